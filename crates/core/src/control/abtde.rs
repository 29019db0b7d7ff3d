//! Adaptive backstepping with TDE and the TDR estimator (ABTDE), document 002
//! ch. 4, eqs. (4.6)–(4.19) read per errata 002: e1 = η1 − η_d,
//! ξ = η̇_d − k1e1, e2 = η2 − ξ (4.6)–(4.8, with ė1 = e2 + ξ − η̇_d),
//! U = −k2e2 − e1 − f − Ĥ + ξ̇ with Ĥ = H_TDE + ε̂ and
//! ε̂(t) = ε̂(t − td) + k3·e2 (4.17)–(4.19; sign in `tde.rs`), τ = M0·U.
//! It is BITDE-R (`bitde.rs`) without the integral term (Γ = 0).

use super::bitde::BacksteppingTde;
use super::tde::Velocity;

/// ABTDE from per-joint gains (Table 4.4: k1 = 15, k2 = 150, k3 = 0.12).
pub fn abtde(k1: Vec<f64>, k2: Vec<f64>, k3: Vec<f64>, velocity: Velocity, smoothing_hz: f64) -> BacksteppingTde {
    let n = k1.len();
    BacksteppingTde::new("ABTDE", k1, k2, k3, vec![0.0; n], velocity, smoothing_hz)
}

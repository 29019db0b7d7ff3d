//! OBSMC, document 000's baseline ("optimal backstepping SMC", ref. [36]): the
//! NABSMC law without the neural uncertainty observer, U = U_eq + U_hit
//! (eqs. 13–15), its gains optimised offline on the nominal model (errata
//! 000; `exorehab.tuning.optimise_obsmc`, gains stored in the experiment files).

use super::nabsmc::Nabsmc;

/// Build OBSMC from its gains.
pub fn obsmc(c: Vec<f64>, lambda: Vec<f64>, k: Vec<f64>, phi: f64, rho: f64) -> Nabsmc {
    Nabsmc::new(c, lambda, k, phi, rho, 1.0, 1.0, 1).without_observer()
}

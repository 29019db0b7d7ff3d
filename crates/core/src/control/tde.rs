//! Time-delay estimation (TDE) and the recursive time-delay-error (TDR)
//! estimator of document 002 (Youcef-Toumi & Ito 1990), written once for
//! every TDE controller (chs. 3–6).
//!
//! With η̇2 = U + f + H (eqs. 3.4, 4.4, 5.4, 6.3), U = M0⁻¹τ and
//! f = −M0⁻¹(C0 q̇ + G0), the lumped uncertainty one sample ago is
//! Ĥ(t) = H(t − td) = η̇2(t − td) − f(t − td) − U(t − td) (eqs. 3.17, 4.19,
//! 5.25, 6.24), td = one control period.
//!
//! How the two terms are obtained, as on hardware (errata 002):
//! - η̇2(t − td): the backward difference of the *measured* velocity. The
//!   drive's velocity is itself a first-order low-pass (cutoff f_v) of the
//!   position difference, so this difference equals LP_fv applied to the
//!   second difference of the position, i.e. to the mean true acceleration
//!   of the last two periods.
//! - f + U at t − td: the previous command *as applied*: τ clamped to the
//!   nominal effort limits, through the nominal forward dynamics M0⁻¹(τ −
//!   C0 q̇ − G0) (one ABA on the previous measured state), averaged over the
//!   last two periods and passed through the same LP_fv (with an exact
//!   velocity, `Velocity::Exact`, the last period's command alone). Matching the
//!   filters is what keeps the estimate H and not a lagged copy of the
//!   command (without it the loop a(t) = v − a(t − D) + a(t − td) is
//!   unstable for a filter lag D ≥ 2 samples).
//!
//! An extra low-pass (`smoothing_hz`, first order, applied to both terms
//! alike, so Ĥ stays an estimate of the low-passed H) trades noise for
//! bandwidth. The thesis does not say how it differentiates; on ETS-MARSE's
//! Hall sensors (0.04° counts at 2 kHz) each count puts a ≈180 rad/s² spike
//! into the raw second difference and the loop goes unstable without it
//! (measured with every TDE controller). The default is 5 Hz (`TDE_SMOOTHING_HZ`): on
//! the ETS-MARSE joint task it gives the same tracking as 10–50 Hz with half
//! the torque noise (docs/experiments.md has the sweep); Ĥ is then a
//! disturbance estimate of 5 Hz bandwidth rather than a one-sample copy.
//!
//! The TDR estimator (eqs. 4.18, 5.26, 6.25): ε̂(t) = ε̂(t − td) + k·σ(t),
//! ε̂ = 0 for t ≤ 0, σ the controller's error signal (e2 or S), and the
//! control law subtracts ε̂ with Ĥ. The thesis prints −k·σ; with U carrying
//! −ε̂ that is positive feedback on σ (σ̇ = … + ε − ε̂ grows σ, ε̂ follows it
//! away). The sign that makes the Lyapunov difference of eqs. (4.22), (6.29)
//! hold, ½k⁻¹(ε̃(t)² − ε̃(t − td)²) = ε̃·σ − (k/2)σ², is +k: ε̂ then
//! converges to the residual ε = H − Ĥ (tests in this file).

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use crate::error::{Error, Result};
use crate::filters::FirstOrder;
use crate::multibody::data::Data;
use crate::multibody::dynamics::aba;
use crate::multibody::model::Model;

/// How the velocity a controller receives was measured, which fixes what
/// the applied command must be paired with.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Velocity {
    /// Exact (ideal sensors): the velocity difference over a period is the
    /// plant's mean acceleration under that period's held command.
    #[default]
    Exact,
    /// Backward position difference through a first-order low-pass of this
    /// cutoff (Hz; ∞ = the raw difference): the difference of two such
    /// velocities is the low-passed mean of the last *two* periods.
    Differenced {
        /// Cutoff of the low-pass (Hz; ∞ = the raw difference).
        cutoff_hz: f64,
    },
}

/// The parameter every TDE law takes for its velocity pairing.
pub const VELOCITY_FILTER_HZ: ParamSpec = ParamSpec {
    default: ParamDefault::Unset,
    meaning: "velocity filter the TDE pairs its commands with (unset: the trial's own velocity measurement)",
    ..ParamSpec::new("velocity_filter_hz", "Hz", Shape::Scalar, 0.0, Bounds::above_or_infinite(0.0))
};

/// The extra low-pass of both TDE terms (module docs: why 5 Hz).
pub const TDE_SMOOTHING_HZ: ParamSpec = ParamSpec {
    meaning: "first-order low-pass of both TDE terms (∞ = none)",
    ..ParamSpec::new("tde_smoothing_hz", "Hz", Shape::Scalar, 5.0, Bounds::above_or_infinite(0.0))
};

/// The velocity measurement a TDE law pairs with: `velocity_filter_hz` if
/// given, else the trial's.
pub fn velocity_of(p: &Params, ctx: &BuildContext<'_>) -> Result<Velocity> {
    Ok(match p.optional_scalar(VELOCITY_FILTER_HZ.name)? {
        Some(cutoff_hz) => Velocity::Differenced { cutoff_hz },
        None => ctx.velocity,
    })
}

/// Ĥ(t) = H(t − td) from measured velocities and the applied commands.
#[derive(Clone, Debug, Default)]
pub struct TimeDelayEstimator {
    velocity: Velocity,
    smoothing_hz: f64,
    /// Measured position at t − td.
    q_prev: Vec<f64>,
    /// Measured velocity at t − td.
    qd_prev: Vec<f64>,
    /// Applied (clamped) torque at t − td.
    tau_prev: Vec<f64>,
    /// Nominal f + U of the period before t − td (for the two-period mean).
    cmd_prev: Vec<f64>,
    cmd_lp: Vec<FirstOrder>,
    acc_smooth: Vec<FirstOrder>,
    cmd_smooth: Vec<FirstOrder>,
    acc: Vec<f64>,
    acc_lp: Vec<f64>,
    h: Vec<f64>,
    samples: usize,
}

impl TimeDelayEstimator {
    /// `velocity`: how the velocity is measured; `smoothing_hz`: the extra
    /// low-pass of both terms (∞ = none).
    pub fn new(velocity: Velocity, smoothing_hz: f64) -> TimeDelayEstimator {
        TimeDelayEstimator { velocity, smoothing_hz, ..Default::default() }
    }

    /// Check the filters and allocate for `n` joints, cleared.
    pub fn configure(&mut self, n: usize) -> Result<()> {
        let cutoff = match self.velocity {
            Velocity::Exact => f64::INFINITY,
            Velocity::Differenced { cutoff_hz } => cutoff_hz,
        };
        for (name, v) in [("velocity_filter_hz", cutoff), ("tde_smoothing_hz", self.smoothing_hz)] {
            if v.is_nan() || v <= 0.0 {
                return Err(Error::argument(name, format!("{v} must be > 0 (inf = no filter)")));
            }
        }
        self.q_prev = vec![0.0; n];
        self.qd_prev = vec![0.0; n];
        self.tau_prev = vec![0.0; n];
        self.cmd_prev = vec![0.0; n];
        self.cmd_lp = vec![FirstOrder::new(1.0, 1.0); n];
        self.acc_smooth = self.cmd_lp.clone();
        self.cmd_smooth = self.cmd_lp.clone();
        self.acc = vec![0.0; n];
        self.acc_lp = vec![0.0; n];
        self.h = vec![0.0; n];
        self.samples = 0;
        Ok(())
    }

    /// Clear the state for a new trial (the filters are set for the control
    /// period at the first `estimate`); allocation-free.
    pub fn clear(&mut self) {
        for v in [
            &mut self.q_prev,
            &mut self.qd_prev,
            &mut self.tau_prev,
            &mut self.cmd_prev,
            &mut self.acc,
            &mut self.acc_lp,
            &mut self.h,
        ] {
            v.fill(0.0);
        }
        for f in self.cmd_lp.iter_mut().chain(self.acc_smooth.iter_mut()).chain(self.cmd_smooth.iter_mut()) {
            *f = FirstOrder::new(1.0, 1.0);
        }
        self.samples = 0;
    }

    /// Update with the current measurement and return Ĥ(t) (0 until a
    /// command has been applied: eq. 4.18's Ĥ = 0 for t ≤ 0).
    pub fn estimate(&mut self, model: &Model, data: &mut Data, qd: &[f64], dt: f64) -> Result<&[f64]> {
        let n = model.dof();
        if self.h.len() != n {
            return Err(Error::argument("controller", "time-delay estimator used before configure"));
        }
        if self.samples == 0 {
            if !(dt > 0.0 && dt.is_finite()) {
                return Err(Error::argument("dt", format!("control period {dt} must be > 0")));
            }
            for i in 0..n {
                let cutoff = match self.velocity {
                    Velocity::Exact => f64::INFINITY,
                    Velocity::Differenced { cutoff_hz } => cutoff_hz,
                };
                self.cmd_lp[i] = FirstOrder::new(cutoff, dt);
                self.acc_smooth[i] = FirstOrder::new(self.smoothing_hz, dt);
                self.cmd_smooth[i] = FirstOrder::new(self.smoothing_hz, dt);
            }
            self.qd_prev.copy_from_slice(qd);
            return Ok(&self.h);
        }
        let cmd = aba(model, data, &self.q_prev, &self.qd_prev, &self.tau_prev, &[])?;
        for i in 0..n {
            // The first period has no predecessor: its own command stands in.
            let before = match self.velocity {
                Velocity::Exact => cmd[i],
                Velocity::Differenced { .. } if self.samples == 1 => cmd[i],
                Velocity::Differenced { .. } => self.cmd_prev[i],
            };
            if self.samples == 1 {
                self.cmd_lp[i].reset(cmd[i]);
            }
            let c = self.cmd_lp[i].step(0.5 * (cmd[i] + before));
            self.cmd_prev[i] = cmd[i];
            self.acc[i] = (qd[i] - self.qd_prev[i]) / dt;
            if self.samples == 1 {
                self.acc_smooth[i].reset(self.acc[i]);
                self.cmd_smooth[i].reset(c);
            }
            self.acc_lp[i] = self.acc_smooth[i].step(self.acc[i]);
            self.h[i] = self.acc_lp[i] - self.cmd_smooth[i].step(c);
        }
        self.qd_prev.copy_from_slice(qd);
        Ok(&self.h)
    }

    /// Record the torque commanded at this sample (clamped to the nominal
    /// effort limits, i.e. what the drives apply) and the state it acts from.
    pub fn record(&mut self, model: &Model, q: &[f64], tau: &[f64]) {
        for (i, j) in model.joints.iter().enumerate() {
            let lim = j.limits.effort;
            self.tau_prev[i] = crate::filters::sat(tau[i], -lim, lim);
        }
        self.q_prev.copy_from_slice(q);
        self.samples += 1;
    }

    /// Ĥ of the last `estimate`.
    pub fn value(&self) -> &[f64] {
        &self.h
    }

    /// η̇2(t − td) of the last `estimate` (measured acceleration).
    pub fn acceleration(&self) -> &[f64] {
        &self.acc
    }

    /// The measured acceleration through the TDE's own low-pass (`smoothing_hz`).
    pub fn smoothed_acceleration(&self) -> &[f64] {
        &self.acc_lp
    }
}

/// ε̂(t) = ε̂(t − td) + k·σ(t), ε̂(0) = 0 (module doc for the sign).
#[derive(Clone, Debug, Default)]
pub struct TdrEstimator {
    /// Gain k per joint (0 = no TDR term); its unit is that of ε̂ over σ's.
    pub k: Vec<f64>,
    eps: Vec<f64>,
}

impl TdrEstimator {
    /// The estimator with gains `k` (allocated by `configure`).
    pub fn new(k: Vec<f64>) -> TdrEstimator {
        TdrEstimator { k, eps: Vec::new() }
    }

    /// Check the gains (`name` in errors) and allocate for `n` joints.
    pub fn configure(&mut self, name: &str, n: usize) -> Result<()> {
        super::check_gains(name, &self.k, n)?;
        self.eps = vec![0.0; n];
        Ok(())
    }

    /// ε̂ = 0.
    pub fn clear(&mut self) {
        self.eps.fill(0.0);
    }

    /// Advance with this sample's error signal and return ε̂(t).
    pub fn update(&mut self, sigma: &[f64]) -> &[f64] {
        for ((e, k), s) in self.eps.iter_mut().zip(&self.k).zip(sigma) {
            *e += k * s;
        }
        &self.eps
    }

    /// ε̂ of the last `update`.
    pub fn value(&self) -> &[f64] {
        &self.eps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::Differentiator;
    use crate::multibody::dynamics::rnea;
    use crate::multibody::robots;

    /// A plant = the nominal model plus a constant joint-torque disturbance
    /// d = M0(q0)·h0, driven by exact computed torque (which knows nothing of
    /// d) along a slow sinusoid; held command, fine Euler substeps; measured
    /// velocity through the drive's differentiator. Returns the estimate's
    /// worst error against the true H = M0(q)⁻¹d after the start-up
    /// transient, and the largest |H|.
    fn run(h0: &[f64], velocity_hz: f64, dt: f64) -> (f64, f64) {
        let model = robots::ets_marse();
        let n = model.dof();
        let mut data = Data::new(&model);
        let q0 = vec![0.3, 0.5, 0.1, 1.2, 0.1, 0.05, 0.05];
        let (mut q, mut qd) = (q0.clone(), vec![0.0; n]);
        let m0 = crate::multibody::dynamics::crba(&model, &mut data, &q0).unwrap().clone();
        let d: Vec<f64> = (m0 * nalgebra::DVector::from_column_slice(h0)).iter().copied().collect();
        let mut tde = TimeDelayEstimator::new(Velocity::Differenced { cutoff_hz: velocity_hz }, f64::INFINITY);
        tde.configure(n).unwrap();
        let mut diff: Vec<Differentiator> = (0..n).map(|_| Differentiator::new(velocity_hz, dt)).collect();
        for (i, f) in diff.iter_mut().enumerate() {
            f.reset(q[i], 0.0);
        }
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        let zero = vec![0.0; n];
        for k in 0..(0.6 / dt) as usize {
            let t = k as f64 * dt;
            let qdm: Vec<f64> = if k == 0 { qd.clone() } else { (0..n).map(|i| diff[i].step(q[i])).collect() };
            let h = tde.estimate(&model, &mut data, &qdm, dt).unwrap().to_vec();
            if t > 0.3 {
                let a_d = aba(&model, &mut data, &q, &zero, &d, &[]).unwrap().clone();
                let a_0 = aba(&model, &mut data, &q, &zero, &zero, &[]).unwrap().clone();
                for i in 0..n {
                    let truth = a_d[i] - a_0[i];
                    worst = worst.max((h[i] - truth).abs());
                    scale = scale.max(truth.abs());
                }
            }
            let v: Vec<f64> = (0..n).map(|i| -100.0 * (q[i] - q0[i] - 0.2 * (3.0 * t).sin()) - 20.0 * qdm[i]).collect();
            let tau = rnea(&model, &mut data, &q, &qdm, &v, &[]).unwrap().clone();
            tde.record(&model, &q, tau.as_slice());
            let sub = 20;
            let hs = dt / sub as f64;
            for _ in 0..sub {
                let total: Vec<f64> = (0..n).map(|i| tau[i] + d[i]).collect();
                let a = aba(&model, &mut data, &q, &qd, &total, &[]).unwrap().clone();
                for i in 0..n {
                    q[i] += hs * qd[i] + 0.5 * hs * hs * a[i];
                    qd[i] += hs * a[i];
                }
            }
        }
        eprintln!("TDE td={dt} fv={velocity_hz}: worst {worst:.4} |H| {scale:.3}");
        (worst, scale)
    }

    #[test]
    fn tde_recovers_an_injected_disturbance_within_a_bound_proportional_to_td() {
        let d = [1.5, -2.0, 0.5, 1.0, -0.8, 0.6, 0.4];
        let (e1, scale) = run(&d, f64::INFINITY, 1e-3);
        let (e2, _) = run(&d, f64::INFINITY, 5e-4);
        assert!(scale > 1.0, "the disturbance must be visible: {scale}");
        assert!(e1 < 0.005 * scale, "TDE error {e1} vs |H| {scale}");
        // Halving td roughly halves the error (first order in td).
        assert!(e2 < 0.6 * e1, "td/2 gives {e2}, td gives {e1}");
    }

    #[test]
    fn tde_with_a_filtered_velocity_matches_the_filter_and_stays_accurate() {
        let d = [1.5, -2.0, 0.5, 1.0, -0.8, 0.6, 0.4];
        let (e, scale) = run(&d, 20.0, 5e-4);
        assert!(e < 0.03 * scale, "TDE error {e} vs |H| {scale} with a 20 Hz velocity filter");
    }

    /// σ̇ = −a σ + (ε − ε̂) with a constant residual ε: the recursion with +k
    /// drives ε̂ → ε and σ → 0; with the printed −k it diverges.
    fn tdr_residual(k: f64) -> (f64, f64) {
        let (dt, a, eps) = (5e-4, 10.0, 3.0);
        // Built directly: `reset` refuses negative gains, the printed sign is tried on purpose.
        let mut tdr = TdrEstimator { k: vec![k], eps: vec![0.0] };
        let mut sigma = 0.0;
        for _ in 0..20_000 {
            let e = tdr.update(&[sigma])[0];
            sigma += dt * (-a * sigma + eps - e);
            if !sigma.is_finite() || sigma.abs() > 1e6 {
                return (f64::INFINITY, sigma);
            }
        }
        ((eps - tdr.value()[0]).abs(), sigma)
    }

    #[test]
    fn tdr_estimator_converges_to_the_residual_and_the_printed_sign_diverges() {
        let (left, sigma) = tdr_residual(0.01);
        assert!(left < 1e-6 && sigma.abs() < 1e-6, "residual left {left}, σ {sigma}");
        // Without the estimator σ settles at ε/a = 0.3.
        let (_, sigma0) = tdr_residual(0.0);
        assert!((sigma0 - 0.3).abs() < 1e-6);
        let (left_neg, _) = tdr_residual(-0.01);
        assert!(left_neg.is_infinite(), "the −k reading should diverge");
    }
}

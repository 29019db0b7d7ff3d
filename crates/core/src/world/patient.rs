//! A virtual patient: someone wearing the robot who intends a path and
//! pushes the handle towards it, whatever the robot does (issue: the
//! active modes need somebody pushing whose intention the test knows).
//!
//! The patient sees the hand with a reaction delay and pushes with a
//! saturated PD law towards the intended path:
//! F = sat_Fmax(K_p (x_int(t) + n(t) − x(t − τ)) + K_d (ẋ_int(t) − ẋ(t − τ))),
//! with n(t) a slow (0.5 Hz low-passed) wander of standard deviation
//! `precision` — a person does not follow a line exactly — and pushes
//! nothing after `stop_time`. Forces only (no moments) at the handle, in
//! base axes; the plant adds them to the dynamics and the F/T sensor
//! measures them. Values by default (ASSUMED, healthy adult guiding a
//! handle): K_p = 300 N/m, K_d = 30 N·s/m, 25 N, 150 ms, 5 mm; the "weak"
//! preset pushes at most 3 N, too little to carry a passive arm through the
//! path alone.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::filters::FirstOrder;

/// How a virtual patient pushes (the push law's parameters), whatever the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatientManner {
    /// Position gain K_p of the push, N/m.
    pub stiffness: f64,
    /// Velocity gain K_d of the push, N·s/m.
    pub damping: f64,
    /// Largest push magnitude F_max, N.
    pub max_force: f64,
    /// Reaction delay τ, s (rounded to whole control periods).
    pub delay: f64,
    /// Standard deviation of the wander n(t) about the path, m.
    pub precision: f64,
    /// Time from which the patient pushes nothing, s (`inf`: never).
    pub stop_time: f64,
}

/// Parameters of a virtual patient: the intended path and the push law.
#[derive(Clone, Debug, PartialEq)]
pub struct PatientConfig {
    /// Intended path sampled at `dt`: positions (m, base frame).
    pub path: Vec<[f64; 3]>,
    /// Sample period of `path`, s.
    pub dt: f64,
    /// How the patient pushes.
    pub manner: PatientManner,
}

impl PatientConfig {
    /// Check that every value is in range and the path is non-empty and finite.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64, zero_ok: bool| {
            if v.is_nan() || v < 0.0 || (!zero_ok && v == 0.0) || v.is_infinite() && name != "stop_time" {
                Err(Error::argument(name, format!("{v} must be finite and {}", if zero_ok { "≥ 0" } else { "> 0" })))
            } else {
                Ok(())
            }
        };
        pos("dt", self.dt, false)?;
        let m = &self.manner;
        pos("stiffness", m.stiffness, true)?;
        pos("damping", m.damping, true)?;
        pos("max_force", m.max_force, true)?;
        pos("delay", m.delay, true)?;
        pos("precision", m.precision, true)?;
        if m.stop_time.is_nan() {
            return Err(Error::argument("stop_time", "must be a time or inf"));
        }
        if self.path.is_empty() || self.path.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::argument("path", "the intended path needs finite positions"));
        }
        Ok(())
    }
}

/// The patient's state during a trial (allocation-free per step).
pub struct VirtualPatient {
    /// The patient's parameters.
    pub config: PatientConfig,
    /// Ring buffer of the hand's (position, velocity), one per control period.
    history: Vec<[f64; 6]>,
    head: usize,
    filled: usize,
    lag: usize,
    rng: ChaCha8Rng,
    wander: [FirstOrder; 3],
    force: [f64; 3],
}

impl VirtualPatient {
    /// `control_dt`: the period at which `push` is called.
    pub fn new(config: PatientConfig, control_dt: f64, seed: u64) -> Result<VirtualPatient> {
        config.validate()?;
        let lag = (config.manner.delay / control_dt).round() as usize;
        // The wander is white noise through 0.5 Hz; its std is scaled to `precision`.
        let mut wander = [FirstOrder::new(0.5, control_dt); 3];
        for w in wander.iter_mut() {
            w.reset(0.0);
        }
        Ok(VirtualPatient {
            config,
            history: vec![[0.0; 6]; lag + 1],
            head: 0,
            filled: 0,
            lag,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x9A71_E27A),
            wander,
            force: [0.0; 3],
        })
    }

    /// The intended position and velocity at time t (held at the ends).
    pub fn intention(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let c = &self.config;
        let k = ((t / c.dt).floor().max(0.0) as usize).min(c.path.len() - 1);
        let k1 = (k + 1).min(c.path.len() - 1);
        let a = Vector3::from(c.path[k]);
        let b = Vector3::from(c.path[k1]);
        let u = ((t - k as f64 * c.dt) / c.dt).clamp(0.0, 1.0);
        let v = if k1 > k { (b - a) / c.dt } else { Vector3::zeros() };
        (a + (b - a) * u, v)
    }

    /// Record the hand's true state at time t and return the force the
    /// patient applies over the next period (N, base axes).
    pub fn push(&mut self, t: f64, x: &Vector3<f64>, v: &Vector3<f64>) -> [f64; 3] {
        let n = self.history.len();
        self.history[self.head] = [x.x, x.y, x.z, v.x, v.y, v.z];
        self.head = (self.head + 1) % n;
        self.filled = (self.filled + 1).min(n);
        let c = &self.config;
        // The perceived state: `lag` periods old (the oldest there is at the start).
        let idx = if self.filled < n { 0 } else { self.head };
        let seen = self.history[idx];
        let scale = c.manner.precision * (2.0 * 0.5 / (1.0 - (-2.0 * std::f64::consts::PI * 0.5 * c.dt).exp())).sqrt();
        let mut noise = [0.0; 3];
        for (k, w) in self.wander.iter_mut().enumerate() {
            let g: f64 = StandardNormal.sample(&mut self.rng);
            noise[k] = w.step(g * scale);
        }
        if t >= c.manner.stop_time {
            self.force = [0.0; 3];
            return self.force;
        }
        let (xi, vi) = self.intention(t);
        let mut f = [0.0; 3];
        for k in 0..3 {
            f[k] = c.manner.stiffness * (xi[k] + noise[k] - seen[k]) + c.manner.damping * (vi[k] - seen[3 + k]);
        }
        let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        if norm > c.manner.max_force && norm > 0.0 {
            for x in f.iter_mut() {
                *x *= c.manner.max_force / norm;
            }
        }
        self.force = f;
        f
    }

    /// The force returned by the last `push` (N, base axes).
    pub fn force(&self) -> [f64; 3] {
        self.force
    }

    /// The reaction delay in control periods.
    pub fn lag_samples(&self) -> usize {
        self.lag
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> PatientConfig {
        PatientConfig {
            path: (0..1000).map(|k| [k as f64 * 1e-4, 0.0, 0.0]).collect(),
            dt: 1e-3,
            manner: PatientManner {
                stiffness: 300.0,
                damping: 0.0,
                max_force: 25.0,
                delay: 0.1,
                precision: 0.0,
                stop_time: 0.5,
            },
        }
    }

    #[test]
    fn pushes_towards_the_intention_with_delay_saturation_and_stops() {
        let mut p = VirtualPatient::new(cfg(), 1e-3, 1).unwrap();
        assert_eq!(p.lag_samples(), 100);
        let mut last = [0.0; 3];
        for k in 0..600 {
            let t = k as f64 * 1e-3;
            // The hand stays at the origin; until 0.1 s it is seen at the origin too.
            last = p.push(t, &Vector3::zeros(), &Vector3::zeros());
            if k == 200 {
                // Intention at 0.2 s is 0.02 m ahead: 300 · 0.02 = 6 N.
                assert!((last[0] - 6.0).abs() < 0.31, "{last:?}");
            }
            if k == 499 {
                // 0.05 m ahead would be 15 N; the limit is 25 N.
                assert!(last[0] <= 25.0 + 1e-12 && last[0] > 14.0);
            }
        }
        assert_eq!(last, [0.0; 3], "it stops pushing after stop_time");
        let mut bad = cfg();
        bad.manner.max_force = -1.0;
        assert!(VirtualPatient::new(bad, 1e-3, 1).is_err());
    }

    #[test]
    fn the_delay_is_in_the_perceived_hand_position() {
        let mut c = cfg();
        c.manner.stop_time = f64::INFINITY;
        let mut p = VirtualPatient::new(c, 1e-3, 1).unwrap();
        // The hand jumps to the intention at 0.3 s; the push reacts 0.1 s later.
        let mut f_before = 0.0;
        for k in 0..500 {
            let t = k as f64 * 1e-3;
            let x = if t >= 0.3 { p.intention(t).0 } else { Vector3::zeros() };
            let f = p.push(t, &x, &Vector3::zeros());
            if k == 390 {
                f_before = f[0];
            }
            if k == 420 {
                // Seen at 0.32 s on the path: only the path's advance over the
                // delay is left, 300 N/m · 0.1 m/s · 0.1 s = 3 N (11.7 N before).
                assert!((f[0] - 3.0).abs() < 1e-6 && (f_before - 11.7).abs() < 1e-6, "{} vs {}", f[0], f_before);
            }
        }
    }
}

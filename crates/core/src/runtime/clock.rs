//! The reference's clock in a session: the task's time, which runs at the
//! control rate while the session runs, stands still while it is paused,
//! held safe or stopped, and never jumps back into motion. Every start of
//! motion (the session's start, a resume, the end of an approach after a
//! reset) goes through a lead-in: the clock's rate ρ rises from 0 to 1
//! along the minimum-jerk profile ρ(s) = 10s³ − 15s⁴ + 6s⁵, s = t/T, so the
//! reference leaves rest smoothly and joins the task at the task's own
//! speed. With ρ, the reference is the task warped in time, τ(t):
//! q_r = q(τ), q̇_r = ρ q̇(τ), q̈_r = ρ² q̈(τ) + ρ̇ q̇(τ).
//!
//! T is the longer of the torque ramp and the time that keeps the lead-in's
//! jerk, ρ̈·|q̇|, within the session's `approach_jerk` (ρ̈ peaks at 5.77/T²).
//!
//! Without a lead-in (ramp_in_s = 0 and no stop of the clock) the clock is
//! exactly k·T at cycle k, as in a batch trial.

/// Peak of the minimum-jerk profile's second derivative, in 1/T² (10√3/3).
const RHO_DDOT_PEAK: f64 = 5.773502691896258;

/// The reference's clock (module docs).
#[derive(Clone, Debug, Default)]
pub struct RefClock {
    /// Task time at the last origin (s).
    base: f64,
    /// Cycles advanced at full rate since the origin.
    steps: u64,
    /// A lead-in under way: cycles done and its length in cycles.
    lead: Option<(u64, u64)>,
    /// The last cycle's rate ρ and its derivative ρ̇ (1/s).
    rho: f64,
    rho_dot: f64,
}

impl RefClock {
    /// A clock at task time 0, running at full rate.
    pub fn new() -> RefClock {
        RefClock { rho: 1.0, ..RefClock::default() }
    }

    /// The task time of the next advancing cycle (s).
    pub fn now(&self, dt: f64) -> f64 {
        match self.lead {
            None => self.base + self.steps as f64 * dt,
            Some((j, n)) => {
                let t = n as f64 * dt;
                let s = j as f64 / n as f64;
                self.base + t * s.powi(4) * (2.5 - 3.0 * s + s * s)
            }
        }
    }

    /// Begin a lead-in of `duration` s from the present task time.
    pub fn lead_in(&mut self, duration: f64, dt: f64) {
        self.base = self.now(dt);
        self.steps = 0;
        let n = (duration / dt).ceil() as u64;
        self.lead = (n > 0).then_some((0, n));
    }

    /// Whether a lead-in is under way.
    pub fn leading(&self) -> bool {
        self.lead.is_some()
    }

    /// The rate ρ and its derivative ρ̇ at the time `now` gives.
    pub fn rate(&self, dt: f64) -> (f64, f64) {
        match self.lead {
            None => (1.0, 0.0),
            Some((j, n)) => {
                let s = j as f64 / n as f64;
                let t = n as f64 * dt;
                (s * s * s * (10.0 - 15.0 * s + 6.0 * s * s), 30.0 * s * s * (1.0 - s) * (1.0 - s) / t)
            }
        }
    }

    /// Advance one cycle (after the cycle's reference was taken at `now`).
    pub fn advance(&mut self, dt: f64) {
        let (rho, rho_dot) = self.rate(dt);
        self.rho = rho;
        self.rho_dot = rho_dot;
        match &mut self.lead {
            None => self.steps += 1,
            Some((j, n)) => {
                *j += 1;
                if *j >= *n {
                    // The lead-in's end: the task time it reached is the new origin.
                    self.base += *n as f64 * dt * 0.5;
                    self.steps = 0;
                    self.lead = None;
                }
            }
        }
    }

    /// A lead-in's length (s): at least `ramp_s`, and long enough that its
    /// jerk ρ̈·|q̇| stays within `jerk` for a reference speed `speed` (rad/s)
    /// at the join.
    pub fn lead_in_duration(ramp_s: f64, speed: f64, jerk: f64) -> f64 {
        ramp_s.max((RHO_DDOT_PEAK * speed / jerk).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_lead_in_the_clock_is_the_cycle_count() {
        let (mut c, dt) = (RefClock::new(), 1.0 / 2000.0);
        for k in 0..5000u64 {
            assert_eq!(c.now(dt), k as f64 * dt);
            c.advance(dt);
        }
    }

    #[test]
    fn a_lead_in_starts_at_rest_and_joins_at_full_rate_continuously() {
        let (mut c, dt) = (RefClock::new(), 0.01);
        for _ in 0..10 {
            c.advance(dt);
        }
        let t0 = c.now(dt);
        c.lead_in(1.0, dt);
        assert_eq!(c.now(dt), t0, "no jump at the start");
        assert_eq!(c.rate(dt), (0.0, 0.0), "from rest");
        let mut last = t0;
        for _ in 0..100 {
            c.advance(dt);
            let now = c.now(dt);
            assert!(now >= last && now - last <= dt * 1.0001, "monotone, never faster than real time");
            last = now;
        }
        assert!(!c.leading());
        // T·∫ρ = T/2: half the lead-in's length of task time.
        assert!((c.now(dt) - (t0 + 0.5)).abs() < 1e-12, "{}", c.now(dt));
        c.advance(dt);
        assert!((c.now(dt) - (t0 + 0.5 + dt)).abs() < 1e-12, "full rate after it");
    }
}

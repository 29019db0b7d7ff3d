//! A planned approach: the move from where the arm is held back to the
//! reference, after a reset. Each joint follows a quintic from rest at the
//! held posture to the reference's position, velocity and acceleration at
//! the time the reference was frozen, all joints over one duration T: the
//! shortest (to a control period) whose peak speed and peak jerk stay within
//! the session's `approach_speed` and `approach_jerk`. Peak values are
//! found on a fine grid of the normalised polynomial, so the bound holds
//! whatever the boundary velocities.
//!
//! Planned once per reset on the loop's thread into buffers sized at the
//! start (no allocation).

/// Samples of the normalised quintic a duration is checked on.
const GRID: usize = 256;

/// Longest approach (s): a reference too far or too fast for the limits is
/// still reached, slowly, and a session that cannot reach it at all (a
/// target speed over the limit) is reached in this time at the target's
/// own speed.
pub const MAX_APPROACH_S: f64 = 60.0;

/// A joint-space approach (module docs).
#[derive(Clone, Debug)]
pub struct Approach {
    /// Per joint, the quintic's coefficients in normalised time s ∈ [0, 1]:
    /// q(s) = Σ c_k s^k.
    c: Vec<[f64; 6]>,
    /// Duration (s).
    duration: f64,
    /// Cycles it spans, and how many have been sampled.
    cycles: u64,
    done: u64,
    active: bool,
}

impl Approach {
    /// An inactive approach for `n` joints.
    pub fn new(n: usize) -> Approach {
        Approach { c: vec![[0.0; 6]; n], duration: 0.0, cycles: 0, done: 0, active: false }
    }

    /// Whether an approach is under way.
    pub fn active(&self) -> bool {
        self.active
    }

    /// Its duration (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Cancel it (a fault, an e-stop).
    pub fn cancel(&mut self) {
        self.active = false;
    }

    /// Plan the move from rest at `from` to `target` (position, velocity,
    /// acceleration) at period `dt`, within `speed` (rad/s) and `jerk`
    /// (rad/s³) on every joint.
    pub fn plan(&mut self, from: &[f64], target: [&[f64]; 3], dt: f64, speed: f64, jerk: f64) {
        let [to, v1, a1] = target;
        let coeffs = |t: f64, i: usize| -> [f64; 6] {
            // Rest at s = 0; position, velocity and acceleration of the target at s = 1,
            // velocities in normalised time (× T) and accelerations (× T²).
            let d = to[i] - from[i];
            let (v, a) = (v1[i] * t, a1[i] * t * t);
            let c3 = 10.0 * d - 4.0 * v + 0.5 * a;
            let c4 = -15.0 * d + 7.0 * v - a;
            let c5 = 6.0 * d - 3.0 * v + 0.5 * a;
            [from[i], 0.0, 0.0, c3, c4, c5]
        };
        let peaks = |t: f64| -> (f64, f64) {
            let (mut vmax, mut jmax) = (0.0f64, 0.0f64);
            for i in 0..from.len() {
                let c = coeffs(t, i);
                for g in 0..=GRID {
                    let s = g as f64 / GRID as f64;
                    let v = 3.0 * c[3] * s * s + 4.0 * c[4] * s * s * s + 5.0 * c[5] * s.powi(4);
                    let j = 6.0 * c[3] + 24.0 * c[4] * s + 60.0 * c[5] * s * s;
                    vmax = vmax.max(v.abs() / t);
                    jmax = jmax.max(j.abs() / (t * t * t));
                }
            }
            (vmax, jmax)
        };
        // A target moving faster than the approach limit is reached at its own speed.
        let target_speed = v1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let speed = speed.max(1.05 * target_speed);
        let d = (0..from.len()).fold(0.0f64, |m, i| m.max((to[i] - from[i]).abs()));
        // Rest-to-rest lower bounds (1.875 d/T ≤ speed, 60 d/T³ ≤ jerk), then longer until both hold.
        let mut t = (1.875 * d / speed).max((60.0 * d / jerk).cbrt()).max(dt);
        for _ in 0..200 {
            let (v, j) = peaks(t);
            if (v <= speed && j <= jerk) || t >= MAX_APPROACH_S {
                break;
            }
            t *= 1.05;
        }
        let t = t.min(MAX_APPROACH_S);
        let cycles = (t / dt).ceil().max(1.0) as u64;
        let t = cycles as f64 * dt;
        for i in 0..from.len() {
            self.c[i] = coeffs(t, i);
        }
        self.duration = t;
        self.cycles = cycles;
        self.done = 0;
        self.active = true;
    }

    /// The next sample (q, q̇, q̈) into the buffers; the approach ends after
    /// the sample before the target (the reference's own clock takes over
    /// at the target).
    pub fn next(&mut self, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        let s = self.done as f64 / self.cycles as f64;
        let t = self.duration;
        for (i, c) in self.c.iter().enumerate() {
            q[i] = c[0] + s * s * s * (c[3] + s * (c[4] + s * c[5]));
            qd[i] = s * s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])) / t;
            qdd[i] = s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5])) / (t * t);
        }
        self.done += 1;
        if self.done >= self.cycles {
            self.active = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_approach_reaches_its_target_within_its_speed_and_jerk() {
        let (from, to) = ([0.0, 1.0], [0.7, 0.2]);
        let (v1, a1) = ([0.2, -0.1], [0.0, 0.3]);
        let (dt, speed, jerk) = (1e-3, 0.5, 5.0);
        let mut a = Approach::new(2);
        a.plan(&from, [&to, &v1, &a1], dt, speed, jerk);
        let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let mut samples = Vec::new();
        while a.active() {
            a.next(&mut q, &mut qd, &mut qdd);
            samples.push((q, qd, qdd));
        }
        assert_eq!(samples[0].0, from, "starts where the arm is held");
        assert_eq!(samples[0].1, [0.0; 2], "from rest");
        // Finite differences of the samples: speed and jerk within bounds.
        for w in samples.windows(2) {
            for i in 0..2 {
                let v = (w[1].0[i] - w[0].0[i]) / dt;
                assert!(v.abs() <= speed * 1.001, "speed {v}");
            }
        }
        for w in samples.windows(2) {
            for i in 0..2 {
                let j = (w[1].2[i] - w[0].2[i]) / dt;
                assert!(j.abs() <= jerk * 1.01, "jerk {j}");
            }
        }
        // One period past the last sample is the target (the reference's own clock takes over there).
        let (last_q, last_qd, _) = samples.last().copied().unwrap();
        for i in 0..2 {
            assert!((last_q[i] + last_qd[i] * dt - to[i]).abs() < 1e-5, "joint {i}: {last_q:?} → {to:?}");
        }
        // Not needlessly slow: one of the two limits is nearly reached (the search steps by 5 %).
        let peak = |f: &dyn Fn(&(f64, f64)) -> f64| {
            samples
                .windows(2)
                .flat_map(|w| (0..2).map(move |i| (w[0], w[1], i)))
                .map(|(a, b, i)| f(&(a.0[i] - b.0[i], a.2[i] - b.2[i])))
                .fold(0.0, f64::max)
        };
        let (v, j) = (peak(&|d| d.0.abs() / dt), peak(&|d| d.1.abs() / dt));
        assert!(v > 0.85 * speed || j > 0.85 * jerk, "peak speed {v}, jerk {j}: slower than it need be");
    }
}

//! Reference generators ("tasks"): each gives q_d, q̇_d, q̈_d for every joint
//! at any time, continuous and consistent (q̇_d, q̈_d are the exact
//! derivatives of q_d), and is checked against the joint range before a
//! trial starts. Cartesian tasks also give x_d, ẋ_d, ẍ_d.

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector, Vector3};

use crate::error::{Error, Result};
use crate::multibody::kinematics::{fk, frame_jacobian};
use crate::multibody::model::{FrameId, Model};
use crate::Data;

/// Quintic smoothstep s(u) = 10u³ − 15u⁴ + 6u⁵ and its derivatives in u;
/// the minimum-jerk profile (Flash & Hogan 1985). Clamped outside [0, 1].
#[inline]
pub fn min_jerk(u: f64) -> (f64, f64, f64) {
    if u <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let u2 = u * u;
        let u3 = u2 * u;
        (
            10.0 * u3 - 15.0 * u3 * u + 6.0 * u3 * u2,
            30.0 * u2 - 60.0 * u3 + 30.0 * u3 * u,
            60.0 * u - 180.0 * u2 + 120.0 * u3,
        )
    }
}

/// ∫₀ᵘ s(v) dv for the smoothstep (u clamped to [0, 1], linear beyond).
#[inline]
fn min_jerk_integral(u: f64) -> f64 {
    if u <= 0.0 {
        0.0
    } else if u >= 1.0 {
        0.5 + (u - 1.0)
    } else {
        let u4 = u * u * u * u;
        2.5 * u4 - 3.0 * u4 * u + u4 * u * u
    }
}

/// One segment of a piecewise sinusoid: from `start` (s) on, per joint
/// amplitude (rad) and frequency (Hz).
#[derive(Clone, Debug, PartialEq)]
pub struct SineSegment {
    /// Time at which the segment starts, s.
    pub start: f64,
    /// Amplitude per joint, rad.
    pub amplitude: Vec<f64>,
    /// Frequency per joint, Hz.
    pub frequency: Vec<f64>,
}

/// A reference generator.
#[derive(Clone, Debug, PartialEq)]
pub enum Task {
    /// q = offset + A·sin(2πf t + φ) per joint; A = 0 holds the offset.
    Sinusoid {
        /// Amplitude A per joint, rad.
        amplitude: Vec<f64>,
        /// Frequency f per joint, Hz.
        frequency: Vec<f64>,
        /// Phase φ per joint, rad.
        phase: Vec<f64>,
        /// Centre position per joint, rad.
        offset: Vec<f64>,
        /// Length of the task, s.
        duration: f64,
    },
    /// Amplitude and frequency switch at segment starts. The phase is carried
    /// across a switch (errata 000) and amplitude and frequency blend over
    /// `blend` seconds with a minimum-jerk profile, so q, q̇ and q̈ stay
    /// continuous (a bare switch would jump in position when sin φ ≠ 0).
    PiecewiseSinusoid {
        /// Segments in order of start time.
        segments: Vec<SineSegment>,
        /// Phase per joint at the first segment's start, rad.
        phase: Vec<f64>,
        /// Centre position per joint, rad.
        offset: Vec<f64>,
        /// Blend time of amplitude and frequency after a switch, s.
        blend: f64,
        /// Length of the task, s.
        duration: f64,
    },
    /// From `initial` to `target` at `time`; `rise` > 0 makes the transition a
    /// minimum-jerk move of that length, `rise` = 0 an ideal step (q̇_d = q̈_d = 0).
    Step {
        /// Position per joint before the step, rad.
        initial: Vec<f64>,
        /// Position per joint after the step, rad.
        target: Vec<f64>,
        /// Time at which the step starts, s.
        time: f64,
        /// Duration of the minimum-jerk transition, s (0: ideal step).
        rise: f64,
        /// Length of the task, s.
        duration: f64,
    },
    /// Minimum-jerk point-to-point from `start` to `goal` over [t0, t0 + move_time].
    MinJerk {
        /// Start position per joint, rad.
        start: Vec<f64>,
        /// Goal position per joint, rad.
        goal: Vec<f64>,
        /// Time at which the move starts, s.
        t0: f64,
        /// Duration of the move, s.
        move_time: f64,
        /// Length of the task, s.
        duration: f64,
    },
    /// Back and forth between `low` and `high` at `speed` (rad/s) per joint,
    /// trapezoidal velocity with acceleration `accel` (rad/s²) at the turns;
    /// joints with speed 0 hold `low`. Starts at `low`, moving up.
    ConstantSpeed {
        /// Lower turning point per joint, rad.
        low: Vec<f64>,
        /// Upper turning point per joint, rad.
        high: Vec<f64>,
        /// Cruise speed per joint, rad/s (0: hold `low`).
        speed: Vec<f64>,
        /// Acceleration at the turns, rad/s² (all joints).
        accel: f64,
        /// Length of the task, s.
        duration: f64,
    },
    /// Joint trajectory sampled at `dt` (used for Cartesian tasks after IK),
    /// interpolated by quintic Hermite polynomials.
    Sampled {
        /// Sample period, s.
        dt: f64,
        /// Joint positions, rad, sample-major (sample k, joint i at `k·n + i`).
        q: Vec<f64>,
        /// Joint velocities, rad/s, same layout as `q`.
        qd: Vec<f64>,
        /// Joint accelerations, rad/s², same layout as `q`.
        qdd: Vec<f64>,
        /// Desired frame position, velocity, acceleration per sample, `[x_d; ẋ_d; ẍ_d]` (m, m/s, m/s², base frame).
        x: Vec<[f64; 9]>,
        /// Length of the task, s.
        duration: f64,
    },
}

impl Task {
    /// A reference standing still at `q` for `duration` s (a sinusoid of
    /// zero amplitude): a hold, a rest posture, a start away from the arm.
    pub fn still(q: &[f64], duration: f64) -> Task {
        let n = q.len();
        Task::Sinusoid {
            amplitude: vec![0.0; n],
            frequency: vec![0.0; n],
            phase: vec![0.0; n],
            offset: q.to_vec(),
            duration,
        }
    }

    /// The peak speed per joint of `n` (rad/s), sampled every millisecond over
    /// the task's duration: what a session checks against its speed limits.
    pub fn peak_speed(&self, n: usize) -> Vec<f64> {
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut peak = vec![0.0f64; n];
        let steps = (self.duration() * 1000.0).ceil().clamp(1.0, 1e7) as usize;
        for k in 0..=steps {
            self.sample(k as f64 * 1e-3, &mut q, &mut qd, &mut qdd);
            for (p, v) in peak.iter_mut().zip(&qd) {
                if v.is_finite() {
                    *p = p.max(v.abs());
                }
            }
        }
        peak
    }

    /// Length of the task, s.
    pub fn duration(&self) -> f64 {
        match self {
            Task::Sinusoid { duration, .. }
            | Task::PiecewiseSinusoid { duration, .. }
            | Task::Step { duration, .. }
            | Task::MinJerk { duration, .. }
            | Task::ConstantSpeed { duration, .. }
            | Task::Sampled { duration, .. } => *duration,
        }
    }

    /// Number of joints the task drives.
    pub fn dof(&self) -> usize {
        match self {
            Task::Sinusoid { offset, .. } | Task::PiecewiseSinusoid { offset, .. } => offset.len(),
            Task::Step { initial, .. } => initial.len(),
            Task::MinJerk { start, .. } => start.len(),
            Task::ConstantSpeed { low, .. } => low.len(),
            Task::Sampled { q, x, .. } => q.len() / x.len().max(1),
        }
    }

    /// Desired position, velocity and acceleration at time t (allocation-free).
    pub fn sample(&self, t: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        match self {
            Task::Sinusoid { amplitude, frequency, phase, offset, .. } => {
                for i in 0..offset.len() {
                    let w = 2.0 * PI * frequency[i];
                    let (s, c) = (w * t + phase[i]).sin_cos();
                    q[i] = offset[i] + amplitude[i] * s;
                    qd[i] = amplitude[i] * w * c;
                    qdd[i] = -amplitude[i] * w * w * s;
                }
            }
            Task::PiecewiseSinusoid { segments, phase, offset, blend, .. } => {
                for i in 0..offset.len() {
                    let (a, ad, add, ph, phd, phdd) = piecewise_state(segments, i, t, *blend, phase[i]);
                    let (s, c) = ph.sin_cos();
                    q[i] = offset[i] + a * s;
                    qd[i] = ad * s + a * phd * c;
                    qdd[i] = add * s + 2.0 * ad * phd * c + a * (phdd * c - phd * phd * s);
                }
            }
            Task::Step { initial, target, time, rise, .. } => {
                for i in 0..initial.len() {
                    let d = target[i] - initial[i];
                    if *rise > 0.0 {
                        let (s, sd, sdd) = min_jerk((t - time) / rise);
                        q[i] = initial[i] + d * s;
                        qd[i] = d * sd / rise;
                        qdd[i] = d * sdd / (rise * rise);
                    } else {
                        q[i] = if t >= *time { target[i] } else { initial[i] };
                        qd[i] = 0.0;
                        qdd[i] = 0.0;
                    }
                }
            }
            Task::MinJerk { start, goal, t0, move_time, .. } => {
                let (s, sd, sdd) = min_jerk((t - t0) / move_time);
                for i in 0..start.len() {
                    let d = goal[i] - start[i];
                    q[i] = start[i] + d * s;
                    qd[i] = d * sd / move_time;
                    qdd[i] = d * sdd / (move_time * move_time);
                }
            }
            Task::ConstantSpeed { low, high, speed, accel, .. } => {
                for i in 0..low.len() {
                    (q[i], qd[i], qdd[i]) = trapezoid_wave(low[i], high[i], speed[i], *accel, t);
                }
            }
            Task::Sampled { dt, q: qs, qd: qds, qdd: qdds, x, .. } => {
                // Quintic Hermite interpolation of (q, q̇, q̈) between samples:
                // exact at the samples, and q̇, q̈ are the exact derivatives of q.
                let n = qs.len() / x.len();
                let last = x.len() - 1;
                let k = ((t / dt).floor().max(0.0) as usize).min(last.saturating_sub(1));
                let h = *dt;
                let tau = ((t - k as f64 * h) / h).clamp(0.0, 1.0);
                for i in 0..n {
                    let (p0, v0, a0) = (qs[k * n + i], qds[k * n + i], qdds[k * n + i]);
                    let k1 = (k + 1).min(last);
                    let (p1, v1, a1) = (qs[k1 * n + i], qds[k1 * n + i], qdds[k1 * n + i]);
                    let (dp, hv0, hv1, ha0, ha1) = (p1 - p0, h * v0, h * v1, h * h * a0, h * h * a1);
                    let c2 = 0.5 * ha0;
                    let c3 = 10.0 * dp - 6.0 * hv0 - 4.0 * hv1 - 1.5 * ha0 + 0.5 * ha1;
                    let c4 = -15.0 * dp + 8.0 * hv0 + 7.0 * hv1 + 1.5 * ha0 - ha1;
                    let c5 = 6.0 * dp - 3.0 * hv0 - 3.0 * hv1 - 0.5 * ha0 + 0.5 * ha1;
                    let t2 = tau * tau;
                    let t3 = t2 * tau;
                    q[i] = p0 + hv0 * tau + c2 * t2 + c3 * t3 + c4 * t3 * tau + c5 * t3 * t2;
                    qd[i] = (hv0 + 2.0 * c2 * tau + 3.0 * c3 * t2 + 4.0 * c4 * t3 + 5.0 * c5 * t3 * tau) / h;
                    qdd[i] = (2.0 * c2 + 6.0 * c3 * tau + 12.0 * c4 * t2 + 20.0 * c5 * t3) / (h * h);
                }
            }
        }
    }

    /// Desired Cartesian position, velocity, acceleration of a Cartesian task.
    pub fn cartesian(&self, t: f64) -> Option<[f64; 9]> {
        match self {
            Task::Sampled { dt, x, .. } if !x.is_empty() => {
                let k = ((t / dt).round().max(0.0) as usize).min(x.len() - 1);
                Some(x[k])
            }
            _ => None,
        }
    }

    /// Check sizes, values and the joint range over the whole task (sampled
    /// every millisecond and at the end).
    pub fn validate(&self, model: &Model) -> Result<()> {
        self.validate_watched(model, &mut |_| Ok(()))
    }

    /// [`Task::validate`], calling `watch` with the time reached every
    /// 65,536 samples (a 10,000 s task has 10 million): an error from it
    /// (a pending Ctrl-C) stops the check.
    pub fn validate_watched(&self, model: &Model, watch: &mut dyn FnMut(f64) -> Result<()>) -> Result<()> {
        let n = model.dof();
        let err = |m: String| Err(Error::argument("task", m));
        if self.dof() != n {
            return err(format!("drives {} joints, the robot '{}' has {n}", self.dof(), model.name));
        }
        let d = self.duration();
        if !(d.is_finite() && d > 0.0) {
            return err(format!("duration {d} s must be finite and > 0"));
        }
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let steps = ((d / 1e-3).ceil() as usize).clamp(1, 10_000_000);
        for k in 0..=steps {
            let t = d * k as f64 / steps as f64;
            if k % 65_536 == 65_535 {
                watch(t)?;
            }
            self.sample(t, &mut q, &mut qd, &mut qdd);
            for (i, j) in model.joints.iter().enumerate() {
                let v = [q[i], qd[i], qdd[i]];
                if v.iter().any(|x| !x.is_finite()) {
                    return err(format!("reference of joint '{}' is not finite at t = {t:.3} s", j.name));
                }
                let tol = 1e-9;
                if q[i] < j.limits.lower - tol || q[i] > j.limits.upper + tol {
                    return err(format!(
                        "leaves the range of joint '{}' at t = {t:.3} s: q = {:.2}° outside [{:.2}°, {:.2}°]",
                        j.name,
                        q[i].to_degrees(),
                        j.limits.lower.to_degrees(),
                        j.limits.upper.to_degrees()
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Amplitude, phase and their derivatives of joint i of a piecewise sinusoid.
///
/// Phase φ(t) = φ0 + 2π∫f; in segment k ≥ 1, f = f_k + (f_{k−1} − f_k)(1 − s(u))
/// and A = A_{k−1} + (A_k − A_{k−1}) s(u), u = (t − start_k)/blend, s the
/// smoothstep; ∫(1 − s) over the blend has the closed form u − S(u).
fn piecewise_state(segs: &[SineSegment], i: usize, t: f64, blend: f64, phase0: f64) -> (f64, f64, f64, f64, f64, f64) {
    let b = blend.max(1e-9);
    let mut phase =
        phase0 + 2.0 * PI * segs[0].frequency[i] * (t.min(segs.get(1).map_or(t, |s| s.start)) - segs[0].start);
    let mut current = 0;
    for k in 1..segs.len() {
        let start = segs[k].start;
        if t <= start {
            break;
        }
        current = k;
        let end = segs.get(k + 1).map_or(f64::INFINITY, |s| s.start);
        let dt = t.min(end) - start;
        let (f_old, f_new) = (segs[k - 1].frequency[i], segs[k].frequency[i]);
        let uc = (dt / b).min(1.0);
        phase += 2.0 * PI * (f_new * dt + (f_old - f_new) * b * (uc - min_jerk_integral(uc)));
    }
    if current == 0 {
        return (segs[0].amplitude[i], 0.0, 0.0, phase, 2.0 * PI * segs[0].frequency[i], 0.0);
    }
    let (prev, seg) = (&segs[current - 1], &segs[current]);
    let (s, sd, sdd) = min_jerk((t - seg.start) / b);
    let (f_old, f_new) = (prev.frequency[i], seg.frequency[i]);
    let (a_old, a_new) = (prev.amplitude[i], seg.amplitude[i]);
    let freq = f_new + (f_old - f_new) * (1.0 - s);
    let freq_d = (f_new - f_old) * sd / b;
    let amp = a_old + (a_new - a_old) * s;
    (amp, (a_new - a_old) * sd / b, (a_new - a_old) * sdd / (b * b), phase, 2.0 * PI * freq, 2.0 * PI * freq_d)
}

/// Position, velocity, acceleration of a periodic trapezoidal-velocity sweep.
fn trapezoid_wave(low: f64, high: f64, speed: f64, accel: f64, t: f64) -> (f64, f64, f64) {
    let span = high - low;
    if speed <= 0.0 || span <= 0.0 {
        return (low, 0.0, 0.0);
    }
    // One stroke low → high: accelerate to v (or less if the span is short), cruise, decelerate.
    let mut v = speed;
    let mut ta = v / accel;
    if accel * ta * ta > span {
        ta = (span / accel).sqrt();
        v = accel * ta;
    }
    let tc = (span - accel * ta * ta) / v;
    let stroke = 2.0 * ta + tc;
    let period = 2.0 * stroke;
    let tm = t.rem_euclid(period);
    let (dir, ts) = if tm < stroke { (1.0, tm) } else { (-1.0, tm - stroke) };
    let (p, pv, pa) = if ts < ta {
        (0.5 * accel * ts * ts, accel * ts, accel)
    } else if ts < ta + tc {
        (0.5 * accel * ta * ta + v * (ts - ta), v, 0.0)
    } else {
        let r = stroke - ts;
        (span - 0.5 * accel * r * r, accel * r, -accel)
    };
    if dir > 0.0 {
        (low + p, pv, pa)
    } else {
        (high - p, -pv, -pa)
    }
}

/// How a Cartesian path becomes a joint reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CartesianIk {
    /// First-order damped-least-squares resolved rate with position
    /// feedback, clamped to the joint range; q̇, q̈ by central differences.
    Dls,
    /// Document 002 eq. (5.1): θ̇_d = J⁺ẋ_d, θ̈_d = J⁺(ẍ_d − J̇θ̇_d), integrated
    /// (semi-implicit Euler, 4 substeps per sample) so that q_d, q̇_d, q̈_d are
    /// one consistent trajectory; plus the usual closed-loop IK feedback
    /// (K_p = 400 s⁻², K_v = 40 s⁻¹ on the Cartesian error, so integration
    /// drift cannot accumulate) and a slow null-space pull to the start
    /// posture (4 s⁻², 4 s⁻¹). J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹ with λ = 0 unless the
    /// smallest singular value σ of the position Jacobian drops below 0.03 m,
    /// then λ² = 0.03² − σ² (Nakamura's damping); a path whose σ falls below
    /// 0.01 m is refused (it passes a singularity).
    PseudoInverse,
    /// Pose task (the start's orientation held): document 002's human-like
    /// analytic IK at every sample, elbow at swivel angle `swivel` (rad),
    /// each solve seeded with the previous sample (ETS-MARSE only).
    HumanLike {
        /// Swivel angle φ of the elbow, rad (0: elbow at its lowest).
        swivel: f64,
    },
    /// Pose task (the start's orientation held): pseudo-inverse IK with
    /// point-to-point stepping at every sample (the thesis's B-PIK).
    PointToPoint,
}

/// A Cartesian path: straight segments through `waypoints` from the
/// start, each a minimum-jerk move peaking at `speed`, `hold` s at each point.
pub(crate) struct CartesianPath {
    points: Vec<Vector3<f64>>,
    times: Vec<f64>,
    hold: f64,
    pub(crate) duration: f64,
}

impl CartesianPath {
    pub(crate) fn new(start: Vector3<f64>, waypoints: &[[f64; 3]], speed: f64, dt: f64, hold: f64) -> CartesianPath {
        let mut points = vec![start];
        points.extend(waypoints.iter().map(|p| Vector3::new(p[0], p[1], p[2])));
        let mut times = vec![0.0];
        for w in points.windows(2) {
            let len = (w[1] - w[0]).norm();
            let t_last = *times.last().unwrap_or(&0.0);
            times.push(t_last + (len / speed * 15.0 / 8.0).max(dt) + hold);
        }
        let duration = *times.last().unwrap_or(&0.0) + hold;
        CartesianPath { points, times, hold, duration }
    }

    /// (x_d, ẋ_d, ẍ_d) at time t.
    pub(crate) fn sample(&self, t: f64, dt: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let times = &self.times;
        let seg = times.windows(2).position(|w| t < w[1]).unwrap_or(times.len() - 2);
        let (t0, t1) = (times[seg], times[seg + 1] - self.hold);
        let (a, b) = (self.points[seg], self.points[seg + 1]);
        let (s, sd, sdd) = min_jerk(if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 });
        let span = (t1 - t0).max(dt);
        (a + (b - a) * s, (b - a) * (sd / span), (b - a) * (sdd / (span * span)))
    }
}

/// Positions of a Cartesian path from the start posture's `frame` position
/// through `waypoints` (min-jerk segments peaking at `speed`, `hold` s at
/// each), sampled at `dt` — e.g. what a virtual patient intends.
pub fn cartesian_path_positions(
    model: &Model,
    frame: FrameId,
    q0: &[f64],
    waypoints: &[[f64; 3]],
    speed: f64,
    dt: f64,
    hold: f64,
) -> Result<Vec<[f64; 3]>> {
    let (_, path) = start_path(model, frame, q0, waypoints, speed, dt, hold)?;
    let steps = (path.duration / dt).ceil() as usize + 1;
    Ok((0..steps).map(|k| path.sample(k as f64 * dt, dt).0.into()).collect())
}

/// Checked arguments of a Cartesian path, a workspace, and the path from
/// the start posture's `frame` position through `waypoints`.
fn start_path(
    model: &Model,
    frame: FrameId,
    q0: &[f64],
    waypoints: &[[f64; 3]],
    speed: f64,
    dt: f64,
    hold: f64,
) -> Result<(Data, CartesianPath)> {
    crate::error::check_vector("q0", q0, model.dof())?;
    let bad = |v: f64, zero_ok: bool| v.is_nan() || v < 0.0 || (!zero_ok && v == 0.0);
    if waypoints.is_empty() || bad(speed, false) || bad(dt, false) || bad(hold, true) {
        return Err(Error::argument("task", "Cartesian task needs waypoints, speed > 0, dt > 0 and hold ≥ 0"));
    }
    if let Some(p) = waypoints.iter().find(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(Error::argument("waypoints", format!("{p:?} is not a finite position")));
    }
    let mut data = Data::new(model);
    let start = fk(model, &mut data, q0, frame)?.trans;
    let path = CartesianPath::new(start, waypoints, speed, dt, hold);
    // The joint reference is sampled and stored (q, q̇, q̈ and x, ẋ, ẍ per
    // sample): refuse a path whose samples would not fit before allocating.
    let samples = path.duration / dt;
    let bytes = samples * ((3 * model.dof() + 9) * 8) as f64;
    if !bytes.is_finite() || bytes > crate::sim::MAX_LOG_BYTES as f64 {
        return Err(Error::argument(
            "task",
            format!(
                "the Cartesian path lasts {} s ({samples:.3e} samples at {dt} s, {:.1} GiB stored); \
                 raise the speed or move the waypoints closer",
                path.duration,
                bytes / (1u64 << 30) as f64
            ),
        ));
    }
    Ok((data, path))
}

/// Position Jacobian (3 × n), its pseudo-inverse with the shared
/// singular-value treatment (`ik::damped_pseudo_inverse`), and σ_min.
fn position_pinv(j6: &nalgebra::Matrix6xX<f64>, sigma_damp: f64) -> Result<(DMatrix<f64>, DMatrix<f64>, f64)> {
    let jl = DMatrix::from_fn(3, j6.ncols(), |r, c| j6[(r, c)]);
    let sigma = crate::reference::ik::smallest_singular_value(&jl);
    let pinv = crate::reference::ik::damped_pseudo_inverse(&jl, 0.0, sigma_damp)?;
    Ok((jl, pinv, sigma))
}

/// Cartesian waypoints for `frame` (positions, base frame), turned into a
/// joint reference by `method`, sampled at `dt`.
#[allow(clippy::too_many_arguments)]
pub fn cartesian_waypoints(
    model: &Model,
    frame: FrameId,
    q0: &[f64],
    waypoints: &[[f64; 3]],
    speed: f64,
    dt: f64,
    hold: f64,
    method: CartesianIk,
) -> Result<Task> {
    let (mut data, path) = start_path(model, frame, q0, waypoints, speed, dt, hold)?;
    match method {
        CartesianIk::Dls => dls_reference(model, &mut data, frame, q0, &path, dt),
        CartesianIk::PseudoInverse => pinv_reference(model, &mut data, frame, q0, &path, dt),
        CartesianIk::HumanLike { .. } | CartesianIk::PointToPoint => {
            pose_reference(model, &mut data, frame, q0, &path, dt, method)
        }
    }
}

/// A pose path (positions of `path`, the start's orientation) solved sample
/// by sample by an IK; q̇, q̈ by central differences of the solutions.
fn pose_reference(
    model: &Model,
    data: &mut Data,
    frame: FrameId,
    q0: &[f64],
    path: &CartesianPath,
    dt: f64,
    method: CartesianIk,
) -> Result<Task> {
    let n = model.dof();
    let duration = path.duration;
    let steps = (duration / dt).ceil() as usize + 1;
    let rot = fk(model, data, q0, frame)?.rot;
    let mut q = q0.to_vec();
    let (mut qs, mut xs) = (Vec::with_capacity(steps * n), Vec::with_capacity(steps));
    for k in 0..steps {
        let t = k as f64 * dt;
        let (xd, vd, ad) = path.sample(t, dt);
        let pose = crate::multibody::spatial::SE3::new(rot, xd);
        let at = |e: Error| match e {
            Error::Unreachable(why) => Error::Unreachable(format!("Cartesian task at t = {t:.3} s: {why}")),
            other => other,
        };
        q = match method {
            CartesianIk::HumanLike { swivel } => {
                crate::reference::ik::hik(model, &pose, swivel, &q).map_err(at)?.to_vec()
            }
            _ => {
                let mut sol = crate::reference::ik::pik(model, data, &pose, &q, frame).map_err(at)?;
                // The pseudo-inverse knows no joint range: like the thesis's
                // algorithm, a solution outside is set at the mechanical limit.
                for (x, j) in sol.iter_mut().zip(&model.joints) {
                    *x = x.clamp(j.limits.lower, j.limits.upper);
                }
                sol
            }
        };
        qs.extend_from_slice(&q);
        xs.push([xd.x, xd.y, xd.z, vd.x, vd.y, vd.z, ad.x, ad.y, ad.z]);
    }
    let (qds, qdds) = central_derivatives(&qs, n, steps, dt);
    Ok(Task::Sampled { dt, q: qs, qd: qds, qdd: qdds, x: xs, duration })
}

/// q̇, q̈ by central differences of sampled positions (one-sided at the ends).
fn central_derivatives(qs: &[f64], n: usize, steps: usize, dt: f64) -> (Vec<f64>, Vec<f64>) {
    let central = |v: &[f64], k: usize, i: usize| {
        let (kp, km) = ((k + 1).min(steps - 1), k.saturating_sub(1));
        (v[kp * n + i] - v[km * n + i]) / ((kp - km).max(1) as f64 * dt)
    };
    let mut qds = vec![0.0; qs.len()];
    for k in 0..steps {
        for i in 0..n {
            qds[k * n + i] = central(qs, k, i);
        }
    }
    let mut qdds = vec![0.0; qs.len()];
    for k in 0..steps {
        for i in 0..n {
            qdds[k * n + i] = central(&qds, k, i);
        }
    }
    (qds, qdds)
}

fn dls_reference(
    model: &Model,
    data: &mut Data,
    frame: FrameId,
    q0: &[f64],
    path: &CartesianPath,
    dt: f64,
) -> Result<Task> {
    let n = model.dof();
    let duration = path.duration;
    let steps = (duration / dt).ceil() as usize + 1;
    let mut q = DVector::from_column_slice(q0);
    let (mut qs, mut xs) = (Vec::with_capacity(steps * n), Vec::with_capacity(steps));
    let lambda2 = 1e-4; // DLS damping² (m²): small, only active near singularities
    let k_pos = 50.0; // 1/s, position feedback of the resolved-rate loop
    let k_null = 2.0; // 1/s, pull towards the start posture in the null space
    let mut worst = (0.0, 0.0); // (distance from the path, m; time, s)
    for k in 0..steps {
        let (xd, vd, ad) = path.sample(k as f64 * dt, dt);
        let qs_now: Vec<f64> = q.iter().copied().collect();
        let x = fk(model, data, &qs_now, frame)?.trans;
        let off = (xd - x).norm();
        if off > worst.0 {
            worst = (off, k as f64 * dt);
        }
        let j = frame_jacobian(model, data, &qs_now, frame)?;
        let jl = DMatrix::from_fn(3, n, |r, c| j[(r, c)]);
        let jjt = &jl * jl.transpose() + DMatrix::identity(3, 3) * lambda2;
        let inv = jjt.try_inverse().ok_or_else(|| Error::Numerical("Cartesian task: singular Jacobian".into()))?;
        let pinv = jl.transpose() * inv;
        let v = vd + (xd - x) * k_pos;
        let null = DMatrix::identity(n, n) - &pinv * &jl;
        let qd =
            &pinv * DVector::from_column_slice(v.as_slice()) + null * (DVector::from_column_slice(q0) - &q) * k_null;
        qs.extend(q.iter());
        xs.push([xd.x, xd.y, xd.z, vd.x, vd.y, vd.z, ad.x, ad.y, ad.z]);
        q += &qd * dt;
        // Stay inside the joint range; the position feedback absorbs the clamp.
        for (i, j) in model.joints.iter().enumerate() {
            q[i] = q[i].clamp(j.limits.lower, j.limits.upper);
        }
    }
    // A path the arm cannot follow (a waypoint outside the workspace or past
    // a joint limit) leaves the clamped solution behind it: refused, as the
    // pseudo-inverse and the analytic IKs refuse it, instead of a reference
    // that silently stops short.
    if worst.0 > DLS_PATH_TOLERANCE_M {
        return Err(Error::Unreachable(format!(
            "Cartesian task at t = {:.3} s: the DLS solution is {:.3} m from the path (beyond the workspace or \
             a joint limit; at most {DLS_PATH_TOLERANCE_M} m is accepted)",
            worst.1, worst.0
        )));
    }
    // Velocities and accelerations by central differences of the (clamped)
    // IK positions, so the three agree at the samples.
    let (qds, qdds) = central_derivatives(&qs, n, steps, dt);
    Ok(Task::Sampled { dt, q: qs, qd: qds, qdd: qdds, x: xs, duration })
}

/// Largest distance (m) between the DLS joint reference's hand and the
/// Cartesian path. A reachable path is followed to ≤ 5e-5 m (feed-forward
/// plus 50 s⁻¹ feedback; random paths of ±12 cm around the start on the three
/// built-in robots at their control rates), so 1 mm is a shortfall, not lag.
pub const DLS_PATH_TOLERANCE_M: f64 = 1e-3;

fn pinv_reference(
    model: &Model,
    data: &mut Data,
    frame: FrameId,
    q0: &[f64],
    path: &CartesianPath,
    dt: f64,
) -> Result<Task> {
    const KP: f64 = 400.0;
    const KV: f64 = 40.0;
    const KP_NULL: f64 = 4.0;
    const KD_NULL: f64 = 4.0;
    const SIGMA_DAMP: f64 = 0.03;
    const SIGMA_MIN: f64 = 0.01;
    const SUBSTEPS: usize = 4;
    let n = model.dof();
    let duration = path.duration;
    let steps = (duration / dt).ceil() as usize + 1;
    let q_home = DVector::from_column_slice(q0);
    let (mut q, mut qd) = (q_home.clone(), DVector::zeros(n));
    let (mut qs, mut qds, mut qdds) = (Vec::with_capacity(steps * n), Vec::with_capacity(steps * n), Vec::new());
    let mut xs = Vec::with_capacity(steps);
    let h = dt / SUBSTEPS as f64;
    let mut acceleration = |t: f64, q: &DVector<f64>, qd: &DVector<f64>| -> Result<DVector<f64>> {
        let (xd, vd, ad) = path.sample(t, dt);
        let (qv, qdv) = (q.as_slice(), qd.as_slice());
        let x = fk(model, data, qv, frame)?.trans;
        let jdqd = crate::multibody::kinematics::frame_jdot_qdot(model, data, qv, qdv, frame)?;
        let j6 = frame_jacobian(model, data, qv, frame)?;
        let (jl, pinv, sigma) = position_pinv(j6, SIGMA_DAMP)?;
        if sigma < SIGMA_MIN {
            return Err(Error::argument(
                "task",
                format!(
                    "Cartesian path passes a singularity at t = {t:.2} s (smallest singular value of the position \
                     Jacobian {sigma:.4} m); move the waypoints away from it"
                ),
            ));
        }
        let v = &jl * qd;
        let mut a = ad - Vector3::new(jdqd[0], jdqd[1], jdqd[2]);
        a += (vd - Vector3::new(v[0], v[1], v[2])) * KV + (xd - x) * KP;
        let null = DMatrix::identity(n, n) - &pinv * &jl;
        let posture = -(q - &q_home) * KP_NULL - qd * KD_NULL;
        Ok(&pinv * DVector::from_column_slice(a.as_slice()) + null * posture)
    };
    for k in 0..steps {
        let t = k as f64 * dt;
        let qdd = acceleration(t, &q, &qd)?;
        let (xd, vd, ad) = path.sample(t, dt);
        qs.extend(q.iter());
        qds.extend(qd.iter());
        qdds.extend(qdd.iter());
        xs.push([xd.x, xd.y, xd.z, vd.x, vd.y, vd.z, ad.x, ad.y, ad.z]);
        let mut a = qdd;
        for s in 0..SUBSTEPS {
            if s > 0 {
                a = acceleration(t + s as f64 * h, &q, &qd)?;
            }
            qd += &a * h;
            q += &qd * h;
        }
    }
    Ok(Task::Sampled { dt, q: qs, qd: qds, qdd: qdds, x: xs, duration })
}

//! Shared signal helpers: saturation, smooth sign, discrete filters and
//! differentiators. Written once, used by sensors, plant and controllers.
//! Every filter is allocation-free per sample and has `reset(value)`.

use std::f64::consts::PI;

/// Clamp to [lo, hi]; NaN maps to 0 clamped (a command that is not a number
/// must not reach an actuator).
#[inline]
pub fn sat(x: f64, lo: f64, hi: f64) -> f64 {
    if x.is_nan() {
        0.0f64.clamp(lo, hi)
    } else {
        x.clamp(lo, hi)
    }
}

/// sign(x) with sign(0) = 0.
#[inline]
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Smooth sign x/√(x² + ε²), for friction and switching laws: odd, slope
/// 1/ε at 0, within 1 % of ±1 beyond |x| = 7ε (an algebraic sigmoid: a
/// tenth of tanh's cost, which matters in the plant's inner loop).
#[inline]
pub fn smooth_sign(x: f64, eps: f64) -> f64 {
    let d = (x * x + eps * eps).sqrt();
    if d.is_normal() {
        x / d
    } else if x == 0.0 {
        0.0 // 0/0 when ε² underflows (ε = 5e-324 made a law's state NaN)
    } else {
        x / x.hypot(eps) // both squares underflowed: hypot does not
    }
}

/// Quantize to multiples of `step` (round to nearest); `step <= 0` is exact.
#[inline]
pub fn quantize(x: f64, step: f64) -> f64 {
    if step > 0.0 {
        (x / step).round() * step
    } else {
        x
    }
}

/// Second-order (biquad) section in direct form II transposed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// 2nd-order Butterworth low-pass with cutoff `wc` (rad/s) at sample time
    /// `dt`, by the bilinear transform with the cutoff pre-warped, so the
    /// discrete filter has exactly −3 dB at `wc`. Requires wc·dt < π.
    pub fn butterworth_lowpass(wc: f64, dt: f64) -> Biquad {
        let k = (wc * dt / 2.0).tan();
        let k2 = k * k;
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k2);
        let b0 = k2 * norm;
        Biquad { b: [b0, 2.0 * b0, b0], a: [2.0 * (k2 - 1.0) * norm, (1.0 - sqrt2 * k + k2) * norm], z: [0.0; 2] }
    }

    /// Start in steady state at input (and output) `x`.
    pub fn reset(&mut self, x: f64) {
        // Steady state of DF2T: y = x, z1 = x(b1+b2) - y(a1+a2) - ... solve directly.
        let y = x * (self.b[0] + self.b[1] + self.b[2]) / (1.0 + self.a[0] + self.a[1]);
        self.z[1] = self.b[2] * x - self.a[1] * y;
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
    }

    /// Filter one input sample `x`; returns the output sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// First-order low-pass y' = (x − y)/τ, discretised exactly for a held input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstOrder {
    alpha: f64,
    y: f64,
}

impl FirstOrder {
    /// Cutoff `fc` in Hz at sample time `dt`; `fc = inf` passes the input through.
    pub fn new(fc: f64, dt: f64) -> FirstOrder {
        let alpha = if fc.is_infinite() { 1.0 } else { 1.0 - (-2.0 * PI * fc * dt).exp() };
        FirstOrder { alpha, y: 0.0 }
    }

    /// Restart with output `y` (steady state at input `y`).
    pub fn reset(&mut self, y: f64) {
        self.y = y;
    }

    /// Filter one input sample `x`; returns the new output.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        self.y += self.alpha * (x - self.y);
        self.y
    }

    /// Current output, without stepping.
    pub fn value(&self) -> f64 {
        self.y
    }
}

/// Velocity from sampled positions: backward difference, then a first-order
/// low-pass (what a drive does with an encoder or Hall signal).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Differentiator {
    dt: f64,
    last: f64,
    lp: FirstOrder,
}

impl Differentiator {
    /// Low-pass cutoff `cutoff_hz` in Hz at sample time `dt` (s); starts at rest at 0.
    pub fn new(cutoff_hz: f64, dt: f64) -> Differentiator {
        Differentiator { dt, last: 0.0, lp: FirstOrder::new(cutoff_hz, dt) }
    }

    /// Restart at position `x` moving at `v`.
    pub fn reset(&mut self, x: f64, v: f64) {
        self.last = x;
        self.lp.reset(v);
    }

    /// Take position sample `x`; returns the filtered velocity (position unit per s).
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let raw = (x - self.last) / self.dt;
        self.last = x;
        self.lp.step(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady-state gain of a filter at angular frequency w, by simulation.
    fn gain(mut f: impl FnMut(f64) -> f64, w: f64, dt: f64) -> f64 {
        let n = (40.0 * 2.0 * PI / w / dt) as usize;
        let mut peak: f64 = 0.0;
        for k in 0..n {
            let y = f((w * k as f64 * dt).sin());
            if k > n / 2 {
                peak = peak.max(y.abs());
            }
        }
        peak
    }

    #[test]
    fn smooth_sign_is_finite_and_odd_even_where_the_squares_underflow() {
        for eps in [0.5, 1e-3, 1e-200, 5e-324] {
            for x in [0.0, 1e-320, 1e-200, 1e-3, 1.0, 1e300] {
                let (p, m) = (smooth_sign(x, eps), smooth_sign(-x, eps));
                assert!(p.is_finite() && (0.0..=1.0).contains(&p), "smooth_sign({x}, {eps}) = {p}");
                assert_eq!(m, -p);
            }
        }
        assert_eq!(smooth_sign(0.0, 5e-324), 0.0);
        assert!((smooth_sign(1e-200, 1e-200) - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
        assert!((smooth_sign(0.3, 0.4) - 0.6).abs() < 1e-15);
    }

    #[test]
    fn butterworth_has_unit_dc_gain_and_minus_3db_at_cutoff() {
        let (wc, dt) = (30.0, 0.01); // document 000: 30 rad/s at 100 Hz
        let mut f = Biquad::butterworth_lowpass(wc, dt);
        f.reset(2.5);
        for _ in 0..10 {
            assert!((f.step(2.5) - 2.5).abs() < 1e-12);
        }
        let mut f = Biquad::butterworth_lowpass(wc, dt);
        let g = gain(|x| f.step(x), wc, dt);
        assert!((g - 1.0 / 2f64.sqrt()).abs() < 0.01, "gain at cutoff {g}");
        let mut f = Biquad::butterworth_lowpass(wc, dt);
        let g10 = gain(|x| f.step(x), 10.0 * wc / 3.0, dt);
        // 2nd order: about −40 dB/decade beyond the cutoff (≈ 1/11 at 3.33 wc, warped).
        assert!(g10 < 0.11, "gain {g10}");
    }

    #[test]
    fn differentiator_recovers_a_ramp_and_first_order_settles() {
        let dt = 1e-3;
        let mut d = Differentiator::new(50.0, dt);
        d.reset(0.0, 2.0);
        let mut v = 0.0;
        for k in 1..2000 {
            v = d.step(2.0 * k as f64 * dt);
        }
        assert!((v - 2.0).abs() < 1e-9);
        let mut f = FirstOrder::new(1.0, dt);
        f.reset(0.0);
        let mut y = 0.0;
        for _ in 0..((1.0 / (2.0 * PI) / dt) as usize) {
            y = f.step(1.0);
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 2e-3, "{y}");
    }

    #[test]
    fn helpers() {
        assert_eq!(sat(f64::NAN, -1.0, 1.0), 0.0);
        assert_eq!(sat(5.0, -1.0, 1.0), 1.0);
        assert_eq!(sign(0.0), 0.0);
        assert_eq!(quantize(0.26, 0.1), 0.30000000000000004);
        assert!((quantize(0.26, 0.1) - 0.3).abs() < 1e-15);
        assert_eq!(quantize(0.26, 0.0), 0.26);
    }
}

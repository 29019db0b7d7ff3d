//! What the controller sees: joint positions through quantization, noise and
//! filters, velocities by filtered differentiation (never the plant's true
//! velocity unless the sensors are ideal), an F/T sensor at the handle and an
//! optional camera measuring the end-effector position. Seeded, so a trial is
//! reproducible bit for bit.

use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::filters::{quantize, Biquad, Differentiator};

/// Sensor models of one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorConfig {
    /// Exact q, q̇, F/T and camera (for verification runs).
    pub ideal: bool,
    /// Position quantization step per joint (rad); 0 = none.
    pub quantization: Vec<f64>,
    /// Position noise standard deviation (rad).
    pub noise: f64,
    /// 2nd-order Butterworth low-pass on positions (rad/s); None = none.
    pub butterworth: Option<f64>,
    /// Low-pass cutoff of the velocity differentiator (Hz); inf = raw difference.
    pub velocity_cutoff_hz: f64,
    /// F/T sensor noise standard deviation: force (N), torque (N·m).
    pub ft_noise: [f64; 2],
    /// F/T sensor bias standard deviation, drawn once per trial: force (N), torque (N·m).
    pub ft_bias: [f64; 2],
    /// Camera measuring the end-effector position; None = no camera.
    pub camera: Option<CameraConfig>,
}

/// A camera measuring the end-effector position, with a calibration error
/// drawn once per trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraConfig {
    /// Frame rate, Hz (the measurement is held between frames).
    pub rate_hz: f64,
    /// Position noise standard deviation per axis, m.
    pub noise: f64,
    /// Calibration rotation error (angle about a random axis), rad.
    pub rotation_error: f64,
    /// Calibration translation error standard deviation per axis, m.
    pub translation_error: f64,
    /// Calibration scale error, as a fraction (0.02 = 2 %).
    pub scale_error: f64,
}

/// Sensor state for one trial.
pub struct Sensors {
    cfg: SensorConfig,
    rng: ChaCha8Rng,
    filters: Vec<Biquad>,
    diff: Vec<Differentiator>,
    ft_bias: [f64; 6],
    cam_rot: Matrix3<f64>,
    cam_trans: Vector3<f64>,
    cam_scale: f64,
    cam_period: f64,
    cam_next: f64,
    cam_value: [f64; 3],
    started: bool,
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

impl Sensors {
    /// Sensors for `n` joints sampled every `dt` (s, the control period), random streams from `seed`.
    pub fn new(cfg: SensorConfig, n: usize, dt: f64, seed: u64) -> Sensors {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let filters = (0..n)
            .map(|_| {
                cfg.butterworth
                    .map_or_else(|| Biquad::butterworth_lowpass(1.0, 1.0), |wc| Biquad::butterworth_lowpass(wc, dt))
            })
            .collect();
        let diff = (0..n).map(|_| Differentiator::new(cfg.velocity_cutoff_hz, dt)).collect();
        let mut ft_bias = [0.0; 6];
        if !cfg.ideal {
            for (k, b) in ft_bias.iter_mut().enumerate() {
                *b = cfg.ft_bias[k / 3] * gauss(&mut rng);
            }
        }
        let (mut cam_rot, mut cam_trans, mut cam_scale) = (Matrix3::identity(), Vector3::zeros(), 1.0);
        if let (Some(c), false) = (cfg.camera, cfg.ideal) {
            let axis = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)).normalize();
            cam_rot = crate::multibody::spatial::axis_angle(&axis, c.rotation_error);
            cam_trans = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * c.translation_error;
            cam_scale = 1.0 + c.scale_error;
        }
        let cam_period = cfg.camera.map_or(f64::INFINITY, |c| 1.0 / c.rate_hz);
        Sensors {
            cfg,
            rng,
            filters,
            diff,
            ft_bias,
            cam_rot,
            cam_trans,
            cam_scale,
            cam_period,
            cam_next: 0.0,
            cam_value: [0.0; 3],
            started: false,
        }
    }

    /// The configuration these sensors were built from.
    pub fn config(&self) -> &SensorConfig {
        &self.cfg
    }

    /// Measure joint positions and velocities from the true state.
    pub fn measure(&mut self, q: &[f64], qd: &[f64], q_meas: &mut [f64], qd_meas: &mut [f64]) {
        if self.cfg.ideal {
            q_meas.copy_from_slice(q);
            qd_meas.copy_from_slice(qd);
            return;
        }
        for i in 0..q.len() {
            let mut x = q[i];
            if self.cfg.noise > 0.0 {
                x += self.cfg.noise * gauss(&mut self.rng);
            }
            x = quantize(x, self.cfg.quantization.get(i).copied().unwrap_or(0.0));
            if self.cfg.butterworth.is_some() {
                if !self.started {
                    self.filters[i].reset(x);
                }
                x = self.filters[i].step(x);
            }
            if !self.started {
                // The drive has been running: its differentiator starts at the true velocity.
                self.diff[i].reset(x, qd[i]);
            }
            q_meas[i] = x;
            qd_meas[i] = if self.started { self.diff[i].step(x) } else { qd[i] };
        }
        self.started = true;
    }

    /// F/T reading from the true wrench (sensor axes).
    pub fn force_torque(&mut self, wrench: &[f64; 6]) -> [f64; 6] {
        if self.cfg.ideal {
            return *wrench;
        }
        let mut out = *wrench;
        for (k, v) in out.iter_mut().enumerate() {
            *v += self.ft_bias[k];
            if self.cfg.ft_noise[k / 3] > 0.0 {
                *v += self.cfg.ft_noise[k / 3] * gauss(&mut self.rng);
            }
        }
        out
    }

    /// Camera measurement of a true position (held between frames), if there is a camera.
    pub fn camera(&mut self, t: f64, x: &[f64; 3]) -> Option<[f64; 3]> {
        let c = self.cfg.camera?;
        if self.cfg.ideal {
            return Some(*x);
        }
        if t + 1e-12 >= self.cam_next {
            let p = self.cam_rot * Vector3::from(*x) * self.cam_scale + self.cam_trans;
            for k in 0..3 {
                self.cam_value[k] = p[k] + c.noise * gauss(&mut self.rng);
            }
            self.cam_next += self.cam_period;
        }
        Some(self.cam_value)
    }
}

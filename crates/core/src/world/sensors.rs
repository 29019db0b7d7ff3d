//! What the controller sees: joint positions through quantization, noise and
//! filters, velocities by filtered differentiation (never the plant's true
//! velocity unless the sensors are ideal), an F/T sensor at the handle, one in
//! the upper-arm cuff on robots that have it, and an optional camera
//! measuring the end-effector position. Seeded, so a trial is reproducible
//! bit for bit.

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

/// One six-axis F/T sensor's bias (drawn once per trial) and, where the
/// robot filters its analog signals, its six Butterworth filters.
struct ForceTorque {
    bias: [f64; 6],
    filters: Option<[Biquad; 6]>,
    started: bool,
}

impl ForceTorque {
    fn new(cfg: &SensorConfig, dt: f64, rng: &mut ChaCha8Rng) -> ForceTorque {
        let mut bias = [0.0; 6];
        if !cfg.ideal {
            for (k, b) in bias.iter_mut().enumerate() {
                *b = cfg.ft_bias[k / 3] * gauss(rng);
            }
        }
        // Document 000 filters every analog signal, the F/T sensors' included,
        // through the potentiometers' 2nd-order Butterworth.
        let filters = cfg.butterworth.map(|wc| [(); 6].map(|_| Biquad::butterworth_lowpass(wc, dt)));
        ForceTorque { bias, filters, started: false }
    }

    fn read(&mut self, cfg: &SensorConfig, rng: &mut ChaCha8Rng, wrench: &[f64; 6]) -> [f64; 6] {
        if cfg.ideal {
            return *wrench;
        }
        let mut out = *wrench;
        for (k, v) in out.iter_mut().enumerate() {
            *v += self.bias[k];
            if cfg.ft_noise[k / 3] > 0.0 {
                *v += cfg.ft_noise[k / 3] * gauss(rng);
            }
        }
        if let Some(f) = self.filters.as_mut() {
            for (v, f) in out.iter_mut().zip(f.iter_mut()) {
                if !self.started {
                    f.reset(*v);
                }
                *v = f.step(*v);
            }
        }
        self.started = true;
        out
    }
}

/// Seed offset of the upper-arm cuff's random stream: its own stream, so
/// that a robot without a cuff draws exactly the numbers it drew before.
const CUFF_STREAM: u64 = 0xC0FF_5E45_0000;

/// Sensor state for one trial.
pub struct Sensors {
    cfg: SensorConfig,
    rng: ChaCha8Rng,
    filters: Vec<Biquad>,
    diff: Vec<Differentiator>,
    handle: ForceTorque,
    cuff: ForceTorque,
    cuff_rng: ChaCha8Rng,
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
        let handle = ForceTorque::new(&cfg, dt, &mut rng);
        let mut cuff_rng = ChaCha8Rng::seed_from_u64(seed ^ CUFF_STREAM);
        let cuff = ForceTorque::new(&cfg, dt, &mut cuff_rng);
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
            handle,
            cuff,
            cuff_rng,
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

    /// The handle's F/T reading from the true wrench (sensor axes).
    pub fn force_torque(&mut self, wrench: &[f64; 6]) -> [f64; 6] {
        self.handle.read(&self.cfg, &mut self.rng, wrench)
    }

    /// The upper-arm cuff's F/T reading from the true wrench (sensor axes):
    /// the same sensor model as the handle's, with a bias and noise of its own.
    pub fn cuff_force_torque(&mut self, wrench: &[f64; 6]) -> [f64; 6] {
        self.cuff.read(&self.cfg, &mut self.cuff_rng, wrench)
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

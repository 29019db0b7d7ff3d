//! The record of a trial: every control sample, row-major (steps, width) buffers.

/// Everything recorded at each control sample.
#[derive(Clone, Debug, Default)]
pub struct TrialLog {
    /// Joints.
    pub n: usize,
    /// Control samples.
    pub steps: usize,
    /// Time (s), one per sample.
    pub t: Vec<f64>,
    /// True plant position (rad).
    pub q: Vec<f64>,
    /// True plant velocity (rad/s).
    pub qd: Vec<f64>,
    /// Measured position: what the controller saw (rad).
    pub q_meas: Vec<f64>,
    /// Estimated velocity: what the controller saw (rad/s).
    pub qd_meas: Vec<f64>,
    /// Reference position (rad).
    pub q_des: Vec<f64>,
    /// Reference velocity (rad/s).
    pub qd_des: Vec<f64>,
    /// Reference acceleration (rad/s²).
    pub qdd_des: Vec<f64>,
    /// Joint torque the actuators apply (after saturation and lag), N·m.
    pub tau: Vec<f64>,
    /// Controller output (joint torque before conversion and limits), N·m.
    pub command: Vec<f64>,
    /// End-effector position (true), 3 per sample.
    pub x: Vec<f64>,
    /// F/T reading at the handle (sensor axes), 6 per sample (0 without a sensor).
    pub wrench: Vec<f64>,
    /// F/T reading in the upper-arm cuff (sensor axes), 6 per sample (empty without one).
    pub cuff: Vec<f64>,
    /// Cartesian reference [x; ẋ; ẍ], 9 per sample (empty unless the task is Cartesian).
    pub x_des: Vec<f64>,
    /// Camera measurement, 3 per sample (empty without a camera).
    pub camera: Vec<f64>,
    /// Virtual patient's force at the handle (N, base axes), 3 per sample
    /// (empty without a patient).
    pub patient_force: Vec<f64>,
    /// Virtual patient's intended position, 3 per sample (empty without a patient).
    pub intended: Vec<f64>,
    /// Names of the controller's internal signals.
    pub log_names: Vec<String>,
    /// The controller's internal signals, `log_names.len()` per sample.
    pub log: Vec<f64>,
}

impl TrialLog {
    /// Bytes a log of `steps` samples needs (every channel it would allocate).
    pub fn bytes(n: usize, steps: usize, log_channels: usize, has: LogChannels) -> u128 {
        let opt = |on: bool, width: usize| if on { width } else { 0 };
        let width = 1 + 9 * n + 3 + 6 + log_channels;
        let width =
            width + opt(has.cartesian_reference, 9) + opt(has.camera, 3) + opt(has.cuff, 6) + opt(has.patient, 6);
        (steps as u128) * (width as u128) * 8
    }

    /// A log of `steps` samples of `n` joints, every buffer allocated once.
    pub fn new(n: usize, steps: usize, log_names: Vec<String>, has: LogChannels) -> TrialLog {
        let opt = |on: bool, width: usize| if on { vec![0.0; steps * width] } else { Vec::new() };
        let nl = log_names.len();
        TrialLog {
            n,
            steps,
            t: vec![0.0; steps],
            q: vec![0.0; steps * n],
            qd: vec![0.0; steps * n],
            q_meas: vec![0.0; steps * n],
            qd_meas: vec![0.0; steps * n],
            q_des: vec![0.0; steps * n],
            qd_des: vec![0.0; steps * n],
            qdd_des: vec![0.0; steps * n],
            tau: vec![0.0; steps * n],
            command: vec![0.0; steps * n],
            x: vec![0.0; steps * 3],
            wrench: vec![0.0; steps * 6],
            cuff: opt(has.cuff, 6),
            x_des: opt(has.cartesian_reference, 9),
            camera: opt(has.camera, 3),
            patient_force: opt(has.patient, 3),
            intended: opt(has.patient, 3),
            log_names,
            log: vec![0.0; steps * nl],
        }
    }
}

/// Which optional channels a log records.
#[derive(Clone, Copy, Debug, Default)]
pub struct LogChannels {
    /// The Cartesian reference.
    pub cartesian_reference: bool,
    /// The camera.
    pub camera: bool,
    /// The upper-arm cuff's F/T sensor.
    pub cuff: bool,
    /// The virtual patient's force and intention.
    pub patient: bool,
}

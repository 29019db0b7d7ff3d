//! The compiled trial runner: reference → sensors → controller → actuator
//! command (zero-order hold, optional one-sample computation delay) → plant
//! integrated by RK4 at the plant rate, for the whole trial, logging every
//! control sample. Allocation-free per step after set-up (the controller's
//! own code aside).

use crate::control::{ControlInput, Controller, Output};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::{fk, frame_jacobian};
use crate::multibody::model::{FrameId, Model};
use crate::reference::active::ActiveReference;
use crate::reference::trajectory::Task;
use crate::world::patient::VirtualPatient;
use crate::world::plant::{Actuator, Plant};
use crate::world::sensors::Sensors;

/// Control and plant rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    pub control_rate_hz: f64,
    /// Must be an integer multiple of the control rate.
    pub plant_rate_hz: f64,
    /// Apply each command one control period late (computation delay).
    pub delay: bool,
}

impl Timing {
    pub fn substeps(&self) -> Result<usize> {
        let ratio = self.plant_rate_hz / self.control_rate_hz;
        let m = ratio.round();
        if !(self.control_rate_hz > 0.0 && self.control_rate_hz.is_finite()) {
            return Err(Error::argument("control_rate_hz", format!("{} must be > 0", self.control_rate_hz)));
        }
        if m < 1.0 || (ratio - m).abs() > 1e-9 * ratio {
            return Err(Error::argument(
                "plant_rate_hz",
                format!(
                    "{} Hz must be an integer multiple (≥ 1) of control_rate_hz {} Hz",
                    self.plant_rate_hz, self.control_rate_hz
                ),
            ));
        }
        Ok(m as usize)
    }
}

/// Everything recorded at each control sample (row-major (steps, n) buffers).
#[derive(Clone, Debug, Default)]
pub struct TrialLog {
    pub n: usize,
    pub steps: usize,
    pub t: Vec<f64>,
    /// True plant state.
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    /// What the controller saw.
    pub q_meas: Vec<f64>,
    pub qd_meas: Vec<f64>,
    pub q_des: Vec<f64>,
    pub qd_des: Vec<f64>,
    pub qdd_des: Vec<f64>,
    /// Joint torque the actuators apply (after saturation and lag), N·m.
    pub tau: Vec<f64>,
    /// Controller output (before saturation).
    pub command: Vec<f64>,
    /// End-effector position (true), 3 per sample.
    pub x: Vec<f64>,
    /// F/T reading at the handle (sensor axes), 6 per sample (0 without a sensor).
    pub wrench: Vec<f64>,
    /// Cartesian reference [x; ẋ; ẍ], 9 per sample (empty unless the task is Cartesian).
    pub x_des: Vec<f64>,
    /// Camera measurement, 3 per sample (empty without a camera).
    pub camera: Vec<f64>,
    /// Virtual patient: its force at the handle (N, base axes) and intended
    /// position, 3 each per sample (empty without a patient).
    pub patient_force: Vec<f64>,
    pub intended: Vec<f64>,
    pub log_names: Vec<String>,
    pub log: Vec<f64>,
}

/// Where the runner looks: end-effector frame (true position log, camera,
/// F/T sensor) and whether an F/T sensor is fitted.
#[derive(Clone, Copy, Debug)]
pub struct Probes {
    pub end_effector: FrameId,
    pub force_sensor: bool,
}

/// Someone at the handle: an active mode turning the measured force into
/// the reference, a virtual patient pushing, or both.
#[derive(Default)]
pub struct Interaction<'a> {
    pub active: Option<&'a mut ActiveReference>,
    pub patient: Option<&'a mut VirtualPatient>,
}

/// Run one trial.
pub fn run(
    nominal: &Model,
    plant: &mut Plant,
    sensors: &mut Sensors,
    task: &Task,
    controller: &mut dyn Controller,
    timing: &Timing,
    probes: Probes,
) -> Result<TrialLog> {
    run_with(nominal, plant, sensors, task, controller, timing, probes, Interaction::default())
}

/// Run one trial with someone at the handle. With an active mode the task
/// gives the start posture and the duration; the reference comes from the
/// mode. The patient's force is applied at the end effector, held over each
/// control period, and the F/T sensor (if fitted) measures it.
#[allow(clippy::too_many_arguments)]
pub fn run_with(
    nominal: &Model,
    plant: &mut Plant,
    sensors: &mut Sensors,
    task: &Task,
    controller: &mut dyn Controller,
    timing: &Timing,
    probes: Probes,
    mut interaction: Interaction<'_>,
) -> Result<TrialLog> {
    let n = nominal.dof();
    if plant.model.dof() != n {
        return Err(Error::argument("plant", "the plant and the nominal model have different joint counts"));
    }
    task.validate(nominal)?;
    let substeps = timing.substeps()?;
    let dt = 1.0 / timing.control_rate_hz;
    let dt_plant = dt / substeps as f64;
    let steps = (task.duration() / dt + 1e-9).floor() as usize + 1;
    controller.reset(nominal)?;
    let names = controller.log_names();
    let nl = names.len();
    let mut log = TrialLog {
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
        x_des: if task.cartesian(0.0).is_some() { vec![0.0; steps * 9] } else { Vec::new() },
        camera: if sensors.config().camera.is_some() { vec![0.0; steps * 3] } else { Vec::new() },
        patient_force: if interaction.patient.is_some() { vec![0.0; steps * 3] } else { Vec::new() },
        intended: if interaction.patient.is_some() { vec![0.0; steps * 3] } else { Vec::new() },
        log_names: names,
        log: vec![0.0; steps * nl],
    };
    let mut data = Data::new(nominal);
    let mut truth = Data::new(&plant.model);
    let (mut qm, mut qdm) = (vec![0.0; n], vec![0.0; n]);
    let (mut qr, mut qdr, mut qddr) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut out, mut held, mut applied) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let pam = match &plant.config.actuator {
        Actuator::Pam { muscles, .. } => Some(muscles.clone()),
        Actuator::Motor { .. } => None,
    };
    // The F/T reading at the first sample, subtracted in active modes (a tare,
    // as is done before every session: the sensor's bias would otherwise
    // make an admittance creep).
    let mut tare = [0.0; 6];
    if interaction.active.is_some() && !probes.force_sensor {
        return Err(Error::argument(
            "mode",
            "an active mode needs the F/T sensor at the handle (scenario force_sensor)",
        ));
    }
    for k in 0..steps {
        let t = k as f64 * dt;
        task.sample(t, &mut qr, &mut qdr, &mut qddr);
        sensors.measure(plant.q(), plant.qd(), &mut qm, &mut qdm);
        let x_true = fk(&plant.model, &mut truth, plant.q(), probes.end_effector)?.trans;
        if let Some(p) = interaction.patient.as_deref_mut() {
            let j = frame_jacobian(&plant.model, &mut truth, plant.q(), probes.end_effector)?;
            let qd = plant.qd();
            let v = nalgebra::Vector3::from_fn(|r, _| (0..n).map(|c| j[(r, c)] * qd[c]).sum());
            let f = p.push(t, &x_true, &v);
            plant.set_interaction(Some((probes.end_effector, [f[0], f[1], f[2], 0.0, 0.0, 0.0])));
            log.patient_force[3 * k..3 * k + 3].copy_from_slice(&f);
            log.intended[3 * k..3 * k + 3].copy_from_slice(p.intention(t).0.as_slice());
        }
        let ft = if probes.force_sensor {
            Some(sensors.force_torque(&plant.wrench_at(probes.end_effector, t)?))
        } else {
            None
        };
        let cam = sensors.camera(t, &[x_true.x, x_true.y, x_true.z]);
        if let Some(c) = &cam {
            if !log.camera.is_empty() {
                log.camera[3 * k..3 * k + 3].copy_from_slice(c);
            }
        }
        if let (Some(a), Some(w)) = (interaction.active.as_deref_mut(), ft.as_ref()) {
            if k == 0 {
                a.reset(nominal, &qm)?;
                tare = *w;
            }
            // The tared F/T reading in base axes, by the measured posture.
            let tared: [f64; 6] = std::array::from_fn(|i| w[i] - tare[i]);
            let base = crate::control::wrench_in_base(nominal, &mut data, &qm, &tared)?;
            a.update(nominal, &mut data, &qm, &base, dt)?;
            let (q_a, qd_a, qdd_a) = a.get();
            qr.copy_from_slice(q_a);
            qdr.copy_from_slice(qd_a);
            qddr.copy_from_slice(qdd_a);
        }
        let x_des = task.cartesian(t);
        if let (Some(x), false) = (&x_des, log.x_des.is_empty()) {
            log.x_des[9 * k..9 * k + 9].copy_from_slice(x);
        }
        let input = ControlInput {
            t,
            dt,
            q: &qm,
            qd: &qdm,
            q_des: &qr,
            qd_des: &qdr,
            qdd_des: &qddr,
            wrench: ft.as_ref(),
            camera: cam.as_ref(),
            x_des: x_des.as_ref(),
        };
        controller.step(&input, nominal, &mut data, &mut out)?;
        let row = k * n..(k + 1) * n;
        log.command[row.clone()].copy_from_slice(&out);
        // Torque-commanding controllers on muscles go through eq. (30)'s static
        // inverse u = τ / f(θ) on the measured angle.
        if let (Some(m), Output::Torque) = (&pam, controller.output()) {
            for i in 0..n {
                let f = m[i].torque_gain(qm[i]);
                out[i] = if f > 0.0 { out[i] / f } else { 0.0 };
            }
        }
        if timing.delay && k > 0 {
            std::mem::swap(&mut out, &mut held);
            plant.set_command(&out);
        } else {
            plant.set_command(&out);
            held.copy_from_slice(&out);
        }
        if k == 0 {
            plant.settle_actuators();
        }
        plant.applied_torque(&mut applied);
        log.t[k] = t;
        log.q[row.clone()].copy_from_slice(plant.q());
        log.qd[row.clone()].copy_from_slice(plant.qd());
        log.q_meas[row.clone()].copy_from_slice(&qm);
        log.qd_meas[row.clone()].copy_from_slice(&qdm);
        log.q_des[row.clone()].copy_from_slice(&qr);
        log.qd_des[row.clone()].copy_from_slice(&qdr);
        log.qdd_des[row.clone()].copy_from_slice(&qddr);
        log.tau[row].copy_from_slice(&applied);
        log.x[3 * k..3 * k + 3].copy_from_slice(x_true.as_slice());
        if let Some(w) = ft {
            log.wrench[6 * k..6 * k + 6].copy_from_slice(&w);
        }
        if nl > 0 {
            controller.log(&mut log.log[k * nl..(k + 1) * nl]);
        }
        if k + 1 < steps {
            for _ in 0..substeps {
                plant.step(dt_plant)?;
            }
        }
    }
    Ok(log)
}

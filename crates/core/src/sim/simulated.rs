//! The simulated robot a batch trial drives: the truth plant with its
//! sensors and, optionally, a virtual patient pushing the handle. It fills
//! the control loop's measurements, takes its command and advances the
//! plant between control samples.

use super::control_loop::{Actuation, Measurement};
use super::log::TrialLog;
use crate::control::Interfaces;
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::{fk, frame_jacobian};
use crate::multibody::model::FrameId;
use crate::world::patient::VirtualPatient;
use crate::world::plant::{Actuator, Plant};
use crate::world::sensors::Sensors;

/// Where the simulated robot looks: the end-effector frame (true position
/// log, camera, F/T sensor, patient) and whether an F/T sensor is fitted.
#[derive(Clone, Copy, Debug)]
pub struct Probes {
    /// End-effector frame.
    pub end_effector: FrameId,
    /// Whether the F/T sensor is fitted.
    pub force_sensor: bool,
}

/// Truth plant + sensors + patient, advanced in lock-step with a control loop.
pub struct SimulatedRobot<'a> {
    plant: &'a mut Plant,
    sensors: &'a mut Sensors,
    patient: Option<&'a mut VirtualPatient>,
    probes: Probes,
    truth: Data,
    /// Apply each command one sample late (computation delay).
    delay: bool,
    held: Vec<f64>,
    applied: Vec<f64>,
    x_true: [f64; 3],
    patient_force: [f64; 3],
    intended: [f64; 3],
}

impl<'a> SimulatedRobot<'a> {
    /// The plant as seen through `sensors` at `probes`, with an optional patient.
    pub fn new(
        plant: &'a mut Plant,
        sensors: &'a mut Sensors,
        patient: Option<&'a mut VirtualPatient>,
        probes: Probes,
        delay: bool,
    ) -> SimulatedRobot<'a> {
        let n = plant.model.dof();
        let truth = Data::new(&plant.model);
        SimulatedRobot {
            plant,
            sensors,
            patient,
            probes,
            truth,
            delay,
            held: vec![0.0; n],
            applied: vec![0.0; n],
            x_true: [0.0; 3],
            patient_force: [0.0; 3],
            intended: [0.0; 3],
        }
    }

    /// The plant's joints.
    pub fn dof(&self) -> usize {
        self.plant.model.dof()
    }

    /// What the sensors provide beyond the joints.
    pub fn interfaces(&self) -> Interfaces {
        Interfaces {
            wrench: self.probes.force_sensor,
            camera: self.sensors.config().camera.is_some(),
            cartesian_reference: false,
        }
    }

    /// How the plant's joints are driven (the control loop's actuate stage).
    pub fn actuation(&self) -> Actuation {
        match &self.plant.config.actuator {
            Actuator::Pam { muscles, .. } => Actuation::Muscles(muscles.clone()),
            Actuator::Motor { .. } => Actuation::torque(&self.plant.model),
        }
    }

    /// Whether a virtual patient pushes the handle.
    pub fn has_patient(&self) -> bool {
        self.patient.is_some()
    }

    /// Measure at time `t` into `m`: joint sensors, then the patient pushes
    /// (its force held over the control period), then the F/T sensor and the
    /// camera read.
    pub fn sense(&mut self, t: f64, m: &mut Measurement) -> Result<()> {
        let ee = self.probes.end_effector;
        self.sensors.measure(self.plant.q(), self.plant.qd(), &mut m.q, &mut m.qd);
        let x = fk(&self.plant.model, &mut self.truth, self.plant.q(), ee)?.trans;
        self.x_true = [x.x, x.y, x.z];
        if let Some(p) = self.patient.as_deref_mut() {
            let n = self.plant.model.dof();
            let j = frame_jacobian(&self.plant.model, &mut self.truth, self.plant.q(), ee)?;
            let qd = self.plant.qd();
            let v = nalgebra::Vector3::from_fn(|r, _| (0..n).map(|c| j[(r, c)] * qd[c]).sum());
            let f = p.push(t, &x, &v);
            self.plant.set_interaction(Some((ee, [f[0], f[1], f[2], 0.0, 0.0, 0.0])));
            self.patient_force = f;
            self.intended.copy_from_slice(p.intention(t).0.as_slice());
        }
        m.wrench = if self.probes.force_sensor {
            Some(self.sensors.force_torque(&self.plant.wrench_at(ee, t)?))
        } else {
            None
        };
        m.camera = self.sensors.camera(t, &self.x_true);
        Ok(())
    }

    /// Hold `command` (actuator units) from sample `k` on, or the previous
    /// one with a computation delay; at the first sample the actuators start
    /// settled at it.
    pub fn actuate(&mut self, k: usize, command: &[f64]) {
        if self.delay && k > 0 {
            self.plant.set_command(&self.held);
        } else {
            self.plant.set_command(command);
        }
        self.held.copy_from_slice(command);
        if k == 0 {
            self.plant.settle_actuators();
        }
        self.plant.applied_torque(&mut self.applied);
    }

    /// Integrate the plant over one control period in `substeps` steps of `dt` (s).
    pub fn advance(&mut self, substeps: usize, dt: f64) -> Result<()> {
        for _ in 0..substeps {
            self.plant.step(dt)?;
        }
        Ok(())
    }

    /// Write this sample's truth into row `k` of `log`: state, applied
    /// torque, hand position, the patient's force and intention.
    pub fn record(&self, log: &mut TrialLog, k: usize) {
        let n = self.applied.len();
        let row = k * n..(k + 1) * n;
        log.q[row.clone()].copy_from_slice(self.plant.q());
        log.qd[row.clone()].copy_from_slice(self.plant.qd());
        log.tau[row].copy_from_slice(&self.applied);
        log.x[3 * k..3 * k + 3].copy_from_slice(&self.x_true);
        if !log.patient_force.is_empty() {
            log.patient_force[3 * k..3 * k + 3].copy_from_slice(&self.patient_force);
            log.intended[3 * k..3 * k + 3].copy_from_slice(&self.intended);
        }
    }

    /// An error unless the plant has `n` joints.
    pub fn check_joints(&self, n: usize) -> Result<()> {
        if self.dof() != n {
            return Err(Error::argument("plant", "the plant and the nominal model have different joint counts"));
        }
        Ok(())
    }
}

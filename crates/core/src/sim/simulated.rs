//! The simulated robot a batch trial drives: the truth plant with its
//! sensors and, optionally, a virtual patient pushing the handle. It fills
//! the control loop's measurements, takes its command and advances the
//! plant between control samples.

use std::borrow::BorrowMut;

use super::control_loop::{Actuation, Measurement};
use super::log::TrialLog;
use crate::control::Interfaces;
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::{fk, frame_jacobian};
use crate::multibody::model::{FrameId, Model};
use crate::world::human::{upper_arm_cuff, CuffSite};
use crate::world::patient::VirtualPatient;
use crate::world::plant::{Actuator, Plant};
use crate::world::sensors::Sensors;

/// Where the simulated robot looks: the end-effector frame (true position
/// log, camera, F/T sensor, patient), whether the F/T sensors are fitted and
/// the upper-arm cuff's sensor frame, if the robot has one.
#[derive(Clone, Copy, Debug)]
pub struct Probes {
    /// End-effector frame.
    pub end_effector: FrameId,
    /// Whether the F/T sensor is fitted.
    pub force_sensor: bool,
    /// The upper-arm cuff's sensor frame, if it is fitted.
    pub cuff: Option<FrameId>,
}

impl Probes {
    /// `model`'s probes: its end effector, and its cuff sensor
    /// (`world::human::upper_arm_cuff`) when the F/T sensors are fitted.
    pub fn new(model: &Model, force_sensor: bool) -> Result<Probes> {
        let cuff = match (force_sensor, upper_arm_cuff(&model.name)) {
            (true, Some(link)) => Some(model.frame_id(link)?),
            _ => None,
        };
        Ok(Probes { end_effector: model.end_effector, force_sensor, cuff })
    }
}

/// Truth plant + sensors + patient, advanced in lock-step with a control loop.
/// It owns its parts or borrows them (`P`, `S`, `V` are the parts or `&mut`
/// to them): a batch trial lends its own, a simulated device owns them.
pub struct SimulatedRobot<P = Plant, S = Sensors, V = VirtualPatient>
where
    P: BorrowMut<Plant>,
    S: BorrowMut<Sensors>,
    V: BorrowMut<VirtualPatient>,
{
    plant: P,
    sensors: S,
    patient: Option<V>,
    probes: Probes,
    truth: Data,
    /// Apply each command one sample late (computation delay).
    delay: bool,
    held: Vec<f64>,
    applied: Vec<f64>,
    /// What the position sensors see (`Plant::sensed_state`).
    sensed_q: Vec<f64>,
    sensed_qd: Vec<f64>,
    x_true: [f64; 3],
    patient_force: [f64; 3],
    intended: [f64; 3],
}

impl<P, S, V> SimulatedRobot<P, S, V>
where
    P: BorrowMut<Plant>,
    S: BorrowMut<Sensors>,
    V: BorrowMut<VirtualPatient>,
{
    /// The plant as seen through `sensors` at `probes`, with an optional patient.
    pub fn new(plant: P, sensors: S, patient: Option<V>, probes: Probes, delay: bool) -> SimulatedRobot<P, S, V> {
        let n = plant.borrow().model.dof();
        let truth = Data::new(&plant.borrow().model);
        SimulatedRobot {
            plant,
            sensors,
            patient,
            probes,
            truth,
            delay,
            held: vec![0.0; n],
            applied: vec![0.0; n],
            sensed_q: vec![0.0; n],
            sensed_qd: vec![0.0; n],
            x_true: [0.0; 3],
            patient_force: [0.0; 3],
            intended: [0.0; 3],
        }
    }

    /// The plant's joints.
    pub fn dof(&self) -> usize {
        self.plant.borrow().model.dof()
    }

    /// What the sensors provide beyond the joints.
    pub fn interfaces(&self) -> Interfaces {
        Interfaces {
            wrench: self.probes.force_sensor,
            cuff: self.probes.cuff.is_some(),
            camera: self.sensors.borrow().config().camera.is_some(),
            cartesian_reference: false,
        }
    }

    /// How the plant's joints are driven (the control loop's actuate stage).
    pub fn actuation(&self) -> Actuation {
        match &self.plant.borrow().config.actuator {
            Actuator::Pam { muscles, .. } => Actuation::Muscles(muscles.clone()),
            Actuator::Motor { .. } => Actuation::torque(&self.plant.borrow().model),
        }
    }

    /// Whether a virtual patient pushes the handle.
    pub fn has_patient(&self) -> bool {
        self.patient.is_some()
    }

    /// Measure at time `t` into `m`: joint sensors, then the patient pushes
    /// (its force held over the control period), then the F/T sensors and
    /// the camera read.
    pub fn sense(&mut self, t: f64, m: &mut Measurement) -> Result<()> {
        let ee = self.probes.end_effector;
        let plant: &mut Plant = self.plant.borrow_mut();
        let sensors: &mut Sensors = self.sensors.borrow_mut();
        plant.sensed_state(&mut self.sensed_q, &mut self.sensed_qd);
        sensors.measure(&self.sensed_q, &self.sensed_qd, &mut m.q, &mut m.qd);
        let x = fk(&plant.model, &mut self.truth, plant.q(), ee)?.trans;
        self.x_true = [x.x, x.y, x.z];
        if let Some(p) = self.patient.as_mut() {
            let p: &mut VirtualPatient = p.borrow_mut();
            let n = plant.model.dof();
            let j = frame_jacobian(&plant.model, &mut self.truth, plant.q(), ee)?;
            let qd = plant.qd();
            let v = nalgebra::Vector3::from_fn(|r, _| (0..n).map(|c| j[(r, c)] * qd[c]).sum());
            let f = p.push(t, &x, &v);
            plant.set_interaction(Some((ee, [f[0], f[1], f[2], 0.0, 0.0, 0.0])));
            self.patient_force = f;
            self.intended.copy_from_slice(p.intention(t).0.as_slice());
        }
        m.wrench = match self.probes.force_sensor {
            true => Some(sensors.force_torque(&plant.sensed_wrench(ee, CuffSite::Handle, t)?)),
            false => None,
        };
        m.cuff = match self.probes.cuff {
            Some(frame) => Some(sensors.cuff_force_torque(&plant.sensed_wrench(frame, CuffSite::UpperArm, t)?)),
            None => None,
        };
        m.camera = sensors.camera(t, &self.x_true);
        Ok(())
    }

    /// Hold `command` (actuator units) from sample `k` on, or the previous
    /// one with a computation delay; at the first sample the actuators start
    /// settled at it.
    pub fn actuate(&mut self, k: usize, command: &[f64]) {
        let plant: &mut Plant = self.plant.borrow_mut();
        if self.delay && k > 0 {
            plant.set_command(&self.held);
        } else {
            plant.set_command(command);
        }
        self.held.copy_from_slice(command);
        if k == 0 {
            plant.settle_actuators();
        }
        plant.applied_torque(&mut self.applied);
    }

    /// Integrate the plant over one control period in `substeps` steps of `dt` (s).
    pub fn advance(&mut self, substeps: usize, dt: f64) -> Result<()> {
        let plant: &mut Plant = self.plant.borrow_mut();
        for _ in 0..substeps {
            plant.step(dt)?;
        }
        Ok(())
    }

    /// The truth plant.
    pub fn plant(&self) -> &Plant {
        self.plant.borrow()
    }

    /// The truth plant, to act on it from outside the loop (a device's brakes).
    pub fn plant_mut(&mut self) -> &mut Plant {
        self.plant.borrow_mut()
    }

    /// The true hand (end-effector) position at the last `sense` (m, base frame).
    pub fn hand_position(&self) -> &[f64; 3] {
        &self.x_true
    }

    /// The virtual patient's force at the handle at the last `sense` (N, base axes; zero without one).
    pub fn patient_force(&self) -> &[f64; 3] {
        &self.patient_force
    }

    /// The torque the actuators apply since the last `actuate` (N·m).
    pub fn applied_torque(&self) -> &[f64] {
        &self.applied
    }

    /// Write this sample's truth into row `k` of `log`: state, applied
    /// torque, hand position, the patient's force and intention.
    pub fn record(&self, log: &mut TrialLog, k: usize) {
        let n = self.applied.len();
        let row = k * n..(k + 1) * n;
        log.q[row.clone()].copy_from_slice(self.plant.borrow().q());
        log.qd[row.clone()].copy_from_slice(self.plant.borrow().qd());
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

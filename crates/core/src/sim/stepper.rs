//! A simulation stepped from outside, one control sample per call: the
//! command a caller gives (a Python controller, a reinforcement-learning
//! policy, a Gymnasium environment) takes the law's place in the same
//! per-sample loop a batch trial runs ([`ControlLoop`]: sense, reference,
//! then actuate and limit on that command, as a session's supervisor writes
//! its verdict into the loop), against the same simulated robot (truth plant,
//! sensors, virtual patient). Nothing of the physics or the sensing is
//! implemented twice.
//!
//! A step allocates nothing: every buffer is the loop's, the robot's or the
//! plant's, made when the trial was assembled ([`Trial::into_stepper`](super::trial::Trial::into_stepper)).

use super::control_loop::{ControlLoop, Measurement};
use super::simulated::{Probes, SimulatedRobot};
use super::timing::Timing;
use crate::control::tde::Velocity;
use crate::control::{BuildContext, Controller, Interfaces, ZeroTorque};
use crate::error::{check_vector, Result};
use crate::multibody::model::Model;
use crate::reference::active::ActiveReference;
use crate::reference::trajectory::Task;
use crate::world::patient::VirtualPatient;
use crate::world::plant::Plant;
use crate::world::sensors::Sensors;

/// The loop of a stepped simulation: it owns its parts.
type OwnedLoop = ControlLoop<'static, Model, Box<dyn Controller>, Task, ActiveReference>;

/// A simulation advanced one control sample at a time by [`Stepper::step`];
/// made from an assembled trial ([`Trial::into_stepper`](super::trial::Trial::into_stepper)),
/// so it is the trial's plant, sensors, patient and reference.
pub struct Stepper {
    robot: SimulatedRobot,
    lp: OwnedLoop,
    substeps: usize,
    dt: f64,
    k: usize,
    filter_cutoff: Option<f64>,
    velocity: Velocity,
    q0: Vec<f64>,
}

/// What [`Stepper::from_parts`] takes: an assembled trial's parts.
pub(crate) struct Parts {
    pub nominal: Model,
    pub task: Task,
    pub plant: Plant,
    pub sensors: Sensors,
    pub timing: Timing,
    pub probes: Probes,
    pub patient: Option<VirtualPatient>,
    pub filter_cutoff: Option<f64>,
    pub velocity: Velocity,
    pub q0: Vec<f64>,
}

impl Stepper {
    /// The loop on the trial's parts, its first measurement taken:
    /// [`Stepper::measurement`] is the observation at t = 0.
    pub(crate) fn from_parts(p: Parts) -> Result<Stepper> {
        let n = p.nominal.dof();
        let substeps = p.timing.substeps()?;
        let dt = p.timing.control_dt();
        let robot = SimulatedRobot::new(p.plant, p.sensors, p.patient, p.probes, p.timing.delay);
        robot.check_joints(n)?;
        let (actuation, provided) = (robot.actuation(), robot.interfaces());
        // The law's place is the caller's: the loop's own controller never runs.
        let law: Box<dyn Controller> = Box::new(ZeroTorque);
        let lp = ControlLoop::new(p.nominal, law, p.task, None, actuation, dt, provided)?;
        let mut s =
            Stepper { robot, lp, substeps, dt, k: 0, filter_cutoff: p.filter_cutoff, velocity: p.velocity, q0: p.q0 };
        s.robot.sense(0.0, s.lp.measurement_mut())?;
        s.lp.step1(0, 0.0)?;
        Ok(s)
    }

    /// What a controller's builder gets, as in the trial this was made from:
    /// a built-in controller built with it and stepped on [`Stepper::measurement`]
    /// and [`Stepper::desired`] commands exactly what it would in that trial.
    pub fn controller_context(&self) -> BuildContext<'_> {
        BuildContext {
            model: self.lp.nominal(),
            control_rate_hz: 1.0 / self.dt,
            filter_cutoff: self.filter_cutoff,
            velocity: self.velocity,
            q0: &self.q0,
            actuator_lag_s: self.robot.plant().config.actuator.lag(),
        }
    }

    /// The inputs the robot's sensors provide (what a controller may declare it needs).
    pub fn interfaces(&self) -> Interfaces {
        Interfaces { cartesian_reference: self.lp.cartesian_reference().is_some(), ..self.robot.interfaces() }
    }

    /// The Cartesian reference now, on a Cartesian task.
    pub fn cartesian_reference(&self) -> Option<&[f64; 9]> {
        self.lp.cartesian_reference()
    }

    /// Apply `command` (joint torques, N·m; the loop converts and limits it as
    /// it does a law's) over one control period, then measure: the
    /// observation of the next sample. A command of the wrong length or not
    /// finite is refused before anything moves.
    pub fn step(&mut self, command: &[f64]) -> Result<()> {
        check_vector("command", command, self.lp.nominal().dof())?;
        self.lp.command_mut().copy_from_slice(command);
        let out = self.lp.output_stage();
        self.robot.actuate(self.k, out);
        self.robot.advance(self.substeps, self.dt / self.substeps as f64)?;
        self.k += 1;
        let t = self.k as f64 * self.dt;
        self.robot.sense(t, self.lp.measurement_mut())?;
        self.lp.step1(self.k, t)
    }

    /// What the controller sees now: time, measured angles, estimated
    /// velocities, F/T readings, camera.
    pub fn measurement(&self) -> &Measurement {
        self.lp.measurement()
    }

    /// The reference now: (q_d, q̇_d, q̈_d).
    pub fn desired(&self) -> (&[f64], &[f64], &[f64]) {
        self.lp.desired()
    }

    /// The simulated robot: true state, applied torque, hand position, patient.
    pub fn robot(&self) -> &SimulatedRobot {
        &self.robot
    }

    /// Samples taken since the start.
    pub fn samples(&self) -> usize {
        self.k
    }

    /// The control period (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The nominal model (what a controller gets).
    pub fn nominal(&self) -> &Model {
        self.lp.nominal()
    }
}

//! The batch trial: a [`ControlLoop`] driven in lock-step with a
//! [`SimulatedRobot`], and the builder that assembles one from a robot, a
//! scenario, a subject, a task and, optionally, an active mode and a virtual
//! patient — the start posture from the task, the plant and sensors from the
//! scenario and the robot's defaults, what the controller's builder gets.

use super::control_loop::ControlLoop;
use super::log::{LogChannels, TrialLog};
use super::simulated::{Probes, SimulatedRobot};
use super::timing::Timing;
use crate::control::params::BuildContext;
use crate::control::tde::Velocity;
use crate::control::Controller;
use crate::error::{Error, Result};
use crate::multibody::model::Model;
use crate::reference::active::ActiveReference;
use crate::reference::trajectory::{cartesian_path_positions, Task};
use crate::world::human::Subject;
use crate::world::patient::{PatientConfig, PatientManner, VirtualPatient};
use crate::world::plant::Plant;
use crate::world::scenario::{self, RobotDefaults, Scenario};
use crate::world::sensors::Sensors;

/// Someone at the handle: an active mode turning the measured force into
/// the reference, a virtual patient pushing, or both.
#[derive(Default)]
pub struct Interaction<'a> {
    /// The active mode, if any.
    pub active: Option<&'a mut ActiveReference>,
    /// The virtual patient, if any.
    pub patient: Option<&'a mut VirtualPatient>,
}

/// Largest trial log allocated by default (bytes): a 600 s trial of a 7-joint
/// robot at 2 kHz needs 0.8 GB; 4 GiB leaves room for longer ones while a
/// mistyped duration (1e9 s) is refused before the memory is asked for.
pub const MAX_LOG_BYTES: u64 = 4 << 30;

const GIB: f64 = (1u64 << 30) as f64;

/// Control steps between two calls of [`RunOptions::watch`]: ~10 ms of
/// computing at the usual 2–5 µs per step, so Ctrl-C stops a trial at once.
pub const WATCH_EVERY: usize = 4096;

/// How a trial is recorded and watched while it runs.
pub struct RunOptions<'a> {
    /// Record every k-th control sample (1 = every sample); the first sample
    /// is always recorded. Controllers still run at every step.
    pub record_every: usize,
    /// Refuse a trial whose log would need more bytes than this.
    pub max_log_bytes: u64,
    /// Called every [`WATCH_EVERY`] steps with the trial time; an error stops
    /// the trial (a pending Ctrl-C, a deadline).
    pub watch: Option<&'a mut (dyn FnMut(f64) -> Result<()> + Send)>,
}

impl Default for RunOptions<'_> {
    fn default() -> Self {
        RunOptions { record_every: 1, max_log_bytes: MAX_LOG_BYTES, watch: None }
    }
}

/// The control samples of a trial of `duration` s at period `dt` s, and how
/// many of them a log recording every `every`-th keeps.
pub fn sample_counts(duration: f64, dt: f64, every: usize) -> Result<(usize, usize)> {
    let steps = duration / dt + 1e-9;
    if !steps.is_finite() || steps >= (1u64 << 52) as f64 {
        return Err(Error::argument("duration", format!("{duration} s at {dt} s per step is too many steps")));
    }
    let steps = steps.floor() as usize + 1;
    if every == 0 {
        return Err(Error::argument("record_every", "must be ≥ 1"));
    }
    Ok((steps, (steps - 1) / every + 1))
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
    run_with(nominal, plant, sensors, task, controller, timing, probes, Interaction::default(), RunOptions::default())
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
    interaction: Interaction<'_>,
    options: RunOptions<'_>,
) -> Result<TrialLog> {
    let n = nominal.dof();
    let substeps = timing.substeps()?;
    let dt = timing.control_dt();
    let dt_plant = dt / substeps as f64;
    let every = options.record_every;
    let (steps, rows) = sample_counts(task.duration(), dt, every)?;
    let mut robot = SimulatedRobot::new(plant, sensors, interaction.patient, probes, timing.delay);
    robot.check_joints(n)?;
    let channels = LogChannels {
        cartesian_reference: task.cartesian(0.0).is_some(),
        camera: robot.interfaces().camera,
        cuff: robot.interfaces().cuff,
        patient: robot.has_patient(),
    };
    let (actuation, provided) = (robot.actuation(), robot.interfaces());
    let mut lp = ControlLoop::new(nominal, controller, task, interaction.active, actuation, dt, provided)?;
    let log_names = lp.controller().log_names();
    let bytes = TrialLog::bytes(n, rows, log_names.len(), channels);
    if bytes > options.max_log_bytes as u128 {
        let fit = (bytes * every as u128).div_ceil(options.max_log_bytes as u128);
        return Err(Error::argument(
            "duration",
            format!(
                "a {} s trial at {:.0} Hz records {rows} samples ({:.1} GiB), more than the {:.1} GiB allowed; \
                 record every k-th sample (record_every ≥ {fit}) or shorten the trial",
                task.duration(),
                1.0 / dt,
                bytes as f64 / GIB,
                options.max_log_bytes as f64 / GIB
            ),
        ));
    }
    let mut log = TrialLog::new(n, rows, log_names, channels);
    let mut watch = options.watch;
    let law = lp.controller().name().to_string();
    for k in 0..steps {
        let t = k as f64 * dt;
        if k % WATCH_EVERY == WATCH_EVERY - 1 {
            if let Some(w) = watch.as_mut() {
                w(t)?;
            }
        }
        robot.sense(t, lp.measurement_mut())?;
        lp.step1(k, t)?;
        // A law whose state diverged (an adaptation constant near 0, say) is
        // named here, not as its own dynamics call's "argument 'qdd'" or the
        // plant's. (A session's supervisor turns the same into a fault and
        // the safe state.)
        lp.control_stage().map_err(|e| diverged(&law, t, &e.to_string()))?;
        if let Some(i) = lp.command().iter().position(|v| !v.is_finite()) {
            let what = format!("a torque of {} on joint '{}'", lp.command()[i], nominal.joints[i].name);
            return Err(diverged(&law, t, &what));
        }
        let command = lp.output_stage();
        robot.actuate(k, command);
        if k % every == 0 {
            lp.record(&mut log, k / every);
            robot.record(&mut log, k / every);
        }
        if k + 1 < steps {
            robot.advance(substeps, dt_plant)?;
        }
    }
    Ok(log)
}

/// The error of a law that failed or gave a non-finite torque at time `t`.
fn diverged(law: &str, t: f64, what: &str) -> Error {
    Error::Numerical(format!(
        "controller '{law}' at t = {t:.4} s: {what} — its state diverged (check its gains, e.g. an adaptation \
         constant near 0)"
    ))
}

/// A virtual patient's intention and manner: waypoints (m, base frame)
/// walked at `speed` (m/s) with `hold` (s) at each, pushed as `manner` says
/// (`world::patient`).
#[derive(Clone, Debug, PartialEq)]
pub struct PatientSpec {
    /// Intended waypoints after the start (m, base frame).
    pub waypoints: Vec<[f64; 3]>,
    /// Walking speed along the path (m/s).
    pub speed: f64,
    /// Pause at each waypoint (s).
    pub hold: f64,
    /// How the patient pushes.
    pub manner: PatientManner,
}

impl PatientSpec {
    /// The patient, their path from the hand's position at `q0`, sampled every `dt`.
    pub fn build(&self, model: &Model, q0: &[f64], dt: f64, seed: u64) -> Result<VirtualPatient> {
        let path = cartesian_path_positions(model, model.end_effector, q0, &self.waypoints, self.speed, dt, self.hold)?;
        VirtualPatient::new(PatientConfig { path, dt, manner: self.manner }, dt, seed)
    }
}

/// Assembles a [`Trial`]: create it with the robot, scenario, subject and
/// seed; build a Cartesian task with [`TrialBuilder::control_dt`]; then
/// [`TrialBuilder::build`].
pub struct TrialBuilder<'a> {
    model: &'a Model,
    scenario: Scenario,
    subject: Option<Subject>,
    seed: u64,
    defaults: RobotDefaults,
}

impl<'a> TrialBuilder<'a> {
    /// A trial of `model` (the nominal model the controller gets) under
    /// `scenario`, worn by `subject`, seeded by `seed`.
    pub fn new(model: &'a Model, scenario: Scenario, subject: Option<Subject>, seed: u64) -> Result<TrialBuilder<'a>> {
        let defaults = scenario::robot_defaults(model)?;
        Ok(TrialBuilder { model, scenario, subject, seed, defaults })
    }

    /// The control period (s): the scenario's rate, else the robot's.
    pub fn control_dt(&self) -> f64 {
        1.0 / self.scenario.control_rate_hz.unwrap_or(self.defaults.control_rate_hz)
    }

    /// The trial of `task`, with an optional active mode and virtual patient.
    pub fn build(self, task: Task, mode: Option<ActiveReference>, patient: Option<&PatientSpec>) -> Result<Trial<'a>> {
        self.build_watched(task, mode, patient, &mut |_| Ok(()))
    }

    /// [`TrialBuilder::build`], with `watch` called during the task's check
    /// (which samples it every millisecond) as [`RunOptions::watch`] is during the run.
    pub fn build_watched(
        self,
        task: Task,
        mode: Option<ActiveReference>,
        patient: Option<&PatientSpec>,
        watch: &mut dyn FnMut(f64) -> Result<()>,
    ) -> Result<Trial<'a>> {
        let model = self.model;
        task.validate_watched(model, watch)?;
        let n = model.dof();
        let (mut q0, mut qd0, mut qdd0) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        task.sample(0.0, &mut q0, &mut qd0, &mut qdd0);
        let (plant, sensors, timing, ft) =
            scenario::build(model, self.subject.as_ref(), &self.scenario, &q0, &qd0, self.seed)?;
        let dt = timing.control_dt();
        let patient = match patient {
            Some(p) => Some(p.build(model, &q0, dt, self.seed)?),
            None => None,
        };
        let ideal = self.scenario.sensors == scenario::SensorModel::Ideal;
        let filter_cutoff = if ideal { None } else { self.defaults.sensors.butterworth };
        let velocity = if ideal {
            Velocity::Exact
        } else {
            Velocity::Differenced { cutoff_hz: sensors.config().velocity_cutoff_hz }
        };
        Ok(Trial {
            model,
            task,
            plant,
            sensors,
            timing,
            probes: Probes::new(model, ft)?,
            active: mode,
            patient,
            filter_cutoff,
            velocity,
            q0,
        })
    }
}

/// One assembled trial, ready to run a controller.
pub struct Trial<'a> {
    model: &'a Model,
    task: Task,
    plant: Plant,
    sensors: Sensors,
    timing: Timing,
    probes: Probes,
    active: Option<ActiveReference>,
    patient: Option<VirtualPatient>,
    filter_cutoff: Option<f64>,
    velocity: Velocity,
    q0: Vec<f64>,
}

impl Trial<'_> {
    /// The trial as a simulation stepped from outside, one control sample per
    /// call ([`Stepper`](super::stepper::Stepper)): the same plant, sensors,
    /// patient and reference. An active mode is not carried over: a stepped
    /// simulation's command is the caller's.
    pub fn into_stepper(self) -> Result<super::stepper::Stepper> {
        if self.active.is_some() {
            return Err(Error::argument(
                "mode",
                "a stepped simulation takes its command from the caller, not an active mode",
            ));
        }
        super::stepper::Stepper::from_parts(self.into_parts())
    }

    /// The trial's parts, for what runs them otherwise (a stepped simulation,
    /// the simulated device of a session): one assembly for all of them.
    pub(crate) fn into_parts(self) -> super::stepper::Parts {
        super::stepper::Parts {
            nominal: self.model.clone(),
            task: self.task,
            plant: self.plant,
            sensors: self.sensors,
            timing: self.timing,
            probes: self.probes,
            patient: self.patient,
            filter_cutoff: self.filter_cutoff,
            velocity: self.velocity,
            q0: self.q0,
        }
    }

    /// What a controller's builder gets: the nominal model, the control rate,
    /// how positions are filtered and velocities measured, the start posture.
    pub fn controller_context(&self) -> BuildContext<'_> {
        BuildContext {
            model: self.model,
            control_rate_hz: self.timing.control_rate_hz,
            filter_cutoff: self.filter_cutoff,
            velocity: self.velocity,
            q0: &self.q0,
            actuator_lag_s: self.plant.config.actuator.lag(),
        }
    }

    /// Control and plant rates.
    pub fn timing(&self) -> &Timing {
        &self.timing
    }

    /// Run `controller` through the trial.
    pub fn run(&mut self, controller: &mut dyn Controller) -> Result<TrialLog> {
        self.run_with(controller, RunOptions::default())
    }

    /// Run `controller` through the trial, recorded and watched as `options` say.
    pub fn run_with(&mut self, controller: &mut dyn Controller, options: RunOptions<'_>) -> Result<TrialLog> {
        let interaction = Interaction { active: self.active.as_mut(), patient: self.patient.as_mut() };
        run_with(
            self.model,
            &mut self.plant,
            &mut self.sensors,
            &self.task,
            controller,
            &self.timing,
            self.probes,
            interaction,
            options,
        )
    }
}

//! The simulated device: the truth plant of a batch trial (robot, subject,
//! scenario, sensors, an optional virtual patient) behind the device
//! interface, one control period of physics per `write`, so the runtime's
//! clock paces it. Faults can be injected into its readings for tests
//! (`SimFaults`).
//!
//! Its firmware follows the control word (`device::control`): it applies the
//! values while operation is enabled; in its quick stop, after its own
//! watchdog (`SimDevice::watchdog_trip`) it holds the arm itself
//! (`FirmwareHold`, the supervisor's hold on its own, unfaulted sensors)
//! until its brakes, if it has them, engage; engaged brakes lock the joints
//! where they engaged; with operation disabled, torque is off.

use super::device::{control, status, CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces};
use super::supervisor::{Limits, Supervisor};
use crate::control::Interfaces;
use crate::error::{Error, Result};
use crate::multibody::model::Model;
use crate::reference::trajectory::Task;
use crate::sim::control_loop::Actuation;
use crate::sim::simulated::SimulatedRobot;
use crate::sim::trial::{PatientSpec, Trial, TrialBuilder};
use crate::world::human::Subject;
use crate::world::scenario::Scenario;

/// Faults injected into the simulated device's readings, by cycle (sample
/// index); `None` = never.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SimFaults {
    /// From this cycle on, for `stale_cycles` cycles, the device repeats its
    /// last reading (same sequence number): a stalled link.
    pub stale_from: Option<u64>,
    /// How many cycles the reading stays stale.
    pub stale_cycles: u64,
    /// At this cycle, joint `nan_joint`'s position reads NaN.
    pub nan_at: Option<u64>,
    /// The joint whose reading goes NaN.
    pub nan_joint: usize,
    /// From this cycle on, joint `frozen_joint`'s position reading no longer changes.
    pub frozen_from: Option<u64>,
    /// The joint whose reading freezes.
    pub frozen_joint: usize,
    /// From this cycle on, the status word carries `status::FAULT`.
    pub device_fault_at: Option<u64>,
    /// At this cycle, joint `spike_joint`'s position reads `spike_rad` off.
    pub spike_at: Option<u64>,
    /// The joint whose reading spikes.
    pub spike_joint: usize,
    /// The spike (rad).
    pub spike_rad: f64,
}

impl SimFaults {
    /// Every joint a fault names exists on a device of `n` joints.
    pub fn check(&self, device: &str, n: usize) -> Result<()> {
        for (name, j) in
            [("nan_joint", self.nan_joint), ("frozen_joint", self.frozen_joint), ("spike_joint", self.spike_joint)]
        {
            if j >= n {
                return Err(Error::argument("faults", format!("{name} = {j}: {device} has joints 0–{}", n - 1)));
            }
        }
        Ok(())
    }
}

/// A device's own safe hold: the supervisor's, e-stopped at the posture
/// where it begins (the gains of `Limits::for_robot`, designed from the
/// robot's rate, sensors and actuator), so a firmware author copies the hold
/// the runtime uses. It knows the robot, not the wearer: its spring and
/// integral carry the arm.
pub struct FirmwareHold {
    sup: Supervisor,
    zeros: Vec<f64>,
    tau: Vec<f64>,
    k: u64,
}

impl FirmwareHold {
    /// A hold of `q` on `model` at period `dt` (s), taking over `load`: what
    /// the actuators were carrying beyond the robot's own gravity (N·m; the
    /// wearer's arm), as a drive's quick stop keeps its torque as feed-forward.
    pub fn new(model: &Model, q: &[f64], dt: f64, load: &[f64]) -> Result<FirmwareHold> {
        let mut sup = Supervisor::new(model, Limits::for_robot(model, q)?, dt, false)?;
        sup.set_load(load);
        sup.estop();
        let n = model.dof();
        Ok(FirmwareHold { sup, zeros: vec![0.0; n], tau: vec![0.0; n], k: 0 })
    }

    /// Hold afresh, from the next reading's posture, taking over `load`
    /// (no allocation: a firmware re-arms it in its loop).
    pub fn restart(&mut self, load: &[f64]) {
        self.sup.restart();
        self.sup.set_load(load);
        self.sup.estop();
        self.k = 0;
    }

    /// This cycle's hold on the reading `state`, in the device's own units
    /// (N·m, or a muscle's bar), clamped to the joints' efforts.
    pub fn command(&mut self, model: &Model, state: &DeviceState, actuation: &CommandInterface, out: &mut [f64]) {
        let q = &state.measurement.q;
        self.sup.supervise(model, self.k, state, q, Some(&self.zeros), &mut self.tau);
        self.k += 1;
        match actuation {
            CommandInterface::MusclePressure(m) => {
                for i in 0..out.len() {
                    out[i] = m[i].saturate(m[i].pressure_for(q[i], self.tau[i]));
                }
            }
            _ => {
                for (i, j) in model.joints.iter().enumerate() {
                    out[i] = self.tau[i].clamp(-j.limits.effort, j.limits.effort);
                }
            }
        }
    }
}

/// Emulated brakes: how long they take to engage and to release (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Brakes {
    /// From asked to engaged (s).
    pub engage_s: f64,
    /// From asked to released (s).
    pub release_s: f64,
}

/// The truth plant as a device (module docs).
pub struct SimDevice {
    info: DeviceInfo,
    robot: SimulatedRobot,
    lifecycle: Lifecycle,
    substeps: usize,
    dt_plant: f64,
    dt: f64,
    k: u64,
    last: DeviceState,
    frozen: f64,
    status: u32,
    /// Faults to inject.
    pub faults: SimFaults,
    model: Model,
    /// What the firmware's own sensors see (the device's sensor faults, not
    /// the link's), this cycle and the one before.
    clean: DeviceState,
    prev_clean: DeviceState,
    brakes: Option<Brakes>,
    /// Whether the brakes are engaged now, whether they are asked to be
    /// released, and since when (s) the ask stands.
    engaged: bool,
    release_asked: bool,
    asked_for_s: f64,
    /// The firmware's own hold (made once), and whether it holds now.
    hold: FirmwareHold,
    holding: bool,
    /// The watchdog tripped (latched until a fault reset or a new session).
    watchdog: bool,
    last_word: u16,
    values: Vec<f64>,
    /// What the actuators carry beyond the robot's gravity while the values
    /// are applied: a low-pass over `LOAD_TIME_S` of the applied torque minus
    /// G0(q) (N·m); the firmware's hold takes it over.
    load: Vec<f64>,
    data: crate::multibody::data::Data,
    /// Where the brakes engaged.
    locked: Vec<f64>,
}

/// Time constant of the firmware's load estimate (s): the supervisor's.
const LOAD_TIME_S: f64 = 0.3;

impl SimDevice {
    /// `model` worn by `subject` under `scenario`, starting at rest at `q0`, seeded.
    pub fn new(
        model: &Model,
        scenario: &Scenario,
        subject: Option<&Subject>,
        q0: &[f64],
        seed: u64,
    ) -> Result<SimDevice> {
        SimDevice::with_patient(model, scenario, subject, q0, seed, None)
    }

    /// [`SimDevice::new`] with a virtual patient pushing the handle, as in
    /// an active trial (the F/T sensor, when fitted, measures the push).
    pub fn with_patient(
        model: &Model,
        scenario: &Scenario,
        subject: Option<&Subject>,
        q0: &[f64],
        seed: u64,
        patient: Option<&PatientSpec>,
    ) -> Result<SimDevice> {
        let n = model.dof();
        crate::error::check_vector("q0", q0, n)?;
        // At rest at q0: a still reference is all the trial's assembly needs of a task here.
        let rest = Task::still(q0, 1.0);
        let trial = TrialBuilder::new(model, scenario.clone(), subject.cloned(), seed)?.build(rest, None, patient)?;
        SimDevice::from_trial(trial)
    }

    /// The truth plant of `trial` — its plant, sensors, timing, probes and
    /// patient, assembled by the trial builder — as a device: a session on
    /// it runs what the batch trial runs, bit for bit, while nothing trips.
    pub fn from_trial(trial: Trial<'_>) -> Result<SimDevice> {
        let p = trial.into_parts();
        let model = p.nominal;
        let n = model.dof();
        let substeps = p.timing.substeps()?;
        let dt = p.timing.control_dt();
        let rate_hz = p.timing.control_rate_hz;
        let robot = SimulatedRobot::new(p.plant, p.sensors, p.patient, p.probes, p.timing.delay);
        let Interfaces { wrench, camera, cuff, .. } = robot.interfaces();
        let command = match robot.actuation() {
            Actuation::Torque { .. } => CommandInterface::Torque,
            Actuation::Muscles(m) => CommandInterface::MusclePressure(m),
        };
        let info = DeviceInfo {
            name: format!("sim:{}", model.name),
            joints: model.joints.iter().map(|j| j.name.clone()).collect(),
            rate_hz,
            state: StateInterfaces { velocity: true, effort: true, wrench, camera, cuff },
            command,
            brakes: false,
            effort_limit: model.joints.iter().map(|j| j.limits.effort).collect(),
            joint_limits: Vec::new(),
        };
        let q0 = p.q0;
        let hold = FirmwareHold::new(&model, &q0, dt, &vec![0.0; n])?;
        Ok(SimDevice {
            info,
            robot,
            lifecycle: Lifecycle::Unconfigured,
            substeps,
            dt_plant: dt / substeps as f64,
            dt,
            k: 0,
            last: DeviceState::new(n),
            frozen: 0.0,
            status: 0,
            faults: SimFaults::default(),
            data: crate::multibody::data::Data::new(&model),
            model,
            clean: DeviceState::new(n),
            prev_clean: DeviceState::new(n),
            brakes: None,
            engaged: false,
            release_asked: false,
            asked_for_s: 0.0,
            hold,
            holding: false,
            watchdog: false,
            last_word: control::OPERATE,
            values: vec![0.0; n],
            load: vec![0.0; n],
            locked: q0,
        })
    }

    /// The device with brakes that engage and release in these times (s):
    /// they start engaged and report `status::BRAKES_ON` while engaged.
    pub fn with_brakes(mut self, brakes: Brakes) -> Result<SimDevice> {
        for (name, v) in [("engage_s", brakes.engage_s), ("release_s", brakes.release_s)] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(Error::argument("brakes", format!("{name} = {v}: must be in [0, 10] s")));
            }
        }
        self.brakes = Some(brakes);
        self.info.brakes = true;
        self.engaged = true;
        self.locked.copy_from_slice(self.robot.plant().q());
        Ok(self)
    }

    /// The firmware's watchdog tripped (no command in time): FAULT set, the
    /// arm held by the firmware until a fault reset or a new session.
    pub fn watchdog_trip(&mut self) {
        self.watchdog = true;
    }

    /// A new session starts: a watchdog fault (whose cause, the lost
    /// client, is gone) clears; the arm stays held until it is commanded.
    pub fn new_session(&mut self) {
        self.watchdog = false;
        self.last_word = control::QUICK_STOP;
    }

    /// Whether the firmware holds the arm itself now.
    pub fn firmware_holds(&self) -> bool {
        self.holding
    }

    /// Whether the brakes are engaged.
    pub fn brakes_engaged(&self) -> bool {
        self.engaged
    }

    /// The firmware's reading of this cycle's control word: the brakes move
    /// towards what is asked, a fault reset's rising edge clears the
    /// watchdog's fault, and the command that reaches the actuators is the
    /// values, the firmware's hold, or torque off.
    fn firmware(&mut self, values: &[f64], word: u16) -> Result<()> {
        if word & control::FAULT_RESET != 0 && self.last_word & control::FAULT_RESET == 0 {
            self.watchdog = false;
        }
        self.last_word = word;
        let drive = control::drive(word);
        if let Some(b) = self.brakes {
            let release = drive == control::Drive::Operate && word & control::RELEASE_BRAKES != 0 && !self.watchdog;
            if release != self.release_asked {
                self.release_asked = release;
                self.asked_for_s = 0.0;
            } else {
                self.asked_for_s += self.dt;
            }
            let needed = if release { b.release_s } else { b.engage_s };
            if self.asked_for_s + 1e-12 >= needed {
                if !release && !self.engaged {
                    self.locked.copy_from_slice(self.robot.plant().q());
                }
                self.engaged = !release;
            }
        }
        let holds = (self.watchdog || drive == control::Drive::QuickStop) && !self.engaged;
        if holds {
            if !self.holding {
                // Primed with the reading before this one: the hold anchors there, never on this
                // cycle's reading, which may be the glitch that started it.
                self.hold.restart(&self.load);
                if self.k > 0 {
                    self.hold.command(&self.model, &self.prev_clean, &self.info.command, &mut self.values);
                }
                self.holding = true;
            }
            self.hold.command(&self.model, &self.clean, &self.info.command, &mut self.values);
        } else {
            self.holding = false;
            if drive == control::Drive::Disabled {
                match &self.info.command {
                    CommandInterface::MusclePressure(m) => {
                        for (v, m) in self.values.iter_mut().zip(m) {
                            *v = m.saturate(0.0);
                        }
                    }
                    _ => self.values.fill(0.0),
                }
            } else {
                self.values.copy_from_slice(values);
            }
        }
        Ok(())
    }

    /// The truth plant's joint positions (rad): what the arm really does.
    pub fn true_q(&self) -> &[f64] {
        self.robot.plant().q()
    }

    /// The truth plant's joint velocities (rad/s).
    pub fn true_qd(&self) -> &[f64] {
        self.robot.plant().qd()
    }

    /// The torque the actuators apply now (N·m).
    pub fn applied_torque(&self) -> &[f64] {
        self.robot.applied_torque()
    }

    /// The link's faults: what the runtime gets, not what the device sees.
    fn inject_link(&mut self, state: &mut DeviceState) {
        let f = self.faults;
        let k = self.k;
        if f.stale_from.is_some_and(|s| k >= s && k < s + f.stale_cycles) {
            state.copy_from(&self.last);
        }
    }

    /// The device's own sensor and status faults: its firmware sees them too.
    fn inject_sensor(&mut self, state: &mut DeviceState) {
        let f = self.faults;
        let k = self.k;
        if f.nan_at == Some(k) {
            state.measurement.q[f.nan_joint] = f64::NAN;
        }
        if f.spike_at == Some(k) {
            state.measurement.q[f.spike_joint] += f.spike_rad;
        }
        if let Some(s) = f.frozen_from {
            if k == s {
                self.frozen = state.measurement.q[f.frozen_joint];
            }
            if k >= s {
                state.measurement.q[f.frozen_joint] = self.frozen;
            }
        }
        if f.device_fault_at.is_some_and(|s| k >= s) {
            state.status |= status::FAULT;
        }
    }
}

impl Device for SimDevice {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn lifecycle(&self) -> Lifecycle {
        self.lifecycle
    }

    fn configure(&mut self) -> Result<()> {
        if let Err(e) = self.faults.check(&self.info.name, self.info.joints.len()) {
            self.lifecycle = Lifecycle::Error;
            return Err(e);
        }
        self.lifecycle = Lifecycle::Inactive;
        Ok(())
    }

    fn activate(&mut self) -> Result<()> {
        self.lifecycle.activate(&self.info.name)
    }

    fn deactivate(&mut self) -> Result<()> {
        self.lifecycle = Lifecycle::Inactive;
        Ok(())
    }

    fn read(&mut self, state: &mut DeviceState) -> Result<()> {
        if self.lifecycle != Lifecycle::Active {
            return Err(Error::argument("device", format!("{}: read while {:?}", self.info.name, self.lifecycle)));
        }
        let t = self.k as f64 * self.dt;
        self.robot.sense(t, &mut state.measurement)?;
        state.measurement.t = t;
        state.seq = self.k;
        state.timestamp_s = t;
        state.status = self.status;
        state.effort.copy_from_slice(self.robot.applied_torque());
        if self.watchdog {
            state.status |= status::FAULT;
        }
        if self.engaged {
            state.status |= status::BRAKES_ON;
        }
        self.inject_sensor(state);
        self.prev_clean.copy_from(&self.clean);
        self.clean.copy_from(state);
        if !self.holding && self.clean.measurement.q.iter().all(|v| v.is_finite()) {
            let q = &self.clean.measurement.q;
            if let Ok(g) = crate::multibody::dynamics::gravity(&self.model, &mut self.data, q) {
                let a = self.dt / (LOAD_TIME_S + self.dt);
                for (i, l) in self.load.iter_mut().enumerate() {
                    *l += a * (self.clean.effort[i] - g[i] - *l);
                }
            }
        }
        self.inject_link(state);
        self.last.copy_from(state);
        Ok(())
    }

    fn write(&mut self, command: &[f64], word: u16) -> Result<()> {
        if self.lifecycle != Lifecycle::Active {
            return Err(Error::argument("device", format!("{}: write while {:?}", self.info.name, self.lifecycle)));
        }
        // The last guard: a non-finite or misshapen command never reaches the
        // plant (the supervisor upstream already replaced it).
        crate::error::check_vector("command", command, self.info.joints.len())
            .map_err(|e| Error::argument("command", format!("{}: {e}", self.info.name)))?;
        self.firmware(command, word)?;
        self.robot.actuate(self.k as usize, &self.values);
        self.robot.advance(self.substeps, self.dt_plant)?;
        if self.engaged {
            self.robot.plant_mut().lock_joints(&self.locked);
        }
        self.k += 1;
        Ok(())
    }
}

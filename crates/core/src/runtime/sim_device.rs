//! The simulated device: the truth plant of a batch trial (robot, subject,
//! scenario, sensors, an optional virtual patient) behind the device
//! interface, one control period of physics per `write`, so the runtime's
//! clock paces it. Faults can be injected into its readings for tests
//! (`SimFaults`).

use super::device::{status, CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces};
use crate::control::Interfaces;
use crate::error::{Error, Result};
use crate::multibody::model::Model;
use crate::sim::control_loop::Actuation;
use crate::sim::simulated::{Probes, SimulatedRobot};
use crate::sim::trial::PatientSpec;
use crate::world::human::Subject;
use crate::world::scenario::{self, Scenario};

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
}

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
        let (plant, sensors, timing, ft) = scenario::build(model, subject, scenario, q0, &vec![0.0; n], seed)?;
        let substeps = timing.substeps()?;
        let dt = timing.control_dt();
        let patient = patient.map(|p| p.build(model, q0, dt, seed)).transpose()?;
        let robot = SimulatedRobot::new(plant, sensors, patient, Probes::new(model, ft)?, timing.delay);
        let Interfaces { camera, cuff, .. } = robot.interfaces();
        let command = match robot.actuation() {
            Actuation::Torque { .. } => CommandInterface::Torque,
            Actuation::Muscles(m) => CommandInterface::MusclePressure(m),
        };
        let info = DeviceInfo {
            name: format!("sim:{}", model.name),
            joints: model.joints.iter().map(|j| j.name.clone()).collect(),
            rate_hz: timing.control_rate_hz,
            state: StateInterfaces { velocity: true, effort: true, wrench: ft, camera, cuff },
            command,
            brakes: false,
            effort_limit: model.joints.iter().map(|j| j.limits.effort).collect(),
            joint_limits: Vec::new(),
        };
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
        })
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

    fn inject(&mut self, state: &mut DeviceState) {
        let f = self.faults;
        let k = self.k;
        if f.stale_from.is_some_and(|s| k >= s && k < s + f.stale_cycles) {
            state.copy_from(&self.last);
            return;
        }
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

impl SimDevice {
    /// Status bits every reading carries from now on (an emulator's own
    /// safe state sets FAULT and BRAKES_ON).
    pub fn set_status(&mut self, bits: u32) {
        self.status = bits;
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
        self.inject(state);
        self.last.copy_from(state);
        Ok(())
    }

    fn write(&mut self, command: &[f64]) -> Result<()> {
        if self.lifecycle != Lifecycle::Active {
            return Err(Error::argument("device", format!("{}: write while {:?}", self.info.name, self.lifecycle)));
        }
        // The last guard: a non-finite or misshapen command never reaches the
        // plant (the supervisor upstream already replaced it).
        crate::error::check_vector("command", command, self.info.joints.len())
            .map_err(|e| Error::argument("command", format!("{}: {e}", self.info.name)))?;
        self.robot.actuate(self.k as usize, command);
        self.robot.advance(self.substeps, self.dt_plant)?;
        self.k += 1;
        Ok(())
    }
}

//! The device interface: what a robot's I/O layer provides and accepts,
//! behind a lifecycle (after ros2_control's hardware interface:
//! unconfigured → configure → inactive → activate → active → deactivate →
//! inactive; any failure → error).
//!
//! A device declares its state interfaces (joint positions always;
//! velocities, joint efforts, the F/T sensor and a camera if it has them;
//! a status word and a timestamp always) and its command interface (joint
//! torque, joint position, or the actuators' own input such as muscle
//! pressure), and whether it has brakes. The session checks a controller's
//! declared needs against it before the first sample.

use crate::control::Interfaces;
use crate::error::{Error, Result};
use crate::sim::control_loop::Measurement;
use crate::world::actuator::PamMuscle;

/// Where a device is in its lifecycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lifecycle {
    /// Created, not configured.
    Unconfigured,
    /// Configured, not commanding.
    Inactive,
    /// Exchanging state and commands every cycle.
    Active,
    /// Failed; needs to be configured again.
    Error,
}

/// What a device reads every cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StateInterfaces {
    /// Joint velocities measured by the device (else the runtime differentiates).
    pub velocity: bool,
    /// Joint efforts (motor current or torque) measured by the device.
    pub effort: bool,
    /// An F/T sensor at the handle.
    pub wrench: bool,
    /// A camera measuring the handle's position.
    pub camera: bool,
    /// An F/T sensor in the upper-arm cuff.
    pub cuff: bool,
}

/// What a device accepts every cycle.
#[derive(Clone, Debug, PartialEq)]
pub enum CommandInterface {
    /// Joint torque (N·m), e.g. current-controlled motor drives.
    Torque,
    /// Joint position (rad), e.g. position-mode servo drives.
    Position,
    /// The actuators' own input: pneumatic muscles' pressure (bar), with the
    /// muscle model that turns a joint torque into it (document 001, eq. 30).
    MusclePressure(Vec<PamMuscle>),
}

/// A device's declaration, exchanged at configure.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceInfo {
    /// Name, e.g. `sim:ets_marse`.
    pub name: String,
    /// Joint names, in the order of every vector.
    pub joints: Vec<String>,
    /// The device's control rate (Hz).
    pub rate_hz: f64,
    /// What it reads.
    pub state: StateInterfaces,
    /// What it accepts.
    pub command: CommandInterface,
    /// Whether it has brakes: the safe state engages them (holding the
    /// posture until the device reports them on, then torque off) and a
    /// ramp-in releases them before torque ramps (`control::RELEASE_BRAKES`).
    pub brakes: bool,
    /// The device's own effort limits (N·m), one per joint.
    pub effort_limit: Vec<f64>,
    /// The device's declared limits per joint, [lower, upper (rad), velocity
    /// (rad/s), effort (N·m)] (empty: the robot's). A session enforces the
    /// intersection of the robot's, the patient's and these.
    pub joint_limits: Vec<[f64; 4]>,
}

impl DeviceInfo {
    /// The control inputs it provides beyond the joints.
    pub fn interfaces(&self) -> Interfaces {
        Interfaces {
            wrench: self.state.wrench,
            cuff: self.state.cuff,
            camera: self.state.camera,
            cartesian_reference: false,
        }
    }

    /// An error unless the device drives `joints` (same names, same order).
    pub fn check_joints(&self, joints: &[String]) -> Result<()> {
        if self.joints != joints {
            return Err(Error::argument(
                "device",
                format!("{} drives joints {:?}, the robot has {:?}", self.name, self.joints, joints),
            ));
        }
        Ok(())
    }
}

/// Status word bits a device reports.
pub mod status {
    /// The device reports a fault of its own (drive fault, over-temperature, …).
    pub const FAULT: u32 = 1;
    /// The device's own e-stop button is pressed.
    pub const ESTOP: u32 = 1 << 1;
    /// The brakes are engaged.
    pub const BRAKES_ON: u32 = 1 << 2;
    /// Set by the runtime's UDP client, never by a device (bit 31 is reserved
    /// in the protocol): this reading came more than
    /// its sequence step × the device period plus [`LATE_S`](crate::runtime::udp::LATE_S)
    /// (wall time) after the one before it.
    pub const LATE: u32 = 1 << 31;
}

/// The control word a COMMAND carries (after CiA 402's control word: the
/// same bit positions for the same meanings; docs/protocol.md). All zero is
/// the safe default a device must assume: torque off, brakes engaged.
pub mod control {
    /// CiA 402 bit 0: switch on.
    pub const SWITCH_ON: u16 = 1;
    /// CiA 402 bit 1: enable voltage.
    pub const ENABLE_VOLTAGE: u16 = 1 << 1;
    /// CiA 402 bit 2, active low: while clear (with bits 0, 1 and 3 set),
    /// the device runs its own quick stop: it brings the joints to rest and
    /// holds them on its own sensors (then engages any brakes), whatever
    /// the values.
    pub const NO_QUICK_STOP: u16 = 1 << 2;
    /// CiA 402 bit 3: enable operation: the values are applied.
    pub const ENABLE_OPERATION: u16 = 1 << 3;
    /// CiA 402 bit 7: fault reset, on its rising edge.
    pub const FAULT_RESET: u16 = 1 << 7;
    /// Bit 14 (manufacturer-specific in CiA 402): the brakes are released
    /// while it is set and engage when it clears. The device reports
    /// `status::BRAKES_ON` once every brake has engaged.
    pub const RELEASE_BRAKES: u16 = 1 << 14;
    /// Bits a device must refuse a COMMAND for if set (reserved).
    pub const RESERVED: u16 =
        !(SWITCH_ON | ENABLE_VOLTAGE | NO_QUICK_STOP | ENABLE_OPERATION | FAULT_RESET | RELEASE_BRAKES);
    /// Operation enabled: the values are applied.
    pub const OPERATE: u16 = SWITCH_ON | ENABLE_VOLTAGE | NO_QUICK_STOP | ENABLE_OPERATION;
    /// Quick stop active.
    pub const QUICK_STOP: u16 = SWITCH_ON | ENABLE_VOLTAGE | ENABLE_OPERATION;
    /// Switched on, operation disabled: torque off (brakes engaged).
    pub const SWITCHED_ON: u16 = SWITCH_ON | ENABLE_VOLTAGE | NO_QUICK_STOP;

    /// What a device does with a control word.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum Drive {
        /// Apply the values.
        Operate,
        /// Its own quick stop: hold on its own sensors.
        QuickStop,
        /// Torque off (brakes engaged).
        Disabled,
    }

    /// The device's reading of `word` (the brake and fault-reset bits aside).
    pub fn drive(word: u16) -> Drive {
        if word & OPERATE == OPERATE {
            Drive::Operate
        } else if word & OPERATE == QUICK_STOP {
            Drive::QuickStop
        } else {
            Drive::Disabled
        }
    }
}

/// One cycle's reading.
#[derive(Clone, Debug)]
pub struct DeviceState {
    /// Sequence number of the reading; consecutive cycles differ by 1.
    pub seq: u64,
    /// The device's timestamp (s).
    pub timestamp_s: f64,
    /// Status word (`status::*` bits).
    pub status: u32,
    /// Joint positions and velocities, F/T sensors, camera.
    pub measurement: Measurement,
    /// Measured joint efforts (N·m), when the device has them (else zeros).
    pub effort: Vec<f64>,
}

impl DeviceState {
    /// Zeros for `n` joints.
    pub fn new(n: usize) -> DeviceState {
        DeviceState { seq: 0, timestamp_s: 0.0, status: 0, measurement: Measurement::new(n), effort: vec![0.0; n] }
    }

    /// Copy `other` into `self` without allocating (same joint count).
    pub fn copy_from(&mut self, other: &DeviceState) {
        self.seq = other.seq;
        self.timestamp_s = other.timestamp_s;
        self.status = other.status;
        self.measurement.copy_from(&other.measurement);
        self.effort.copy_from_slice(&other.effort);
    }
}

impl Lifecycle {
    /// Inactive → active for the device called `name`; an error from any other state.
    pub fn activate(&mut self, name: &str) -> Result<()> {
        if *self != Lifecycle::Inactive {
            return Err(Error::argument("device", format!("{name}: activate from {self:?}")));
        }
        *self = Lifecycle::Active;
        Ok(())
    }
}

/// A robot's I/O layer (module docs). `read` and `write` run in the control
/// loop and must not allocate.
pub trait Device: Send {
    /// Its declaration.
    fn info(&self) -> &DeviceInfo;

    /// Where it is in its lifecycle.
    fn lifecycle(&self) -> Lifecycle;

    /// Unconfigured → inactive: open, check, allocate.
    fn configure(&mut self) -> Result<()>;

    /// Inactive → active: start exchanging.
    fn activate(&mut self) -> Result<()>;

    /// Active → inactive: stop commanding (safe state first).
    fn deactivate(&mut self) -> Result<()>;

    /// This cycle's reading into `state`.
    fn read(&mut self, state: &mut DeviceState) -> Result<()>;

    /// This cycle's command, in the units of `info().command`, with its
    /// control word (`control::*`: operate, quick stop, brakes).
    fn write(&mut self, command: &[f64], control: u16) -> Result<()>;
}

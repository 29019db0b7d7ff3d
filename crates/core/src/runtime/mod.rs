//! The real-time side: a device behind an interface with a lifecycle (after
//! ros2_control's hardware interface), the simulated device, the safety
//! supervisor that no controller can bypass, and the session that drives
//! the per-sample control loop (`sim::ControlLoop`, the same loop a batch
//! trial runs) against a device, cycle by cycle.

pub mod approach;
pub mod auth;
pub mod clock;
pub mod device;
pub mod emulator;
pub mod protocol;
pub mod realtime;
pub mod record;
pub mod runner;
pub mod session;
pub mod sim_device;
pub mod supervisor;
pub mod udp;

pub use device::{CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces};
pub use session::Session;
pub use sim_device::SimDevice;
pub use supervisor::{Fault, Limits, Mode, ResetRefusal, Supervisor, Transition};

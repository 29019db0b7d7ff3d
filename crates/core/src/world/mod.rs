//! The world a controller acts on in simulation: the truth plant (robot,
//! subject, payloads and the hardware's non-idealities), its actuators and
//! sensors, the virtual subject and the virtual patient, and the scenario
//! that assembles them. Controllers never see it; they get the nominal model.

pub mod actuator;
pub mod human;
pub mod patient;
pub mod plant;
pub mod scenario;
pub mod sensors;

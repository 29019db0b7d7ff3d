//! Binding of a session on its own thread (`exorehab_core::runtime::runner`):
//! the controller, task and limits converted, the loop started in the core;
//! Python reads the status and sends e-stop, stop and reset.

use exorehab_core as core;
use exorehab_core::control::tde::Velocity;
use exorehab_core::control::BuildContext;
use exorehab_core::runtime::runner::{DeviceSpec, Outcome, Runner};
use exorehab_core::runtime::supervisor::Mode;
use exorehab_core::runtime::Limits;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::controller::from_dict;
use crate::convert::opt;
use crate::scenario::scenario_from;
use crate::task::task_from;
use crate::{to_py_err, PyRobot};

fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::RampIn => "ramp_in",
        Mode::Running => "running",
        Mode::RampOut => "ramp_out",
        Mode::Stopped => "stopped",
        Mode::Safe => "safe",
    }
}

/// A session on its own thread. `device`: "sim" or "udp://HOST:PORT".
#[pyclass(name = "Session", module = "exorehab._core")]
pub(crate) struct PySession {
    runner: Option<Runner>,
}

fn limits_from(d: Option<&Bound<'_, PyDict>>, defaults: Limits) -> PyResult<Limits> {
    let Some(d) = d else { return Ok(defaults) };
    let w = "limits";
    let mut l = defaults;
    for (key, field) in
        [("lower", &mut l.lower), ("upper", &mut l.upper), ("velocity", &mut l.velocity), ("torque", &mut l.torque)]
    {
        if let Some(v) = opt::<Vec<f64>>(d, w, key)? {
            *field = v;
        }
    }
    if let Some(v) = opt::<f64>(d, w, "ramp_in_s")? {
        l.ramp_in_s = v;
    }
    if let Some(v) = opt::<f64>(d, w, "ramp_out_s")? {
        l.ramp_out_s = v;
    }
    for k in d.keys() {
        let k: String = k.extract()?;
        if !["lower", "upper", "velocity", "torque", "ramp_in_s", "ramp_out_s"].contains(&k.as_str()) {
            return Err(PyValueError::new_err(format!("limits: unknown field '{k}'")));
        }
    }
    Ok(l)
}

#[pymethods]
impl PySession {
    /// Start `controller` ({kind, params}) on `robot` following `task`
    /// against `device` for `seconds`; `scenario`: the simulated device's.
    #[new]
    #[pyo3(signature = (robot, controller, task, device, seconds, scenario, seed = 0, limits = None, fifo = false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &PyRobot,
        controller: &Bound<'_, PyDict>,
        task: &Bound<'_, PyDict>,
        device: &str,
        seconds: f64,
        scenario: &Bound<'_, PyDict>,
        seed: u64,
        limits: Option<&Bound<'_, PyDict>>,
        fifo: bool,
    ) -> PyResult<Self> {
        let model = robot.model.clone();
        let scen = scenario_from(scenario)?;
        let d = core::world::scenario::robot_defaults(&model).map_err(to_py_err)?;
        let rate = scen.control_rate_hz.unwrap_or(d.control_rate_hz);
        let task = task_from(task, &model, 1.0 / rate)?;
        task.validate(&model).map_err(to_py_err)?;
        let n = model.dof();
        let (mut q0, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        task.sample(0.0, &mut q0, &mut qd, &mut qdd);
        let spec = if device == "sim" {
            DeviceSpec::Sim { scenario: scen, seed }
        } else if let Some(addr) = device.strip_prefix("udp://") {
            DeviceSpec::Udp { addr: addr.to_string() }
        } else {
            return Err(PyValueError::new_err(format!("device: '{device}' must be 'sim' or 'udp://HOST:PORT'")));
        };
        let ctx = BuildContext {
            model: &model,
            control_rate_hz: rate,
            filter_cutoff: d.sensors.butterworth,
            velocity: Velocity::Differenced { cutoff_hz: d.sensors.velocity_cutoff_hz },
            q0: &q0,
        };
        let ctl = from_dict(controller, &ctx)?;
        let lim = limits_from(limits, Limits::for_robot(&model, &q0).map_err(to_py_err)?)?;
        let runner = Runner::spawn(model, ctl, task, spec, lim, seconds, fifo).map_err(to_py_err)?;
        Ok(PySession { runner: Some(runner) })
    }

    /// {cycle, mode, misses, last_cycle_us, done}.
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.runner.as_ref().ok_or_else(|| PyValueError::new_err("session: already waited for"))?;
        let s = r.status();
        let d = PyDict::new(py);
        d.set_item("cycle", s.cycle)?;
        d.set_item("mode", mode_name(s.mode))?;
        d.set_item("misses", s.misses)?;
        d.set_item("last_cycle_us", s.last_cycle_ns as f64 / 1e3)?;
        d.set_item("done", s.done)?;
        Ok(d)
    }

    /// E-stop: the safe state from the next cycle.
    fn estop(&self) {
        if let Some(r) = &self.runner {
            r.estop();
        }
    }

    /// Stop: torque ramps out, then the hold.
    fn stop(&self) {
        if let Some(r) = &self.runner {
            r.stop();
        }
    }

    /// Clear a latched fault.
    fn reset_fault(&self) {
        if let Some(r) = &self.runner {
            r.reset_fault();
        }
    }

    /// End the loop after the current cycle (after estop or stop).
    fn quit(&self) {
        if let Some(r) = &self.runner {
            r.quit();
        }
    }

    /// Wait for the end: {mode, fault, cycles, misses, transitions: [(cycle, t, from, to, cause)]}.
    fn wait<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.runner.take().ok_or_else(|| PyValueError::new_err("session: already waited for"))?;
        let out: Outcome = py.detach(move || r.wait()).map_err(to_py_err)?;
        let d = PyDict::new(py);
        d.set_item("mode", mode_name(out.mode))?;
        d.set_item("fault", out.fault.map(|f| format!("{f:?}")))?;
        d.set_item("cycles", out.timing.cycle_ns.len())?;
        d.set_item("misses", out.timing.misses)?;
        d.set_item("warnings", out.timing.warnings.clone())?;
        let tr: Vec<(u64, f64, &str, &str, Option<String>)> = out
            .transitions
            .iter()
            .map(|t| (t.cycle, t.t, mode_name(t.from), mode_name(t.to), t.cause.map(|c| format!("{c:?}"))))
            .collect();
        d.set_item("transitions", tr)?;
        Ok(d)
    }
}

/// The device emulator: the simulated robot, at rest at `q0`, served over the
/// device protocol on `host:port` (0 = any free port), in real time, until `stop()`.
#[pyclass(name = "DeviceEmulator", module = "exorehab._core")]
pub(crate) struct PyEmulator {
    emulator: Option<core::runtime::udp::Emulator>,
}

#[pymethods]
impl PyEmulator {
    #[new]
    #[pyo3(signature = (robot, host, port, scenario, q0, seed = 0))]
    fn new(
        py: Python<'_>,
        robot: &PyRobot,
        host: &str,
        port: u16,
        scenario: &Bound<'_, PyDict>,
        q0: &Bound<'_, PyAny>,
        seed: u64,
    ) -> PyResult<Self> {
        let model = &robot.model;
        let scen = scenario_from(scenario)?;
        let mut q0v = Vec::new();
        crate::read_vector(py, q0, "q0", model.dof(), &mut q0v)?;
        let q0 = q0v;
        let sim = core::runtime::SimDevice::new(model, &scen, None, &q0, seed).map_err(to_py_err)?;
        let emulator = core::runtime::udp::Emulator::start(&format!("{host}:{port}"), model, sim).map_err(to_py_err)?;
        Ok(PyEmulator { emulator: Some(emulator) })
    }

    /// The address served on, "HOST:PORT".
    #[getter]
    fn address(&self) -> PyResult<String> {
        self.emulator.as_ref().map(|e| e.addr().to_string()).ok_or_else(|| PyValueError::new_err("emulator: stopped"))
    }

    /// Stop serving: {cycles, commands, held, malformed}.
    fn stop<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = self.emulator.take().ok_or_else(|| PyValueError::new_err("emulator: already stopped"))?;
        let s = py.detach(move || e.stop()).map_err(to_py_err)?;
        let d = PyDict::new(py);
        d.set_item("cycles", s.cycles)?;
        d.set_item("commands", s.commands)?;
        d.set_item("held", s.held)?;
        d.set_item("malformed", s.malformed)?;
        Ok(d)
    }
}

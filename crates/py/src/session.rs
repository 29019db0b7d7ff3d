//! Binding of a session on its own thread (`exorehab_core::runtime::runner`):
//! the controller, task and limits converted, the loop started in the core;
//! Python reads the status and sends e-stop, stop and reset.

use exorehab_core as core;
use std::collections::BTreeMap;
use std::path::PathBuf;

use exorehab_core::control::Controller;
use exorehab_core::multibody::model::Model;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::record::{mode_name, RecordConfig};
use exorehab_core::runtime::runner::{DeviceSpec, Outcome, RunConfig, Runner};
use exorehab_core::runtime::Limits;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::controller::from_dict;
use crate::convert::opt;
use crate::scenario::scenario_from;
use crate::task::task_from;
use crate::{to_py_err, PyRobot};

/// Everything a session needs, checked, until `start`.
struct Pending {
    model: Model,
    controller: Box<dyn Controller>,
    task: Task,
    active: Option<exorehab_core::reference::active::ActiveReference>,
    device: DeviceSpec,
    limits: Limits,
    run: RunConfig,
}

/// A session on its own thread. `device`: "sim" or "udp://HOST:PORT".
///
/// Frozen, so that every method may be called from any thread at any time:
/// `estop()` from a console thread while another thread is in `wait()`.
#[pyclass(name = "Session", module = "exorehab._core", frozen)]
pub(crate) struct PySession {
    // Taken once, by start(). (A Mutex also because a Python class must be
    // Sync and a controller is Send alone.)
    pending: std::sync::Mutex<Option<Pending>>,
    runner: std::sync::OnceLock<Runner>,
    seconds: f64,
}

impl PySession {
    fn runner(&self) -> PyResult<&Runner> {
        self.runner.get().ok_or_else(|| PyValueError::new_err("session: not started (call start())"))
    }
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
    if let Some(b) = opt::<[[f64; 3]; 2]>(d, w, "handle_box")? {
        l.handle_box = Some(b);
    }
    if let Some(b) = opt::<bool>(d, w, "carry_wearer")? {
        l.carry_wearer = b;
    }
    for (key, field) in [
        ("approach_speed", &mut l.approach_speed),
        ("approach_jerk", &mut l.approach_jerk),
        ("following_error_rad", &mut l.following_error_rad),
        ("following_s", &mut l.following_s),
    ] {
        if let Some(v) = opt::<f64>(d, w, key)? {
            *field = v;
        }
    }
    for k in d.keys() {
        let k: String = k.extract()?;
        if ![
            "lower",
            "upper",
            "velocity",
            "torque",
            "ramp_in_s",
            "ramp_out_s",
            "handle_box",
            "approach_speed",
            "approach_jerk",
            "following_error_rad",
            "following_s",
            "carry_wearer",
        ]
        .contains(&k.as_str())
        {
            return Err(PyValueError::new_err(format!("limits: unknown field '{k}'")));
        }
    }
    Ok(l)
}

#[pymethods]
impl PySession {
    /// Check and hold `controller` ({kind, params}) on `robot` following
    /// `task` against `device` for `seconds`; `scenario`: the simulated
    /// device's; `record`: an MCAP file to write; `live`: "HOST:PORT" of a
    /// Foxglove WebSocket server; `metadata`: the session's description.
    #[new]
    #[pyo3(signature = (robot, controller, task, device, seconds, scenario, seed = 0, limits = None, fifo = false,
                        spin_us = 0.0, record = None, live = None, metadata = None, mode = None, subject = None,
                        patient = None, lock_memory = None, safe_wait_s = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &PyRobot,
        controller: &Bound<'_, PyDict>,
        task: &Bound<'_, PyDict>,
        device: &str,
        seconds: Option<f64>,
        scenario: &Bound<'_, PyDict>,
        seed: u64,
        limits: Option<&Bound<'_, PyDict>>,
        fifo: bool,
        spin_us: f64,
        record: Option<PathBuf>,
        live: Option<String>,
        metadata: Option<BTreeMap<String, String>>,
        mode: Option<&Bound<'_, PyDict>>,
        subject: Option<&Bound<'_, PyDict>>,
        patient: Option<&Bound<'_, PyDict>>,
        lock_memory: Option<bool>,
        safe_wait_s: f64,
    ) -> PyResult<Self> {
        if !(0.0..=core::runtime::runner::MAX_PAUSE_S).contains(&safe_wait_s) {
            return Err(PyValueError::new_err(format!(
                "safe_wait_s: {safe_wait_s} must be in [0, {}] s",
                core::runtime::runner::MAX_PAUSE_S
            )));
        }
        let active = mode.map(crate::active::active_from).transpose()?;
        let subject = subject.map(crate::scenario::subject_from).transpose()?;
        let patient = patient.map(crate::active::patient_from).transpose()?;
        let model = robot.model.clone();
        let scen = scenario_from(scenario)?;
        let d = core::world::scenario::robot_defaults(&model).map_err(to_py_err)?;
        let rate = scen.control_rate_hz.unwrap_or(d.control_rate_hz);
        let task = task_from(task, &model, 1.0 / rate)?;
        task.validate(&model).map_err(to_py_err)?;
        // No length given: the task's own.
        let seconds = seconds.unwrap_or_else(|| task.duration());
        let n = model.dof();
        let (mut q0, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        task.sample(0.0, &mut q0, &mut qd, &mut qdd);
        if device != "sim" && (subject.is_some() || patient.is_some()) {
            return Err(PyValueError::new_err(format!(
                "subject, patient: a simulated wearer is for device 'sim'; '{device}' is a real device with its own"
            )));
        }
        let spec = DeviceSpec::parse(device, || DeviceSpec::Sim { scenario: scen, seed, subject, patient })
            .map_err(to_py_err)?;
        // The law is built as the batch trial builds it (on the simulated device: its scenario's
        // sensors), so a session and a trial of the same setup run the same law.
        let setting = spec.controller_setting(&model, &task, Some(rate)).map_err(to_py_err)?;
        let ctx = setting.context(&model, &q0);
        let ctl = from_dict(controller, &ctx)?;
        // The recording carries the gains the law runs with, defaults resolved.
        let mut metadata = metadata.unwrap_or_default();
        metadata.insert("controller_params".into(), crate::controller::resolved_json(controller, &ctx)?);
        let lim = limits_from(limits, Limits::for_robot(&model, &q0).map_err(to_py_err)?)?;
        if !(0.0..=1e5).contains(&spin_us) {
            return Err(PyValueError::new_err(format!("spin_us: {spin_us} must be in [0, 100000]")));
        }
        lim.check(&model).map_err(to_py_err)?;
        let urdf = crate::robot::builtin_urdf(&model.name).ok().map(str::to_string);
        let record = RecordConfig { path: record, metadata, urdf, live };
        let lock_memory = lock_memory.unwrap_or(fifo);
        let run = RunConfig { seconds, fifo, lock_memory, spin_ns: (spin_us * 1e3) as i64, record, safe_wait_s };
        Ok(PySession {
            pending: std::sync::Mutex::new(Some(Pending {
                model,
                controller: ctl,
                task,
                active,
                device: spec,
                limits: lim,
                run,
            })),
            runner: std::sync::OnceLock::new(),
            seconds,
        })
    }

    /// Start the loop (and open the recording and the live server: an error names the path or the port).
    fn start(&self) -> PyResult<()> {
        let p = self
            .pending
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
            .ok_or_else(|| PyValueError::new_err("session: already started"))?;
        let runner =
            Runner::spawn(p.model, p.controller, p.task, p.active, p.device, p.limits, p.run).map_err(to_py_err)?;
        if self.runner.set(runner).is_err() {
            unreachable!("pending is taken once");
        }
        Ok(())
    }

    /// The session's length before its ramp out (s): as given, or the task's duration.
    #[getter]
    fn seconds(&self) -> f64 {
        self.seconds
    }

    /// The live telemetry server's port, when one runs.
    #[getter]
    fn live_port(&self) -> Option<u16> {
        self.runner.get().and_then(|r| r.live_port())
    }

    /// {cycle, mode, misses, last_cycle_us, error_deg, dropped, done, paused}.
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.runner()?.status();
        let d = PyDict::new(py);
        d.set_item("cycle", s.cycle)?;
        d.set_item("mode", mode_name(s.mode))?;
        d.set_item("misses", s.misses)?;
        d.set_item("last_cycle_us", s.last_cycle_ns as f64 / 1e3)?;
        d.set_item("error_deg", s.error.to_degrees())?;
        d.set_item("dropped", s.dropped)?;
        d.set_item("done", s.done)?;
        d.set_item("paused", s.paused)?;
        Ok(d)
    }

    /// E-stop: the safe state from the next cycle.
    fn estop(&self) -> PyResult<()> {
        self.runner()?.estop();
        Ok(())
    }

    /// Stop: torque ramps out, then the hold.
    fn stop(&self) -> PyResult<()> {
        self.runner()?.stop();
        Ok(())
    }

    /// Pause: the reference held still from the next cycle (at most MAX_PAUSE_S in all).
    fn pause(&self) -> PyResult<()> {
        self.runner()?.pause();
        Ok(())
    }

    /// Resume: the reference goes on from where it was held.
    fn resume(&self) -> PyResult<()> {
        self.runner()?.resume();
        Ok(())
    }

    /// Clear a latched fault: waits for the loop's answer; a refusal raises
    /// RuntimeError with the reason.
    fn reset_fault(&self, py: Python<'_>) -> PyResult<()> {
        let runner = self.runner()?;
        py.detach(|| runner.reset_fault())
            .map_err(|r| pyo3::exceptions::PyRuntimeError::new_err(format!("reset refused: {r}")))
    }

    /// End the loop after the current cycle (after estop or stop).
    fn quit(&self) -> PyResult<()> {
        self.runner()?.quit();
        Ok(())
    }

    /// Wait for the end: {mode, fault, cycles, misses, transitions: [(cycle, t, from, to, cause)]}.
    fn wait<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.runner()?;
        let out: Outcome = py.detach(|| r.wait()).map_err(to_py_err)?;
        let d = PyDict::new(py);
        d.set_item("mode", mode_name(out.mode))?;
        d.set_item("fault", out.fault.map(|f| format!("{f:?}")))?;
        d.set_item("cycles", out.timing.cycle_ns.len())?;
        d.set_item("misses", out.timing.misses)?;
        d.set_item("warnings", out.timing.warnings.clone())?;
        let pct = exorehab_core::runtime::realtime::percentile;
        for (name, v) in [("wake_jitter", &out.timing.wake_jitter_ns), ("cycle", &out.timing.cycle_ns)] {
            d.set_item(format!("{name}_p99_us"), pct(v, 99.0) as f64 / 1e3)?;
            d.set_item(format!("{name}_max_us"), pct(v, 100.0) as f64 / 1e3)?;
        }
        d.set_item("fifo", out.timing.fifo)?;
        let tr: Vec<(u64, f64, &str, &str, Option<String>)> = out
            .transitions
            .iter()
            .map(|t| (t.cycle, t.t, mode_name(t.from), mode_name(t.to), t.cause.map(|c| format!("{c:?}"))))
            .collect();
        d.set_item("transitions", tr)?;
        if let Some(r) = &out.record {
            let rd = PyDict::new(py);
            rd.set_item("cycles", r.cycles)?;
            rd.set_item("transitions", r.transitions)?;
            rd.set_item("dropped", r.dropped)?;
            rd.set_item("flushes", r.flushes)?;
            d.set_item("record", rd)?;
        }
        Ok(d)
    }
}

/// The device emulator: the simulated robot, at rest at `q0`, served over the
/// device protocol on `host:port` (0 = any free port), in real time, until `stop()`.
#[pyclass(name = "DeviceEmulator", module = "exorehab._core", frozen)]
pub(crate) struct PyEmulator {
    // Frozen with a Mutex: any thread may ask the address or stop it.
    emulator: std::sync::Mutex<Option<core::runtime::emulator::Emulator>>,
}

impl PyEmulator {
    fn emulator(&self) -> std::sync::MutexGuard<'_, Option<core::runtime::emulator::Emulator>> {
        self.emulator.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyEmulator {
    /// `subject`: who wears it (a subject dict); `faults`: `KEY=VALUE,…`
    /// (`parse_faults`); `key`: a pre-shared key file (every session then
    /// authenticated); `brakes`: emulate holding brakes (engage 40 ms, release
    /// 60 ms). Every session after the first starts a fresh arm at `q0`.
    #[new]
    #[pyo3(signature = (robot, host, port, scenario, q0, seed = 0, subject = None, faults = "", key = None,
                        brakes = false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        robot: &PyRobot,
        host: &str,
        port: u16,
        scenario: &Bound<'_, PyDict>,
        q0: &Bound<'_, PyAny>,
        seed: u64,
        subject: Option<&Bound<'_, PyDict>>,
        faults: &str,
        key: Option<PathBuf>,
        brakes: bool,
    ) -> PyResult<Self> {
        use core::runtime::sim_device::Brakes;
        let model = robot.model.clone();
        let scen = scenario_from(scenario)?;
        let subject = subject.map(crate::scenario::subject_from).transpose()?;
        let (net, sensor) = core::runtime::emulator::parse_faults(faults).map_err(to_py_err)?;
        let mut q0v = Vec::new();
        crate::read_vector(py, q0, "q0", model.dof(), &mut q0v)?;
        let key = key.map(|k| core::runtime::auth::PresharedKey::from_file(&k)).transpose().map_err(to_py_err)?;
        // ASSUMED: spring-applied holding brakes, 40 ms to engage and 60 ms to release (drive
        // vendors' 10–100 ms); docs/protocol.md.
        let brakes = brakes.then_some(Brakes { engage_s: 0.04, release_s: 0.06 });
        let m = model.clone();
        let make = move || -> core::Result<core::runtime::SimDevice> {
            let mut sim = core::runtime::SimDevice::new(&m, &scen, subject.as_ref(), &q0v, seed)?;
            sim.faults = sensor;
            match brakes {
                Some(b) => sim.with_brakes(b),
                None => Ok(sim),
            }
        };
        let first = make().map_err(to_py_err)?;
        let serving = core::runtime::emulator::Serving { faults: net, key, fresh: Some(Box::new(make)) };
        let emulator = core::runtime::emulator::Emulator::serve(&format!("{host}:{port}"), &model, first, serving)
            .map_err(to_py_err)?;
        Ok(PyEmulator { emulator: std::sync::Mutex::new(Some(emulator)) })
    }

    /// Why the last runtime refused this device's HELLO (its NAK), if one did.
    #[getter]
    fn last_refusal(&self) -> Option<String> {
        self.emulator().as_ref().and_then(|e| e.last_refusal())
    }

    /// The address served on, "HOST:PORT".
    #[getter]
    fn address(&self) -> PyResult<String> {
        self.emulator().as_ref().map(|e| e.addr().to_string()).ok_or_else(|| PyValueError::new_err("emulator: stopped"))
    }

    /// Stop serving: {cycles, commands, held, malformed}.
    fn stop<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = self.emulator().take().ok_or_else(|| PyValueError::new_err("emulator: already stopped"))?;
        let s = py.detach(move || e.stop()).map_err(to_py_err)?;
        let d = PyDict::new(py);
        d.set_item("cycles", s.cycles)?;
        d.set_item("commands", s.commands)?;
        d.set_item("held", s.held)?;
        d.set_item("malformed", s.malformed)?;
        d.set_item("dropped", s.dropped)?;
        d.set_item("duplicated", s.duplicated)?;
        d.set_item("reordered", s.reordered)?;
        d.set_item("watchdog", s.watchdog)?;
        d.set_item("sessions", s.sessions)?;
        d.set_item("naks", s.naks)?;
        d.set_item("refused", s.refused)?;
        Ok(d)
    }
}

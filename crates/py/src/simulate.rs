//! Binding of the batch trial (`exorehab_core::sim::TrialBuilder`): the
//! arguments converted, the trial assembled and run in the core, its log
//! returned as NumPy arrays.

use exorehab_core::sim::{RunOptions, TrialBuilder, TrialLog};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use std::sync::Mutex;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::active::{active_from, patient_from};
use crate::controller::{from_dict, PythonController};
use crate::convert::rows_owned;
use crate::scenario::{scenario_from, subject_from};
use crate::task::task_from;
use crate::{to_py_err, PyRobot};

/// Run one trial. `controller` is a dict {kind, PARAM: value, ...} for a
/// registered controller, or any object with `step(...)`.
#[pyfunction]
#[pyo3(signature = (robot, controller, task, subject, scenario, seed, mode = None, patient = None, record_every = 1))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    controller: &Bound<'py, PyAny>,
    task: &Bound<'py, PyDict>,
    subject: Option<&Bound<'py, PyDict>>,
    scenario: &Bound<'py, PyDict>,
    seed: u64,
    mode: Option<&Bound<'py, PyDict>>,
    patient: Option<&Bound<'py, PyDict>>,
    record_every: usize,
) -> PyResult<Bound<'py, PyDict>> {
    if record_every == 0 {
        return Err(PyValueError::new_err("argument 'record_every': must be ≥ 1, got 0"));
    }
    let model = &robot.model;
    let builder = TrialBuilder::new(model, scenario_from(scenario)?, subject.map(subject_from).transpose()?, seed)
        .map_err(to_py_err)?;
    let task = task_from(task, model, builder.control_dt())?;
    let mode = mode.map(active_from).transpose()?;
    let patient = patient.map(patient_from).transpose()?;
    // The task's check and the trial run without the interpreter lock; every
    // few thousand steps they take it back to see whether Ctrl-C was pressed.
    let pending: Mutex<Option<PyErr>> = Mutex::new(None);
    let interrupted = || pending.lock().unwrap_or_else(|p| p.into_inner()).take();
    let mut watch = |_t: f64| -> exorehab_core::Result<()> {
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => Ok(()),
            Err(e) => {
                *pending.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                Err(exorehab_core::Error::Numerical("interrupted".into()))
            }
        }
    };
    let built = py.detach(|| builder.build_watched(task, mode, patient.as_ref(), &mut watch));
    if let Some(e) = interrupted() {
        return Err(e);
    }
    let mut trial = built.map_err(to_py_err)?;
    let log = if let Ok(d) = controller.downcast::<PyDict>() {
        let mut c = from_dict(d, &trial.controller_context())?;
        let options = RunOptions { record_every, watch: Some(&mut watch), ..RunOptions::default() };
        let r = py.detach(|| trial.run_with(c.as_mut(), options));
        if let Some(e) = interrupted() {
            return Err(e);
        }
        r.map_err(to_py_err)?
    } else {
        if !controller.hasattr("step")? {
            return Err(PyValueError::new_err(
                "controller: expected an exorehab controller or an object with a step(...) method",
            ));
        }
        let mut c = PythonController::new(controller.clone().unbind());
        let r = trial.run_with(&mut c, RunOptions { record_every, ..RunOptions::default() });
        if let Some(e) = c.take_error() {
            return Err(e);
        }
        r.map_err(to_py_err)?
    };
    log_to_py(py, log, trial.timing().control_rate_hz, trial.timing().plant_rate_hz)
}

/// The log as NumPy arrays. Each buffer is moved into its array, not copied:
/// a long trial needs its log's memory once, not twice.
fn log_to_py<'py>(
    py: Python<'py>,
    log: TrialLog,
    control_rate_hz: f64,
    plant_rate_hz: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let n = log.n;
    let out = PyDict::new(py);
    let nl = log.log_names.len().max(1);
    let TrialLog { t, q, qd, q_meas, qd_meas, q_des, qd_des, qdd_des, tau, command, x, wrench, .. } = log;
    out.set_item("t", PyArray1::from_vec(py, t))?;
    for (name, v, w) in [
        ("q", q, n),
        ("qd", qd, n),
        ("q_meas", q_meas, n),
        ("qd_meas", qd_meas, n),
        ("q_des", q_des, n),
        ("qd_des", qd_des, n),
        ("qdd_des", qdd_des, n),
        ("tau", tau, n),
        ("command", command, n),
        ("x", x, 3),
        ("wrench", wrench, 6),
    ] {
        out.set_item(name, rows_owned(py, v, w)?)?;
    }
    let TrialLog { x_des, camera, cuff, patient_force, intended, log_names, log: signals, .. } = log;
    for (name, v, w) in [
        ("x_des", x_des, 9),
        ("camera", camera, 3),
        ("cuff", cuff, 6),
        ("patient_force", patient_force, 3),
        ("intended", intended, 3),
    ] {
        if v.is_empty() {
            out.set_item(name, py.None())?;
        } else {
            out.set_item(name, rows_owned(py, v, w)?)?;
        }
    }
    out.set_item("log_names", PyList::new(py, &log_names)?)?;
    out.set_item("log", rows_owned(py, signals, nl)?)?;
    out.set_item("control_rate_hz", control_rate_hz)?;
    out.set_item("plant_rate_hz", plant_rate_hz)?;
    Ok(out)
}

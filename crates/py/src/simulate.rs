//! Binding of the batch trial (`exorehab_core::sim::TrialBuilder`): the
//! arguments converted, the trial assembled and run in the core, its log
//! returned as NumPy arrays.

use exorehab_core::sim::{TrialBuilder, TrialLog};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::active::{active_from, patient_from};
use crate::controller::{from_dict, PythonController};
use crate::convert::rows;
use crate::scenario::{scenario_from, subject_from};
use crate::task::task_from;
use crate::{to_py_err, PyRobot};

/// Run one trial. `controller` is a dict {kind, PARAM: value, ...} for a
/// registered controller, or any object with `step(...)`.
#[pyfunction]
#[pyo3(signature = (robot, controller, task, subject, scenario, seed, mode = None, patient = None))]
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
) -> PyResult<Bound<'py, PyDict>> {
    let model = &robot.model;
    let builder = TrialBuilder::new(model, scenario_from(scenario)?, subject.map(subject_from).transpose()?, seed)
        .map_err(to_py_err)?;
    let task = task_from(task, model, builder.control_dt())?;
    let mode = mode.map(active_from).transpose()?;
    let patient = patient.map(patient_from).transpose()?;
    let mut trial = builder.build(task, mode, patient.as_ref()).map_err(to_py_err)?;
    let log = if let Ok(d) = controller.downcast::<PyDict>() {
        let mut c = from_dict(d, &trial.controller_context())?;
        py.detach(|| trial.run(c.as_mut())).map_err(to_py_err)?
    } else {
        if !controller.hasattr("step")? {
            return Err(PyValueError::new_err(
                "controller: expected an exorehab controller or an object with a step(...) method",
            ));
        }
        let mut c = PythonController::new(controller.clone().unbind());
        let r = trial.run(&mut c);
        if let Some(e) = c.take_error() {
            return Err(e);
        }
        r.map_err(to_py_err)?
    };
    log_to_py(py, &log, trial.timing().control_rate_hz, trial.timing().plant_rate_hz)
}

fn log_to_py<'py>(
    py: Python<'py>,
    log: &TrialLog,
    control_rate_hz: f64,
    plant_rate_hz: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let n = log.n;
    let out = PyDict::new(py);
    out.set_item("t", PyArray1::from_slice(py, &log.t))?;
    for (name, v, w) in [
        ("q", &log.q, n),
        ("qd", &log.qd, n),
        ("q_meas", &log.q_meas, n),
        ("qd_meas", &log.qd_meas, n),
        ("q_des", &log.q_des, n),
        ("qd_des", &log.qd_des, n),
        ("qdd_des", &log.qdd_des, n),
        ("tau", &log.tau, n),
        ("command", &log.command, n),
        ("x", &log.x, 3),
        ("wrench", &log.wrench, 6),
    ] {
        out.set_item(name, rows(py, v, w)?)?;
    }
    for (name, v, w) in [
        ("x_des", &log.x_des, 9),
        ("camera", &log.camera, 3),
        ("patient_force", &log.patient_force, 3),
        ("intended", &log.intended, 3),
    ] {
        if v.is_empty() {
            out.set_item(name, py.None())?;
        } else {
            out.set_item(name, rows(py, v, w)?)?;
        }
    }
    let names = PyList::new(py, &log.log_names)?;
    out.set_item("log_names", names)?;
    out.set_item("log", rows(py, &log.log, log.log_names.len().max(1))?)?;
    out.set_item("control_rate_hz", control_rate_hz)?;
    out.set_item("plant_rate_hz", plant_rate_hz)?;
    Ok(out)
}

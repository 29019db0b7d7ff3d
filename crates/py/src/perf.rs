//! Bindings of the speed measurements (`exorehab_core::perf`).

use exorehab_core as core;
use pyo3::prelude::*;

use crate::{to_py_err, PyRobot};

/// Mean nanoseconds per call of each algorithm, timed in compiled code
/// (no Python in the loop) on a robot's model.
#[pyfunction]
#[pyo3(signature = (robot, iterations = 20000))]
pub(crate) fn native_timings(py: Python<'_>, robot: &PyRobot, iterations: usize) -> Vec<(&'static str, f64)> {
    let model = robot.model.clone();
    py.detach(move || core::perf::time_algorithms(&model, iterations))
}

/// Microseconds per IK solve (ETS-MARSE-like models): hik, pik_tracking, pik_from_start.
#[pyfunction]
pub(crate) fn ik_timings(py: Python<'_>, robot: &PyRobot, solves: usize) -> PyResult<Vec<(&'static str, f64)>> {
    let model = robot.model.clone();
    py.detach(move || core::perf::time_ik(&model, solves)).map_err(to_py_err)
}

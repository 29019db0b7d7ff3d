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

/// Nanoseconds per control step of the dynamics calls a trial must make, on
/// its own states (`exorehab_core::perf::time_floor`).
#[pyfunction]
#[pyo3(signature = (truth, nominal, q, qd, tau, aba_per_step, fk_per_step, repeats = 3))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn floor_timing(
    py: Python<'_>,
    truth: &PyRobot,
    nominal: &PyRobot,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    aba_per_step: usize,
    fk_per_step: usize,
    repeats: usize,
) -> PyResult<f64> {
    let (t, m) = (truth.model.clone(), nominal.model.clone());
    py.detach(move || core::perf::time_floor(&t, &m, &q, &qd, &tau, aba_per_step, fk_per_step, repeats))
        .map_err(to_py_err)
}

/// Microseconds per IK solve (ETS-MARSE-like models): hik, pik_tracking, pik_from_start.
#[pyfunction]
pub(crate) fn ik_timings(py: Python<'_>, robot: &PyRobot, solves: usize) -> PyResult<Vec<(&'static str, f64)>> {
    let model = robot.model.clone();
    py.detach(move || core::perf::time_ik(&model, solves)).map_err(to_py_err)
}

/// `seconds` of a real-time session on the simulated robot at its control
/// rate (`exorehab perf rt`): wake-up jitter and cycle time percentiles
/// (µs), deadline misses, whether SCHED_FIFO and locked memory were had;
/// `spin_us`: spin that long before each deadline instead of sleeping.
#[pyfunction]
#[pyo3(signature = (robot, seconds, fifo, spin_us = 0.0))]
pub(crate) fn rt_timings<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    seconds: f64,
    fifo: bool,
    spin_us: f64,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use core::runtime::realtime::{benchmark, percentile};
    let model = robot.model.clone();
    let spin = (spin_us * 1e3).round() as i64;
    let r = py.detach(move || benchmark(&model, seconds, fifo, spin)).map_err(to_py_err)?;
    let d = pyo3::types::PyDict::new(py);
    for (name, v) in [("jitter", &r.wake_jitter_ns), ("cycle", &r.cycle_ns)] {
        for (p, key) in [(50.0, "p50"), (99.0, "p99"), (99.9, "p999"), (100.0, "max")] {
            d.set_item(format!("{name}_{key}_us"), percentile(v, p) as f64 / 1e3)?;
        }
    }
    d.set_item("cycles", r.cycle_ns.len())?;
    d.set_item("misses", r.misses)?;
    d.set_item("fifo", r.fifo)?;
    d.set_item("memory_locked", r.memory_locked)?;
    d.set_item("warnings", r.warnings)?;
    Ok(d)
}

/// `seconds` of the same session over UDP against the device emulator on
/// loopback (`exorehab perf rt`): the loop's cycle time (µs, including the
/// wait for each reading), and the round trip STATE → COMMAND as the
/// emulator saw it (µs), p50 / p99 / p99.9 / max.
#[pyfunction]
pub(crate) fn rt_udp_timings<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    seconds: f64,
    fifo: bool,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use core::runtime::realtime::{benchmark_udp, percentile};
    let model = robot.model.clone();
    let (r, rtt) = py.detach(move || benchmark_udp(&model, seconds, fifo)).map_err(to_py_err)?;
    let d = pyo3::types::PyDict::new(py);
    for (name, v) in [("cycle", &r.cycle_ns), ("rtt", &rtt)] {
        for (p, key) in [(50.0, "p50"), (99.0, "p99"), (99.9, "p999"), (100.0, "max")] {
            d.set_item(format!("{name}_{key}_us"), percentile(v, p) as f64 / 1e3)?;
        }
    }
    d.set_item("cycles", r.cycle_ns.len())?;
    d.set_item("round_trips", rtt.len())?;
    d.set_item("fifo", r.fifo)?;
    d.set_item("memory_locked", r.memory_locked)?;
    d.set_item("warnings", r.warnings)?;
    Ok(d)
}

//! Python bindings of exorehab-core. No logic lives here: argument
//! conversion and checking, error mapping, and calls into the core.
//!
//! Every numeric argument is an array-like of float64; a wrong length,
//! NaN/inf or a non-numeric value raises `ValueError` naming the argument and
//! the expected shape. Inputs are copied into per-robot buffers, so a call
//! allocates only the NumPy array it returns.

mod active;
mod controller;
mod convert;
mod ik;
mod perf;
mod record;
mod robot;
mod scenario;
mod session;
mod simulate;
mod stepper;
mod task;

use exorehab_core as core;
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pub(crate) use robot::PyRobot;

create_exception!(
    _core,
    ModelError,
    PyValueError,
    "A robot description (URDF file, DH table) is malformed or physically invalid."
);

pub(crate) fn to_py_err(e: core::Error) -> PyErr {
    match e {
        core::Error::Model { .. } | core::Error::UnsupportedJoint { .. } => ModelError::new_err(e.to_string()),
        core::Error::Unreachable(_) => Unreachable::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// Copy a 1-D array-like of float64 named `name` into `buf` (length `n`).
pub(crate) fn read_vector(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    n: usize,
    buf: &mut Vec<f64>,
) -> PyResult<()> {
    buf.clear();
    if let Ok(arr) = obj.downcast::<PyArray1<f64>>() {
        let ro = arr.readonly();
        match ro.as_slice() {
            Ok(s) => buf.extend_from_slice(s),
            Err(_) => buf.extend(ro.as_array().iter().copied()),
        }
    } else {
        let np = py.import("numpy")?;
        let type_name = || obj.get_type().name().map(|s| s.to_string()).unwrap_or_default();
        let arr = np.call_method1("asarray", (obj,)).map_err(|e| {
            PyValueError::new_err(format!(
                "argument '{name}': expected an array-like of float64 with shape ({n},), got a non-numeric {} ({e})",
                type_name()
            ))
        })?;
        // Only real numbers: no silent drop of an imaginary part, no parsing of
        // strings, no booleans or objects (e.g. None).
        let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
        if !matches!(kind.as_str(), "i" | "u" | "f") {
            let dtype = arr.getattr("dtype")?.str()?.to_string();
            return Err(PyValueError::new_err(format!(
                "argument '{name}': expected real numbers with shape ({n},), got a {} of dtype {dtype}",
                type_name()
            )));
        }
        let arr = arr.call_method1("astype", ("float64",))?;
        let arr = arr.downcast::<numpy::PyArrayDyn<f64>>()?;
        if arr.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "argument '{name}': expected shape ({n},), got shape {:?}",
                arr.shape()
            )));
        }
        buf.extend(arr.readonly().as_array().iter().copied());
    }
    core::error::check_vector(name, buf, n).map_err(to_py_err)
}

/// Results must be finite: overflowing inputs give an error, not a silent inf/NaN.
pub(crate) fn check_finite(what: &str, values: &[f64]) -> PyResult<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!("{what}: the result is not finite (inputs too large for float64?)")))
    }
}

/// A NumPy (C-order) copy of a column-major nalgebra matrix.
pub(crate) fn colmajor_to_py<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: &[f64],
) -> Bound<'py, PyArray2<f64>> {
    let out = PyArray2::<f64>::zeros(py, [rows, cols], false);
    {
        // SAFETY: `out` was just created, is C-contiguous and not shared.
        let s = unsafe { out.as_slice_mut().expect("fresh array is contiguous") };
        for (c, column) in data.chunks_exact(rows).enumerate() {
            for (r, v) in column.iter().enumerate() {
                s[r * cols + c] = *v;
            }
        }
    }
    out
}

pub(crate) fn matrix_to_py<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    at: impl Fn(usize, usize) -> f64,
) -> Bound<'py, PyArray2<f64>> {
    let out = PyArray2::<f64>::zeros(py, [rows, cols], false);
    {
        // SAFETY: `out` was just created, is C-contiguous and not shared.
        let s = unsafe { out.as_slice_mut().expect("fresh array is contiguous") };
        for r in 0..rows {
            for c in 0..cols {
                s[r * cols + c] = at(r, c);
            }
        }
    }
    out
}

pub(crate) fn se3_to_py<'py>(py: Python<'py>, x: &core::SE3) -> Bound<'py, PyArray2<f64>> {
    let h = x.to_homogeneous();
    matrix_to_py(py, 4, 4, |r, c| h[r][c])
}

pub(crate) fn se3_from_py(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<core::SE3> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|_| PyValueError::new_err(format!("argument '{name}': expected a 4x4 homogeneous transform")))?;
    let arr = arr.downcast::<numpy::PyArrayDyn<f64>>()?;
    if arr.shape() != [4, 4] {
        return Err(PyValueError::new_err(format!("argument '{name}': expected shape (4, 4), got {:?}", arr.shape())));
    }
    let a = arr.readonly();
    let a = a.as_array();
    if a.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("argument '{name}': entries must be finite")));
    }
    let rot = Matrix3::from_fn(|r, c| a[[r, c]]);
    if (rot.transpose() * rot - Matrix3::identity()).abs().max() > 1e-9 || rot.determinant() < 0.0 {
        return Err(PyValueError::new_err(format!("argument '{name}': the 3x3 block is not a rotation")));
    }
    Ok(core::SE3::new(rot, Vector3::new(a[[0, 3]], a[[1, 3]], a[[2, 3]])))
}

create_exception!(
    _core,
    Unreachable,
    PyValueError,
    "No joint configuration reaches the requested pose; the message says why."
);

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRobot>()?;
    m.add_class::<session::PySession>()?;
    m.add_class::<session::PyEmulator>()?;
    m.add_class::<robot::PyPamMuscle>()?;
    m.add_class::<stepper::PySimulator>()?;
    m.add_class::<stepper::PyControllerStep>()?;
    m.add_function(wrap_pyfunction!(robot::pam4_muscles, m)?)?;
    m.add_function(wrap_pyfunction!(robot::builtin_urdf, m)?)?;
    m.add_function(wrap_pyfunction!(robot::_robot_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(robot::_pam_muscle_from_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(perf::native_timings, m)?)?;
    m.add_function(wrap_pyfunction!(perf::floor_timing, m)?)?;
    m.add_function(wrap_pyfunction!(perf::ik_timings, m)?)?;
    m.add_function(wrap_pyfunction!(perf::rt_timings, m)?)?;
    m.add_function(wrap_pyfunction!(perf::rt_udp_timings, m)?)?;
    m.add_function(wrap_pyfunction!(controller::controller_specs, m)?)?;
    m.add_function(wrap_pyfunction!(controller::check_controller, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(record::write_trial_mcap, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::truth_model, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::robot_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::plant_integrators, m)?)?;
    m.add_function(wrap_pyfunction!(task::sample_task, m)?)?;
    m.add_function(wrap_pyfunction!(task::task_peak_speed, m)?)?;
    m.add("ModelError", m.py().get_type::<ModelError>())?;
    m.add("Unreachable", m.py().get_type::<Unreachable>())?;
    m.add_function(wrap_pyfunction!(ik::hik, m)?)?;
    m.add_function(wrap_pyfunction!(ik::hik_branches, m)?)?;
    m.add_function(wrap_pyfunction!(ik::pik, m)?)?;
    m.add_function(wrap_pyfunction!(ik::dls, m)?)?;
    m.add_function(wrap_pyfunction!(ik::swivel_angle, m)?)?;
    m.add("BUILTIN_ROBOTS", core::multibody::robots::NAMES.to_vec())?;
    m.add("DLS_PATH_TOLERANCE_M", core::reference::trajectory::DLS_PATH_TOLERANCE_M)?;
    m.add("MAX_PAUSE_S", core::runtime::runner::MAX_PAUSE_S)?;
    m.add("MAX_LOG_BYTES", core::sim::MAX_LOG_BYTES)?;
    Ok(())
}

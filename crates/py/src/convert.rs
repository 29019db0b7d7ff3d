//! Reading plain Python data (dicts built and validated on the Python side):
//! a missing or mistyped field is a `ValueError` naming it.

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Field `key` of `d` (`what` names the dict in errors).
pub(crate) fn get<'py, T: FromPyObject<'py>>(d: &Bound<'py, PyDict>, what: &str, key: &str) -> PyResult<T> {
    let v = d.get_item(key)?.ok_or_else(|| PyValueError::new_err(format!("{what}: missing field '{key}'")))?;
    v.extract::<T>().map_err(|e| PyValueError::new_err(format!("{what}: field '{key}': {e}")))
}

/// Field `key` of `d`, None if absent or None.
pub(crate) fn opt<'py, T: FromPyObject<'py>>(d: &Bound<'py, PyDict>, what: &str, key: &str) -> PyResult<Option<T>> {
    match d.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v.extract::<T>().map(Some).map_err(|e| PyValueError::new_err(format!("{what}: field '{key}': {e}"))),
    }
}

/// Field `key` of `d`, which must be present; None (no value) allowed.
pub(crate) fn nullable<'py, T: FromPyObject<'py>>(
    d: &Bound<'py, PyDict>,
    what: &str,
    key: &str,
) -> PyResult<Option<T>> {
    if !d.contains(key)? {
        return Err(PyValueError::new_err(format!("{what}: missing field '{key}'")));
    }
    opt(d, what, key)
}

/// A (steps, width) NumPy array from a row-major buffer.
pub(crate) fn rows<'py>(py: Python<'py>, v: &[f64], width: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let steps = v.len().checked_div(width).unwrap_or(0);
    PyArray1::from_slice(py, v).reshape([steps, width])
}

/// A (steps, width) NumPy array that takes over a row-major buffer (no copy).
pub(crate) fn rows_owned(py: Python<'_>, v: Vec<f64>, width: usize) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let steps = v.len().checked_div(width).unwrap_or(0);
    PyArray1::from_vec(py, v).reshape([steps, width])
}

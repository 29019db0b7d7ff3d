//! Binding of `runtime::record::write_cycles`: a finished trial's arrays
//! written as a recording with a session's topics.

use std::collections::BTreeMap;
use std::path::PathBuf;

use exorehab_core::runtime::record::{write_cycles, CycleRecord, RecordConfig};
use exorehab_core::runtime::Mode;
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{to_py_err, PyRobot};

const JOINT_ARRAYS: [&str; 7] = ["q_meas", "qd_meas", "q_des", "qd_des", "qdd_des", "command", "tau"];

/// Write a trial's samples to the MCAP file `path` (never overwritten) with a
/// session's topics; `arrays` holds t (N,), the joint arrays (N, n) of
/// JOINT_ARRAYS and wrench, cuff (N, 6) or None; `metadata` the file's
/// `session` metadata. Returns the recording's summary.
#[pyfunction]
pub(crate) fn write_trial_mcap<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    path: PathBuf,
    rate_hz: f64,
    arrays: &Bound<'py, PyDict>,
    metadata: BTreeMap<String, String>,
    urdf: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let model = &robot.model;
    let n = model.dof();
    let get = |k: &str| -> PyResult<Bound<'py, PyAny>> {
        arrays.get_item(k)?.ok_or_else(|| PyValueError::new_err(format!("trial: missing array '{k}'")))
    };
    let t: PyReadonlyArray1<f64> = get("t")?.extract()?;
    let t = t.as_array();
    let steps = t.len();
    let mut joint = Vec::new();
    for k in JOINT_ARRAYS {
        let a: PyReadonlyArray2<f64> = get(k)?.extract()?;
        if a.shape() != [steps, n] {
            return Err(PyValueError::new_err(format!(
                "trial: '{k}' has shape {:?}, expected ({steps}, {n})",
                a.shape()
            )));
        }
        joint.push(a.as_array().to_owned());
    }
    let mut six = Vec::new();
    for k in ["wrench", "cuff"] {
        let v = get(k)?;
        if v.is_none() {
            six.push(None);
            continue;
        }
        let a: PyReadonlyArray2<f64> = v.extract()?;
        if a.shape() != [steps, 6] {
            return Err(PyValueError::new_err(format!(
                "trial: '{k}' has shape {:?}, expected ({steps}, 6)",
                a.shape()
            )));
        }
        six.push(Some(a.as_array().to_owned()));
    }
    let config = RecordConfig { path: Some(path), metadata, urdf, live: None };
    let cycles = (0..steps).map(|k| {
        let mut r =
            CycleRecord { cycle: k as u64, t: t[k], n, seq: k as u64, mode: Mode::Running, ..CycleRecord::default() };
        let rows =
            [&mut r.q_meas, &mut r.qd_meas, &mut r.q_des, &mut r.qd_des, &mut r.qdd_des, &mut r.command, &mut r.tau];
        for (dst, src) in rows.into_iter().zip(&joint) {
            for (i, v) in src.row(k).iter().enumerate() {
                dst[i] = *v;
            }
        }
        let row6 = |a: &Option<numpy::ndarray::Array2<f64>>| a.as_ref().map(|a| std::array::from_fn(|i| a[(k, i)]));
        r.wrench = row6(&six[0]);
        r.cuff = row6(&six[1]);
        r
    });
    let summary = py.detach(|| write_cycles(model, rate_hz, config, cycles)).map_err(to_py_err)?;
    let out = PyDict::new(py);
    out.set_item("cycles", summary.cycles)?;
    out.set_item("dropped", summary.dropped)?;
    Ok(out)
}

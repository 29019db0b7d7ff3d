//! Bindings of the inverse kinematics (`exorehab_core::reference::ik`): poses as 4×4
//! arrays, joint vectors as NumPy arrays, `Unreachable` with the reason.

use exorehab_core as core;
use nalgebra::{DMatrix, DVector};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::{se3_from_py, to_py_err, PyRobot};

fn q_of(py: Python<'_>, obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Vec<f64>> {
    let mut buf = Vec::new();
    crate::read_vector(py, obj, name, n, &mut buf)?;
    Ok(buf)
}

/// Human-like IK of ETS-MARSE (document 002 ch. 2): the joint vector inside
/// the limits that puts the end effector at `pose` with the elbow at swivel
/// angle `swivel` (rad, 0 = lowest), closest to `q_ref`.
#[pyfunction]
pub(crate) fn hik<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    pose: &Bound<'py, PyAny>,
    swivel: f64,
    q_ref: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pose = se3_from_py(pose, "pose")?;
    let q_ref = q_of(py, q_ref, "q_ref", robot.model.dof())?;
    let q = core::reference::ik::hik(&robot.model, &pose, swivel, &q_ref).map_err(to_py_err)?;
    Ok(PyArray1::from_slice(py, &q))
}

/// Every HIK branch (rows), joint limits not applied.
#[pyfunction]
pub(crate) fn hik_branches<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    pose: &Bound<'py, PyAny>,
    swivel: f64,
    q_ref: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let pose = se3_from_py(pose, "pose")?;
    let q_ref = q_of(py, q_ref, "q_ref", robot.model.dof())?;
    let b = core::reference::ik::hik_branches(&robot.model, &pose, swivel, &q_ref).map_err(to_py_err)?;
    let flat: Vec<f64> = b.iter().flatten().copied().collect();
    PyArray1::from_slice(py, &flat).reshape([b.len(), 7])
}

/// Pseudo-inverse IK with point-to-point stepping from `q0`.
#[pyfunction]
#[pyo3(signature = (robot, pose, q0, frame = None))]
pub(crate) fn pik<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    pose: &Bound<'py, PyAny>,
    q0: &Bound<'py, PyAny>,
    frame: Option<&str>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pose = se3_from_py(pose, "pose")?;
    let q0 = q_of(py, q0, "q0", robot.model.dof())?;
    let f = match frame {
        None => robot.model.end_effector,
        Some(name) => robot.model.frame_id(name).map_err(to_py_err)?,
    };
    let mut data = core::Data::new(&robot.model);
    let q = core::reference::ik::pik(&robot.model, &mut data, &pose, &q0, f).map_err(to_py_err)?;
    Ok(PyArray1::from_slice(py, &q))
}

/// Damped least squares Jᵀ(JJᵀ + λ²I)⁻¹·x.
#[pyfunction]
pub(crate) fn dls<'py>(
    py: Python<'py>,
    jacobian: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    damping: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let np = py.import("numpy")?;
    let j = np.call_method1("asarray", (jacobian, "float64"))?;
    let j = j.downcast::<numpy::PyArrayDyn<f64>>()?;
    if j.ndim() != 2 {
        return Err(PyValueError::new_err(format!("argument 'J': expected a 2-D matrix, got shape {:?}", j.shape())));
    }
    let (rows, cols) = (j.shape()[0], j.shape()[1]);
    let ro = j.readonly();
    let a = ro.as_array();
    if a.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err("argument 'J': entries must be finite"));
    }
    let jm = DMatrix::from_fn(rows, cols, |r, c| a[[r, c]]);
    let xv = q_of(py, x, "x", rows)?;
    let out = core::reference::ik::dls(&jm, &DVector::from_vec(xv), damping).map_err(to_py_err)?;
    Ok(PyArray1::from_slice(py, out.as_slice()))
}

/// Swivel angle (rad) of a configuration of ETS-MARSE.
#[pyfunction]
pub(crate) fn swivel_angle(py: Python<'_>, robot: &PyRobot, q: &Bound<'_, PyAny>) -> PyResult<f64> {
    let q = q_of(py, q, "q", robot.model.dof())?;
    let mut data = core::Data::new(&robot.model);
    core::reference::ik::swivel_angle(&robot.model, &mut data, &q).map_err(to_py_err)
}

//! Bindings of the robot model (`exorehab_core::multibody`): `Robot` with
//! every algorithm as a method over its own workspace, the built-in robots
//! and document 001's pneumatic muscle.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

use exorehab_core as core;
use exorehab_core::{Data, ExternalWrench, FrameId, Model};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::{check_finite, colmajor_to_py, matrix_to_py, read_vector, se3_from_py, se3_to_py, to_py_err, ModelError};

/// A robot model with its workspace. Create with `Robot.from_urdf`,
/// `Robot.from_dh` or `exorehab.robots.*`.
///
/// Immutable and safe to share: the model never changes, and each call
/// borrows the robot's workspace or, when another thread (or a Python
/// controller inside `simulate`) holds it at that moment, uses a fresh one.
#[pyclass(name = "Robot", module = "exorehab._core", frozen)]
pub(crate) struct PyRobot {
    pub(crate) model: Model,
    work: Mutex<Work>,
}

/// The scratch space of one call: the algorithms' `Data` and the argument buffers.
struct Work {
    data: Data,
    buf: [Vec<f64>; 3],
    wrench: Vec<f64>,
}

impl Work {
    fn new(model: &Model) -> Work {
        let n = model.dof();
        Work {
            data: Data::new(model),
            buf: [Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n)],
            wrench: Vec::with_capacity(6),
        }
    }

    fn read(&mut self, py: Python<'_>, n: usize, k: usize, obj: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
        read_vector(py, obj, name, n, &mut self.buf[k])
    }
}

/// The robot's own workspace, or a fresh one when it is in use.
enum WorkGuard<'a> {
    Shared(MutexGuard<'a, Work>),
    Own(Box<Work>),
}

impl std::ops::Deref for WorkGuard<'_> {
    type Target = Work;
    fn deref(&self) -> &Work {
        match self {
            WorkGuard::Shared(g) => g,
            WorkGuard::Own(w) => w,
        }
    }
}

impl std::ops::DerefMut for WorkGuard<'_> {
    fn deref_mut(&mut self) -> &mut Work {
        match self {
            WorkGuard::Shared(g) => g,
            WorkGuard::Own(w) => w,
        }
    }
}

impl PyRobot {
    pub(crate) fn new(model: Model) -> Self {
        let work = Mutex::new(Work::new(&model));
        PyRobot { model, work }
    }

    /// The workspace for one call. Never blocks: a workspace in use (or one
    /// left by a call that panicked) is replaced by a fresh one for this call.
    fn work(&self) -> WorkGuard<'_> {
        match self.work.try_lock() {
            Ok(g) => WorkGuard::Shared(g),
            Err(_) => WorkGuard::Own(Box::new(Work::new(&self.model))),
        }
    }

    fn frame(&self, frame: Option<&str>) -> PyResult<FrameId> {
        match frame {
            None => Ok(self.model.end_effector),
            Some(name) => self.model.frame_id(name).map_err(to_py_err),
        }
    }

    fn external(
        &self,
        py: Python<'_>,
        w: &mut Work,
        wrench: Option<&Bound<'_, PyAny>>,
        frame: Option<&str>,
    ) -> PyResult<Option<ExternalWrench>> {
        match wrench {
            None => {
                if frame.is_some() {
                    return Err(PyValueError::new_err("argument 'frame' given without 'wrench'"));
                }
                Ok(None)
            }
            Some(x) => {
                read_vector(py, x, "wrench", 6, &mut w.wrench)?;
                let mut arr = [0.0; 6];
                arr.copy_from_slice(&w.wrench);
                Ok(Some(ExternalWrench { frame: self.frame(frame)?, wrench: arr }))
            }
        }
    }

    fn vec_out<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, v)
    }
}

fn dh_row_from_dict(table: &str, i: usize, d: &Bound<'_, PyDict>) -> PyResult<core::DhRow> {
    let ctx = |m: String| ModelError::new_err(format!("{table} row {}: {m}", i + 1));
    let mut row = core::DhRow {
        joint: format!("joint{}", i + 1),
        link: format!("link{}", i + 1),
        alpha: 0.0,
        a: 0.0,
        d: 0.0,
        theta_offset: 0.0,
        inertial: core::LinkInertial { mass: 0.0, com: Vector3::zeros(), inertia: Matrix3::zeros() },
        limits: core::JointLimits::default(),
        drive: core::Drive::default(),
    };
    let mut stribeck_torque = None;
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| ctx("keys must be strings".into()))?;
        let num = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
            v.extract::<f64>().map_err(|_| {
                ctx(format!("'{key}' must be a number, got {}", v.repr().map(|r| r.to_string()).unwrap_or_default()))
            })
        };
        match key.as_str() {
            "joint" => row.joint = v.extract().map_err(|_| ctx("'joint' must be a string".into()))?,
            "link" => row.link = v.extract().map_err(|_| ctx("'link' must be a string".into()))?,
            "alpha" => row.alpha = num(&v)?,
            "a" => row.a = num(&v)?,
            "d" => row.d = num(&v)?,
            "theta_offset" => row.theta_offset = num(&v)?,
            "mass" => row.inertial.mass = num(&v)?,
            "com" => {
                let c: Vec<f64> = v.extract().map_err(|_| ctx("'com' must be 3 numbers".into()))?;
                if c.len() != 3 {
                    return Err(ctx(format!("'com' must have 3 entries, got {}", c.len())));
                }
                row.inertial.com = Vector3::new(c[0], c[1], c[2]);
            }
            "inertia" => {
                let m: Vec<Vec<f64>> = v.extract().map_err(|_| ctx("'inertia' must be a 3x3 matrix".into()))?;
                if m.len() != 3 || m.iter().any(|r| r.len() != 3) {
                    return Err(ctx("'inertia' must be a 3x3 matrix".into()));
                }
                row.inertial.inertia = Matrix3::from_fn(|r, c| m[r][c]);
            }
            "lower" => row.limits.lower = num(&v)?,
            "upper" => row.limits.upper = num(&v)?,
            "velocity" => row.limits.velocity = num(&v)?,
            "effort" => row.limits.effort = num(&v)?,
            "gear_ratio" => row.drive.gear_ratio = num(&v)?,
            "armature" => row.drive.armature = num(&v)?,
            "coulomb" => row.drive.friction.coulomb = num(&v)?,
            "viscous" => row.drive.friction.viscous = num(&v)?,
            "stribeck_torque" => stribeck_torque = Some(num(&v)?),
            "stribeck_velocity" => row.drive.friction.stribeck_velocity = num(&v)?,
            other => return Err(ctx(format!("unknown key '{other}'"))),
        }
    }
    row.drive.friction.stribeck_torque = stribeck_torque.unwrap_or(row.drive.friction.coulomb);
    Ok(row)
}

#[pymethods]
impl PyRobot {
    /// Load a URDF file (revolute, continuous and fixed joints).
    #[staticmethod]
    fn from_urdf(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let p = path.to_string_lossy().to_string();
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!("{p}: no such URDF file")));
        }
        // Read outside the interpreter lock: a large file does not stall other threads.
        py.detach(|| core::model_from_urdf_file(&p)).map(PyRobot::new).map_err(to_py_err)
    }

    /// Parse URDF text; `source` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, source = "<string>"))]
    fn from_urdf_string(text: &Bound<'_, PyAny>, source: &str) -> PyResult<Self> {
        let text = text
            .downcast::<pyo3::types::PyString>()
            .map_err(|_| ModelError::new_err(format!("{source}: URDF text must be a str")))?;
        let text = text
            .to_str()
            .map_err(|e| ModelError::new_err(format!("{source}: URDF text is not valid Unicode ({e})")))?;
        core::model_from_urdf_str(text, source).map(PyRobot::new).map_err(to_py_err)
    }

    /// Build a serial chain from a modified (Craig) DH table: a list of dicts
    /// with keys alpha, a, d, theta_offset, joint, link, mass, com, inertia
    /// (about the COM, link axes), lower, upper, velocity, effort, gear_ratio,
    /// armature, coulomb, viscous, stribeck_torque, stribeck_velocity.
    /// `world` = (name, 4x4 placement of DH frame 0 in it); `tool` = (name,
    /// 4x4 placement in the last joint frame).
    #[staticmethod]
    #[pyo3(signature = (rows, name = "dh_robot", base = "base", world = None, tool = None))]
    fn from_dh(
        rows: &Bound<'_, PyAny>,
        name: &str,
        base: &str,
        world: Option<(String, Bound<'_, PyAny>)>,
        tool: Option<(String, Bound<'_, PyAny>)>,
    ) -> PyResult<Self> {
        let table = format!("DH table '{name}'");
        if rows.is_instance_of::<pyo3::types::PyString>() || rows.is_instance_of::<PyDict>() {
            return Err(ModelError::new_err(format!("{table}: rows must be a list of dicts")));
        }
        let iter =
            rows.try_iter().map_err(|_| ModelError::new_err(format!("{table}: rows must be a list of dicts")))?;
        let mut parsed = Vec::new();
        for (i, r) in iter.enumerate() {
            if i >= core::multibody::model::MAX_DOF {
                return Err(ModelError::new_err(format!(
                    "{table}: more than {} rows; at most {} joints are supported",
                    core::multibody::model::MAX_DOF,
                    core::multibody::model::MAX_DOF
                )));
            }
            let r = r?;
            let d = r
                .downcast::<PyDict>()
                .map_err(|_| ModelError::new_err(format!("{table} row {}: must be a dict", i + 1)))?;
            parsed.push(dh_row_from_dict(&table, i, d)?);
        }
        let world = match &world {
            Some((n, x)) => Some((n.as_str(), se3_from_py(x, "world")?)),
            None => None,
        };
        let tool = match &tool {
            Some((n, x)) => Some((n.as_str(), se3_from_py(x, "tool")?)),
            None => None,
        };
        core::model_from_dh(name, base, world, &parsed, tool).map(PyRobot::new).map_err(to_py_err)
    }

    /// A built-in robot: "ets_marse", "nuaa7" or "pam4".
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        core::multibody::robots::by_name(name).map(PyRobot::new).ok_or_else(|| {
            PyValueError::new_err(format!(
                "unknown robot '{name}'; built-in robots: {}",
                core::multibody::robots::NAMES.join(", ")
            ))
        })
    }

    /// The robot's name (the URDF's robot name).
    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }
    /// Number of joints n.
    #[getter]
    fn dof(&self) -> usize {
        self.model.dof()
    }
    /// Joint names, in depth-first order (the order of every joint vector).
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joints.iter().map(|j| j.name.clone()).collect()
    }
    /// Names of all frames (one per URDF link), in depth-first order.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.model.frames.iter().map(|f| f.name.clone()).collect()
    }
    /// Name of the end-effector frame (the handle).
    #[getter]
    fn end_effector(&self) -> String {
        self.model.frames[self.model.end_effector.0].name.clone()
    }
    /// Lower joint limits (rad), (n,).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.limits.lower)
    }
    /// Upper joint limits (rad), (n,).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.limits.upper)
    }
    /// Joint velocity limits (rad/s), (n,).
    #[getter]
    fn velocity_limit<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.limits.velocity)
    }
    /// Joint effort limits (N·m), (n,).
    #[getter]
    fn effort_limit<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.limits.effort)
    }
    /// Drive gear ratios, (n,).
    #[getter]
    fn gear_ratio<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.drive.gear_ratio)
    }
    /// Reflected rotor inertia per joint (kg·m²), added on M's diagonal, (n,).
    #[getter]
    fn armature<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.drive.armature)
    }
    /// Coulomb friction per joint (N·m), (n,).
    #[getter]
    fn coulomb<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.drive.friction.coulomb)
    }
    /// Viscous friction per joint (N·m·s/rad), (n,).
    #[getter]
    fn viscous<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.drive.friction.viscous)
    }
    /// Stribeck (static) friction torque per joint (N·m), (n,).
    #[getter]
    fn stribeck_torque<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.drive.friction.stribeck_torque)
    }
    /// Stribeck velocity per joint (rad/s), (n,).
    #[getter]
    fn stribeck_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.joint_field(py, |j| j.drive.friction.stribeck_velocity)
    }
    /// Gravity acceleration in the base frame (m/s²).
    #[getter]
    fn gravity_acceleration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        Self::vec_out(py, self.model.gravity.as_slice())
    }
    /// Index of each joint's parent joint (-1 for the base).
    #[getter]
    fn joint_parents(&self) -> Vec<i64> {
        self.model.joints.iter().map(|j| j.parent.map_or(-1, |p| p as i64)).collect()
    }
    /// Joint rotation axes in their joint frames, (n, 3).
    #[getter]
    fn joint_axes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let j = &self.model.joints;
        matrix_to_py(py, j.len(), 3, |r, c| j[r].axis[c])
    }
    /// Joint placements in their parent frames at q = 0, (n, 4, 4).
    fn joint_placements<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let n = self.model.dof();
        let out = PyArray3::<f64>::zeros(py, [n, 4, 4], false);
        {
            // SAFETY: fresh, contiguous, unshared.
            let s = unsafe { out.as_slice_mut().expect("fresh array is contiguous") };
            for (i, j) in self.model.joints.iter().enumerate() {
                let h = j.placement.to_homogeneous();
                for r in 0..4 {
                    for c in 0..4 {
                        s[16 * i + 4 * r + c] = h[r][c];
                    }
                }
            }
        }
        out
    }
    /// Frames as (name, joint index or -1 for the base, 4x4 placement in that joint frame).
    fn frames<'py>(&self, py: Python<'py>) -> Vec<(String, i64, Bound<'py, PyArray2<f64>>)> {
        self.model
            .frames
            .iter()
            .map(|f| (f.name.clone(), f.joint.map_or(-1, |j| j as i64), se3_to_py(py, &f.placement)))
            .collect()
    }
    /// Inertial parameters π, 10 per joint body (Pinocchio's order
    /// m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz about the joint origin).
    #[getter]
    fn inertial_parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        Self::vec_out(py, &self.model.inertial_parameters())
    }

    /// Pose (4x4) of `frame` (default: the end effector) in the base frame.
    #[pyo3(signature = (q, frame = None))]
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        let x = core::fk(&self.model, &mut w.data, &w.buf[0], f).map_err(to_py_err)?;
        check_finite("fk", x.trans.as_slice())?;
        Ok(se3_to_py(py, &x))
    }

    /// Geometric Jacobian (6, n) of `frame`: [linear; angular], base-frame axes, at the frame origin.
    #[pyo3(signature = (q, frame = None))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        let j = core::frame_jacobian(&self.model, &mut w.data, &w.buf[0], f).map_err(to_py_err)?;
        check_finite("jacobian", j.as_slice())?;
        Ok(colmajor_to_py(py, 6, j.ncols(), j.as_slice()))
    }

    /// Time derivative J̇ (6, n) of `jacobian`.
    #[pyo3(signature = (q, qd, frame = None))]
    fn jacobian_dot<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.frame(frame)?;
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        let j = core::frame_jacobian_time_variation(&self.model, &mut w.data, &w.buf[0], &w.buf[1], f)
            .map_err(to_py_err)?;
        check_finite("jacobian_dot", j.as_slice())?;
        Ok(colmajor_to_py(py, 6, j.ncols(), j.as_slice()))
    }

    /// J̇·q̇ (6,): the frame's classical acceleration [linear; angular] at q̈ = 0.
    #[pyo3(signature = (q, qd, frame = None))]
    fn jdot_qdot<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let f = self.frame(frame)?;
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        let a = core::frame_jdot_qdot(&self.model, &mut w.data, &w.buf[0], &w.buf[1], f).map_err(to_py_err)?;
        check_finite("jdot_qdot", a.as_slice())?;
        Ok(Self::vec_out(py, a.as_slice()))
    }

    /// Joint-space mass matrix M(q), (n, n).
    fn mass_matrix<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        let m = core::crba(&self.model, &mut w.data, &w.buf[0]).map_err(to_py_err)?;
        check_finite("mass_matrix", m.as_slice())?;
        Ok(colmajor_to_py(py, m.nrows(), m.ncols(), m.as_slice()))
    }

    /// Coriolis matrix C(q, q̇) from the Christoffel symbols of M (Ṁ − 2C skew), (n, n).
    fn coriolis_matrix<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        let c = core::coriolis_matrix(&self.model, &mut w.data, &w.buf[0], &w.buf[1]).map_err(to_py_err)?;
        check_finite("coriolis_matrix", c.as_slice())?;
        Ok(colmajor_to_py(py, c.nrows(), c.ncols(), c.as_slice()))
    }

    /// Generalized gravity G(q), (n,).
    fn gravity<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        let g = core::gravity(&self.model, &mut w.data, &w.buf[0]).map_err(to_py_err)?;
        check_finite("gravity", g.as_slice())?;
        Ok(Self::vec_out(py, g.as_slice()))
    }

    /// C(q, q̇)·q̇ + G(q), (n,).
    fn nonlinear_effects<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        let h = core::nonlinear_effects(&self.model, &mut w.data, &w.buf[0], &w.buf[1]).map_err(to_py_err)?;
        check_finite("nonlinear_effects", h.as_slice())?;
        Ok(Self::vec_out(py, h.as_slice()))
    }

    /// τ = M q̈ + C q̇ + G − Jᵀ·wrench; `wrench` = [f; τ] (6,) acting on the
    /// robot at `frame`'s origin (default end effector), base-frame axes.
    #[pyo3(signature = (q, qd, qdd, wrench = None, frame = None))]
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
        wrench: Option<&Bound<'py, PyAny>>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        w.read(py, n, 2, qdd, "qdd")?;
        let ext = self.external(py, w, wrench, frame)?;
        let ext = ext.as_slice();
        let tau = core::rnea(&self.model, &mut w.data, &w.buf[0], &w.buf[1], &w.buf[2], ext).map_err(to_py_err)?;
        check_finite("inverse_dynamics", tau.as_slice())?;
        Ok(Self::vec_out(py, tau.as_slice()))
    }

    /// q̈ = M⁻¹(τ − C q̇ − G + Jᵀ·wrench) (articulated-body algorithm).
    #[pyo3(signature = (q, qd, tau, wrench = None, frame = None))]
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        wrench: Option<&Bound<'py, PyAny>>,
        frame: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        w.read(py, n, 2, tau, "tau")?;
        let ext = self.external(py, w, wrench, frame)?;
        let ext = ext.as_slice();
        let qdd = core::aba(&self.model, &mut w.data, &w.buf[0], &w.buf[1], &w.buf[2], ext).map_err(to_py_err)?;
        check_finite("forward_dynamics", qdd.as_slice())?;
        Ok(Self::vec_out(py, qdd.as_slice()))
    }

    /// Joint-torque regressor Y (n, 10n) with τ = Y·π (π = `inertial_parameters`; armature excluded).
    fn regressor<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        w.read(py, n, 2, qdd, "qdd")?;
        let y = core::joint_torque_regressor(&self.model, &mut w.data, &w.buf[0], &w.buf[1], &w.buf[2])
            .map_err(to_py_err)?;
        check_finite("regressor", y.as_slice())?;
        Ok(colmajor_to_py(py, y.nrows(), y.ncols(), y.as_slice()))
    }

    /// Joint friction torque (Coulomb + viscous + Stribeck) at joint velocities `qd`, (n,).
    fn friction_torque<'py>(&self, py: Python<'py>, qd: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 1, qd, "qd")?;
        let out: Vec<f64> = self.model.joints.iter().zip(&w.buf[1]).map(|(j, v)| j.drive.friction.torque(*v)).collect();
        check_finite("friction_torque", &out)?;
        Ok(Self::vec_out(py, &out))
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ (J).
    fn kinetic_energy(&self, py: Python<'_>, q: &Bound<'_, PyAny>, qd: &Bound<'_, PyAny>) -> PyResult<f64> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        w.read(py, n, 1, qd, "qd")?;
        let e = core::kinetic_energy(&self.model, &mut w.data, &w.buf[0], &w.buf[1]).map_err(to_py_err)?;
        check_finite("kinetic_energy", &[e])?;
        Ok(e)
    }

    /// Gravitational potential energy (J), zero at the base origin.
    fn potential_energy(&self, py: Python<'_>, q: &Bound<'_, PyAny>) -> PyResult<f64> {
        let (n, mut work) = (self.model.dof(), self.work());
        let w = &mut *work;
        w.read(py, n, 0, q, "q")?;
        let e = core::potential_energy(&self.model, &mut w.data, &w.buf[0]).map_err(to_py_err)?;
        check_finite("potential_energy", &[e])?;
        Ok(e)
    }

    /// The model as URDF text, with exorehab's `<exorehab>` block (end effector,
    /// gear ratios, armature, Stribeck friction): `Robot.from_urdf_string` of it
    /// gives back the same model.
    fn to_urdf(&self) -> String {
        exorehab_core::multibody::export::to_urdf(&self.model)
    }

    /// The model as MuJoCo MJCF text (`mujoco.MjModel.from_xml_string`): the
    /// same tree, inertias, armature, limits, viscous (`damping`) and dry
    /// (`frictionloss`) friction, a site per frame, a torque motor per joint;
    /// `timestep` in s (default 0.5 ms).
    #[pyo3(signature = (timestep=0.0005))]
    fn to_mjcf(&self, timestep: f64) -> PyResult<String> {
        if !(timestep.is_finite() && timestep > 0.0) {
            return Err(PyValueError::new_err(format!("timestep: {timestep} must be a finite number of seconds > 0")));
        }
        Ok(exorehab_core::multibody::export::to_mjcf(&self.model, timestep))
    }

    /// The model as bytes (every number bit for bit); `Robot.from_bytes` reads them back.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.model.to_bytes())
    }

    /// A robot from `to_bytes`, checked as a loaded model is.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        Model::from_bytes(data, "Robot.from_bytes").map(PyRobot::new).map_err(to_py_err)
    }

    /// Pickling (and `copy.deepcopy`, and sending to a process pool or a Dask worker).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let load = py.import("exorehab._core")?.getattr("_robot_from_bytes")?;
        Ok((load, (self.to_bytes(py),)))
    }

    fn __repr__(&self) -> String {
        format!("Robot('{}', dof={}, end_effector='{}')", self.model.name, self.model.dof(), self.end_effector())
    }

    /// A notebook's view: the joints with their ranges, effort limits and gear ratios.
    fn _repr_html_(&self) -> String {
        let esc = |s: &str| s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
        let rows: String = self
            .model
            .joints
            .iter()
            .map(|j| {
                format!(
                    "<tr><td>{}</td><td>{:.1}° … {:.1}°</td><td>{}</td><td>{}</td></tr>",
                    esc(&j.name),
                    j.limits.lower.to_degrees(),
                    j.limits.upper.to_degrees(),
                    j.limits.effort,
                    j.drive.gear_ratio
                )
            })
            .collect();
        format!(
            "<p><b>{}</b></p><table><tr><th>joint</th><th>range</th><th>effort (N·m)</th><th>gear ratio</th></tr>{rows}</table>",
            esc(&self.__repr__())
        )
    }
}

impl PyRobot {
    fn joint_field<'py>(&self, py: Python<'py>, f: impl Fn(&core::Joint) -> f64) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self.model.joints.iter().map(f).collect();
        Self::vec_out(py, &v)
    }
}

/// Pneumatic artificial muscle of document 001 (eq. 1, 30): τ = f(θ)·u, u in bar, one-way.
#[pyclass(name = "PamMuscle", module = "exorehab._core", frozen)]
#[derive(Clone)]
pub(crate) struct PyPamMuscle {
    inner: core::PamMuscle,
}

#[pymethods]
impl PyPamMuscle {
    /// Festo MAS-20 on a pulley of radius `pulley_radius` (m); `printed=True`
    /// uses the document's printed α = 480, β = 17.58 instead of eq. (1)'s.
    #[new]
    #[pyo3(signature = (pulley_radius, printed = false))]
    fn new(pulley_radius: f64, printed: bool) -> PyResult<Self> {
        if !pulley_radius.is_finite() || pulley_radius <= 0.0 {
            return Err(PyValueError::new_err(format!("argument 'pulley_radius': must be > 0, got {pulley_radius}")));
        }
        let inner = if printed {
            core::PamMuscle::festo_mas20_printed(pulley_radius)
        } else {
            core::PamMuscle::festo_mas20(pulley_radius)
        };
        Ok(PyPamMuscle { inner })
    }
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.alpha
    }
    #[getter]
    fn beta(&self) -> f64 {
        self.inner.beta
    }
    #[getter]
    fn u_max(&self) -> f64 {
        self.inner.u_max
    }
    #[getter]
    fn pulley_radius(&self) -> f64 {
        self.inner.pulley_radius
    }
    fn contraction(&self, theta: f64) -> f64 {
        self.inner.contraction(theta)
    }
    /// f(θ), N·m per bar.
    fn torque_gain(&self, theta: f64) -> f64 {
        self.inner.torque_gain(theta)
    }
    /// τ = f(θ)·sat(u), u saturated to [0, u_max].
    fn torque(&self, theta: f64, u: f64) -> f64 {
        self.inner.torque(theta, u)
    }
    fn saturate(&self, u: f64) -> f64 {
        self.inner.saturate(u)
    }
    /// Pickling and `copy.deepcopy`.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let load = py.import("exorehab._core")?.getattr("_pam_muscle_from_bytes")?;
        let bytes = postcard::to_stdvec(&self.inner).expect("a muscle always serializes");
        Ok((load, (PyBytes::new(py, &bytes),)))
    }

    fn __repr__(&self) -> String {
        format!(
            "PamMuscle(pulley_radius={}, alpha={:.3}, beta={:.3}, u_max={} bar)",
            self.inner.pulley_radius, self.inner.alpha, self.inner.beta, self.inner.u_max
        )
    }
}

/// Unpickle a `Robot` (`Robot.__reduce__`).
#[pyfunction]
pub(crate) fn _robot_from_bytes(data: &[u8]) -> PyResult<PyRobot> {
    PyRobot::from_bytes(data)
}

/// Unpickle a `PamMuscle` (`PamMuscle.__reduce__`).
#[pyfunction]
pub(crate) fn _pam_muscle_from_bytes(data: &[u8]) -> PyResult<PyPamMuscle> {
    let inner: core::PamMuscle = postcard::from_bytes(data)
        .map_err(|e| PyValueError::new_err(format!("PamMuscle: corrupt pickled muscle ({e})")))?;
    let fields = [inner.pulley_radius, inner.r0, inner.l0, inner.alpha, inner.beta, inner.max_contraction, inner.u_max];
    if fields.iter().any(|v| !v.is_finite() || *v <= 0.0) {
        return Err(PyValueError::new_err("PamMuscle: corrupt pickled muscle (a constant is not finite and > 0)"));
    }
    Ok(PyPamMuscle { inner })
}

/// The URDF text of a built-in robot (the file in `models/`, compiled in).
#[pyfunction]
pub(crate) fn builtin_urdf(name: &str) -> PyResult<&'static str> {
    match name {
        "ets_marse" => Ok(core::multibody::robots::ETS_MARSE_URDF),
        "nuaa7" => Ok(core::multibody::robots::NUAA7_URDF),
        "pam4" => Ok(core::multibody::robots::PAM4_URDF),
        _ => Err(PyValueError::new_err(format!(
            "unknown robot '{name}'; built-in robots: {}",
            core::multibody::robots::NAMES.join(", ")
        ))),
    }
}

/// The four muscles of `pam4`, joint order.
#[pyfunction]
pub(crate) fn pam4_muscles() -> Vec<PyPamMuscle> {
    core::multibody::robots::pam4_muscles().into_iter().map(|m| PyPamMuscle { inner: m }).collect()
}

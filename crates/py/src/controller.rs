//! Bindings of the controller registry (`exorehab_core::control::registry`):
//! every controller's declaration as plain data (the Python classes, tuning
//! spaces and docs tables are generated from it), checking and building a
//! controller from its name and parameters, and controllers written in Python.

use exorehab_core as core;
use exorehab_core::control::params::{ParamDefault, ParamSpec, Shape, Value};
use exorehab_core::control::registry::{self, REGISTRY};
use exorehab_core::control::{BuildContext, ControlContext, ControlInput, Controller, Interfaces};
use exorehab_core::{Data, Model};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList};

use crate::{to_py_err, PyRobot};

fn interfaces<'py>(py: Python<'py>, i: &Interfaces) -> PyResult<Bound<'py, PyList>> {
    let mut v = Vec::new();
    if i.wrench {
        v.push("wrench");
    }
    if i.cuff {
        v.push("cuff");
    }
    if i.camera {
        v.push("camera");
    }
    if i.cartesian_reference {
        v.push("cartesian_reference");
    }
    PyList::new(py, v)
}

fn param<'py>(py: Python<'py>, p: &ParamSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", p.name)?;
    d.set_item("unit", p.unit)?;
    let (shape, length) = match p.shape {
        Shape::Scalar => ("scalar", None),
        Shape::PerJoint => ("per_joint", None),
        Shape::Fixed(k) => ("fixed", Some(k)),
        Shape::Flag => ("flag", None),
        Shape::Count => ("count", None),
    };
    d.set_item("shape", shape)?;
    d.set_item("length", length)?;
    match p.default {
        ParamDefault::Value(x) if p.shape == Shape::Flag => d.set_item("default", x != 0.0)?,
        ParamDefault::Value(x) => d.set_item("default", x)?,
        _ => d.set_item("default", py.None())?,
    }
    match p.default {
        ParamDefault::Rule { rule, .. } => d.set_item("default_rule", rule)?,
        ParamDefault::Unset => d.set_item("default_rule", "unset")?,
        ParamDefault::Value(_) => d.set_item("default_rule", py.None())?,
    }
    let b = p.bounds;
    d.set_item("bounds", (b.lo, b.hi, b.lo_closed, b.hi_closed))?;
    d.set_item("bounds_text", b.describe())?;
    d.set_item("search", p.search)?;
    d.set_item("meaning", p.meaning)?;
    d.set_item("equation", p.equation)?;
    Ok(d)
}

/// Every registered controller, in registry order: name, source, summary,
/// needs and parameters (name, unit, shape, default or default rule, bounds,
/// search range, meaning, equation).
#[pyfunction]
pub(crate) fn controller_specs(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let out = PyList::empty(py);
    for c in REGISTRY {
        let d = PyDict::new(py);
        d.set_item("name", c.name)?;
        d.set_item("file", c.file)?;
        d.set_item("source", c.source)?;
        d.set_item("summary", c.summary)?;
        d.set_item("requires", interfaces(py, &c.needs.required)?)?;
        d.set_item("uses", interfaces(py, &c.needs.optional)?)?;
        let params = PyList::empty(py);
        for p in c.params {
            params.append(param(py, p)?)?;
        }
        d.set_item("params", params)?;
        out.append(d)?;
    }
    Ok(out)
}

/// Parameter values from a dict of numbers, booleans and lists of numbers.
pub(crate) fn values(name: &str, d: &Bound<'_, PyDict>, skip: &[&str]) -> PyResult<Vec<(String, Value)>> {
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k.extract()?;
        if skip.contains(&key.as_str()) {
            continue;
        }
        let value = if v.is_instance_of::<PyBool>() {
            Value::Flag(v.extract()?)
        } else if let Ok(x) = v.extract::<f64>() {
            Value::Scalar(x)
        } else if let Ok(x) = v.extract::<Vec<f64>>() {
            Value::Vector(x)
        } else {
            return Err(PyValueError::new_err(format!(
                "{name}: parameter '{key}' must be a number, a list of numbers or a boolean, got {}",
                v.repr()?
            )));
        };
        out.push((key, value));
    }
    Ok(out)
}

/// Check `params` for controller `name` without a robot (names, kinds, bounds).
#[pyfunction]
pub(crate) fn check_controller(name: &str, params: &Bound<'_, PyDict>) -> PyResult<()> {
    let spec = registry::find(name).map_err(to_py_err)?;
    spec.check(&values(name, params, &[])?).map_err(to_py_err)
}

/// Build a registered controller from `{kind: NAME, PARAM: value, ...}`.
pub(crate) fn from_dict(d: &Bound<'_, PyDict>, ctx: &BuildContext<'_>) -> PyResult<Box<dyn Controller>> {
    let kind: String = crate::convert::get(d, "controller", "kind")?;
    let given = values(&kind, d, &["kind"])?;
    registry::build(&kind, &given, ctx).map_err(to_py_err)
}

/// The resolved parameters of the controller `d` ({kind, params}) for `ctx`, as JSON.
pub(crate) fn resolved_json(d: &Bound<'_, PyDict>, ctx: &BuildContext<'_>) -> PyResult<String> {
    let kind: String = crate::convert::get(d, "controller", "kind")?;
    let given = values(&kind, d, &["kind"])?;
    Ok(registry::resolve(&kind, &given, ctx).map_err(to_py_err)?.to_json())
}

/// A controller written in Python: `step(t, q, qd, q_des, qd_des, qdd_des, extras) -> torque`.
pub(crate) struct PythonController {
    obj: Py<PyAny>,
    robot: Option<Py<PyRobot>>,
    error: Option<PyErr>,
}

impl Controller for PythonController {
    fn name(&self) -> &str {
        "python"
    }

    /// Calls the object's `reset(robot)`, if it has one, with the nominal robot.
    fn configure(&mut self, ctx: &ControlContext<'_>) -> core::Result<()> {
        let model = ctx.model;
        Python::attach(|py| {
            let robot = Py::new(py, PyRobot::new(model.clone())).map_err(|e| self.keep(e))?;
            if self.obj.bind(py).hasattr("reset").unwrap_or(false) {
                self.obj.bind(py).call_method1("reset", (robot.clone_ref(py),)).map_err(|e| self.keep(e))?;
            }
            self.robot = Some(robot);
            Ok(())
        })
    }

    /// A Python controller keeps its own state; `reset(robot)` was called at configure.
    fn reset(&mut self) {}

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, _data: &mut Data, out: &mut [f64]) -> core::Result<()> {
        let n = model.dof();
        Python::attach(|py| {
            let extras = PyDict::new(py);
            let set = |k: &str, v: Option<&[f64]>| -> PyResult<()> {
                match v {
                    Some(v) => extras.set_item(k, PyArray1::from_slice(py, v)),
                    None => extras.set_item(k, py.None()),
                }
            };
            let r = (|| -> PyResult<Vec<f64>> {
                extras.set_item("dt", x.dt)?;
                set("wrench", x.wrench.map(|w| &w[..]))?;
                set("cuff", x.cuff.map(|w| &w[..]))?;
                set("camera", x.camera.map(|w| &w[..]))?;
                set("x_des", x.x_des.map(|w| &w[..]))?;
                let args = (
                    x.t,
                    PyArray1::from_slice(py, x.q),
                    PyArray1::from_slice(py, x.qd),
                    PyArray1::from_slice(py, x.q_des),
                    PyArray1::from_slice(py, x.qd_des),
                    PyArray1::from_slice(py, x.qdd_des),
                    extras.clone(),
                );
                let res = self.obj.bind(py).call_method1("step", args)?;
                let mut buf = Vec::with_capacity(n);
                crate::read_vector(py, &res, "controller.step() result", n, &mut buf)?;
                Ok(buf)
            })();
            match r {
                Ok(v) => {
                    out.copy_from_slice(&v);
                    Ok(())
                }
                Err(e) => Err(self.keep(e)),
            }
        })
    }
}

impl PythonController {
    /// Wrap a Python object with a `step(...)` method.
    pub(crate) fn new(obj: Py<PyAny>) -> PythonController {
        PythonController { obj, robot: None, error: None }
    }

    /// The Python exception a call raised, if any (re-raised as it was).
    pub(crate) fn take_error(&mut self) -> Option<PyErr> {
        self.error.take()
    }

    fn keep(&mut self, e: PyErr) -> core::Error {
        let msg = e.to_string();
        self.error = Some(e);
        core::Error::Argument { arg: "controller".into(), message: msg }
    }
}

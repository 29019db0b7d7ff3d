//! Binding of the stepped simulation (`exorehab_core::sim::Stepper`) and of a
//! built-in controller stepped by hand: the trial assembled in the core, the
//! caller's command applied one control sample per call, the observation
//! returned as NumPy arrays.

use exorehab_core::control::{prepare, ControlContext, ControlInput, Controller};
use exorehab_core::sim::{Stepper, TrialBuilder};
use exorehab_core::{Data, Model};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::active::patient_from;
use crate::controller::from_dict;
use crate::convert::opt;
use crate::scenario::{scenario_from, subject_from};
use crate::task::task_from;
use crate::{read_vector, to_py_err, PyRobot};

/// A simulation stepped one control sample at a time (`ex.Simulator`).
#[pyclass(name = "Simulator", module = "exorehab._core", unsendable)]
pub(crate) struct PySimulator {
    inner: Stepper,
    command: Vec<f64>,
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (robot, task, subject, scenario, seed, patient = None))]
    fn new(
        robot: &PyRobot,
        task: &Bound<'_, PyDict>,
        subject: Option<&Bound<'_, PyDict>>,
        scenario: &Bound<'_, PyDict>,
        seed: u64,
        patient: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = &robot.model;
        let builder = TrialBuilder::new(model, scenario_from(scenario)?, subject.map(subject_from).transpose()?, seed)
            .map_err(to_py_err)?;
        let task = task_from(task, model, builder.control_dt())?;
        let patient = patient.map(patient_from).transpose()?;
        let trial = builder.build(task, None, patient.as_ref()).map_err(to_py_err)?;
        let inner = trial.into_stepper().map_err(to_py_err)?;
        Ok(PySimulator { command: Vec::with_capacity(model.dof()), inner })
    }

    /// Apply `command` (joint torques, N·m) over one control period and measure.
    fn step(&mut self, py: Python<'_>, command: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.inner.nominal().dof();
        read_vector(py, command, "command", n, &mut self.command)?;
        self.inner.step(&self.command).map_err(to_py_err)
    }

    /// The observation now: what a controller sees (t, q, qd, wrench, cuff,
    /// camera), the reference (q_des, qd_des, qdd_des, x_des) and the truth
    /// (q_true, qd_true, tau applied, hand position x, patient_force).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let m = self.inner.measurement();
        let (q_des, qd_des, qdd_des) = self.inner.desired();
        let robot = self.inner.robot();
        d.set_item("t", m.t)?;
        for (k, v) in [
            ("q", &m.q[..]),
            ("qd", &m.qd[..]),
            ("q_des", q_des),
            ("qd_des", qd_des),
            ("qdd_des", qdd_des),
            ("q_true", robot.plant().q()),
            ("qd_true", robot.plant().qd()),
            ("tau", robot.applied_torque()),
            ("x", &robot.hand_position()[..]),
            ("patient_force", &robot.patient_force()[..]),
        ] {
            d.set_item(k, PyArray1::from_slice(py, v))?;
        }
        let optional = |v: Option<&[f64]>| v.map(|v| PyArray1::from_slice(py, v));
        d.set_item("wrench", optional(m.wrench.as_ref().map(|w| &w[..])))?;
        d.set_item("cuff", optional(m.cuff.as_ref().map(|w| &w[..])))?;
        d.set_item("camera", optional(m.camera.as_ref().map(|w| &w[..])))?;
        d.set_item("x_des", optional(self.inner.cartesian_reference().map(|w| &w[..])))?;
        Ok(d)
    }

    /// The control period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }

    /// Control samples stepped since the start.
    #[getter]
    fn samples(&self) -> usize {
        self.inner.samples()
    }

    /// A built-in controller (a dict {kind, PARAM: value, …}) built for this
    /// simulation as a trial would build it, to be stepped by hand.
    fn controller(&self, controller: &Bound<'_, PyDict>) -> PyResult<PyControllerStep> {
        let ctx = self.inner.controller_context();
        let mut ctl = from_dict(controller, &ctx)?;
        let model = self.inner.nominal().clone();
        let dt = self.inner.dt();
        prepare(ctl.as_mut(), &ControlContext { model: &model, dt, provided: self.inner.interfaces() })
            .map_err(to_py_err)?;
        let n = model.dof();
        Ok(PyControllerStep {
            data: Data::new(&model),
            model,
            ctl,
            dt,
            bufs: (0..5).map(|_| Vec::with_capacity(n)).collect(),
            out: vec![0.0; n],
        })
    }
}

/// A built-in controller stepped by hand on observations (`Simulator.controller`).
#[pyclass(name = "ControllerStep", module = "exorehab._core", unsendable)]
pub(crate) struct PyControllerStep {
    ctl: Box<dyn Controller>,
    model: Model,
    data: Data,
    dt: f64,
    bufs: Vec<Vec<f64>>,
    out: Vec<f64>,
}

fn fixed<const N: usize>(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Option<[f64; N]>> {
    let v: Option<Vec<f64>> = opt(d, "observation", key)?;
    v.map(|v| {
        v.try_into().map_err(|v: Vec<f64>| {
            PyValueError::new_err(format!("observation: field '{key}': expected {N} values, got {}", v.len()))
        })
    })
    .transpose()
}

#[pymethods]
impl PyControllerStep {
    /// The law's joint torques (N·m) for an observation (a dict with t, q, qd,
    /// q_des, qd_des, qdd_des and, where fitted, wrench, cuff, camera, x_des:
    /// `Simulator.observation()`'s), advancing its internal state one sample.
    fn step<'py>(&mut self, py: Python<'py>, obs: &Bound<'py, PyDict>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        for (k, key) in ["q", "qd", "q_des", "qd_des", "qdd_des"].iter().enumerate() {
            let v = obs.get_item(key)?.ok_or_else(|| PyValueError::new_err(format!("observation: missing '{key}'")))?;
            read_vector(py, &v, key, n, &mut self.bufs[k])?;
        }
        let t: f64 = crate::convert::get(obs, "observation", "t")?;
        let (wrench, cuff) = (fixed::<6>(obs, "wrench")?, fixed::<6>(obs, "cuff")?);
        let (camera, x_des) = (fixed::<3>(obs, "camera")?, fixed::<9>(obs, "x_des")?);
        let x = ControlInput {
            t,
            dt: self.dt,
            q: &self.bufs[0],
            qd: &self.bufs[1],
            q_des: &self.bufs[2],
            qd_des: &self.bufs[3],
            qdd_des: &self.bufs[4],
            wrench: wrench.as_ref(),
            cuff: cuff.as_ref(),
            camera: camera.as_ref(),
            x_des: x_des.as_ref(),
        };
        self.ctl.step(&x, &self.model, &mut self.data, &mut self.out).map_err(to_py_err)?;
        Ok(PyArray1::from_slice(py, &self.out))
    }

    /// The controller's name.
    #[getter]
    fn name(&self) -> String {
        self.ctl.name().to_string()
    }
}

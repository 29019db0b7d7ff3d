//! Bindings of tasks (`exorehab_core::reference::trajectory`): a task from
//! its dict, and sampling it.

use exorehab_core::reference::memo::cartesian_waypoints_memo;
use exorehab_core::reference::trajectory::{CartesianIk, SineSegment, Task};
use exorehab_core::Model;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{get, opt, rows};
use crate::{to_py_err, PyRobot};

/// A task from its dict; `control_dt` (s) samples a Cartesian path's IK.
pub(crate) fn task_from(d: &Bound<'_, PyDict>, model: &Model, control_dt: f64) -> PyResult<Task> {
    let kind: String = get(d, "task", "kind")?;
    let w = "task";
    Ok(match kind.as_str() {
        "sinusoid" => Task::Sinusoid {
            amplitude: get(d, w, "amplitude")?,
            frequency: get(d, w, "frequency")?,
            phase: get(d, w, "phase")?,
            offset: get(d, w, "offset")?,
            duration: get(d, w, "duration")?,
        },
        "piecewise_sinusoid" => {
            let segs: Vec<Bound<'_, PyDict>> = get(d, w, "segments")?;
            let segments = segs
                .iter()
                .map(|s| {
                    Ok(SineSegment {
                        start: get(s, "segment", "start")?,
                        amplitude: get(s, "segment", "amplitude")?,
                        frequency: get(s, "segment", "frequency")?,
                    })
                })
                .collect::<PyResult<Vec<_>>>()?;
            Task::PiecewiseSinusoid {
                segments,
                phase: get(d, w, "phase")?,
                offset: get(d, w, "offset")?,
                blend: get(d, w, "blend")?,
                duration: get(d, w, "duration")?,
            }
        }
        "step" => Task::Step {
            initial: get(d, w, "initial")?,
            target: get(d, w, "target")?,
            time: get(d, w, "time")?,
            rise: get(d, w, "rise")?,
            duration: get(d, w, "duration")?,
        },
        "min_jerk" => Task::MinJerk {
            start: get(d, w, "start")?,
            goal: get(d, w, "goal")?,
            t0: get(d, w, "t0")?,
            move_time: get(d, w, "move_time")?,
            duration: get(d, w, "duration")?,
        },
        "constant_speed" => Task::ConstantSpeed {
            low: get(d, w, "low")?,
            high: get(d, w, "high")?,
            speed: get(d, w, "speed")?,
            accel: get(d, w, "accel")?,
            duration: get(d, w, "duration")?,
        },
        "cartesian" => {
            let frame = match opt::<String>(d, w, "frame")? {
                Some(f) => model.frame_id(&f).map_err(to_py_err)?,
                None => model.end_effector,
            };
            let q0: Vec<f64> = get(d, w, "q0")?;
            let pts: Vec<[f64; 3]> = get(d, w, "waypoints")?;
            let method = match opt::<String>(d, w, "ik")?.as_deref() {
                None | Some("dls") => CartesianIk::Dls,
                Some("pinv") => CartesianIk::PseudoInverse,
                Some("hik") => CartesianIk::HumanLike { swivel: opt(d, w, "swivel")?.unwrap_or(0.0) },
                Some("pik") => CartesianIk::PointToPoint,
                Some(other) => {
                    return Err(PyValueError::new_err(format!(
                        "task: ik '{other}' must be 'dls', 'pinv', 'hik' or 'pik'"
                    )));
                }
            };
            let (speed, hold) = (get(d, w, "speed")?, get(d, w, "hold")?);
            // Memoised: a suite runs each path for every controller and subject (reference::memo).
            cartesian_waypoints_memo(model, frame, &q0, &pts, speed, control_dt, hold, method).map_err(to_py_err)?
        }
        other => return Err(PyValueError::new_err(format!("task: unknown kind '{other}'"))),
    })
}

/// A task's peak speed per joint (rad/s), as a session checks it (`Task::peak_speed`).
#[pyfunction]
pub(crate) fn task_peak_speed(robot: &PyRobot, task: &Bound<'_, PyDict>, control_dt: f64) -> PyResult<Vec<f64>> {
    let model = &robot.model;
    let task = task_from(task, model, control_dt)?;
    task.validate(model).map_err(to_py_err)?;
    Ok(task.peak_speed(model.dof()))
}

/// Sample a task at times `t`: (q, qd, qdd), each (len(t), n).
#[pyfunction]
pub(crate) fn sample_task<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    task: &Bound<'py, PyDict>,
    t: Vec<f64>,
    control_dt: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let model = &robot.model;
    let task = task_from(task, model, control_dt)?;
    task.validate(model).map_err(to_py_err)?;
    let n = model.dof();
    let (mut q, mut qd, mut qdd) = (vec![0.0; t.len() * n], vec![0.0; t.len() * n], vec![0.0; t.len() * n]);
    for (k, tk) in t.iter().enumerate() {
        let r = k * n..(k + 1) * n;
        let (a, b, c) = (&mut q[r.clone()], &mut qd[r.clone()], &mut qdd[r]);
        task.sample(*tk, a, b, c);
    }
    let out = PyDict::new(py);
    out.set_item("q", rows(py, &q, n)?)?;
    out.set_item("qd", rows(py, &qd, n)?)?;
    out.set_item("qdd", rows(py, &qdd, n)?)?;
    out.set_item("duration", task.duration())?;
    let x: Vec<f64> = t.iter().flat_map(|tk| task.cartesian(*tk).unwrap_or([f64::NAN; 9])).collect();
    out.set_item("x", rows(py, &x, 9)?)?;
    Ok(out)
}

//! Bindings of the trial runner: plain Python data (dicts built and
//! validated by `exorehab.simulation`) → core structs → `sim::run` → NumPy.

use exorehab_core as core;
use exorehab_core::control::tde::Velocity;
use exorehab_core::control::{
    abtde, AdaptiveJacobian, Avsmc, AvsmcGains, BacksteppingForceObserver, BacksteppingTde, CheahGains, ComputedTorque,
    ControlInput, Controller, Fsmc, Nabsmc, OpenLoop, PdGravity, Pid, SecondOrderSmcTde, SlotineLi, SmcExp,
    Transparent, ZeroTorque,
};
use exorehab_core::reference::trajectory::{cartesian_waypoints, CartesianIk, SineSegment, Task};
use exorehab_core::world::human::{Sex, Spasticity, Subject, Tremor, Voluntary};
use exorehab_core::world::plant::Disturbance;
use exorehab_core::world::scenario::{AddedMass, DisturbanceSpec, Scenario};
use exorehab_core::{Data, FrameId, Model};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::{to_py_err, PyRobot};

fn get<'py, T: FromPyObject<'py>>(d: &Bound<'py, PyDict>, what: &str, key: &str) -> PyResult<T> {
    let v = d.get_item(key)?.ok_or_else(|| PyValueError::new_err(format!("{what}: missing field '{key}'")))?;
    v.extract::<T>().map_err(|e| PyValueError::new_err(format!("{what}: field '{key}': {e}")))
}

fn opt<'py, T: FromPyObject<'py>>(d: &Bound<'py, PyDict>, what: &str, key: &str) -> PyResult<Option<T>> {
    match d.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v.extract::<T>().map(Some).map_err(|e| PyValueError::new_err(format!("{what}: field '{key}': {e}"))),
    }
}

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
            cartesian_waypoints(model, frame, &q0, &pts, speed, control_dt, hold, method).map_err(to_py_err)?
        }
        other => return Err(PyValueError::new_err(format!("task: unknown kind '{other}'"))),
    })
}

pub(crate) fn subject_from(d: &Bound<'_, PyDict>) -> PyResult<Subject> {
    let w = "subject";
    let sex = match get::<String>(d, w, "sex")?.as_str() {
        "F" | "female" => Sex::Female,
        "M" | "male" => Sex::Male,
        other => return Err(PyValueError::new_err(format!("subject: sex '{other}' must be 'F' or 'M'"))),
    };
    let mut s = Subject::new(&get::<String>(d, w, "name")?, sex, get(d, w, "height_m")?, get(d, w, "mass_kg")?)
        .map_err(to_py_err)?;
    s.right_side = get::<String>(d, w, "side")? == "right";
    s.lengths = get(d, w, "lengths")?;
    s.stiffness = get(d, w, "stiffness")?;
    s.damping = get(d, w, "damping")?;
    for sp in get::<Vec<Bound<'_, PyDict>>>(d, w, "spasticity")? {
        s.spasticity.push(Spasticity {
            joint: get(&sp, "spasticity", "joint")?,
            gain: get(&sp, "spasticity", "gain")?,
            threshold: get(&sp, "spasticity", "threshold")?,
            stretch_direction: get(&sp, "spasticity", "stretch_direction")?,
        });
    }
    if let Some(t) = opt::<Bound<'_, PyDict>>(d, w, "tremor")? {
        s.tremor = Some(Tremor {
            joints: get(&t, "tremor", "joints")?,
            frequency: get(&t, "tremor", "frequency")?,
            amplitude: get(&t, "tremor", "amplitude")?,
        });
    }
    if let Some(v) = opt::<Bound<'_, PyDict>>(d, w, "voluntary")? {
        s.voluntary = Some(Voluntary {
            target: get(&v, "voluntary", "target")?,
            start: get(&v, "voluntary", "start")?,
            move_time: get(&v, "voluntary", "move_time")?,
            stiffness: get(&v, "voluntary", "stiffness")?,
            damping: get(&v, "voluntary", "damping")?,
        });
    }
    Ok(s)
}

pub(crate) fn scenario_from(d: &Bound<'_, PyDict>) -> PyResult<Scenario> {
    let w = "scenario";
    let mut s = Scenario {
        control_rate_hz: opt(d, w, "control_rate_hz")?,
        plant_rate_hz: opt(d, w, "plant_rate_hz")?,
        ideal_sensors: get::<String>(d, w, "sensors")? == "ideal",
        delay: get(d, w, "delay")?,
        perturbation: get(d, w, "perturbation")?,
        payload: get(d, w, "payload_kg")?,
        friction: get(d, w, "friction")?,
        end_stops: get(d, w, "end_stops")?,
        gravity_springs: opt(d, w, "gravity_springs")?,
        drive_inertia: opt(d, w, "drive_inertia")?,
        cable: opt(d, w, "cable")?,
        actuator_lag: opt(d, w, "actuator_lag_s")?,
        force_sensor: opt(d, w, "force_sensor")?,
        camera: get(d, w, "camera")?,
        position_noise: opt(d, w, "position_noise_rad")?,
        locked_joints: get(d, w, "locked_joints")?,
        return_spring: opt(d, w, "return_spring")?,
        ..Scenario::default()
    };
    for m in get::<Vec<Bound<'_, PyDict>>>(d, w, "added_masses")? {
        s.added_masses.push(AddedMass {
            link: get(&m, "added_masses", "link")?,
            mass: get(&m, "added_masses", "mass_kg")?,
            position: get(&m, "added_masses", "position")?,
        });
    }
    let zero = FrameId(0);
    for x in get::<Vec<Bound<'_, PyDict>>>(d, w, "disturbances")? {
        let dw = "disturbance";
        let kind = match get::<String>(&x, dw, "kind")?.as_str() {
            "impulse" => Disturbance::Impulse {
                frame: zero,
                time: get(&x, dw, "time")?,
                duration: get(&x, dw, "duration")?,
                wrench: get(&x, dw, "wrench")?,
            },
            "constant" => Disturbance::Constant {
                frame: zero,
                start: get(&x, dw, "start")?,
                end: get(&x, dw, "end")?,
                wrench: get(&x, dw, "wrench")?,
            },
            "sine" => Disturbance::Sine {
                frame: zero,
                start: get(&x, dw, "start")?,
                end: get(&x, dw, "end")?,
                amplitude: get(&x, dw, "amplitude")?,
                frequency: get(&x, dw, "frequency")?,
            },
            other => return Err(PyValueError::new_err(format!("disturbance: unknown kind '{other}'"))),
        };
        s.disturbances.push(DisturbanceSpec { frame: opt(&x, dw, "frame")?, kind });
    }
    Ok(s)
}

/// A controller written in Python: `step(t, q, qd, q_des, qd_des, qdd_des, extras) -> torque`.
struct PythonController {
    obj: Py<PyAny>,
    robot: Option<Py<PyRobot>>,
    error: Option<PyErr>,
}

impl Controller for PythonController {
    fn name(&self) -> &str {
        "python"
    }

    fn reset(&mut self, model: &Model) -> core::Result<()> {
        Python::attach(|py| {
            let robot = Py::new(py, PyRobot::new(model.clone())).map_err(|e| self.keep(e))?;
            if self.obj.bind(py).hasattr("reset").unwrap_or(false) {
                self.obj.bind(py).call_method1("reset", (robot.clone_ref(py),)).map_err(|e| self.keep(e))?;
            }
            self.robot = Some(robot);
            Ok(())
        })
    }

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
    fn keep(&mut self, e: PyErr) -> core::Error {
        let msg = e.to_string();
        self.error = Some(e);
        core::Error::Argument { arg: "controller".into(), message: msg }
    }
}

fn rust_controller(
    d: &Bound<'_, PyDict>,
    model: &Model,
    control_rate: f64,
    filter: Option<f64>,
    velocity: Velocity,
    q0: &[f64],
) -> PyResult<Box<dyn Controller>> {
    let n = model.dof();
    let kind: String = get(d, "controller", "kind")?;
    let kp: Option<Vec<f64>> = opt(d, "controller", "kp")?;
    let kd: Option<Vec<f64>> = opt(d, "controller", "kd")?;
    let wn = core::control::default_bandwidth(control_rate, filter);
    // Optional parameters with their defaults: per-joint vectors and scalars.
    let per =
        |key: &str, default: f64| -> PyResult<Vec<f64>> { Ok(opt(d, "controller", key)?.unwrap_or(vec![default; n])) };
    let sc = |key: &str, default: f64| -> PyResult<f64> { Ok(opt(d, "controller", key)?.unwrap_or(default)) };
    Ok(match kind.as_str() {
        "ctc" => {
            let def = ComputedTorque::with_bandwidth(n, wn);
            Box::new(ComputedTorque::new(kp.unwrap_or(def.kp), kd.unwrap_or(def.kd)))
        }
        "pd_gravity" => {
            let def = PdGravity::with_bandwidth(model, q0, wn).map_err(to_py_err)?;
            Box::new(PdGravity::new(kp.unwrap_or(def.kp), kd.unwrap_or(def.kd)))
        }
        "zero" => Box::new(ZeroTorque),
        "pid" => {
            let pd = PdGravity::with_bandwidth(model, q0, wn).map_err(to_py_err)?;
            let ki_def: Vec<f64> = pd.kp.iter().map(|k| k * wn / 10.0).collect();
            let ki: Option<Vec<f64>> = opt(d, "controller", "ki")?;
            let cutoff: Option<f64> = opt(d, "controller", "derivative_cutoff_hz")?;
            Box::new(Pid::new(
                kp.unwrap_or(pd.kp),
                ki.unwrap_or(ki_def),
                kd.unwrap_or(pd.kd),
                cutoff.unwrap_or(control_rate / 10.0),
            ))
        }
        "smc_exp" => Box::new(SmcExp::new(per("lambda", wn)?, per("q", wn)?, per("k", 0.5 * wn)?, sc("phi", 0.05)?)),
        "nabsmc" | "obsmc" => {
            let mut c = Nabsmc::new(
                per("c", 5.0)?,
                per("lambda", 5.0)?,
                per("k", 2.0)?,
                sc("phi", 0.05)?,
                sc("rho", 0.2)?,
                sc("eta", 5.0)?,
                sc("f", 10.0)?,
                opt::<usize>(d, "controller", "nodes")?.unwrap_or(9),
            );
            if kind == "obsmc" {
                c = c.without_observer();
            }
            c.gravity = opt(d, "controller", "gravity")?.unwrap_or(false);
            c.friction = opt(d, "controller", "friction")?.unwrap_or(true);
            c.per_joint_basis = opt(d, "controller", "per_joint_basis")?.unwrap_or(true);
            Box::new(c)
        }
        "fsmc" | "afsmc" => {
            let adaptive = if kind == "afsmc" { Some((sc("e_scale", 0.1)?, sc("ed_scale", 0.5)?)) } else { None };
            Box::new(Fsmc::new(
                per("lambda", wn)?,
                per("kr", 5.0)?,
                sc("s_scale", 0.5)?,
                sc("sd_scale", 5.0)?,
                adaptive,
            ))
        }
        "open_loop" => Box::new(OpenLoop),
        "transparent" => Box::new(Transparent),
        // Document 002: TDE controllers know how the velocity is measured (to
        // match it, `tde.rs`); defaults are the thesis's gains.
        "bitde_r" | "bitde" | "abtde" => {
            let fv = tde_velocity(d, velocity)?;
            let smooth = sc("tde_smoothing_hz", 5.0)?;
            if kind == "abtde" {
                Box::new(abtde(per("k1", 15.0)?, per("k2", 150.0)?, per("k3", 0.12)?, fv, smooth))
            } else {
                let (name, k3) = if kind == "bitde" { ("BITDE", 0.0) } else { ("BITDE-R", 0.01) };
                let k3 = if kind == "bitde" { vec![0.0; n] } else { per("k3", k3)? };
                Box::new(BacksteppingTde::new(
                    name,
                    per("k1", 15.0)?,
                    per("k2", 55.5)?,
                    k3,
                    per("gamma", 2.0)?,
                    fv,
                    smooth,
                ))
            }
        }
        "agsosmc" | "sosmc" => {
            let adaptive = kind == "agsosmc";
            let mut c = SecondOrderSmcTde::new(
                per("lambda", 42.2)?,
                per("phi", 15.7)?,
                per("beta", 2.82)?,
                per("k0", if adaptive { 0.01 } else { 5.0 })?,
                adaptive,
                tde_velocity(d, velocity)?,
                sc("tde_smoothing_hz", 5.0)?,
            );
            c.boundary = sc("boundary", 0.5)?;
            Box::new(c)
        }
        "avsmc_r" | "avsmc" => {
            let t = AvsmcGains::thesis();
            let gains = AvsmcGains {
                k1: sc("k1", t.k1)?,
                k2: sc("k2", t.k2)?,
                k3: sc("k3", t.k3)?,
                kf: sc("kf", t.kf)?,
                beta: sc("beta", t.beta)?,
                filter: sc("filter", t.filter)?,
                k_null_p: sc("k_null_p", t.k_null_p)?,
                k_null_d: sc("k_null_d", t.k_null_d)?,
            };
            let k4 = if kind == "avsmc" { vec![0.0; n] } else { per("k4", 0.5)? };
            let fv = tde_velocity(d, velocity)?;
            Box::new(Avsmc::new(gains, k4, fv, sc("tde_smoothing_hz", 5.0)?))
        }
        // Regressor-based adaptive baselines. Gains not in the thesis: Λ = k1
        // of ABTDE and K_D = k2·M0_ii(q0) (ABTDE's error dynamics in torque
        // units); adaptation rates by trial (experiment files).
        "slotine_li" => {
            let m = inertia_diagonal(model, q0)?;
            let kd_def: Vec<f64> = m.iter().map(|mi| 150.0 * mi).collect();
            let kd: Option<Vec<f64>> = opt(d, "controller", "kd")?;
            let mut c = SlotineLi::new(per("lambda", 15.0)?, kd.unwrap_or(kd_def), sc("gamma", 0.05)?);
            c.project_mass = opt(d, "controller", "project_mass")?.unwrap_or(true);
            Box::new(c)
        }
        "adaptive_jacobian" => {
            let m = inertia_diagonal(model, q0)?;
            let k: Option<Vec<f64>> = opt(d, "controller", "k")?;
            let gains = CheahGains {
                kp: sc("kp_x", 400.0)?,
                kv: sc("kv_x", 40.0)?,
                alpha: sc("alpha", 10.0)?,
                kf: sc("kf", 0.01)?,
                gamma_d: sc("gamma_d", 0.05)?,
                filter: sc("filter", 20.0)?,
            };
            Box::new(AdaptiveJacobian::new(gains, k.unwrap_or(m.iter().map(|mi| 20.0 * mi).collect())))
        }
        "bfo" => {
            let thesis = BacksteppingForceObserver::thesis();
            let (k1d, k2d) = if n == thesis.k1.len() { (thesis.k1, thesis.k2) } else { (vec![18.0; n], vec![80.0; n]) };
            let k1: Option<Vec<f64>> = opt(d, "controller", "k1")?;
            let k2: Option<Vec<f64>> = opt(d, "controller", "k2")?;
            let k3: Option<Vec<f64>> = opt(d, "controller", "k3")?;
            let mut c =
                BacksteppingForceObserver::new(k1.unwrap_or(k1d), k2.unwrap_or(k2d), k3.unwrap_or(vec![0.5; 6]));
            c.friction = opt(d, "controller", "friction")?.unwrap_or(true);
            Box::new(c)
        }
        other => return Err(PyValueError::new_err(format!("controller: unknown kind '{other}'"))),
    })
}

/// An active mode from {kind: "compliance", kf_force, kf_moment, bandwidth_hz}
/// or {kind: "intention", gain, damping, bandwidth_hz}.
fn active_from(d: &Bound<'_, PyDict>) -> PyResult<core::reference::active::ActiveReference> {
    let w = "mode";
    let kind: String = get(d, w, "kind")?;
    let mode = match kind.as_str() {
        "compliance" => core::reference::active::Mode::Compliance {
            kf_force: get(d, w, "kf_force")?,
            kf_moment: get(d, w, "kf_moment")?,
        },
        "intention" => {
            core::reference::active::Mode::Intention { gain: get(d, w, "gain")?, damping: get(d, w, "damping")? }
        }
        other => {
            return Err(PyValueError::new_err(format!("mode: kind '{other}' must be 'compliance' or 'intention'")))
        }
    };
    Ok(core::reference::active::ActiveReference::new(mode, get(d, w, "bandwidth_hz")?))
}

/// A virtual patient from {waypoints, speed, hold, stiffness, damping, max_force, delay, precision, stop_time}.
fn patient_from(
    d: &Bound<'_, PyDict>,
    model: &Model,
    q0: &[f64],
    timing: &core::sim::Timing,
    seed: u64,
) -> PyResult<core::world::patient::VirtualPatient> {
    let w = "patient";
    let dt = 1.0 / timing.control_rate_hz;
    let pts: Vec<[f64; 3]> = get(d, w, "waypoints")?;
    let path = core::reference::trajectory::cartesian_path_positions(
        model,
        model.end_effector,
        q0,
        &pts,
        get(d, w, "speed")?,
        dt,
        get(d, w, "hold")?,
    )
    .map_err(to_py_err)?;
    let cfg = core::world::patient::PatientConfig {
        path,
        dt,
        stiffness: get(d, w, "stiffness")?,
        damping: get(d, w, "damping")?,
        max_force: get(d, w, "max_force")?,
        delay: get(d, w, "delay")?,
        precision: get(d, w, "precision")?,
        stop_time: get(d, w, "stop_time")?,
    };
    core::world::patient::VirtualPatient::new(cfg, dt, seed).map_err(to_py_err)
}

/// The velocity measurement a TDE controller pairs its commands with: the
/// trial's own, or a differenced one of cutoff `velocity_filter_hz` if given.
fn tde_velocity(d: &Bound<'_, PyDict>, trial: Velocity) -> PyResult<Velocity> {
    Ok(match opt::<f64>(d, "controller", "velocity_filter_hz")? {
        Some(cutoff_hz) => Velocity::Differenced { cutoff_hz },
        None => trial,
    })
}

/// Diagonal of the nominal mass matrix at q (default gain scaling).
fn inertia_diagonal(model: &Model, q: &[f64]) -> PyResult<Vec<f64>> {
    let mut data = Data::new(model);
    let m = core::multibody::dynamics::crba(model, &mut data, q).map_err(to_py_err)?;
    Ok((0..model.dof()).map(|i| m[(i, i)]).collect())
}

fn rows<'py>(py: Python<'py>, v: &[f64], width: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let steps = v.len().checked_div(width).unwrap_or(0);
    PyArray1::from_slice(py, v).reshape([steps, width])
}

/// Run one trial. `controller` is a dict {kind, kp, kd} for a core controller
/// or any object with `step(...)`.
#[pyfunction]
#[pyo3(signature = (robot, controller, task, subject, scenario, seed, mode = None, patient = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    controller: &Bound<'py, PyAny>,
    task: &Bound<'py, PyDict>,
    subject: Option<&Bound<'py, PyDict>>,
    scenario: &Bound<'py, PyDict>,
    seed: u64,
    mode: Option<&Bound<'py, PyDict>>,
    patient: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let model = robot.model.clone();
    let scen = scenario_from(scenario)?;
    let subj = subject.map(subject_from).transpose()?;
    let defaults = core::world::scenario::robot_defaults(&model).map_err(to_py_err)?;
    let control_rate = scen.control_rate_hz.unwrap_or(defaults.control_rate_hz);
    let task = task_from(task, &model, 1.0 / control_rate)?;
    task.validate(&model).map_err(to_py_err)?;
    let n = model.dof();
    let (mut q0, mut qd0, mut qdd0) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    task.sample(0.0, &mut q0, &mut qd0, &mut qdd0);
    let (mut plant, mut sensors, timing, ft) =
        core::world::scenario::build(&model, subj.as_ref(), &scen, &q0, &qd0, seed).map_err(to_py_err)?;
    let probes = core::sim::Probes { end_effector: model.end_effector, force_sensor: ft };
    let mut active = mode.map(active_from).transpose()?;
    let mut patient = patient.map(|p| patient_from(p, &model, &q0, &timing, seed)).transpose()?;
    let log = if let Ok(d) = controller.downcast::<PyDict>() {
        let filter = if scen.ideal_sensors { None } else { defaults.sensors.butterworth };
        let fv = if scen.ideal_sensors {
            Velocity::Exact
        } else {
            Velocity::Differenced { cutoff_hz: sensors.config().velocity_cutoff_hz }
        };
        let mut c = rust_controller(d, &model, timing.control_rate_hz, filter, fv, &q0)?;
        py.detach(|| {
            let inter = core::sim::Interaction { active: active.as_mut(), patient: patient.as_mut() };
            core::sim::run_with(&model, &mut plant, &mut sensors, &task, c.as_mut(), &timing, probes, inter)
        })
        .map_err(to_py_err)?
    } else {
        if !controller.hasattr("step")? {
            return Err(PyValueError::new_err(
                "controller: expected an exorehab controller or an object with a step(...) method",
            ));
        }
        let mut c = PythonController { obj: controller.clone().unbind(), robot: None, error: None };
        let inter = core::sim::Interaction { active: active.as_mut(), patient: patient.as_mut() };
        let r = core::sim::run_with(&model, &mut plant, &mut sensors, &task, &mut c, &timing, probes, inter);
        if let Some(e) = c.error.take() {
            return Err(e);
        }
        r.map_err(to_py_err)?
    };
    let out = PyDict::new(py);
    out.set_item("t", PyArray1::from_slice(py, &log.t))?;
    for (name, v, w) in [
        ("q", &log.q, n),
        ("qd", &log.qd, n),
        ("q_meas", &log.q_meas, n),
        ("qd_meas", &log.qd_meas, n),
        ("q_des", &log.q_des, n),
        ("qd_des", &log.qd_des, n),
        ("qdd_des", &log.qdd_des, n),
        ("tau", &log.tau, n),
        ("command", &log.command, n),
        ("x", &log.x, 3),
        ("wrench", &log.wrench, 6),
    ] {
        out.set_item(name, rows(py, v, w)?)?;
    }
    for (name, v, w) in [
        ("x_des", &log.x_des, 9),
        ("camera", &log.camera, 3),
        ("patient_force", &log.patient_force, 3),
        ("intended", &log.intended, 3),
    ] {
        if v.is_empty() {
            out.set_item(name, py.None())?;
        } else {
            out.set_item(name, rows(py, v, w)?)?;
        }
    }
    let names = PyList::new(py, &log.log_names)?;
    out.set_item("log_names", names)?;
    out.set_item("log", rows(py, &log.log, log.log_names.len().max(1))?)?;
    out.set_item("control_rate_hz", timing.control_rate_hz)?;
    out.set_item("plant_rate_hz", timing.plant_rate_hz)?;
    Ok(out)
}

/// The truth model a trial would simulate (for inspection and tests).
#[pyfunction]
#[pyo3(signature = (robot, subject, scenario, seed))]
pub(crate) fn truth_model(
    robot: &PyRobot,
    subject: Option<&Bound<'_, PyDict>>,
    scenario: &Bound<'_, PyDict>,
    seed: u64,
) -> PyResult<PyRobot> {
    let scen = scenario_from(scenario)?;
    let subj = subject.map(subject_from).transpose()?;
    let m = core::world::scenario::truth_model(&robot.model, subj.as_ref(), &scen, seed).map_err(to_py_err)?;
    Ok(PyRobot::new(m))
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

/// Per-robot simulation defaults (rates, actuator), for display and docs.
#[pyfunction]
pub(crate) fn robot_defaults<'py>(py: Python<'py>, robot: &PyRobot) -> PyResult<Bound<'py, PyDict>> {
    let d = core::world::scenario::robot_defaults(&robot.model).map_err(to_py_err)?;
    let out = PyDict::new(py);
    out.set_item("control_rate_hz", d.control_rate_hz)?;
    out.set_item("plant_rate_hz", d.plant_rate_hz)?;
    out.set_item("force_sensor", d.force_sensor)?;
    out.set_item("cable", d.cable.is_some())?;
    out.set_item("gravity_springs", !d.gravity_springs.is_empty())?;
    Ok(out)
}

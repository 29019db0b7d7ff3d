//! Bindings of the world (`exorehab_core::world`): scenario and subject
//! from their dicts, the truth model a trial would simulate, the robots' defaults.

use exorehab_core as core;
use exorehab_core::world::human::{Sex, Spasticity, Subject, Tremor, Voluntary};
use exorehab_core::world::plant::{Disturbance, Integrator};
use exorehab_core::world::scenario::{AddedMass, DisturbanceSpec, PlantParameters, Scenario, SensorModel};
use exorehab_core::FrameId;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{get, nullable, opt};
use crate::{to_py_err, PyRobot};

/// A subject from its dict.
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

/// A scenario from its dict: every field of `exorehab.scenario.Scenario`, by the same name, must be present.
pub(crate) fn scenario_from(d: &Bound<'_, PyDict>) -> PyResult<Scenario> {
    let w = "scenario";
    let mut s = Scenario {
        control_rate_hz: nullable(d, w, "control_rate_hz")?,
        plant_rate_hz: nullable(d, w, "plant_rate_hz")?,
        plant_integrator: nullable::<String>(d, w, "plant_integrator")?
            .map(|name| Integrator::from_name(&name))
            .transpose()
            .map_err(to_py_err)?,
        sensors: match get::<String>(d, w, "sensors")?.as_str() {
            "ideal" => SensorModel::Ideal,
            "realistic" => SensorModel::Realistic,
            other => {
                return Err(PyValueError::new_err(format!(
                    "scenario: sensors '{other}' must be 'realistic' or 'ideal'"
                )))
            }
        },
        delay: get(d, w, "delay")?,
        perturbation: get(d, w, "perturbation")?,
        payload_kg: get(d, w, "payload_kg")?,
        friction: get(d, w, "friction")?,
        end_stops: get(d, w, "end_stops")?,
        gravity_springs: nullable(d, w, "gravity_springs")?,
        drive_inertia: nullable(d, w, "drive_inertia")?,
        cable: nullable(d, w, "cable")?,
        actuator_lag_s: nullable(d, w, "actuator_lag_s")?,
        force_sensor: nullable(d, w, "force_sensor")?,
        camera: get(d, w, "camera")?,
        position_noise_rad: nullable(d, w, "position_noise_rad")?,
        locked_joints: get(d, w, "locked_joints")?,
        return_spring: nullable(d, w, "return_spring")?,
        ..Scenario::default()
    };
    let pd = get::<Bound<'_, PyDict>>(d, w, "plant")?;
    let pw = "scenario.plant";
    s.plant = PlantParameters {
        friction_scale: nullable(&pd, pw, "friction_scale")?,
        drive_inertia_scale: nullable(&pd, pw, "drive_inertia_scale")?,
        quantization_scale: nullable(&pd, pw, "quantization_scale")?,
        velocity_cutoff_hz: nullable(&pd, pw, "velocity_cutoff_hz")?,
        cable_stiffness_nm_rad: nullable(&pd, pw, "cable_stiffness_nm_rad")?,
        cable_backlash_rad: nullable(&pd, pw, "cable_backlash_rad")?,
        gravity_spring_fraction: nullable(&pd, pw, "gravity_spring_fraction")?,
        muscle_cable_friction: nullable(&pd, pw, "muscle_cable_friction")?,
        harmonic_drive_stiffness_scale: nullable(&pd, pw, "harmonic_drive_stiffness_scale")?,
        harmonic_drive_lost_motion_rad: nullable(&pd, pw, "harmonic_drive_lost_motion_rad")?,
        friction_time_constant_s: nullable(&pd, pw, "friction_time_constant_s")?,
    };
    for m in get::<Vec<Bound<'_, PyDict>>>(d, w, "added_masses")? {
        s.added_masses.push(AddedMass {
            link: get(&m, "added_masses", "link")?,
            mass_kg: get(&m, "added_masses", "mass_kg")?,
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

/// The plant's Runge–Kutta schemes: name → dynamics evaluations per step
/// (`world::plant::Integrator`, the one definition the scenario schema and
/// the convergence study read).
#[pyfunction]
pub(crate) fn plant_integrators(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let out = PyDict::new(py);
    for i in Integrator::ALL {
        out.set_item(i.name(), i.stages())?;
    }
    Ok(out)
}

/// Per-robot simulation defaults (rates, actuator), for display and docs.
#[pyfunction]
pub(crate) fn robot_defaults<'py>(py: Python<'py>, robot: &PyRobot) -> PyResult<Bound<'py, PyDict>> {
    let d = core::world::scenario::robot_defaults(&robot.model).map_err(to_py_err)?;
    let out = PyDict::new(py);
    out.set_item("control_rate_hz", d.control_rate_hz)?;
    out.set_item("plant_rate_hz", d.plant_rate_hz)?;
    out.set_item("plant_integrator", d.plant_integrator.name())?;
    out.set_item("friction_time_constant_s", d.friction_time_constant_s)?;
    out.set_item("force_sensor", d.force_sensor)?;
    out.set_item("cable", d.cable.is_some())?;
    out.set_item("gravity_springs", !d.gravity_springs.is_empty())?;
    Ok(out)
}

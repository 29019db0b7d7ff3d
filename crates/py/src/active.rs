//! Bindings of the active modes and the virtual patient: from their dicts.

use exorehab_core as core;
use exorehab_core::sim::PatientSpec;
use exorehab_core::world::patient::PatientManner;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::get;

/// An active mode from {kind: "compliance", kf_force, kf_moment, bandwidth_hz}
/// or {kind: "intention", gain, damping, bandwidth_hz}.
pub(crate) fn active_from(d: &Bound<'_, PyDict>) -> PyResult<core::reference::active::ActiveReference> {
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
pub(crate) fn patient_from(d: &Bound<'_, PyDict>) -> PyResult<PatientSpec> {
    let w = "patient";
    Ok(PatientSpec {
        waypoints: get(d, w, "waypoints")?,
        speed: get(d, w, "speed")?,
        hold: get(d, w, "hold")?,
        manner: PatientManner {
            stiffness: get(d, w, "stiffness")?,
            damping: get(d, w, "damping")?,
            max_force: get(d, w, "max_force")?,
            delay: get(d, w, "delay")?,
            precision: get(d, w, "precision")?,
            stop_time: get(d, w, "stop_time")?,
        },
    })
}

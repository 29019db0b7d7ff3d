//! Control and plant rates of a trial.

use crate::error::{Error, Result};

/// Control and plant rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Control rate (Hz).
    pub control_rate_hz: f64,
    /// Plant integration rate (Hz); must be an integer multiple of the control rate.
    pub plant_rate_hz: f64,
    /// Apply each command one control period late (computation delay).
    pub delay: bool,
}

impl Timing {
    /// Plant steps per control period; an error unless the plant rate is an
    /// integer multiple (≥ 1) of a positive control rate.
    pub fn substeps(&self) -> Result<usize> {
        let ratio = self.plant_rate_hz / self.control_rate_hz;
        let m = ratio.round();
        if !(self.control_rate_hz > 0.0 && self.control_rate_hz.is_finite()) {
            return Err(Error::argument("control_rate_hz", format!("{} must be > 0", self.control_rate_hz)));
        }
        if m < 1.0 || (ratio - m).abs() > 1e-9 * ratio {
            return Err(Error::argument(
                "plant_rate_hz",
                format!(
                    "{} Hz must be an integer multiple (≥ 1) of control_rate_hz {} Hz",
                    self.plant_rate_hz, self.control_rate_hz
                ),
            ));
        }
        Ok(m as usize)
    }

    /// The control period (s).
    pub fn control_dt(&self) -> f64 {
        1.0 / self.control_rate_hz
    }
}

//! PID per joint, `τ = K_p e + K_i ∫e + K_d ė_f`, e = q_d − q, with the
//! derivative of the error low-passed (first order, `derivative_cutoff_hz`)
//! and anti-windup by conditional integration: the integrator holds while
//! the output is saturated at the joint's effort limit in the direction the
//! error would push it further.

use super::{check_gains, ControlInput, Controller};
use crate::error::{Error, Result};
use crate::filters::{sat, FirstOrder};
use crate::multibody::data::Data;
use crate::multibody::model::Model;

pub struct Pid {
    pub kp: Vec<f64>,
    pub ki: Vec<f64>,
    pub kd: Vec<f64>,
    pub derivative_cutoff_hz: f64,
    integral: Vec<f64>,
    last_error: Vec<f64>,
    filters: Vec<FirstOrder>,
    started: bool,
}

impl Pid {
    pub fn new(kp: Vec<f64>, ki: Vec<f64>, kd: Vec<f64>, derivative_cutoff_hz: f64) -> Pid {
        Pid {
            kp,
            ki,
            kd,
            derivative_cutoff_hz,
            integral: Vec::new(),
            last_error: Vec::new(),
            filters: Vec::new(),
            started: false,
        }
    }
}

impl Controller for Pid {
    fn name(&self) -> &str {
        "PID"
    }

    fn reset(&mut self, model: &Model) -> Result<()> {
        let n = model.dof();
        check_gains("kp", &self.kp, n)?;
        check_gains("ki", &self.ki, n)?;
        check_gains("kd", &self.kd, n)?;
        if self.derivative_cutoff_hz.is_nan() || self.derivative_cutoff_hz <= 0.0 {
            return Err(Error::argument("derivative_cutoff_hz", format!("{} must be > 0", self.derivative_cutoff_hz)));
        }
        self.integral = vec![0.0; n];
        self.last_error = vec![0.0; n];
        self.filters.clear();
        self.started = false;
        Ok(())
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, _data: &mut Data, out: &mut [f64]) -> Result<()> {
        if !self.started {
            self.filters = (0..model.dof()).map(|_| FirstOrder::new(self.derivative_cutoff_hz, x.dt)).collect();
        }
        for (i, j) in model.joints.iter().enumerate() {
            let e = x.q_des[i] - x.q[i];
            let raw = if self.started { (e - self.last_error[i]) / x.dt } else { x.qd_des[i] - x.qd[i] };
            if !self.started {
                self.filters[i].reset(raw);
            }
            let de = self.filters[i].step(raw);
            self.last_error[i] = e;
            let unclamped = self.kp[i] * e + self.ki[i] * (self.integral[i] + e * x.dt) + self.kd[i] * de;
            let lim = j.limits.effort;
            let saturated = unclamped.abs() > lim && unclamped.signum() == e.signum();
            if !saturated {
                self.integral[i] += e * x.dt;
            }
            out[i] = sat(self.kp[i] * e + self.ki[i] * self.integral[i] + self.kd[i] * de, -lim, lim);
        }
        self.started = true;
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        (0..self.integral.len()).map(|i| format!("integral_{i}")).collect()
    }

    fn log(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.integral);
    }
}

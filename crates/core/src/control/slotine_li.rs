//! Slotine–Li adaptive control (J.-J. E. Slotine, W. Li, "On the adaptive
//! control of robot manipulators", Int. J. Robotics Research 6(3), 1987):
//!
//! - e = q − q_d, q̇_r = q̇_d − Λe, q̈_r = q̈_d − Λė, s = q̇ − q̇_r = ė + Λe;
//! - τ = Y_SL(q, q̇, q̇_r, q̈_r)·π̂ − K_D s, with Y_SL·π = M q̈_r + C q̇_r + G
//!   (`regressor::slotine_li_regressor`, C the Christoffel matrix);
//! - π̂̇ = −Γ Y_SLᵀ s, Γ = γ·I, π̂(0) = the nominal model's inertial
//!   parameters, integrated by explicit Euler at the control period after
//!   the command is computed.
//!
//! With V = ½sᵀM s + ½π̃ᵀΓ⁻¹π̃ (π̃ = π̂ − π) and Ṁ − 2C skew, the rigid plant
//! gives V̇ = −sᵀK_D s: s → 0, hence e → 0, whether or not π̂ → π.
//!
//! Outside the paper's law: reflected rotor inertia (armature) is not a link
//! parameter, so its nominal torque armature·q̈_r is added, not adapted.
//! Friction is not compensated, and there is no robustness modification
//! (σ-modification, dead zone): unmodelled torques and measurement noise
//! act as disturbances that K_D s rejects but that can also make π̂ drift.

use super::params::{Bounds, BuildContext, ParamDefault, ParamSpec, Params, Shape};
use super::registry::ControllerSpec;
use super::{check_gains, ControlContext, ControlInput, Controller, Needs};
use crate::error::{check_vector, Error, Result};
use crate::multibody::data::Data;
use crate::multibody::model::Model;
use crate::multibody::regressor::{descend_parameters, slotine_li_products};

/// Registry entry.
pub const SPEC: ControllerSpec = ControllerSpec {
    name: "SlotineLi",
    file: file!(),
    source: "document 002 ch. 4's conventional (stand-in for Khan et al. 2016): Slotine & Li 1987",
    summary: "adaptive control on the joint-torque regressor, τ = Y π̂ − K_D s, π̂̇ = −Γ Yᵀ s",
    params: &[
        ParamSpec {
            search: Some((2.0, 40.0)),
            meaning: "sliding-surface slope Λ (ABTDE's k1)",
            ..ParamSpec::new("lambda", "1/s", Shape::PerJoint, 15.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            default: ParamDefault::Rule { rule: "150α·M0_ii(q0) (ABTDE's k2 in torque units)", of: kd_default },
            meaning: "sliding gain K_D",
            ..ParamSpec::new("kd", "N·m·s/rad", Shape::PerJoint, 0.0, Bounds::at_least(0.0))
        },
        ParamSpec {
            search: Some((0.001, 0.2)),
            meaning: "adaptation rate γ (Γ = γ·I; 0 freezes π̂ at the nominal parameters)",
            ..ParamSpec::new("gamma", "", Shape::Scalar, 0.05, Bounds::at_least(0.0))
        },
        ParamSpec {
            meaning: "keep every body's mass estimate ≥ 0",
            ..ParamSpec::new("project_mass", "", Shape::Flag, 1.0, Bounds::within(0.0, 1.0))
        },
    ],
    needs: Needs::JOINTS,
    build,
};

fn kd_default(c: &BuildContext<'_>) -> Result<Vec<f64>> {
    let a = c.time_scale(); // 1/s in torque units: one power of the time scale
    Ok(c.inertia_diagonal()?.iter().map(|mi| 150.0 * a * mi).collect())
}

fn build(p: &Params, _: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    let mut c = SlotineLi::new(p.vector("lambda")?, p.vector("kd")?, p.scalar("gamma")?);
    c.project_mass = p.flag("project_mass")?;
    Ok(Box::new(c))
}

/// Slotine–Li adaptive control (module docs).
pub struct SlotineLi {
    /// Λ, per joint, 1/s.
    pub lambda: Vec<f64>,
    /// K_D, per joint, N·m·s/rad.
    pub kd: Vec<f64>,
    /// Adaptation rate γ (Γ = γ·I); 0 freezes π̂ at the nominal parameters.
    pub gamma: f64,
    /// Clamp every body's mass estimate π̂[10·i] at ≥ 0 after each update (on
    /// by default). A negative mass is no body at all, and τ = Y π̂ built on it
    /// is no arm's torque (its gravity term pulls the wrong way). The clamp is
    /// the Euclidean projection onto {m ≥ 0}, a convex set holding the true
    /// parameters, so with Γ = γ·I it never increases ‖π̂ − π‖ and V's
    /// decrease survives. It does not make π̂ fully physical (first moments
    /// and inertias are left alone).
    pub project_mass: bool,
    pi0: Vec<f64>,
    pi: Vec<f64>,
    /// Y_SLᵀ·s of the last step (the adaptation's direction).
    grad: Vec<f64>,
    qd_r: Vec<f64>,
    qdd_r: Vec<f64>,
    s: Vec<f64>,
}

impl SlotineLi {
    /// The law with Λ and K_D per joint and the adaptation rate γ (mass projection on).
    pub fn new(lambda: Vec<f64>, kd: Vec<f64>, gamma: f64) -> SlotineLi {
        SlotineLi {
            lambda,
            kd,
            gamma,
            project_mass: true,
            pi0: Vec::new(),
            pi: Vec::new(),
            grad: Vec::new(),
            qd_r: Vec::new(),
            qdd_r: Vec::new(),
            s: Vec::new(),
        }
    }

    /// The current parameter estimate π̂ (10 per body, `Model::inertial_parameters` order).
    pub fn estimate(&self) -> &[f64] {
        &self.pi
    }
}

impl Controller for SlotineLi {
    fn name(&self) -> &str {
        SPEC.name
    }

    fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
        let (model, n) = (ctx.model, ctx.model.dof());
        check_gains("lambda", &self.lambda, n)?;
        check_gains("kd", &self.kd, n)?;
        if !(self.gamma.is_finite() && self.gamma >= 0.0) {
            return Err(Error::argument("gamma", format!("{} must be finite and ≥ 0", self.gamma)));
        }
        self.pi0 = model.inertial_parameters();
        self.pi = self.pi0.clone();
        self.grad = vec![0.0; 10 * n];
        self.qd_r = vec![0.0; n];
        self.qdd_r = vec![0.0; n];
        self.s = vec![0.0; n];
        Ok(())
    }

    fn reset(&mut self) {
        self.pi.copy_from_slice(&self.pi0);
        for v in [&mut self.qd_r, &mut self.qdd_r, &mut self.s] {
            v.fill(0.0);
        }
    }

    fn step(&mut self, x: &ControlInput<'_>, model: &Model, data: &mut Data, out: &mut [f64]) -> Result<()> {
        let n = model.dof();
        if self.s.len() != n {
            return Err(Error::argument("model", format!("controller was reset for {} joints, not {n}", self.s.len())));
        }
        for (name, v) in [("q", x.q), ("qd", x.qd), ("q_des", x.q_des), ("qd_des", x.qd_des), ("qdd_des", x.qdd_des)] {
            check_vector(name, v, n)?;
        }
        if out.len() != n {
            return Err(Error::argument("out", format!("expected {n} values, got {}", out.len())));
        }
        if !(x.dt.is_finite() && x.dt > 0.0) {
            return Err(Error::argument("dt", format!("{} must be finite and > 0", x.dt)));
        }
        for i in 0..n {
            let (e, de) = (x.q[i] - x.q_des[i], x.qd[i] - x.qd_des[i]);
            self.qd_r[i] = x.qd_des[i] - self.lambda[i] * e;
            self.qdd_r[i] = x.qdd_des[i] - self.lambda[i] * de;
            self.s[i] = de + self.lambda[i] * e;
        }
        for i in 0..n {
            out[i] = model.joints[i].drive.armature * self.qdd_r[i] - self.kd[i] * self.s[i];
        }
        // out += Y_SL·π̂ and grad = Y_SLᵀ·s, both from π̂ before the adaptation.
        slotine_li_products(model, data, x.q, x.qd, &self.qd_r, &self.qdd_r, &self.pi, &self.s, out, &mut self.grad)?;
        if self.gamma > 0.0 {
            descend_parameters(&self.grad, self.gamma * x.dt, self.project_mass, &mut self.pi);
        }
        Ok(())
    }

    fn log_names(&self) -> Vec<String> {
        let mut v = vec!["pi_norm".to_string()];
        v.extend((0..self.s.len()).map(|i| format!("s_{i}")));
        v
    }

    fn log(&self, out: &mut [f64]) {
        out[0] = self.pi.iter().zip(&self.pi0).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        out[1..1 + self.s.len()].copy_from_slice(&self.s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multibody::dynamics::{aba, crba};
    use crate::multibody::spatial::Inertia;
    use std::f64::consts::PI;

    const DT: f64 = 1e-3;

    /// q_d = mid-range + 0.2 sin(2π f_i t) with a different f_i per joint, so
    /// the regressor is excited in many directions (the estimate only
    /// converges along excited ones).
    fn reference(model: &Model, t: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        for (i, j) in model.joints.iter().enumerate() {
            let mid = if j.limits.lower.is_finite() { 0.5 * (j.limits.lower + j.limits.upper) } else { 0.0 };
            let w = 2.0 * PI * (0.3 + 0.13 * i as f64);
            q[i] = mid + 0.2 * (w * t).sin();
            qd[i] = 0.2 * w * (w * t).cos();
            qdd[i] = -0.2 * w * w * (w * t).sin();
        }
    }

    /// Gains for a 10 rad/s error pole (Λ) and a 20/s sliding-variable pole (K_D ≈ 20·M_ii).
    fn controller(model: &Model, gamma: f64) -> SlotineLi {
        let n = model.dof();
        let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        reference(model, 0.0, &mut q, &mut qd, &mut qdd);
        let m = crba(model, &mut Data::new(model), &q).unwrap().clone();
        SlotineLi::new(vec![10.0; n], (0..n).map(|i| 20.0 * m[(i, i)]).collect(), gamma)
    }

    /// Per control sample: ‖e‖ and V = ½sᵀM s + ‖π̂ − π‖²/(2γ) with the plant's M and π.
    struct Run {
        err: Vec<f64>,
        v: Vec<f64>,
        dissipated: Vec<f64>,
    }

    impl Run {
        /// V = ½sᵀMs + ‖π̃‖²/(2γ) does not rise above V(0) and what it loses
        /// is ∫sᵀK_D s dt, both up to the sampling of the law, which the
        /// continuous-time proof ignores (0.7–3.4 % here at 1 kHz, four
        /// times less at 4 kHz). This checks Y_SL, the signs and the update
        /// together: a wrong C or a sign error breaks the balance.
        fn assert_lyapunov(&self, name: &str) {
            let (v0, v_end) = (self.v[0], *self.v.last().unwrap());
            let lost = *self.dissipated.last().unwrap();
            assert!(self.v.iter().all(|v| v.is_finite() && *v <= v0 * (1.0 + 1e-4)), "{name}: V rose above {v0:.3e}");
            assert!(
                ((v0 - v_end) - lost).abs() < 0.05 * lost,
                "{name}: V lost {:.4e}, ∫sᵀK_D s dt = {lost:.4e}",
                v0 - v_end
            );
        }

        fn rms(&self, from: f64, to: f64) -> f64 {
            let w = &self.err[(from / DT) as usize..(to / DT) as usize];
            (w.iter().map(|e| e * e).sum::<f64>() / w.len() as f64).sqrt()
        }
    }

    /// A rigid, frictionless plant (ABA, RK4 at 2 kHz) under the controller
    /// at 1 kHz with zero-order hold, starting `offset` rad off the reference.
    fn simulate(plant: &Model, nominal: &Model, ctl: &mut SlotineLi, seconds: f64, offset: f64) -> Run {
        let n = nominal.dof();
        let (mut pd, mut md, mut nd) = (Data::new(plant), Data::new(plant), Data::new(nominal));
        let (mut qr, mut qdr, mut qddr) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        reference(nominal, 0.0, &mut qr, &mut qdr, &mut qddr);
        let mut q: Vec<f64> = qr.iter().map(|v| v + offset).collect();
        let mut qd = qdr.clone();
        let mut tau = vec![0.0; n];
        let truth = plant.inertial_parameters();
        crate::control::standalone(ctl, nominal, DT).unwrap();
        let mut run = Run { err: Vec::new(), v: Vec::new(), dissipated: Vec::new() };
        let mut dissipated = 0.0;
        let mut f =
            |q: &[f64], qd: &[f64], tau: &[f64]| aba(plant, &mut pd, q, qd, tau, &[]).unwrap().as_slice().to_vec();
        for k in 0..(seconds / DT) as usize {
            reference(nominal, k as f64 * DT, &mut qr, &mut qdr, &mut qddr);
            let s: Vec<f64> = (0..n).map(|i| qd[i] - qdr[i] + ctl.lambda[i] * (q[i] - qr[i])).collect();
            let m = crba(plant, &mut md, &q).unwrap().clone();
            let ms = &m * nalgebra::DVector::from_column_slice(&s);
            let mut v = 0.5 * s.iter().zip(ms.iter()).map(|(a, b)| a * b).sum::<f64>();
            if ctl.gamma > 0.0 {
                v += ctl.estimate().iter().zip(&truth).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / (2.0 * ctl.gamma);
            }
            run.v.push(v);
            run.dissipated.push(dissipated);
            dissipated += DT * (0..n).map(|i| ctl.kd[i] * s[i] * s[i]).sum::<f64>();
            run.err.push(q.iter().zip(&qr).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt());
            let x = ControlInput {
                t: k as f64 * DT,
                dt: DT,
                q: &q,
                qd: &qd,
                q_des: &qr,
                qd_des: &qdr,
                qdd_des: &qddr,
                wrench: None,
                cuff: None,
                camera: None,
                x_des: None,
            };
            ctl.step(&x, nominal, &mut nd, &mut tau).unwrap();
            for _ in 0..2 {
                let h = DT / 2.0;
                let shift = |a: &[f64], b: &[f64], c: f64| a.iter().zip(b).map(|(a, b)| a + c * b).collect::<Vec<_>>();
                let (k1q, k1v) = (qd.clone(), f(&q, &qd, &tau));
                let (q2, v2) = (shift(&q, &k1q, h / 2.0), shift(&qd, &k1v, h / 2.0));
                let (k2q, k2v) = (v2.clone(), f(&q2, &v2, &tau));
                let (q3, v3) = (shift(&q, &k2q, h / 2.0), shift(&qd, &k2v, h / 2.0));
                let (k3q, k3v) = (v3.clone(), f(&q3, &v3, &tau));
                let (q4, v4) = (shift(&q, &k3q, h), shift(&qd, &k3v, h));
                let (k4q, k4v) = (v4.clone(), f(&q4, &v4, &tau));
                for i in 0..n {
                    q[i] += h / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
                    qd[i] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
                }
            }
        }
        run
    }

    /// The nominal model with every body 30 % heavier (same shape: all ten parameters × 1.3).
    fn heavier(model: &Model) -> Model {
        let mut m = model.clone();
        for j in &mut m.joints {
            j.body = Inertia::from_parameters(&j.body.to_parameters().map(|p| 1.3 * p));
        }
        m
    }

    #[test]
    fn tracks_a_sinusoid_on_the_exact_model() {
        for model in
            [crate::multibody::robots::pam4(), crate::multibody::robots::nuaa7(), crate::multibody::robots::ets_marse()]
        {
            let mut ctl = controller(&model, 0.1);
            let run = simulate(&model, &model, &mut ctl, 5.0, 0.05);
            let (first, last) = (run.rms(0.0, 1.0), run.rms(4.0, 5.0));
            // Not down to the γ = 0 floor (≈ 6e-4 rad rms on nuaa7, from the
            // sampling): the transient pushes π̂ off the exact values and the
            // scalar Γ brings it back slowly. Last/first measured: nuaa7 1/7,
            // ets_marse 1/12, pam4 1/31.
            assert!(
                last < 0.2 * first,
                "{}: rms error {first:.3e} in the first second, {last:.3e} in the last",
                model.name
            );
            run.assert_lyapunov(&model.name);
        }
    }

    #[test]
    fn adaptation_beats_the_frozen_law_on_a_heavier_plant() {
        for model in
            [crate::multibody::robots::pam4(), crate::multibody::robots::nuaa7(), crate::multibody::robots::ets_marse()]
        {
            let plant = heavier(&model);
            let (mut adaptive, mut frozen) = (controller(&model, 0.1), controller(&model, 0.0));
            let a = simulate(&plant, &model, &mut adaptive, 10.0, 0.0);
            let b = simulate(&plant, &model, &mut frozen, 10.0, 0.0);
            let (ra, rb) = (a.rms(8.0, 10.0), b.rms(8.0, 10.0));
            assert!(ra < 0.2 * rb, "{}: adaptive rms {ra:.3e} vs frozen {rb:.3e}", model.name);
            a.assert_lyapunov(&model.name);
        }
    }

    #[test]
    fn bad_parameters_are_errors() {
        let model = crate::multibody::robots::pam4();
        let ok = SlotineLi::new(vec![5.0; 4], vec![1.0; 4], 0.1);
        let cases = [
            SlotineLi::new(vec![5.0; 3], vec![1.0; 4], 0.1),
            SlotineLi::new(vec![5.0; 4], vec![1.0; 5], 0.1),
            SlotineLi::new(vec![5.0, -1.0, 5.0, 5.0], vec![1.0; 4], 0.1),
            SlotineLi::new(vec![5.0; 4], vec![1.0, 1.0, f64::NAN, 1.0], 0.1),
            SlotineLi::new(vec![5.0; 4], vec![1.0; 4], f64::NAN),
            SlotineLi::new(vec![5.0; 4], vec![1.0; 4], -0.1),
            SlotineLi::new(vec![5.0; 4], vec![1.0; 4], f64::INFINITY),
        ];
        for mut c in cases {
            assert!(
                matches!(crate::control::standalone(&mut c, &model, 1e-3), Err(Error::Argument { .. })),
                "λ {:?} K_D {:?} γ {}",
                c.lambda,
                c.kd,
                c.gamma
            );
        }
        // A controller reset for another robot, or short inputs, are refused at step.
        let mut c = ok;
        crate::control::standalone(&mut c, &model, 1e-3).unwrap();
        let other = crate::multibody::robots::nuaa7();
        let mut d = Data::new(&other);
        let z = [0.0; 7];
        let mut out = [0.0; 7];
        let x = ControlInput {
            t: 0.0,
            dt: DT,
            q: &z,
            qd: &z,
            q_des: &z,
            qd_des: &z,
            qdd_des: &z,
            wrench: None,
            cuff: None,
            camera: None,
            x_des: None,
        };
        assert!(c.step(&x, &other, &mut d, &mut out).is_err());
        let mut d = Data::new(&model);
        let z4 = [0.0; 4];
        let x = ControlInput { q: &z4, qd: &z4, q_des: &z4, qd_des: &z4, qdd_des: &z, ..x };
        assert!(c.step(&x, &model, &mut d, &mut out[..4]).is_err());
        let x = ControlInput { qdd_des: &z4, dt: f64::NAN, ..x };
        assert!(c.step(&x, &model, &mut d, &mut out[..4]).is_err());
        let x = ControlInput { dt: DT, ..x };
        assert!(c.step(&x, &model, &mut d, &mut out[..4]).is_ok());
    }

    #[test]
    fn logs_name_every_value_and_start_at_the_nominal_parameters() {
        let model = crate::multibody::robots::pam4();
        let mut c = SlotineLi::new(vec![5.0; 4], vec![1.0; 4], 0.1);
        crate::control::standalone(&mut c, &model, 1e-3).unwrap();
        let names = c.log_names();
        assert_eq!(names, ["pi_norm", "s_0", "s_1", "s_2", "s_3"]);
        assert_eq!(c.estimate(), model.inertial_parameters().as_slice());
        let mut out = vec![1.0; names.len()];
        c.log(&mut out);
        assert!(out.iter().all(|v| *v == 0.0));
    }
}

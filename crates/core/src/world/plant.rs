//! The truth plant: robot + subject + payloads with the non-idealities of
//! real hardware, integrated with fixed-step RK4. Controllers never see it;
//! they get the nominal model only.
//!
//! Torque path per joint: command (held between control samples) →
//! saturation to the feasible set → actuator lag (first order, integrated
//! exactly, so the output stays inside the saturation bounds) → optional
//! compliant transmission (Bowden cable or harmonic drive: motor inertia,
//! compliance, backlash or lost motion, sheath friction) →
//! joint, where friction, end stops, gravity springs and the subject's own
//! torques add up and forward dynamics (ABA) with the external wrenches gives q̈.

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::filters::{sat, smooth_sign};
use crate::multibody::data::Data;
use crate::multibody::dynamics::{aba_with_diagonal, gravity};
use crate::multibody::kinematics::{forward_kinematics, frame_placement, ExternalWrench};
use crate::multibody::model::{FrameId, Model};
use crate::world::actuator::PamMuscle;
use crate::world::human::{CuffSite, HumanTorques, SegmentLoad};

/// How commands become joint torques.
#[derive(Clone, Debug, PartialEq)]
pub enum Actuator {
    /// Motor and current loop: torque command saturated to ±effort limit,
    /// first-order lag with time constant `lag` (s).
    Motor {
        /// Time constant of the torque lag, s.
        lag: f64,
    },
    /// One pneumatic muscle per joint (document 001): command u in bar,
    /// saturated to [0, u_max], pressure lag `lag` (s), τ = f(θ)·P.
    /// `cable_friction` μ: the cable's friction on its pulleys is
    /// μ·|τ_muscle| against the motion (tension-dependent, so the up and down
    /// strokes differ: hysteresis); `return_spring` (joint, N·m/rad) pulls
    /// that joint back to 0 (document 001 says J3 needs one).
    Pam {
        /// One muscle per joint, in joint order.
        muscles: Vec<PamMuscle>,
        /// Time constant of the pressure lag, s.
        lag: f64,
        /// Friction coefficient μ of the cable on its pulleys (dimensionless).
        cable_friction: f64,
        /// (joint index, stiffness in N·m/rad) of a spring pulling that joint back to 0.
        return_spring: Option<(usize, f64)>,
    },
}

impl Actuator {
    /// The actuator's own lag (s): the torque's or the pressure's time constant.
    pub fn lag(&self) -> f64 {
        match self {
            Actuator::Motor { lag } | Actuator::Pam { lag, .. } => *lag,
        }
    }
}

/// A compliant transmission between motor and joint: document 000's Bowden
/// cables, or ETS-MARSE's harmonic drives when they are made compliant
/// (`plant.harmonic_drive_stiffness_scale`). The motor side (rotor, reducer
/// input) has its own inertia and state; a torsional spring–damper with lost
/// motion couples it to the link.
#[derive(Clone, Debug, PartialEq)]
pub struct Cable {
    /// Indices of the joints driven through it.
    pub joints: Vec<usize>,
    /// Stiffness, N·m/rad at the joint, one per entry of `joints`.
    pub stiffness: Vec<f64>,
    /// Damping, N·m·s/rad at the joint.
    pub damping: f64,
    /// Total backlash or lost motion (rad).
    pub backlash: f64,
    /// Reflected motor + reducer inertia (kg·m²), one per entry of `joints`.
    pub motor_inertia: Vec<f64>,
    /// Coulomb sheath friction on the motor side, N·m.
    pub coulomb: f64,
    /// Viscous sheath friction on the motor side, N·m·s/rad.
    pub viscous: f64,
    /// The position sensors read the motor side (ETS-MARSE's Hall sensors
    /// count motor turns), else the link (NUAA-7's joint potentiometers).
    pub motor_side_sensors: bool,
}

/// An external wrench over time, acting at a frame (base-frame axes).
#[derive(Clone, Debug, PartialEq)]
pub enum Disturbance {
    /// Half-sine pulse of peak `wrench` over [time, time + duration].
    Impulse {
        /// Frame at whose origin the wrench acts.
        frame: FrameId,
        /// Start of the pulse, s.
        time: f64,
        /// Length of the pulse, s.
        duration: f64,
        /// Peak wrench `[force; torque]`, N and N·m, base axes.
        wrench: [f64; 6],
    },
    /// Constant `wrench` over [start, end).
    Constant {
        /// Frame at whose origin the wrench acts.
        frame: FrameId,
        /// Time it starts, s.
        start: f64,
        /// Time it ends, s.
        end: f64,
        /// Wrench `[force; torque]`, N and N·m, base axes.
        wrench: [f64; 6],
    },
    /// `amplitude`·sin(2π f (t − start)) over [start, end).
    Sine {
        /// Frame at whose origin the wrench acts.
        frame: FrameId,
        /// Time it starts, s.
        start: f64,
        /// Time it ends, s.
        end: f64,
        /// Amplitude wrench `[force; torque]`, N and N·m, base axes.
        amplitude: [f64; 6],
        /// Frequency f, Hz.
        frequency: f64,
    },
}

impl Disturbance {
    /// Frame at whose origin the wrench acts.
    pub fn frame(&self) -> FrameId {
        match self {
            Disturbance::Impulse { frame, .. }
            | Disturbance::Constant { frame, .. }
            | Disturbance::Sine { frame, .. } => *frame,
        }
    }

    /// The wrench at time t.
    pub fn at(&self, t: f64) -> [f64; 6] {
        let scale = |w: &[f64; 6], s: f64| w.map(|x| x * s);
        match self {
            Disturbance::Impulse { time, duration, wrench, .. } => {
                if t >= *time && t <= time + duration && *duration > 0.0 {
                    scale(wrench, (std::f64::consts::PI * (t - time) / duration).sin())
                } else {
                    [0.0; 6]
                }
            }
            Disturbance::Constant { start, end, wrench, .. } => {
                if t >= *start && t < *end {
                    *wrench
                } else {
                    [0.0; 6]
                }
            }
            Disturbance::Sine { start, end, amplitude, frequency, .. } => {
                if t >= *start && t < *end {
                    scale(amplitude, (2.0 * std::f64::consts::PI * frequency * (t - start)).sin())
                } else {
                    [0.0; 6]
                }
            }
        }
    }
}

/// Everything about the plant that is not the rigid-body model.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantConfig {
    /// Joint friction from the model's drive parameters (Coulomb, viscous, Stribeck).
    pub friction: bool,
    /// End-stop spring stiffness beyond the joint limits, N·m/rad; 0 = no end stops.
    pub end_stop_stiffness: f64,
    /// End-stop damping beyond the joint limits, N·m·s/rad.
    pub end_stop_damping: f64,
    /// Passive gravity-balance springs: (joint, fraction of the nominal
    /// robot's gravity torque they cancel), an ideal zero-free-length spring
    /// mechanism (document 000's "passive spring gravity balance").
    pub gravity_springs: Vec<(usize, f64)>,
    /// Bowden-cable transmission, if any.
    pub cable: Option<Cable>,
    /// How commands become joint torques.
    pub actuator: Actuator,
    /// External wrenches over time.
    pub disturbances: Vec<Disturbance>,
    /// Joints whose drives run in position mode (document 000: "the other
    /// joints ... set to run in position control mode"): (joint, held angle).
    /// Their torque is the drive's stiff PD, `LOCK_STIFFNESS (q_hold − q) −
    /// LOCK_DAMPING q̇`, within the effort limit; the controller's command for
    /// them is ignored.
    pub locked: Vec<(usize, f64)>,
    /// The subject's segments that F/T sensors read (document 000's cuffs):
    /// their weight reaches the robot through the sensor, so the sensor reads
    /// it (`Plant::sensed_wrench`). The dynamics are unchanged: the segments
    /// are part of the truth model's links either way.
    pub segment_loads: Vec<SegmentLoad>,
    /// The explicit Runge–Kutta scheme of each plant step.
    pub integrator: Integrator,
}

/// The plant's explicit Runge–Kutta scheme (`Plant::step`), chosen per robot
/// by the convergence study (`exorehab perf convergence`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Integrator {
    /// Classical fourth-order Runge–Kutta: four dynamics evaluations per
    /// step, stable on the real axis to λh = 2.79.
    #[default]
    Rk4,
    /// Ralston's third-order Runge–Kutta (the three-stage, third-order
    /// scheme of least truncation-error bound; Ralston 1962): three
    /// evaluations per step, stable on the real axis to λh = 2.51 and on the
    /// imaginary axis to |λh| = √3 (the midpoint rule's region holds no part
    /// of the imaginary axis: an undamped oscillation grows under it).
    Rk3,
    /// The explicit midpoint rule, second order: two evaluations per step,
    /// stable on the real axis to λh = 2.
    Midpoint,
    /// Semi-implicit (symplectic) Euler, MuJoCo's default: one evaluation
    /// per step, the velocities first (v ← v + h·v̇), then the positions
    /// from the new velocities (q ← q + h·v), cable motors included. First
    /// order, but an undamped oscillation neither grows nor decays under it
    /// up to ωh = 2 (it is symplectic), where the explicit Runge–Kutta
    /// schemes of order ≤ 2 add energy; a damped mode is stable to λh = 2.
    SemiImplicitEuler,
}

impl Integrator {
    /// Every scheme, by [`Integrator::name`].
    pub const ALL: [Integrator; 4] =
        [Integrator::Rk4, Integrator::Rk3, Integrator::Midpoint, Integrator::SemiImplicitEuler];

    /// The name scenario files use.
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Rk4 => "rk4",
            Integrator::Rk3 => "rk3",
            Integrator::Midpoint => "midpoint",
            Integrator::SemiImplicitEuler => "semi_implicit_euler",
        }
    }

    /// Dynamics evaluations per step (the cost the convergence study weighs).
    pub fn stages(self) -> usize {
        match self {
            Integrator::Rk4 => 4,
            Integrator::Rk3 => 3,
            Integrator::Midpoint => 2,
            Integrator::SemiImplicitEuler => 1,
        }
    }

    /// From its name; an error lists the names.
    pub fn from_name(name: &str) -> Result<Integrator> {
        Integrator::ALL.into_iter().find(|i| i.name() == name).ok_or_else(|| {
            let names: Vec<&str> = Integrator::ALL.iter().map(|i| i.name()).collect();
            Error::argument("plant_integrator", format!("'{name}' is not one of {}", names.join(", ")))
        })
    }
}

/// Position-mode drive stiffness of locked joints, N·m/rad (ASSUMED: stiff
/// against the links' inertia and friction, overdamped, RK4-stable at the plant step).
pub const LOCK_STIFFNESS: f64 = 500.0;
/// Position-mode drive damping of locked joints, N·m·s/rad (ASSUMED, see [`LOCK_STIFFNESS`]).
pub const LOCK_DAMPING: f64 = 5.0;

/// The plant's state and workspace.
pub struct Plant {
    /// The truth model (robot + subject + payloads, perturbed).
    pub model: Model,
    data: Data,
    nominal: Option<(Model, Data)>,
    /// The subject's joint torques, if a subject wears the robot.
    pub human: Option<HumanTorques>,
    /// Non-idealities, actuator and disturbances.
    pub config: PlantConfig,
    n: usize,
    cable_of: Vec<Option<usize>>,
    eps: Vec<f64>,
    /// Simulation time, s.
    pub t: f64,
    /// State: joint positions (rad), joint velocities (rad/s), then the cables'
    /// motor-side angles (rad) and velocities (rad/s), in joint units.
    pub y: Vec<f64>,
    /// Actuator output state per joint: torque (N·m) or pressure (bar).
    pub act: Vec<f64>,
    /// Held, saturated command per joint.
    pub cmd: Vec<f64>,
    k: [Vec<f64>; 4],
    ytmp: Vec<f64>,
    tau: Vec<f64>,
    /// Stiffness and damping of the engaged end stops at this stage, and the
    /// diagonal h·b + h²·k they add to the mass matrix (linearly implicit).
    k_loc: Vec<f64>,
    b_loc: Vec<f64>,
    implicit: Vec<f64>,
    /// The step being taken, s.
    h: f64,
    ext: Vec<ExternalWrench>,
    /// A wrench someone applies (a virtual patient), base axes, held between
    /// `set_interaction` calls: (frame, wrench).
    interaction: Option<(FrameId, [f64; 6])>,
}

impl Plant {
    /// `model` is the truth model (robot + subject + payloads, perturbed);
    /// `nominal` is needed for gravity springs; `friction_time_constant` (s)
    /// sets the smoothing of Coulomb friction about zero velocity.
    pub fn new(
        model: Model,
        nominal: Option<Model>,
        human: Option<HumanTorques>,
        config: PlantConfig,
        q0: &[f64],
        qd0: &[f64],
        friction_time_constant: f64,
    ) -> Result<Plant> {
        let n = model.dof();
        crate::error::check_vector("q0", q0, n)?;
        crate::error::check_vector("qd0", qd0, n)?;
        if let Actuator::Pam { muscles, .. } = &config.actuator {
            if muscles.len() != n {
                return Err(Error::argument("actuator", format!("{} muscles for {n} joints", muscles.len())));
            }
        }
        let mut cable_of = vec![None; n];
        let c = config.cable.as_ref().map_or(0, |c| c.joints.len());
        if let Some(cable) = &config.cable {
            if cable.stiffness.len() != cable.joints.len() || cable.motor_inertia.len() != cable.joints.len() {
                return Err(Error::argument("cable", "one stiffness and one motor inertia per driven joint"));
            }
            for (k, &j) in cable.joints.iter().enumerate() {
                if j >= n {
                    return Err(Error::argument("cable", format!("joint index {j} out of range")));
                }
                if !(cable.stiffness[k] > 0.0 && cable.motor_inertia[k] > 0.0) {
                    return Err(Error::argument(
                        "cable",
                        format!("joint {j}: stiffness and motor inertia must be > 0"),
                    ));
                }
                cable_of[j] = Some(k);
            }
        }
        let mut data = Data::new(&model);
        // Coulomb friction is smoothed by tanh(q̇/ε): ε is chosen so that the
        // friction's linearised time constant M_ii·ε/F_c is the given one
        // (twice the plant step it was first tied to: RK4 stays stable at
        // that step and at any finer one), and never below 1 mrad/s. It does
        // not follow the plant step, so a finer step integrates the same law.
        let m = crate::multibody::dynamics::crba(&model, &mut data, q0)?.clone();
        let eps = (0..n)
            .map(|i| {
                let fc = model.joints[i].drive.friction.coulomb.max(model.joints[i].drive.friction.stribeck_torque);
                (fc * friction_time_constant / m[(i, i)].max(1e-9)).max(1e-3)
            })
            .collect();
        let mut y = vec![0.0; 2 * n + 2 * c];
        y[..n].copy_from_slice(q0);
        y[n..2 * n].copy_from_slice(qd0);
        if let Some(cable) = &config.cable {
            for (k, &j) in cable.joints.iter().enumerate() {
                y[2 * n + k] = q0[j];
                y[2 * n + c + k] = qd0[j];
            }
        }
        let nominal = nominal.map(|m| {
            let d = Data::new(&m);
            (m, d)
        });
        let len = y.len();
        Ok(Plant {
            ext: Vec::with_capacity(config.disturbances.len() + 1),
            interaction: None,
            model,
            data,
            nominal,
            human,
            config,
            n,
            cable_of,
            eps,
            t: 0.0,
            y,
            act: vec![0.0; n],
            cmd: vec![0.0; n],
            k: [vec![0.0; len], vec![0.0; len], vec![0.0; len], vec![0.0; len]],
            ytmp: vec![0.0; len],
            tau: vec![0.0; n],
            k_loc: vec![0.0; n],
            b_loc: vec![0.0; n],
            implicit: vec![0.0; n],
            h: 0.0,
        })
    }

    /// Joint positions, rad.
    pub fn q(&self) -> &[f64] {
        &self.y[..self.n]
    }

    /// Joint velocities, rad/s.
    pub fn qd(&self) -> &[f64] {
        &self.y[self.n..2 * self.n]
    }

    /// The angle and velocity the position sensors see, per joint, into
    /// `q`, `qd`: the link's, or the motor side's (in joint units) on joints
    /// whose transmission has motor-side sensors.
    pub fn sensed_state(&self, q: &mut [f64], qd: &mut [f64]) {
        let n = self.n;
        q.copy_from_slice(&self.y[..n]);
        qd.copy_from_slice(&self.y[n..2 * n]);
        if let Some(cable) = self.config.cable.as_ref().filter(|c| c.motor_side_sensors) {
            let c = cable.joints.len();
            for (k, &j) in cable.joints.iter().enumerate() {
                q[j] = self.y[2 * n + k];
                qd[j] = self.y[2 * n + c + k];
            }
        }
    }

    /// Hold a new command (saturated to the feasible set here, the one place it is).
    pub fn set_command(&mut self, command: &[f64]) {
        match &self.config.actuator {
            Actuator::Motor { .. } => {
                for (i, j) in self.model.joints.iter().enumerate() {
                    self.cmd[i] = sat(command[i], -j.limits.effort, j.limits.effort);
                }
            }
            Actuator::Pam { muscles, .. } => {
                for i in 0..self.n {
                    self.cmd[i] = muscles[i].saturate(command[i]);
                }
            }
        }
    }

    /// Start the actuators at the held command (as if the robot had been holding
    /// the start posture) and pre-tension the transmissions accordingly. The
    /// side the position sensors read stays where it was measured: with
    /// link-side sensors the motor side winds up by τ/k + slack; with
    /// motor-side sensors (harmonic drives) the link hangs back by as much, so
    /// the first reading and the second agree (a step between them would be a
    /// velocity spike of wind-up/period in every differentiated velocity).
    pub fn settle_actuators(&mut self) {
        self.act.copy_from_slice(&self.cmd);
        if let Some(cable) = &self.config.cable {
            let (n, c) = (self.n, cable.joints.len());
            for (k, &j) in cable.joints.iter().enumerate() {
                let tau = self.actuator_torque(j, self.act[j], self.y[j]);
                let wind_up = tau / cable.stiffness[k] + 0.5 * cable.backlash * tau.signum();
                if cable.motor_side_sensors {
                    self.y[j] = self.y[2 * n + k] - wind_up;
                } else {
                    self.y[2 * n + k] = self.y[j] + wind_up;
                }
                self.y[2 * n + c + k] = self.y[n + j];
            }
        }
    }

    fn lag(&self) -> f64 {
        match &self.config.actuator {
            Actuator::Motor { lag } | Actuator::Pam { lag, .. } => *lag,
        }
    }

    #[inline]
    fn actuator_torque(&self, i: usize, state: f64, theta: f64) -> f64 {
        match &self.config.actuator {
            Actuator::Motor { .. } => state,
            Actuator::Pam { muscles, .. } => muscles[i].torque_gain(theta) * state,
        }
    }

    /// Torque the actuators apply to the joints now (after saturation and lag), N·m.
    pub fn applied_torque(&self, out: &mut [f64]) {
        for i in 0..self.n {
            out[i] = self
                .locked_torque(i, self.y[i], self.y[self.n + i])
                .unwrap_or_else(|| self.actuator_torque(i, self.act[i], self.y[i]));
        }
    }

    /// The external wrenches acting at time t.
    fn load_disturbances(&mut self, t: f64) {
        self.ext.clear();
        for d in &self.config.disturbances {
            let w = d.at(t);
            if w.iter().any(|v| *v != 0.0) {
                self.ext.push(ExternalWrench { frame: d.frame(), wrench: w });
            }
        }
        if let Some((frame, wrench)) = self.interaction {
            self.ext.push(ExternalWrench { frame, wrench });
        }
    }

    /// Hold `wrench` (base axes) at `frame` from now on (None: nobody pushes).
    /// The F/T sensor at that frame measures it with the disturbances.
    pub fn set_interaction(&mut self, interaction: Option<(FrameId, [f64; 6])>) {
        self.interaction = interaction;
    }

    /// Sum of the disturbance wrenches acting at `frame` at time t, in that
    /// frame's axes; `rot` is the frame's orientation in the base frame.
    pub fn wrench_in(&self, frame: FrameId, t: f64, rot: &nalgebra::Matrix3<f64>) -> [f64; 6] {
        let mut w = [0.0; 6];
        for d in &self.config.disturbances {
            if d.frame() == frame {
                let x = d.at(t);
                for k in 0..6 {
                    w[k] += x[k];
                }
            }
        }
        if let Some((f, x)) = self.interaction {
            if f == frame {
                for k in 0..6 {
                    w[k] += x[k];
                }
            }
        }
        let rt = rot.transpose();
        let f = rt * Vector3::new(w[0], w[1], w[2]);
        let m = rt * Vector3::new(w[3], w[4], w[5]);
        [f.x, f.y, f.z, m.x, m.y, m.z]
    }

    /// Sum of the disturbance wrenches acting at `frame` at time t, in that
    /// frame's axes, at the plant's current posture.
    pub fn wrench_at(&mut self, frame: FrameId, t: f64) -> Result<[f64; 6]> {
        forward_kinematics(&self.model, &mut self.data, &self.y[..self.n])?;
        let rot = frame_placement(&self.model, &self.data, frame)?.rot;
        Ok(self.wrench_in(frame, t, &rot))
    }

    /// What a six-axis sensor at `frame` (the sensor for `site`) reads at
    /// time t, `[f; τ]` about the frame's origin in its axes: the wrenches
    /// applied there (`wrench_at`) and the weight of the subject's segments
    /// strapped to it, at the plant's current posture.
    ///
    /// The segments' weight alone, not their full Newton–Euler reaction: a
    /// quasi-static reading. Velcro straps and soft tissue do not pass a rigid
    /// segment's inertial reaction at the control rate, and with it fed
    /// forward both of document 000's laws tracked worse on shoulder rotation
    /// than with no F/T at all (docs/simulation.md, "Cuff sensors").
    pub fn sensed_wrench(&mut self, frame: FrameId, site: CuffSite, t: f64) -> Result<[f64; 6]> {
        forward_kinematics(&self.model, &mut self.data, &self.y[..self.n])?;
        let at = frame_placement(&self.model, &self.data, frame)?;
        let mut w = self.wrench_in(frame, t, &at.rot);
        let rt = at.rot.transpose();
        for load in self.config.segment_loads.iter().filter(|l| l.site == site) {
            let carrier = frame_placement(&self.model, &self.data, load.link)?;
            let com = carrier.rot * load.com + carrier.trans;
            let f = self.model.gravity * load.mass;
            let (f_s, m_s) = (rt * f, rt * (com - at.trans).cross(&f));
            for k in 0..3 {
                w[k] += f_s[k];
                w[3 + k] += m_s[k];
            }
        }
        Ok(w)
    }

    /// The position-mode drive torque of joint i if it is locked.
    #[inline]
    fn locked_torque(&self, i: usize, q: f64, qd: f64) -> Option<f64> {
        let &(_, hold) = self.config.locked.iter().find(|(k, _)| *k == i)?;
        let lim = self.model.joints[i].limits.effort;
        Some(sat(LOCK_STIFFNESS * (hold - q) - LOCK_DAMPING * qd, -lim, lim))
    }

    /// State derivative at time t, actuator outputs `act_t`.
    fn derivative(
        &mut self,
        t: f64,
        y_index: Option<usize>,
        act0: &[f64],
        tau_lag: f64,
        dt_from_start: f64,
    ) -> Result<()> {
        let n = self.n;
        let y: &[f64] = match y_index {
            None => &self.y,
            Some(_) => &self.ytmp,
        };
        let c = self.config.cable.as_ref().map_or(0, |c| c.joints.len());
        // Actuator outputs at this time: exact first-order response to the held command.
        let decay = if tau_lag > 0.0 { (-dt_from_start / tau_lag).exp() } else { 0.0 };
        let mut out = std::mem::take(&mut self.k[y_index.unwrap_or(0)]);
        self.k_loc.fill(0.0);
        self.b_loc.fill(0.0);
        for i in 0..n {
            let state = self.cmd[i] + (act0[i] - self.cmd[i]) * decay;
            let (q, qd) = (y[i], y[n + i]);
            let mut tau = self.actuator_torque(i, state, q);
            if let Actuator::Pam { cable_friction, return_spring, .. } = &self.config.actuator {
                let muscle = tau;
                let e = self.eps[i].max(1e-2);
                tau -= cable_friction * muscle.abs() * smooth_sign(qd, e);
                if let Some((j, k)) = return_spring {
                    if *j == i {
                        tau -= k * q;
                    }
                }
            }
            if let (Some(k), Some(cable)) = (self.cable_of[i], &self.config.cable) {
                let (qm, qdm) = (y[2 * n + k], y[2 * n + c + k]);
                let stretch = qm - q;
                let half = 0.5 * cable.backlash;
                let dz = if stretch > half {
                    stretch - half
                } else if stretch < -half {
                    stretch + half
                } else {
                    0.0
                };
                let engaged = if dz != 0.0 { 1.0 } else { 0.0 };
                let tau_c = cable.stiffness[k] * dz + engaged * cable.damping * (qdm - qd);
                let fr = cable.coulomb * smooth_sign(qdm, 1e-2) + cable.viscous * qdm;
                out[2 * n + k] = qdm;
                out[2 * n + c + k] = (tau - tau_c - fr) / cable.motor_inertia[k];
                tau = tau_c;
            }
            let j = &self.model.joints[i];
            if let Some(lock) = self.locked_torque(i, q, qd) {
                tau = lock;
            }
            if self.config.friction {
                let f = &j.drive.friction;
                let mut level = f.coulomb;
                if f.stribeck_torque != f.coulomb {
                    level += (f.stribeck_torque - f.coulomb) * (-(qd / f.stribeck_velocity).powi(2)).exp();
                }
                tau -= level * smooth_sign(qd, self.eps[i]) + f.viscous * qd;
            }
            let (k, b) = (self.config.end_stop_stiffness, self.config.end_stop_damping);
            if k > 0.0 {
                let push = if q < j.limits.lower {
                    (k * (j.limits.lower - q) - b * qd).max(0.0)
                } else if q > j.limits.upper {
                    -(k * (q - j.limits.upper) + b * qd).max(0.0)
                } else {
                    0.0
                };
                tau += push;
                if push != 0.0 {
                    self.k_loc[i] += k;
                    self.b_loc[i] += b;
                }
            }
            self.tau[i] = tau;
        }
        let (q, qd) = (&y[..n], &y[n..2 * n]);
        if let Some(h) = &self.human {
            h.add(t, q, qd, &mut self.tau);
        }
        if !self.config.gravity_springs.is_empty() {
            if let Some((m, d)) = &mut self.nominal {
                let g = gravity(m, d, q)?;
                for &(j, frac) in &self.config.gravity_springs {
                    self.tau[j] += frac * g[j];
                }
            }
        }
        out[..n].copy_from_slice(qd);
        // Linearly implicit end stops: their h·b + h²·k on the diagonal (Plant::step).
        let h = self.h;
        for i in 0..n {
            self.implicit[i] = h * self.b_loc[i] + h * h * self.k_loc[i];
        }
        let qdd = aba_with_diagonal(&self.model, &mut self.data, q, qd, &self.tau, &self.ext, Some(&self.implicit))?;
        out[n..2 * n].copy_from_slice(qdd.as_slice());
        self.k[y_index.unwrap_or(0)] = out;
        Ok(())
    }

    /// Hold the joints at `q` at rest, as engaged holding brakes do (their
    /// static torque assumed larger than any load on them), the cables'
    /// motor sides at rest too.
    pub fn lock_joints(&mut self, q: &[f64]) {
        let n = self.n;
        self.y[..n].copy_from_slice(&q[..n]);
        self.y[n..2 * n].fill(0.0);
        let c = (self.y.len() - 2 * n) / 2;
        self.y[2 * n + c..].fill(0.0);
    }

    /// Advance by `dt` with the configured explicit Runge–Kutta scheme
    /// ([`Integrator`]: classical RK4, Ralston's RK3, the midpoint rule or
    /// semi-implicit Euler; command held,
    /// wrenches sampled at the stage times, actuator lag exact), the end
    /// stops linearly implicit:
    /// while a joint is beyond its limit, each stage's forward dynamics solves
    /// (M + diag(h·b + h²·k)) q̈ = τ − h(q̇, q) with the stop's stiffness k and
    /// damping b (one implicit-Euler linearisation, MuJoCo's implicit damping
    /// extended to the stiffness): the contact's frequency and rate fall below
    /// 1/h, so no step diverges on it (explicit RK4 did on NUAA-7's light
    /// distal links at 1 kHz). It changes q̈ by O(h) during contact only.
    ///
    /// Only the stops: made implicit too, the always-on terms (locked
    /// joints' position loops, cables, friction, the subject) cost accuracy
    /// everywhere, NUAA-7's error at 500 Hz rising from 0.07 % to 0.8 %
    /// (`exorehab perf convergence --robot nuaa7`), and they are stable at
    /// the default rates explicitly.
    pub fn step(&mut self, dt: f64) -> Result<()> {
        self.h = dt;
        let t0 = self.t;
        let lag = self.lag();
        let act0 = std::mem::take(&mut self.act);
        let len = self.y.len();
        self.load_disturbances(t0);
        self.derivative(t0, None, &act0, lag, 0.0)?;
        // Stages after the first: (fraction of dt, the slope they start from).
        let stages: &[(f64, usize)] = match self.config.integrator {
            Integrator::Rk4 => &[(0.5, 0), (0.5, 1), (1.0, 2)],
            Integrator::Rk3 => &[(0.5, 0), (0.75, 1)],
            Integrator::Midpoint => &[(0.5, 0)],
            Integrator::SemiImplicitEuler => &[],
        };
        for (stage, &(h, from)) in stages.iter().enumerate() {
            for i in 0..len {
                self.ytmp[i] = self.y[i] + h * dt * self.k[from][i];
            }
            let ts = t0 + h * dt;
            if self.ytmp.iter().any(|v| !v.is_finite()) {
                return Err(Error::Numerical(format!(
                    "the plant state is not finite at t = {ts:.4} s (unstable trial)"
                )));
            }
            self.load_disturbances(ts);
            self.derivative(ts, Some(stage + 1), &act0, lag, h * dt)?;
        }
        match self.config.integrator {
            Integrator::Rk4 => {
                for i in 0..len {
                    self.y[i] += dt / 6.0 * (self.k[0][i] + 2.0 * self.k[1][i] + 2.0 * self.k[2][i] + self.k[3][i]);
                }
            }
            Integrator::Rk3 => {
                for i in 0..len {
                    self.y[i] += dt / 9.0 * (2.0 * self.k[0][i] + 3.0 * self.k[1][i] + 4.0 * self.k[2][i]);
                }
            }
            Integrator::Midpoint => {
                for i in 0..len {
                    self.y[i] += dt * self.k[1][i];
                }
            }
            Integrator::SemiImplicitEuler => {
                // y = [q, q̇, q_m, q̇_m]: each velocity block, then the
                // position block before it from the updated velocities.
                let (n, c) = (self.n, (len - 2 * self.n) / 2);
                for (pos, vel, m) in [(0, n, n), (2 * n, 2 * n + c, c)] {
                    for i in vel..vel + m {
                        self.y[i] += dt * self.k[0][i];
                    }
                    for i in pos..pos + m {
                        self.y[i] += dt * self.y[i + (vel - pos)];
                    }
                }
            }
        }
        let decay = if lag > 0.0 { (-dt / lag).exp() } else { 0.0 };
        self.act = act0;
        for i in 0..self.n {
            self.act[i] = self.cmd[i] + (self.act[i] - self.cmd[i]) * decay;
        }
        self.t = t0 + dt;
        if self.y.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical(format!(
                "the plant state is not finite at t = {:.4} s (unstable trial)",
                self.t
            )));
        }
        Ok(())
    }
}

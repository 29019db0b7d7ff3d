//! One control sample in named stages (module docs of `sim`). The loop owns
//! every buffer it needs, allocated in [`ControlLoop::new`]; a sample
//! allocates nothing (the controller's own code aside).

use std::borrow::{Borrow, BorrowMut};
use std::marker::PhantomData;

use crate::control::{prepare, wrench_in_base, ControlContext, ControlInput, Controller, Interfaces};
use crate::error::{Error, Result};
use crate::filters::sat;
use crate::multibody::data::Data;
use crate::multibody::model::Model;
use crate::reference::active::ActiveReference;
use crate::reference::trajectory::Task;
use crate::world::actuator::PamMuscle;

/// What the loop reads at one sample (filled by the sensors or the device).
#[derive(Clone, Debug)]
pub struct Measurement {
    /// Time (s).
    pub t: f64,
    /// Joint positions (rad).
    pub q: Vec<f64>,
    /// Joint velocities, measured or estimated (rad/s).
    pub qd: Vec<f64>,
    /// F/T reading at the handle, `[f; τ]` in the sensor frame, if fitted.
    pub wrench: Option<[f64; 6]>,
    /// F/T reading in the upper-arm cuff, `[f; τ]` in the sensor frame, if fitted.
    pub cuff: Option<[f64; 6]>,
    /// Camera measurement of the end-effector position, if fitted.
    pub camera: Option<[f64; 3]>,
}

impl Measurement {
    /// Zeros for `n` joints.
    pub fn new(n: usize) -> Measurement {
        Measurement { t: 0.0, q: vec![0.0; n], qd: vec![0.0; n], wrench: None, cuff: None, camera: None }
    }

    /// Copy `other` into `self` without allocating (same joint count).
    pub fn copy_from(&mut self, other: &Measurement) {
        self.t = other.t;
        self.q.copy_from_slice(&other.q);
        self.qd.copy_from_slice(&other.qd);
        self.wrench = other.wrench;
        self.cuff = other.cuff;
        self.camera = other.camera;
    }
}

/// How the joints are driven: what the actuate stage turns the controller's
/// joint torque into, and what the limit stage clamps.
#[derive(Clone, Debug)]
pub enum Actuation {
    /// Torque-controlled drives (current loops): the command is the joint
    /// torque, clamped to ±`effort` (N·m).
    Torque {
        /// Effort limit per joint (N·m).
        effort: Vec<f64>,
    },
    /// Pneumatic muscles: the command is the pressure u = τ / f(θ) (document
    /// 001's eq. 30 static inverse, on the measured angle), clamped to [0, u_max].
    Muscles(Vec<PamMuscle>),
}

impl Actuation {
    /// Torque drives with the model's effort limits.
    pub fn torque(model: &Model) -> Actuation {
        Actuation::Torque { effort: model.joints.iter().map(|j| j.limits.effort).collect() }
    }
}

/// The time the reference is taken at (see [`ControlLoop::step1_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReferenceClock {
    /// The task's (or active mode's) reference at this time (s).
    At(f64),
    /// The last reference, held still.
    Held,
}

/// The per-sample control loop (module docs of `sim`). It borrows its nominal
/// model, controller, task and active mode (a trial's, a session's) or owns
/// them (`M`, `C`, `T`, `A` are the parts or references to them: the
/// stepping simulator owns its own, `sim::stepper`).
pub struct ControlLoop<
    'a,
    M: Borrow<Model> = &'a Model,
    C: BorrowMut<dyn Controller + 'a> = &'a mut (dyn Controller + 'a),
    T: Borrow<Task> = &'a Task,
    A: BorrowMut<ActiveReference> = &'a mut ActiveReference,
> {
    nominal: M,
    controller: C,
    task: T,
    active: Option<A>,
    _parts: PhantomData<&'a ()>,
    actuation: Actuation,
    data: Data,
    dt: f64,
    k: usize,
    meas: Measurement,
    q_des: Vec<f64>,
    qd_des: Vec<f64>,
    qdd_des: Vec<f64>,
    x_des: Option<[f64; 9]>,
    tare: [f64; 6],
    command: Vec<f64>,
    output: Vec<f64>,
}

impl<'a, M, C, T, A> ControlLoop<'a, M, C, T, A>
where
    M: Borrow<Model>,
    C: BorrowMut<dyn Controller + 'a>,
    T: Borrow<Task>,
    A: BorrowMut<ActiveReference>,
{
    /// A loop running `controller` on `task` at period `dt` with what
    /// `provided` says the sensors give. The controller's declared needs
    /// are checked against it here (an error names the controller and the
    /// missing input), then it is configured and reset; an active mode
    /// needs the F/T sensor.
    pub fn new(
        nominal: M,
        mut controller: C,
        task: T,
        active: Option<A>,
        actuation: Actuation,
        dt: f64,
        sensors: Interfaces,
    ) -> Result<ControlLoop<'a, M, C, T, A>> {
        let model: &Model = nominal.borrow();
        let n = model.dof();
        task.borrow().validate(model)?;
        if active.is_some() && !sensors.wrench {
            return Err(Error::argument(
                "mode",
                "an active mode needs the F/T sensor at the handle (scenario force_sensor)",
            ));
        }
        if sensors.cuff && crate::world::human::upper_arm_cuff(&model.name).is_none() {
            return Err(Error::argument(
                "cuff",
                format!("an upper-arm cuff reading is provided, but robot '{}' has no cuff sensor site", model.name),
            ));
        }
        let width = match &actuation {
            Actuation::Torque { effort } => effort.len(),
            Actuation::Muscles(m) => m.len(),
        };
        if width != n {
            return Err(Error::argument("actuation", format!("{width} actuators for {n} joints")));
        }
        let provided = Interfaces { cartesian_reference: task.borrow().cartesian(0.0).is_some(), ..sensors };
        prepare(controller.borrow_mut(), &ControlContext { model, dt, provided })?;
        let data = Data::new(model);
        Ok(ControlLoop {
            nominal,
            controller,
            task,
            active,
            _parts: PhantomData,
            actuation,
            data,
            dt,
            k: 0,
            meas: Measurement::new(n),
            q_des: vec![0.0; n],
            qd_des: vec![0.0; n],
            qdd_des: vec![0.0; n],
            x_des: None,
            tare: [0.0; 6],
            command: vec![0.0; n],
            output: vec![0.0; n],
        })
    }

    /// The measurement buffer the sense stage reads: fill it before `step1`.
    pub fn measurement_mut(&mut self) -> &mut Measurement {
        &mut self.meas
    }

    /// The controller (its name, needs and logged signals).
    pub fn controller(&self) -> &dyn Controller {
        self.controller.borrow()
    }

    /// Stages before the law: sense (sample `k` at time `t`), interact, reference.
    pub fn step1(&mut self, k: usize, t: f64) -> Result<()> {
        self.step1_at(k, t, ReferenceClock::At(t))
    }

    /// `step1` with the reference on its own clock: a paused session holds
    /// the last reference still (`Held`: position kept, velocity and
    /// acceleration zero, an active mode not updated) and, resumed, goes on
    /// from where it stopped (`At(t − time paused)`).
    pub fn step1_at(&mut self, k: usize, t: f64, clock: ReferenceClock) -> Result<()> {
        self.sense(k, t);
        match clock {
            // The first sample always runs: it tares the F/T sensor and sets the reference.
            ReferenceClock::Held if k > 0 => {
                self.qd_des.fill(0.0);
                self.qdd_des.fill(0.0);
            }
            ReferenceClock::Held => {
                self.interact()?;
                self.reference(t);
            }
            ReferenceClock::At(t_ref) => {
                self.interact()?;
                self.reference(t_ref);
            }
        }
        Ok(())
    }

    /// The law and what follows it: control, actuate, limit. Returns the
    /// command to send, in the actuators' own units.
    pub fn step2(&mut self) -> Result<&[f64]> {
        self.control()?;
        Ok(self.output_stage())
    }

    /// `step2` in two halves, for a session that supervises the law's
    /// torque in between: the control stage (the law's joint torque, see
    /// [`ControlLoop::command`] and [`ControlLoop::command_mut`]) …
    pub fn control_stage(&mut self) -> Result<()> {
        self.control()
    }

    /// … and the actuate and limit stages on the (supervised) torque,
    /// returning the command to send in the actuators' units.
    pub fn output_stage(&mut self) -> &[f64] {
        self.actuate();
        self.limit();
        &self.output
    }

    /// The joint torque of the last control stage (N·m).
    pub fn command(&self) -> &[f64] {
        &self.command
    }

    /// The joint torque the actuate stage will convert: a supervisor writes its verdict here.
    pub fn command_mut(&mut self) -> &mut [f64] {
        &mut self.command
    }

    /// The measurement of this sample.
    pub fn measurement(&self) -> &Measurement {
        &self.meas
    }

    /// The reference of this sample: (q_d, q̇_d, q̈_d).
    pub fn desired(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.q_des, &self.qd_des, &self.qdd_des)
    }

    /// The reference of this sample, to replace between `step1` and the
    /// control stage (a session's planned approach after a reset).
    pub fn desired_mut(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        (&mut self.q_des, &mut self.qd_des, &mut self.qdd_des)
    }

    /// Whether an active mode makes the reference (not the task's clock).
    pub fn has_active(&self) -> bool {
        self.active.is_some()
    }

    /// The reference the loop would take at time `t` (the task's; an active
    /// mode's current one, which does not depend on `t`), without taking it.
    pub fn sample_reference(&self, t: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        // An active mode has no reference before its first sample: the task's start then.
        match self.active.as_ref().map(|a| a.borrow()).filter(|a| a.get().0.len() == q.len()) {
            Some(a) => {
                let (aq, aqd, aqdd) = a.get();
                q.copy_from_slice(aq);
                qd.copy_from_slice(aqd);
                qdd.copy_from_slice(aqdd);
            }
            None => self.task.borrow().sample(t, q, qd, qdd),
        }
    }

    /// The Cartesian reference of this sample, on a Cartesian task.
    pub fn cartesian_reference(&self) -> Option<&[f64; 9]> {
        self.x_des.as_ref()
    }

    /// The nominal model.
    pub fn nominal(&self) -> &Model {
        self.nominal.borrow()
    }

    fn sense(&mut self, k: usize, t: f64) {
        self.k = k;
        self.meas.t = t;
    }

    /// An active mode turns the tared F/T reading (in base axes, by the
    /// measured posture) into its reference. The reading at the first sample
    /// is the tare, as is done before every session: the sensor's bias would
    /// otherwise make an admittance creep.
    fn interact(&mut self) -> Result<()> {
        let (Some(a), Some(w)) = (self.active.as_mut().map(|a| a.borrow_mut()), self.meas.wrench.as_ref()) else {
            return Ok(());
        };
        let nominal: &Model = self.nominal.borrow();
        if self.k == 0 {
            a.reset(nominal, &self.meas.q)?;
            self.tare = *w;
        }
        let tared: [f64; 6] = std::array::from_fn(|i| w[i] - self.tare[i]);
        let base = wrench_in_base(nominal, &mut self.data, &self.meas.q, nominal.end_effector, &tared)?;
        a.update(nominal, &mut self.data, &self.meas.q, &base, self.dt)
    }

    /// The reference: the active mode's when there is one (the task then
    /// gives the start posture and the duration), else the task's.
    fn reference(&mut self, t: f64) {
        match self.active.as_ref().map(|a| a.borrow()) {
            Some(a) => {
                let (q, qd, qdd) = a.get();
                self.q_des.copy_from_slice(q);
                self.qd_des.copy_from_slice(qd);
                self.qdd_des.copy_from_slice(qdd);
            }
            None => self.task.borrow().sample(t, &mut self.q_des, &mut self.qd_des, &mut self.qdd_des),
        }
        self.x_des = self.task.borrow().cartesian(t);
    }

    fn control(&mut self) -> Result<()> {
        let m = &self.meas;
        let input = ControlInput {
            t: m.t,
            dt: self.dt,
            q: &m.q,
            qd: &m.qd,
            q_des: &self.q_des,
            qd_des: &self.qd_des,
            qdd_des: &self.qdd_des,
            wrench: m.wrench.as_ref(),
            cuff: m.cuff.as_ref(),
            camera: m.camera.as_ref(),
            x_des: self.x_des.as_ref(),
        };
        self.controller.borrow_mut().step(&input, self.nominal.borrow(), &mut self.data, &mut self.command)
    }

    /// Joint torque → actuator input.
    fn actuate(&mut self) {
        match &self.actuation {
            Actuation::Torque { .. } => self.output.copy_from_slice(&self.command),
            Actuation::Muscles(m) => {
                for i in 0..self.output.len() {
                    self.output[i] = m[i].pressure_for(self.meas.q[i], self.command[i]);
                }
            }
        }
    }

    /// Clamp to what the actuators accept (the same bounds the drives
    /// themselves apply, so a simulated plant sees no difference).
    fn limit(&mut self) {
        match &self.actuation {
            Actuation::Torque { effort } => {
                for (u, lim) in self.output.iter_mut().zip(effort) {
                    *u = sat(*u, -lim, *lim);
                }
            }
            Actuation::Muscles(m) => {
                for (u, muscle) in self.output.iter_mut().zip(m) {
                    *u = muscle.saturate(*u);
                }
            }
        }
    }

    /// Write this sample's loop-side signals into row `k` of `log`: time,
    /// measurements, reference, the controller's command and internal signals.
    pub fn record(&self, log: &mut super::TrialLog, k: usize) {
        let n = self.q_des.len();
        let row = k * n..(k + 1) * n;
        let m = &self.meas;
        log.t[k] = m.t;
        log.q_meas[row.clone()].copy_from_slice(&m.q);
        log.qd_meas[row.clone()].copy_from_slice(&m.qd);
        log.q_des[row.clone()].copy_from_slice(&self.q_des);
        log.qd_des[row.clone()].copy_from_slice(&self.qd_des);
        log.qdd_des[row.clone()].copy_from_slice(&self.qdd_des);
        log.command[row].copy_from_slice(&self.command);
        if let (Some(x), false) = (&self.x_des, log.x_des.is_empty()) {
            log.x_des[9 * k..9 * k + 9].copy_from_slice(x);
        }
        if let (Some(c), false) = (&m.camera, log.camera.is_empty()) {
            log.camera[3 * k..3 * k + 3].copy_from_slice(c);
        }
        if let Some(w) = &m.wrench {
            log.wrench[6 * k..6 * k + 6].copy_from_slice(w);
        }
        if let (Some(w), false) = (&m.cuff, log.cuff.is_empty()) {
            log.cuff[6 * k..6 * k + 6].copy_from_slice(w);
        }
        let nl = log.log_names.len();
        if nl > 0 {
            self.controller.borrow().log(&mut log.log[k * nl..(k + 1) * nl]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{Needs, ZeroTorque};
    use crate::multibody::robots;

    /// A controller that cannot run without the F/T sensor.
    struct NeedsForce(ZeroTorque);

    impl Controller for NeedsForce {
        fn name(&self) -> &str {
            "NeedsForce"
        }
        fn needs(&self) -> Needs {
            Needs { required: Interfaces { wrench: true, ..Interfaces::JOINTS }, optional: Interfaces::JOINTS }
        }
        fn configure(&mut self, ctx: &ControlContext<'_>) -> Result<()> {
            self.0.configure(ctx)
        }
        fn reset(&mut self) {}
        fn step(&mut self, x: &ControlInput<'_>, m: &Model, d: &mut Data, out: &mut [f64]) -> Result<()> {
            self.0.step(x, m, d, out)
        }
    }

    fn hold(model: &Model) -> Task {
        Task::still(&vec![0.0; model.dof()], 0.1)
    }

    /// A loop on borrowed parts, without an active mode.
    fn borrowed<'a>(
        model: &'a Model,
        c: &'a mut dyn Controller,
        task: &'a Task,
        actuation: Actuation,
        provided: Interfaces,
    ) -> Result<ControlLoop<'a>> {
        ControlLoop::new(model, c, task, None::<&mut ActiveReference>, actuation, 1e-3, provided)
    }

    #[test]
    fn unmet_needs_are_refused_before_the_first_sample_naming_controller_and_input() {
        let model = robots::pam4();
        let task = hold(&model);
        let mut c = NeedsForce(ZeroTorque);
        let e = borrowed(&model, &mut c, &task, Actuation::torque(&model), Interfaces::JOINTS)
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains("NeedsForce needs the F/T sensor"), "{e}");
        let with = Interfaces { wrench: true, ..Interfaces::JOINTS };
        assert!(borrowed(&model, &mut c, &task, Actuation::torque(&model), with).is_ok());
    }

    #[test]
    fn the_limit_stage_clamps_to_the_drives_and_the_muscles() {
        let model = robots::pam4();
        let task = hold(&model);
        let mut c = crate::control::Ctc::new(vec![1e9; 4], vec![0.0; 4]);
        let mut lp = borrowed(&model, &mut c, &task, Actuation::torque(&model), Interfaces::JOINTS).unwrap();
        lp.measurement_mut().q.copy_from_slice(&[0.5, -0.5, 0.5, -0.5]);
        lp.step1(0, 0.0).unwrap();
        let out = lp.step2().unwrap().to_vec();
        for (u, j) in out.iter().zip(&model.joints) {
            assert!(u.abs() == j.limits.effort, "{u} vs ±{}", j.limits.effort);
        }
        let muscles = robots::pam4_muscles();
        let u_max = muscles[0].u_max;
        let mut c = crate::control::Ctc::new(vec![1e9; 4], vec![0.0; 4]);
        let mut lp = borrowed(&model, &mut c, &task, Actuation::Muscles(muscles.to_vec()), Interfaces::JOINTS).unwrap();
        lp.measurement_mut().q.copy_from_slice(&[0.5, -0.5, 0.5, -0.5]);
        lp.step1(0, 0.0).unwrap();
        assert!(lp.step2().unwrap().iter().all(|u| (0.0..=u_max).contains(u)));
    }
}

//! A scenario — the conditions of a trial — and the per-robot defaults that
//! turn it into a plant and sensors. Every default that the documents do not
//! give is ASSUMED and explained here (and in docs/simulation.md).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::multibody::model::{FrameId, Model};
use crate::multibody::robots;
use crate::multibody::spatial::Inertia;
use crate::sim::Timing;
use crate::world::human::{attach, segment_loads, HumanTorques, Subject};
use crate::world::plant::{Actuator, Cable, Disturbance, Integrator, Plant, PlantConfig};
use crate::world::sensors::{CameraConfig, SensorConfig, Sensors};
use nalgebra::{Matrix3, Vector3};

/// A point mass carried by a link (document 001's added masses, a payload).
#[derive(Clone, Debug, PartialEq)]
pub struct AddedMass {
    /// Name of the link that carries the mass.
    pub link: String,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Position in the link frame (m).
    pub position: [f64; 3],
}

/// What the controller's sensors are: the robot's realistic ones (its
/// default noise, quantisation and filters) or ideal ones (the true state).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SensorModel {
    /// The robot's sensors as modelled (noise, quantisation, filters).
    #[default]
    Realistic,
    /// The true state, exactly.
    Ideal,
}

/// The conditions of a trial; `None` fields take the robot's defaults. The
/// field names, with their unit suffixes, are the scenario files' (one
/// vocabulary from the files to the core).
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Control rate, Hz.
    pub control_rate_hz: Option<f64>,
    /// Plant integration rate, Hz; an integer multiple of the control rate.
    pub plant_rate_hz: Option<f64>,
    /// The plant's Runge–Kutta scheme.
    pub plant_integrator: Option<Integrator>,
    /// Exact q, q̇, F/T and camera readings (for verification runs).
    pub sensors: SensorModel,
    /// Apply each command one control period late (computation delay).
    pub delay: bool,
    /// ±fraction by which every link's inertial parameters are scaled (uniform, seeded).
    pub perturbation: f64,
    /// Carried object at the end effector (kg), unknown to the controller.
    pub payload_kg: f64,
    /// Point masses carried by links, unknown to the controller.
    pub added_masses: Vec<AddedMass>,
    /// Simulate joint friction (the model's drive parameters).
    pub friction: bool,
    /// Simulate end stops (spring–damper beyond the joint limits).
    pub end_stops: bool,
    /// Fit the robot's gravity-balance springs, if it has any (None = yes).
    pub gravity_springs: Option<bool>,
    /// Add the drives' inertia the nominal model leaves out (None = yes).
    pub drive_inertia: Option<bool>,
    /// Simulate the robot's Bowden cables, if it has any (None = yes).
    pub cable: Option<bool>,
    /// Actuator lag time constant, s.
    pub actuator_lag_s: Option<f64>,
    /// Fit the F/T sensors: at the end effector, and in the upper-arm cuff on
    /// robots that have one (`human::upper_arm_cuff`).
    pub force_sensor: Option<bool>,
    /// Add a camera measuring the end-effector position (30 Hz, 5 mm noise).
    pub camera: bool,
    /// Joint position noise standard deviation, rad.
    pub position_noise_rad: Option<f64>,
    /// External wrenches over time.
    pub disturbances: Vec<DisturbanceSpec>,
    /// Joints held by their drives in position mode at the start posture.
    pub locked_joints: Vec<String>,
    /// Pneumatic robots: (joint, stiffness N·m/rad) of a return spring.
    pub return_spring: Option<(String, f64)>,
    /// The plant's unknown parameters, where a calibration sets them.
    pub plant: PlantParameters,
}

/// The plant's parameters that no document gives (ASSUMED in the robot
/// defaults), as a calibration against a document's published cells sets
/// them. `None` keeps the robot's default; each value is checked when the
/// plant is built, naming the field.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlantParameters {
    /// Factor on every joint's friction (Coulomb, Stribeck peak, viscous).
    pub friction_scale: Option<f64>,
    /// Factor on the drive inertia the nominal model lacks (ETS-MARSE's wave generators).
    pub drive_inertia_scale: Option<f64>,
    /// Factor on the position sensors' quantum (ETS-MARSE's Hall counts, NUAA-7's ADC).
    pub quantization_scale: Option<f64>,
    /// Cutoff of the velocity differentiator's low-pass, Hz (inf: the raw difference).
    pub velocity_cutoff_hz: Option<f64>,
    /// Bowden cables: stiffness at the joint, N·m/rad.
    pub cable_stiffness_nm_rad: Option<f64>,
    /// Bowden cables: total backlash, rad.
    pub cable_backlash_rad: Option<f64>,
    /// Gravity-balance springs: the fraction of the nominal gravity torque they cancel.
    pub gravity_spring_fraction: Option<f64>,
    /// Pneumatic muscles: the cables' friction on their pulleys, as a fraction of the muscle torque.
    pub muscle_cable_friction: Option<f64>,
    /// ETS-MARSE's harmonic drives made compliant: × the catalogue's torsional
    /// stiffness ([`HARMONIC_DRIVE_STIFFNESS`]); None = rigid drives, as the thesis models them.
    pub harmonic_drive_stiffness_scale: Option<f64>,
    /// Lost motion of the compliant harmonic drives, rad (None: [`HARMONIC_DRIVE_LOST_MOTION_RAD`]).
    pub harmonic_drive_lost_motion_rad: Option<f64>,
    /// Time constant of the smoothed Coulomb friction about zero velocity, s
    /// ([`RobotDefaults::friction_time_constant_s`]).
    pub friction_time_constant_s: Option<f64>,
}

/// ETS-MARSE's harmonic drives' torsional stiffness at the joint, N·m/rad
/// (ASSUMED: Harmonic Drive's CSF catalogue, K2 of the size the thesis's
/// torques need — size 20, 7.1·10³, on joints 1–2; size 17, 4.7·10³, on 3–7).
pub const HARMONIC_DRIVE_STIFFNESS: [f64; 7] = [7.1e3, 7.1e3, 4.7e3, 4.7e3, 4.7e3, 4.7e3, 4.7e3];
/// Their structural damping, N·m·s/rad (ASSUMED: a few % of critical with the links).
pub const HARMONIC_DRIVE_DAMPING: f64 = 0.5;
/// Their lost motion, rad (ASSUMED: the catalogue's "< 1 arcmin").
pub const HARMONIC_DRIVE_LOST_MOTION_RAD: f64 = 2.9e-4;

/// `v` if it is finite and in [lo, hi], else an error naming `plant.field`.
fn checked(field: &str, v: f64, lo: f64, hi: f64) -> Result<f64> {
    if v.is_nan() || v < lo || v > hi || (v.is_infinite() && hi.is_finite()) {
        return Err(Error::argument(&format!("plant.{field}"), format!("{v} must be in [{lo}, {hi}]")));
    }
    Ok(v)
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            control_rate_hz: None,
            plant_rate_hz: None,
            plant_integrator: None,
            sensors: SensorModel::Realistic,
            delay: false,
            perturbation: 0.0,
            payload_kg: 0.0,
            added_masses: Vec::new(),
            friction: true,
            end_stops: true,
            gravity_springs: None,
            drive_inertia: None,
            cable: None,
            actuator_lag_s: None,
            force_sensor: None,
            camera: false,
            position_noise_rad: None,
            disturbances: Vec::new(),
            locked_joints: Vec::new(),
            return_spring: None,
            plant: PlantParameters::default(),
        }
    }
}

/// A disturbance with its frame given by name (None = end effector).
#[derive(Clone, Debug, PartialEq)]
pub struct DisturbanceSpec {
    /// Name of the frame the wrench acts at (None = end effector).
    pub frame: Option<String>,
    /// The disturbance; its `frame` is replaced by the named frame.
    pub kind: Disturbance,
}

/// Per-robot hardware defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDefaults {
    /// Control rate, Hz.
    pub control_rate_hz: f64,
    /// Plant integration rate, Hz.
    pub plant_rate_hz: f64,
    /// The plant's Runge–Kutta scheme.
    pub plant_integrator: Integrator,
    /// Time constant of the smoothed Coulomb friction about zero velocity,
    /// s (`Plant::new`): a property of the friction model, not of the
    /// integration, so every plant rate integrates the same law (the
    /// convergence study, `exorehab perf convergence`, needs that). Twice the
    /// plant step the smoothing was derived from before it was decoupled
    /// (2, 1 and 5 kHz), so the law is the one earlier results used; on
    /// ETS-MARSE 1 ms (was 0.2 ms, from its old 10 kHz), see `robot_defaults`.
    /// A scenario sets it with `plant.friction_time_constant_s`.
    pub friction_time_constant_s: f64,
    /// Sensor models.
    pub sensors: SensorConfig,
    /// How commands become joint torques.
    pub actuator: Actuator,
    /// Bowden-cable transmission, if any.
    pub cable: Option<Cable>,
    /// Gravity-balance springs: (joint, fraction of the nominal gravity torque cancelled).
    pub gravity_springs: Vec<(usize, f64)>,
    /// Whether an F/T sensor is fitted at the end effector.
    pub force_sensor: bool,
    /// Reflected drive inertia per joint (kg·m²) that the plant adds to the
    /// nominal model's armature (empty = none).
    pub drive_inertia: Vec<f64>,
}

/// Defaults of the built-in robots (see module docs and docs/simulation.md).
///
/// Plant rates and schemes from the convergence study (`exorehab perf
/// convergence`, docs/performance.md "Plant rate"), the rule's picks (the
/// cheapest converged configuration by dynamics evaluations per simulated
/// second) but for PAM-4's. ETS-MARSE: semi-implicit Euler at 4 kHz (was
/// RK4 at 10 kHz); the midpoint rule diverges on the stiffest plant its
/// calibration admits. NUAA-7: semi-implicit Euler at 5 kHz (was RK4 at
/// 2 kHz); below 2 kHz stress runs diverge (six laws at their default gains
/// with RK4 at 500 Hz, the stiffest admissible subject at 1 kHz), and the
/// midpoint rule, RK3 and semi-implicit Euler at 2 kHz amplify a
/// perturbation of the plant far beyond the floor. PAM-4's RK4 at 1 kHz is a judgement (the rule
/// says RK4 at 20 kHz; its errors do not fall with the rate), with the
/// reasons in the docs. The friction smoothing's time constant is 1 ms on
/// both 7-DOF robots.
///
/// - ets_marse (002): control 2 kHz (500 µs), plant 4 kHz (semi-implicit Euler); Hall-sensor
///   positions quantised at 2π/(72·ratio) (ASSUMED: 12 pole pairs × 6 Hall
///   states per motor turn), velocity by differentiation + 20 Hz low-pass (with 40 Hz the
///   quantisation noise drives PD-type laws at default gains into a limit cycle);
///   current-loop lag 0.5 ms (ASSUMED: the 50 µs PI loop's closed-loop time
///   constant); ATI Nano17 at the tip (noise 0.01 N / 0.0005 N·m, bias
///   0.05 N / 0.002 N·m, ASSUMED from its resolution).
/// - nuaa7 (000): control 100 Hz, plant 5 kHz (semi-implicit Euler); potentiometers with 0.05°
///   noise and 12-bit quantisation over 300° (ASSUMED) through a 2nd-order
///   Butterworth at 30 rad/s (published), velocity by raw differentiation of
///   the filtered angle; AC-servo torque lag 5 ms (ASSUMED); Bowden cables
///   on shoulder and elbow (stiffness 2000 N·m/rad, i.e. a ~13 Hz
///   transmission mode with the arm, damping 2 N·m·s/rad,
///   backlash 0.5°, reflected motor inertia 0.02 kg·m², sheath friction
///   0.5 N·m + 0.1 N·m·s/rad, all ASSUMED); gravity springs cancelling 80 %
///   of the exoskeleton's own gravity on shoulder abduction and flexion (ASSUMED).
/// - pam4 (001): control 100 Hz (ASSUMED, not published), plant 1 kHz;
///   potentiometer angles through the 24-bit ADC (noise 0.05°, no
///   quantisation), velocity differentiation + 20 Hz low-pass; muscle
///   pressure lag 80 ms (ASSUMED, a proportional regulator feeding a 20 mm muscle);
///   cable friction 5 % of the muscle torque against the motion (ASSUMED,
///   a steel cable on pulleys); no J3 return spring unless the scenario asks.
pub fn robot_defaults(model: &Model) -> Result<RobotDefaults> {
    let index = |name: &str| model.joints.iter().position(|j| j.name == name);
    let n = model.dof();
    let base = SensorConfig {
        ideal: false,
        quantization: vec![0.0; n],
        noise: 0.0,
        butterworth: None,
        velocity_cutoff_hz: 20.0,
        ft_noise: [0.01, 0.0005],
        ft_bias: [0.05, 0.002],
        camera: None,
    };
    match model.name.as_str() {
        "ets_marse" => Ok(RobotDefaults {
            control_rate_hz: 2000.0,
            // Semi-implicit Euler at 4 kHz (two steps per control sample,
            // 4000 evaluations per simulated second), the study's pick; RK3
            // at 2 kHz (6000) is converged too. At 2 kHz semi-implicit Euler
            // is not (its first-order error: 4.5 % / 42 % against the floor's
            // 1.9 % / 10 %). Not the midpoint rule: the compliant harmonic
            // drives the calibration admits (3× the catalogue's stiffness)
            // diverge under it at 2 kHz.
            plant_rate_hz: 4000.0,
            plant_integrator: Integrator::SemiImplicitEuler,
            // 1 ms as on NUAA-7 (was 0.2 ms, twice the old 10 kHz step): the
            // friction's λh = h/τ_f · M_ii(M⁻¹)_ii ≤ 0.5 × 1.10 on this arm
            // at 2 kHz (half that at 4 kHz), against real-axis limits of 2
            // (Euler, midpoint) to 2.79 (RK4); 0.2 ms put it at 2.75 with RK4
            // at 2 kHz. F_c does not enter (ε ∝ F_c). What the change does to
            // the suite's metrics, measured: tools/friction_smoothing_change.py,
            // docs/performance.md.
            friction_time_constant_s: 1.0e-3,
            sensors: SensorConfig {
                quantization: model
                    .joints
                    .iter()
                    .map(|j| 2.0 * std::f64::consts::PI / (72.0 * j.drive.gear_ratio))
                    .collect(),
                ..base
            },
            actuator: Actuator::Motor { lag: 0.0005 },
            cable: None,
            gravity_springs: Vec::new(),
            force_sensor: true,
            drive_inertia: ets_marse_drive_inertia(model),
        }),
        "nuaa7" => {
            let cable_joints: Vec<usize> =
                ["shoulder_ie", "shoulder_aa", "shoulder_fe", "elbow_fe"].iter().filter_map(|j| index(j)).collect();
            let springs = ["shoulder_aa", "shoulder_fe"].iter().filter_map(|j| index(j)).map(|j| (j, 0.8)).collect();
            Ok(RobotDefaults {
                control_rate_hz: 100.0,
                // Semi-implicit Euler at 5 kHz (5000 evaluations per simulated
                // second), the study's pick; RK4 at 2 kHz (8000) before. Not the
                // midpoint rule, RK3 or semi-implicit Euler at 2 kHz: they
                // amplify a 1 µg change of the plant far beyond the floor under
                // the sliding-mode laws (6.5 mrad under NABSMC with the midpoint
                // rule; the study's sensitivity runs), and below 2 kHz stress
                // runs diverge.
                plant_rate_hz: 5000.0,
                plant_integrator: Integrator::SemiImplicitEuler,
                friction_time_constant_s: 1.0e-3,
                sensors: SensorConfig {
                    quantization: vec![300f64.to_radians() / 4096.0; n],
                    noise: 0.05f64.to_radians(),
                    butterworth: Some(30.0),
                    velocity_cutoff_hz: f64::INFINITY,
                    ..base
                },
                actuator: Actuator::Motor { lag: 0.005 },
                cable: Some(Cable {
                    stiffness: vec![2000.0; cable_joints.len()],
                    motor_inertia: vec![0.02; cable_joints.len()],
                    joints: cable_joints,
                    damping: 2.0,
                    backlash: 0.5f64.to_radians(),
                    coulomb: 0.5,
                    viscous: 0.1,
                    motor_side_sensors: false,
                }),
                gravity_springs: springs,
                force_sensor: true,
                // The shoulder/elbow motors sit on the frame behind the cables
                // (their inertia is the cable model's motor_inertia).
                drive_inertia: Vec::new(),
            })
        }
        "pam4" => Ok(RobotDefaults {
            control_rate_hz: 100.0,
            plant_rate_hz: 1000.0,
            plant_integrator: Integrator::Rk4,
            friction_time_constant_s: 2.0e-3,
            sensors: SensorConfig { noise: 0.05f64.to_radians(), velocity_cutoff_hz: 20.0, ..base },
            actuator: Actuator::Pam {
                muscles: robots::pam4_muscles().to_vec(),
                lag: 0.08,
                cable_friction: 0.05,
                return_spring: None,
            },
            cable: None,
            gravity_springs: Vec::new(),
            force_sensor: false,
            drive_inertia: Vec::new(),
        }),
        // Any other robot: a torque-controlled arm at 1 kHz with 14-bit
        // encoders and a 1 ms torque lag.
        _ => Ok(RobotDefaults {
            control_rate_hz: 1000.0,
            plant_rate_hz: 5000.0,
            plant_integrator: Integrator::Rk4,
            friction_time_constant_s: 4.0e-4,
            sensors: SensorConfig { quantization: vec![2.0 * std::f64::consts::PI / 16384.0; n], ..base },
            actuator: Actuator::Motor { lag: 0.001 },
            cable: None,
            gravity_springs: Vec::new(),
            force_sensor: false,
            drive_inertia: Vec::new(),
        }),
    }
}

/// ETS-MARSE's drive inertia that the nominal model leaves out: the
/// harmonic drives' wave generators, J_wg·N² (ASSUMED from Harmonic Drive's
/// CSD catalogue: size 20, 0.193 kg·cm², on joints 1, 2; size 17,
/// 0.079 kg·cm², on 3–7; so 0.278, 0.278, 0.079, 0.114, 0.079, 0.079,
/// 0.079 kg·m²). The motors' own rotor inertia is in the nominal model
/// (`Drive::armature`, from the datasheet).
fn ets_marse_drive_inertia(model: &Model) -> Vec<f64> {
    model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let wave_generator = if i < 2 { 0.193e-4 } else { 0.079e-4 };
            wave_generator * j.drive.gear_ratio * j.drive.gear_ratio
        })
        .collect()
}

/// The truth model: nominal robot with seeded inertial perturbation, the
/// drives' unmodelled inertia, the subject's segments, added masses and
/// the payload.
pub fn truth_model(nominal: &Model, subject: Option<&Subject>, scenario: &Scenario, seed: u64) -> Result<Model> {
    let mut model = nominal.clone();
    let pp = &scenario.plant;
    if scenario.drive_inertia.unwrap_or(true) {
        let scale = pp.drive_inertia_scale.map_or(Ok(1.0), |v| checked("drive_inertia_scale", v, 0.0, 100.0))?;
        let rotor = robot_defaults(nominal)?.drive_inertia;
        for (j, r) in model.joints.iter_mut().zip(&rotor) {
            j.drive.armature += scale * r;
        }
    }
    if let Some(v) = pp.friction_scale {
        let s = checked("friction_scale", v, 0.0, 100.0)?;
        for j in model.joints.iter_mut() {
            let f = &mut j.drive.friction;
            f.coulomb *= s;
            f.stribeck_torque *= s;
            f.viscous *= s;
        }
    }
    let p = scenario.perturbation;
    if !(p.is_finite() && (0.0..1.0).contains(&p)) {
        return Err(Error::argument("perturbation", format!("{p} must be in [0, 1)")));
    }
    if p > 0.0 {
        // A separate stream from the sensors', derived from the same seed.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_0F9A_5500);
        for j in model.joints.iter_mut() {
            let s = 1.0 + rng.gen_range(-p..=p);
            let b = j.body;
            j.body = Inertia { mass: b.mass * s, h: b.h * s, i_o: b.i_o * s };
        }
    }
    if let Some(s) = subject {
        attach(&mut model, s)?;
    }
    let point = |model: &mut Model, frame: FrameId, at: Vector3<f64>, mass: f64, what: &str| -> Result<()> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(Error::argument(what, format!("mass {mass} kg must be ≥ 0")));
        }
        let f = model.frames[frame.0].clone();
        let j = f.joint.ok_or_else(|| Error::argument(what, format!("link '{}' does not move", f.name)))?;
        // A small sphere (radius 3 cm) rather than a point, to keep inertias definite.
        let body =
            Inertia::from_com(mass, at, Matrix3::identity() * (0.4 * mass * 0.03 * 0.03)).transformed(&f.placement);
        model.joints[j].body = model.joints[j].body.add(&body);
        Ok(())
    };
    for a in &scenario.added_masses {
        let fid = model.frame_id(&a.link)?;
        point(&mut model, fid, Vector3::from(a.position), a.mass_kg, "added_masses")?;
    }
    if scenario.payload_kg > 0.0 {
        let ee = model.end_effector;
        point(&mut model, ee, Vector3::zeros(), scenario.payload_kg, "payload_kg")?;
    }
    Ok(model)
}

/// The robot's defaults with a calibration's values in place of the ASSUMED ones.
fn apply_plant_parameters(d: &mut RobotDefaults, pp: &PlantParameters) -> Result<()> {
    if let Some(v) = pp.quantization_scale {
        let s = checked("quantization_scale", v, 0.0, 1000.0)?;
        d.sensors.quantization.iter_mut().for_each(|q| *q *= s);
    }
    if let Some(v) = pp.velocity_cutoff_hz {
        d.sensors.velocity_cutoff_hz = checked("velocity_cutoff_hz", v, 0.1, f64::INFINITY)?;
    }
    let no = |field: &str, what: &str| Error::argument(&format!("plant.{field}"), format!("this robot has no {what}"));
    if let Some(v) = pp.cable_stiffness_nm_rad {
        let c = d.cable.as_mut().ok_or_else(|| no("cable_stiffness_nm_rad", "Bowden cables"))?;
        let k = checked("cable_stiffness_nm_rad", v, 10.0, 1e6)?;
        c.stiffness.iter_mut().for_each(|s| *s = k);
    }
    if let Some(v) = pp.cable_backlash_rad {
        let c = d.cable.as_mut().ok_or_else(|| no("cable_backlash_rad", "Bowden cables"))?;
        c.backlash = checked("cable_backlash_rad", v, 0.0, 0.2)?;
    }
    if let Some(v) = pp.gravity_spring_fraction {
        if d.gravity_springs.is_empty() {
            return Err(no("gravity_spring_fraction", "gravity-balance springs"));
        }
        let f = checked("gravity_spring_fraction", v, 0.0, 1.0)?;
        d.gravity_springs.iter_mut().for_each(|(_, x)| *x = f);
    }
    if pp.harmonic_drive_lost_motion_rad.is_some() && pp.harmonic_drive_stiffness_scale.is_none() {
        return Err(Error::argument(
            "plant.harmonic_drive_lost_motion_rad",
            "needs plant.harmonic_drive_stiffness_scale (the drives are rigid without it)",
        ));
    }
    if let Some(v) = pp.harmonic_drive_stiffness_scale {
        if d.cable.is_some() || d.drive_inertia.is_empty() {
            return Err(no("harmonic_drive_stiffness_scale", "harmonic drives"));
        }
        let scale = checked("harmonic_drive_stiffness_scale", v, 0.01, 100.0)?;
        let lost = match pp.harmonic_drive_lost_motion_rad {
            Some(b) => checked("harmonic_drive_lost_motion_rad", b, 0.0, 0.01)?,
            None => HARMONIC_DRIVE_LOST_MOTION_RAD,
        };
        let n = d.drive_inertia.len();
        d.cable = Some(Cable {
            joints: (0..n).collect(),
            stiffness: HARMONIC_DRIVE_STIFFNESS.iter().take(n).map(|k| k * scale).collect(),
            damping: HARMONIC_DRIVE_DAMPING,
            backlash: lost,
            // Filled by `build` from the truth model's armature, which moves to the motor side.
            motor_inertia: vec![0.0; n],
            coulomb: 0.0,
            viscous: 0.0,
            motor_side_sensors: true,
        });
    }
    if let Some(v) = pp.friction_time_constant_s {
        d.friction_time_constant_s = checked("friction_time_constant_s", v, 1e-5, 0.1)?;
    }
    if let Some(v) = pp.muscle_cable_friction {
        match &mut d.actuator {
            Actuator::Pam { cable_friction, .. } => *cable_friction = checked("muscle_cable_friction", v, 0.0, 0.5)?,
            Actuator::Motor { .. } => return Err(no("muscle_cable_friction", "pneumatic muscles")),
        }
    }
    Ok(())
}

/// Build the plant, sensors, timing and probes of a trial.
pub fn build(
    nominal: &Model,
    subject: Option<&Subject>,
    scenario: &Scenario,
    q0: &[f64],
    qd0: &[f64],
    seed: u64,
) -> Result<(Plant, Sensors, Timing, bool)> {
    let mut d = robot_defaults(nominal)?;
    apply_plant_parameters(&mut d, &scenario.plant)?;
    let timing = Timing {
        control_rate_hz: scenario.control_rate_hz.unwrap_or(d.control_rate_hz),
        plant_rate_hz: scenario.plant_rate_hz.unwrap_or(d.plant_rate_hz),
        delay: scenario.delay,
    };
    timing.substeps()?; // the plant rate is a multiple of the control rate, checked before any work
    let mut truth = truth_model(nominal, subject, scenario, seed)?;
    if let Some(c) = d.cable.as_mut().filter(|c| c.motor_side_sensors && scenario.cable.unwrap_or(true)) {
        // Compliant harmonic drives: the rotor and wave generator (the truth
        // model's armature) sit on the motor side of the spring.
        for (k, &j) in c.joints.iter().enumerate() {
            c.motor_inertia[k] = truth.joints[j].drive.armature;
            truth.joints[j].drive.armature = 0.0;
        }
    }
    let mut actuator = d.actuator.clone();
    if let Some(lag) = scenario.actuator_lag_s {
        if !(lag.is_finite() && lag >= 0.0) {
            return Err(Error::argument("actuator_lag_s", format!("{lag} must be ≥ 0")));
        }
        match &mut actuator {
            Actuator::Motor { lag: l } | Actuator::Pam { lag: l, .. } => *l = lag,
        }
    }
    if let Some((name, k)) = &scenario.return_spring {
        let j = nominal.joints.iter().position(|j| &j.name == name).ok_or_else(|| {
            Error::argument("return_spring", format!("'{name}' is not a joint of robot '{}'", nominal.name))
        })?;
        match &mut actuator {
            Actuator::Pam { return_spring, .. } if k.is_finite() && *k >= 0.0 => *return_spring = Some((j, *k)),
            Actuator::Pam { .. } => return Err(Error::argument("return_spring", format!("stiffness {k} must be ≥ 0"))),
            Actuator::Motor { .. } => {
                return Err(Error::argument("return_spring", "only the pneumatic-muscle robot has return springs"))
            }
        }
    }
    let mut disturbances = Vec::new();
    for ds in &scenario.disturbances {
        let frame = match &ds.frame {
            Some(name) => truth.frame_id(name)?,
            None => truth.end_effector,
        };
        let mut k = ds.kind.clone();
        match &mut k {
            Disturbance::Impulse { frame: f, .. }
            | Disturbance::Constant { frame: f, .. }
            | Disturbance::Sine { frame: f, .. } => *f = frame,
        }
        disturbances.push(k);
    }
    let springs = if scenario.gravity_springs.unwrap_or(true) { d.gravity_springs.clone() } else { Vec::new() };
    let cable = if scenario.cable.unwrap_or(true) { d.cable.clone() } else { None };
    let mut locked = Vec::new();
    for name in &scenario.locked_joints {
        let j = nominal.joints.iter().position(|j| &j.name == name).ok_or_else(|| {
            Error::argument("locked_joints", format!("'{name}' is not a joint of robot '{}'", nominal.name))
        })?;
        locked.push((j, q0[j]));
    }
    let config = PlantConfig {
        friction: scenario.friction,
        end_stop_stiffness: if scenario.end_stops { 2000.0 } else { 0.0 },
        end_stop_damping: if scenario.end_stops { 10.0 } else { 0.0 },
        gravity_springs: springs.clone(),
        cable,
        actuator,
        disturbances,
        locked,
        segment_loads: match subject {
            Some(s) => segment_loads(nominal, s)?,
            None => Vec::new(),
        },
        integrator: scenario.plant_integrator.unwrap_or(d.plant_integrator),
    };
    let human = match subject {
        Some(s) => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7E11_0A00);
            Some(HumanTorques::new(nominal, s, q0, rng.gen_range(0.0..std::f64::consts::TAU))?)
        }
        None => None,
    };
    let plant = Plant::new(
        truth,
        if springs.is_empty() { None } else { Some(nominal.clone()) },
        human,
        config,
        q0,
        qd0,
        d.friction_time_constant_s,
    )?;
    let mut sc = d.sensors.clone();
    sc.ideal = scenario.sensors == SensorModel::Ideal;
    if let Some(noise) = scenario.position_noise_rad {
        sc.noise = noise;
    }
    if scenario.camera {
        // Kinect-class camera (002 ch. 6): 30 Hz, 5 mm noise, 2° / 2 cm / 2 % calibration error (ASSUMED).
        sc.camera = Some(CameraConfig {
            rate_hz: 30.0,
            noise: 0.005,
            rotation_error: 2f64.to_radians(),
            translation_error: 0.02,
            scale_error: 0.02,
        });
    }
    let sensors = Sensors::new(sc, nominal.dof(), 1.0 / timing.control_rate_hz, seed);
    Ok((plant, sensors, timing, scenario.force_sensor.unwrap_or(d.force_sensor)))
}

//! Declared controller parameters, after ros2_controllers' parameter files:
//! each parameter is written once, next to its law, with its unit, shape,
//! default (a value or a rule per robot), valid range, tuning search range,
//! meaning and equation. Everything else — validation of a parameter set,
//! the classes that front the registry, the tuning spaces, the tables of docs/controllers.md —
//! is derived from these declarations.

use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::dynamics::crba;
use crate::multibody::model::Model;

use super::tde::Velocity;

/// What a parameter's value is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// One number.
    Scalar,
    /// One number per joint (a scalar given is broadcast).
    PerJoint,
    /// A fixed number of values (a scalar given is broadcast), e.g. the six
    /// axes of a wrench.
    Fixed(usize),
    /// true or false.
    Flag,
    /// A whole number ≥ 1.
    Count,
}

/// Where a parameter's value comes from when it is not given.
#[derive(Clone, Copy)]
pub enum ParamDefault {
    /// This value (broadcast per joint for per-joint parameters; 0 / 1 for flags).
    Value(f64),
    /// Computed for the robot and trial; `rule` says how, in words.
    Rule {
        /// The rule in words, e.g. "2ω_n" (shown in the docs tables).
        rule: &'static str,
        /// Computes the value for a robot and trial: one number for a scalar
        /// parameter, one per joint for a per-joint one.
        of: fn(&BuildContext<'_>) -> Result<Vec<f64>>,
    },
    /// Left unset: the law then uses what the trial gives (`meaning` says what).
    Unset,
}

/// The valid values of a parameter: `lo`..`hi`, each end closed or open.
/// `hi` may be ∞ (closed: ∞ itself allowed, e.g. "no filter").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Whether `lo` itself is valid.
    pub lo_closed: bool,
    /// Whether `hi` itself is valid.
    pub hi_closed: bool,
}

impl Bounds {
    /// x ≥ lo and finite.
    pub const fn at_least(lo: f64) -> Bounds {
        Bounds { lo, hi: f64::INFINITY, lo_closed: true, hi_closed: false }
    }

    /// x > lo and finite.
    pub const fn above(lo: f64) -> Bounds {
        Bounds { lo, hi: f64::INFINITY, lo_closed: false, hi_closed: false }
    }

    /// x > lo, ∞ allowed (a cutoff frequency where ∞ means "no filter").
    pub const fn above_or_infinite(lo: f64) -> Bounds {
        Bounds { lo, hi: f64::INFINITY, lo_closed: false, hi_closed: true }
    }

    /// lo ≤ x ≤ hi.
    pub const fn within(lo: f64, hi: f64) -> Bounds {
        Bounds { lo, hi, lo_closed: true, hi_closed: true }
    }

    /// lo ≤ x < hi.
    pub const fn half_open(lo: f64, hi: f64) -> Bounds {
        Bounds { lo, hi, lo_closed: true, hi_closed: false }
    }

    /// Whether `x` is valid.
    pub fn contains(&self, x: f64) -> bool {
        let lo_ok = if self.lo_closed { x >= self.lo } else { x > self.lo };
        let hi_ok = if self.hi_closed { x <= self.hi } else { x < self.hi };
        lo_ok && hi_ok
    }

    /// The range in interval notation, e.g. `[0, ∞)`.
    pub fn describe(&self) -> String {
        let num = |x: f64| if x.is_infinite() { "∞".to_string() } else { format!("{x}") };
        format!(
            "{}{}, {}{}",
            if self.lo_closed { "[" } else { "(" },
            num(self.lo),
            num(self.hi),
            if self.hi_closed { "]" } else { ")" }
        )
    }
}

/// One declared parameter.
#[derive(Clone, Copy)]
pub struct ParamSpec {
    /// The one name (experiment and suite files, keywords, tuning spaces).
    pub name: &'static str,
    /// Unit, e.g. "1/s", "N·m/rad", "" for a pure number.
    pub unit: &'static str,
    /// Scalar, per joint, fixed length, flag or count.
    pub shape: Shape,
    /// Value when not given.
    pub default: ParamDefault,
    /// Valid values.
    pub bounds: Bounds,
    /// Tuning search range (log-uniform, one value broadcast to every joint),
    /// if the parameter is tuned.
    pub search: Option<(f64, f64)>,
    /// What it is, in one line.
    pub meaning: &'static str,
    /// Where it appears in its source (equation or table), "" if it is ours.
    pub equation: &'static str,
}

impl ParamSpec {
    /// A parameter with a plain default value and no search range (use the
    /// struct-update syntax for the rest).
    pub const fn new(name: &'static str, unit: &'static str, shape: Shape, default: f64, bounds: Bounds) -> ParamSpec {
        ParamSpec {
            name,
            unit,
            shape,
            default: ParamDefault::Value(default),
            bounds,
            search: None,
            meaning: "",
            equation: "",
        }
    }
}

/// A parameter's value as given.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A number (also a count).
    Scalar(f64),
    /// Several numbers (per joint or a fixed length).
    Vector(Vec<f64>),
    /// true or false.
    Flag(bool),
}

/// What a default rule and a law's builder may look at: the nominal model,
/// the control rate and how the trial measures position and velocity.
pub struct BuildContext<'a> {
    /// The nominal model the controller gets.
    pub model: &'a Model,
    /// Control rate (Hz).
    pub control_rate_hz: f64,
    /// Cutoff of the position filter (rad/s), if the sensors have one.
    pub filter_cutoff: Option<f64>,
    /// How the trial measures the velocity (TDE laws pair their commands with it).
    pub velocity: Velocity,
    /// Start posture (PD-type default gains scale with M0_ii there).
    pub q0: &'a [f64],
    /// Time constant of the actuator's own lag (s): a current loop's, a
    /// pneumatic muscle's pressure. With the rate and the filters it sets
    /// the delay the default gains are designed for.
    pub actuator_lag_s: f64,
}

impl BuildContext<'_> {
    /// The delay around the joint loop (s), [`super::loop_delay_s`].
    pub fn delay_s(&self) -> f64 {
        let velocity = match self.velocity {
            Velocity::Exact => None,
            Velocity::Differenced { cutoff_hz } => Some(cutoff_hz),
        };
        super::loop_delay_s(self.control_rate_hz, velocity, self.filter_cutoff, self.actuator_lag_s)
    }

    /// The default closed-loop bandwidth ω_n (rad/s), see [`super::default_bandwidth`].
    pub fn bandwidth(&self) -> f64 {
        super::default_bandwidth(self.control_rate_hz, self.filter_cutoff, self.delay_s())
    }

    /// How much slower than [`super::DESIGN_BANDWIDTH`] this robot's loop
    /// must be (≤ 1): ω_n / 2π·8 Hz. A default value with a time unit is
    /// scaled by it to the power of its unit's inverse seconds
    /// ([`time_exponent`]): the law's closed loop runs as it was designed,
    /// slowed to what the loop's delays allow. 1 on ETS-MARSE.
    pub fn time_scale(&self) -> f64 {
        (self.bandwidth() / super::DESIGN_BANDWIDTH).min(1.0)
    }

    /// The diagonal of the nominal mass matrix at the start posture.
    pub fn inertia_diagonal(&self) -> Result<Vec<f64>> {
        let mut data = Data::new(self.model);
        let m = crba(self.model, &mut data, self.q0)?;
        Ok((0..self.model.dof()).map(|i| m[(i, i)]).collect())
    }
}

/// How a quantity of `unit` scales when a loop is slowed in time by a
/// factor: the power of 1/s in it, the inertia held (N = kg·m/s², so a
/// torque counts 2; Hz 1; rad, m, kg, bar, "—" 0). "1/s²" → 2,
/// "N·m·s/rad" → 1, "N·m/(rad·s)" → 3, "rad/s³" → 3, "m/N" → −2.
/// A unit with a symbol it does not know is an error in the registry's
/// tests, never at run time: it counts 0.
pub fn time_exponent(unit: &str) -> i32 {
    let (num, den) = unit.split_once('/').unwrap_or((unit, ""));
    let power = |part: &str| -> i32 { symbols(part).map(|t| second_power(t).unwrap_or(0)).sum() };
    // The power of s in the unit, negated: a rate (1/s) is faster when time runs faster.
    -(power(num) - power(den))
}

/// Whether every symbol of `unit` is one [`time_exponent`] knows.
pub fn unit_is_known(unit: &str) -> bool {
    symbols(unit).all(|t| second_power(t).is_some())
}

/// The symbols of a unit (or of one side of its '/'): "N·m/(rad·s)" → N, m, rad, s.
fn symbols(unit: &str) -> impl Iterator<Item = &str> {
    unit.split('/').flat_map(|p| p.trim_matches(|c| c == '(' || c == ')').split('·')).map(str::trim)
}

/// The power of the second in a symbol, the one table of them; None for one not known.
fn second_power(symbol: &str) -> Option<i32> {
    match symbol {
        "N" => Some(-2),
        "s" => Some(1),
        "s²" => Some(2),
        "s³" => Some(3),
        "Hz" => Some(-1),
        "" | "—" | "1" | "m" | "m²" | "rad" | "kg" | "bar" => Some(0),
        _ => None,
    }
}

/// A full, validated parameter set of one controller: every declared
/// parameter with its given or default value.
#[derive(Clone, Debug)]
pub struct Params {
    controller: &'static str,
    values: Vec<(&'static str, Option<Value>)>,
}

impl Params {
    /// Check `given` against `specs` (names, shapes, lengths, bounds) and fill
    /// in the defaults. Errors name the controller, the parameter and the value.
    pub fn resolve(
        controller: &'static str,
        specs: &'static [ParamSpec],
        given: &[(String, Value)],
        ctx: &BuildContext<'_>,
    ) -> Result<Params> {
        let n = ctx.model.dof();
        check_names(controller, specs, given)?;
        let mut values = Vec::with_capacity(specs.len());
        for spec in specs {
            let value = match given.iter().find(|(k, _)| k == spec.name) {
                Some((_, v)) => Some(shaped(controller, spec, v, n)?),
                None => match spec.default {
                    ParamDefault::Value(x) => {
                        let k = match spec.shape {
                            Shape::Flag | Shape::Count => 0,
                            _ => time_exponent(spec.unit),
                        };
                        Some(default_value(spec, x * ctx.time_scale().powi(k), n))
                    }
                    ParamDefault::Rule { of, .. } => {
                        let v = of(ctx)?;
                        Some(match spec.shape {
                            Shape::Scalar | Shape::Count => Value::Scalar(v[0]),
                            Shape::Flag => Value::Flag(v[0] != 0.0),
                            Shape::PerJoint | Shape::Fixed(_) => Value::Vector(v),
                        })
                    }
                    ParamDefault::Unset => None,
                },
            };
            values.push((spec.name, value));
        }
        Ok(Params { controller, values })
    }

    /// Every parameter with its resolved value (None: unset), in declaration order.
    pub fn values(&self) -> &[(&'static str, Option<Value>)] {
        &self.values
    }

    /// The resolved values as JSON (numbers, arrays, flags, null for unset):
    /// what a session records as the controller's gains.
    pub fn to_json(&self) -> String {
        let v: serde_json::Map<String, serde_json::Value> = self
            .values
            .iter()
            .map(|(k, v)| {
                let j = match v {
                    Some(Value::Scalar(x)) => serde_json::json!(x),
                    Some(Value::Vector(x)) => serde_json::json!(x),
                    Some(Value::Flag(b)) => serde_json::json!(b),
                    None => serde_json::Value::Null,
                };
                (k.to_string(), j)
            })
            .collect();
        serde_json::Value::Object(v).to_string()
    }

    fn get(&self, name: &str) -> Result<&Option<Value>> {
        match self.values.iter().find(|(k, _)| *k == name) {
            Some((_, v)) => Ok(v),
            None => Err(Error::argument(
                "controller",
                format!("{}: parameter '{name}' is read but not declared", self.controller),
            )),
        }
    }

    /// A scalar (or count) parameter; NaN if it is unset.
    pub fn scalar(&self, name: &str) -> Result<f64> {
        Ok(self.optional_scalar(name)?.unwrap_or(f64::NAN))
    }

    /// A scalar parameter that may be unset ([`ParamDefault::Unset`]).
    pub fn optional_scalar(&self, name: &str) -> Result<Option<f64>> {
        Ok(match self.get(name)? {
            Some(Value::Scalar(x)) => Some(*x),
            _ => None,
        })
    }

    /// A per-joint or fixed-length parameter.
    pub fn vector(&self, name: &str) -> Result<Vec<f64>> {
        Ok(match self.get(name)? {
            Some(Value::Vector(v)) => v.clone(),
            Some(Value::Scalar(x)) => vec![*x],
            _ => Vec::new(),
        })
    }

    /// A flag.
    pub fn flag(&self, name: &str) -> Result<bool> {
        Ok(matches!(self.get(name)?, Some(Value::Flag(true))))
    }

    /// A count.
    pub fn count(&self, name: &str) -> Result<usize> {
        Ok(self.scalar(name)? as usize)
    }
}

/// Unknown names are errors listing the known ones.
pub fn check_names(controller: &str, specs: &[ParamSpec], given: &[(String, Value)]) -> Result<()> {
    for (k, _) in given {
        if !specs.iter().any(|s| s.name == k) {
            let known: Vec<&str> = specs.iter().map(|s| s.name).collect();
            return Err(Error::argument(
                "controller",
                format!("{controller}: unknown parameter '{k}'; its parameters are {known:?}"),
            ));
        }
    }
    Ok(())
}

/// Check one given value's kind and bounds without a robot (a per-joint
/// vector's length is checked when the controller is built for one).
pub fn check_value(controller: &str, spec: &ParamSpec, v: &Value) -> Result<()> {
    let bad = |what: String| Error::argument("controller", format!("{controller}: parameter '{}' {what}", spec.name));
    match (spec.shape, v) {
        (Shape::Flag, Value::Flag(_)) => Ok(()),
        (Shape::Flag, other) => Err(bad(format!("must be true or false, got {other:?}"))),
        (_, Value::Flag(b)) => Err(bad(format!("must be a number, got {b}"))),
        (Shape::Scalar | Shape::Count, Value::Vector(v)) => Err(bad(format!("must be one number, got {v:?}"))),
        (Shape::Count, Value::Scalar(x)) if x.fract() != 0.0 || !spec.bounds.contains(*x) => {
            Err(bad(format!("= {x} must be a whole number in {}", spec.bounds.describe())))
        }
        (_, Value::Scalar(x)) => in_bounds(spec, &[*x]).map_err(bad),
        (_, Value::Vector(v)) => in_bounds(spec, v).map_err(bad),
    }
}

fn in_bounds(spec: &ParamSpec, v: &[f64]) -> std::result::Result<(), String> {
    match v.iter().position(|x| !spec.bounds.contains(*x)) {
        None => Ok(()),
        Some(i) if v.len() == 1 => Err(format!("= {} must be in {}{}", v[i], spec.bounds.describe(), unit(spec))),
        Some(i) => Err(format!("value {i} = {} must be in {}{}", v[i], spec.bounds.describe(), unit(spec))),
    }
}

fn unit(spec: &ParamSpec) -> String {
    if spec.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", spec.unit)
    }
}

fn length(spec: &ParamSpec, n: usize) -> usize {
    match spec.shape {
        Shape::PerJoint => n,
        Shape::Fixed(k) => k,
        _ => 1,
    }
}

fn shaped(controller: &str, spec: &ParamSpec, v: &Value, n: usize) -> Result<Value> {
    check_value(controller, spec, v)?;
    Ok(match (spec.shape, v) {
        (Shape::PerJoint | Shape::Fixed(_), Value::Scalar(x)) => Value::Vector(vec![*x; length(spec, n)]),
        (Shape::PerJoint | Shape::Fixed(_), Value::Vector(v)) => {
            if v.len() != length(spec, n) {
                let what = if spec.shape == Shape::PerJoint { " (one per joint)" } else { "" };
                return Err(Error::argument(
                    "controller",
                    format!(
                        "{controller}: parameter '{}' has {} values, expected {}{what}",
                        spec.name,
                        v.len(),
                        length(spec, n)
                    ),
                ));
            }
            Value::Vector(v.clone())
        }
        _ => v.clone(),
    })
}

fn default_value(spec: &ParamSpec, x: f64, n: usize) -> Value {
    match spec.shape {
        Shape::Scalar | Shape::Count => Value::Scalar(x),
        Shape::Flag => Value::Flag(x != 0.0),
        Shape::PerJoint | Shape::Fixed(_) => Value::Vector(vec![x; length(spec, n)]),
    }
}

//! The controller registry: every controller of the project, by its one
//! name. Each law's file declares its [`ControllerSpec`] (name, source,
//! parameters, needs and builder) next to the law; this list registers it
//! with one line. Whatever lists controllers or their parameters — building
//! one by name, tuning spaces, the parameter tables of docs/controllers.md —
//! is derived from it.
//!
//! Adding a controller: write its file (the law, its `SPEC` and a `build`
//! function), add `pub mod` for it in `control/mod.rs` and one line below.

pub use super::params::Value;
use super::params::{check_names, check_value, BuildContext, ParamSpec, Params};
use super::{Controller, Needs};
use crate::error::{Error, Result};

/// A controller as registered: what it is, what it takes and how it is built.
pub struct ControllerSpec {
    /// The one name (experiment and suite files, the leaderboard, `name()`).
    pub name: &'static str,
    /// The source file that declares it (`file!()`).
    pub file: &'static str,
    /// Where the law comes from, e.g. "document 002 ch. 5, eqs. (5.11)–(5.28)".
    pub source: &'static str,
    /// What it does, in one line.
    pub summary: &'static str,
    /// Its parameters, in the order they are listed and tuned.
    pub params: &'static [ParamSpec],
    /// The inputs it needs and may use.
    pub needs: Needs,
    /// Builds it from a resolved parameter set.
    pub build: fn(&Params, &BuildContext<'_>) -> Result<Box<dyn Controller>>,
}

impl ControllerSpec {
    /// The parameter called `name`, if declared.
    pub fn param(&self, name: &str) -> Option<&'static ParamSpec> {
        self.params.iter().find(|p| p.name == name)
    }

    /// Check given parameters without a robot: names, kinds and bounds.
    pub fn check(&self, given: &[(String, Value)]) -> Result<()> {
        check_names(self.name, self.params, given)?;
        for (k, v) in given {
            if let Some(spec) = self.param(k) {
                check_value(self.name, spec, v)?;
            }
        }
        Ok(())
    }

    /// Build it for a robot and trial from the given parameters (the rest default).
    pub fn instantiate(&self, given: &[(String, Value)], ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
        let params = Params::resolve(self.name, self.params, given, ctx)?;
        (self.build)(&params, ctx)
    }
}

/// Every registered controller, one line each.
pub const REGISTRY: &[&ControllerSpec] = &[
    &super::ctc::SPEC,
    &super::pd_gravity::SPEC,
    &super::pid::SPEC,
    &super::smc_exp::SPEC,
    &super::zero::SPEC,
    &super::open_loop::SPEC,
    &super::transparent::SPEC,
    &super::nabsmc::NABSMC,
    &super::nabsmc::OBSMC,
    &super::fsmc::FSMC,
    &super::fsmc::AFSMC,
    &super::bfo::SPEC,
    &super::agsosmc::AGSOSMC_TDE,
    &super::agsosmc::SOSMC,
    &super::bitde::ABTDE,
    &super::bitde::BITDE_R,
    &super::bitde::BITDE,
    &super::avsmc::AVSMC_R,
    &super::avsmc::AVSMC,
    &super::slotine_li::SPEC,
    &super::adaptive_jacobian::SPEC,
];

/// The controller called `name`; an unknown name is an error listing the known ones.
pub fn find(name: &str) -> Result<&'static ControllerSpec> {
    REGISTRY.iter().copied().find(|c| c.name == name).ok_or_else(|| {
        let known: Vec<&str> = REGISTRY.iter().map(|c| c.name).collect();
        Error::argument("controller", format!("unknown controller '{name}'; known: {known:?}"))
    })
}

/// The parameter set a controller `name` is built with for `ctx`: the given
/// values and every default resolved.
pub fn resolve(name: &str, given: &[(String, Value)], ctx: &BuildContext<'_>) -> Result<super::params::Params> {
    let spec = find(name)?;
    super::params::Params::resolve(spec.name, spec.params, given, ctx)
}

/// Build the controller called `name` from the given parameters.
pub fn build(name: &str, given: &[(String, Value)], ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>> {
    find(name)?.instantiate(given, ctx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::params::Shape;
    use crate::control::tde::Velocity;
    use crate::control::{standalone, ParamDefault};
    use crate::multibody::robots;

    /// Every declared unit is one the time scaling of defaults reads, and
    /// the scaling is dimensional analysis: a rate 1, a torque 2.
    #[test]
    fn every_unit_scales_with_time_as_its_dimension_says() {
        use crate::control::params::{time_exponent, unit_is_known};
        for spec in REGISTRY {
            for p in spec.params {
                assert!(
                    unit_is_known(p.unit),
                    "{}: '{}' has unit '{}' the time scaling does not know",
                    spec.name,
                    p.name,
                    p.unit
                );
            }
        }
        for (unit, k) in [
            ("", 0),
            ("—", 0),
            ("rad", 0),
            ("1/s", 1),
            ("Hz", 1),
            ("1/s²", 2),
            ("rad/s³", 3),
            ("N·m", 2),
            ("N·m/rad", 2),
            ("N·m·s/rad", 1),
            ("N·m/(rad·s)", 3),
            ("N/m", 2),
            ("N·s/m", 1),
            ("m/N", -2),
        ] {
            assert_eq!(time_exponent(unit), k, "{unit}");
        }
    }

    /// Defaults with a time unit are the design values on a robot whose
    /// loop allows the design bandwidth, and scaled by (ω_n / design)^k on
    /// a slower one; the rest are never touched.
    #[test]
    fn defaults_with_a_time_unit_slow_down_with_the_loop() {
        let model = robots::nuaa7();
        let q0 = vec![0.1; model.dof()];
        let ctx = |lag: f64, rate: f64| BuildContext {
            model: &model,
            control_rate_hz: rate,
            filter_cutoff: None,
            velocity: Velocity::Exact,
            q0: &q0,
            actuator_lag_s: lag,
        };
        let fast = ctx(0.0, 2000.0);
        assert_eq!(fast.time_scale(), 1.0);
        let slow = ctx(0.05, 100.0);
        let a = slow.time_scale();
        assert!((a - crate::control::LAW_PHASE_BUDGET / 0.065 / crate::control::DESIGN_BANDWIDTH).abs() < 1e-12, "{a}");
        let bitde = find("BITDE").unwrap();
        let (f, s) = (
            Params::resolve(bitde.name, bitde.params, &[], &fast).unwrap(),
            Params::resolve(bitde.name, bitde.params, &[], &slow).unwrap(),
        );
        for (name, k) in [("k1", 1), ("k2", 1), ("tde_smoothing_hz", 1)] {
            let (vf, vs) = (f.vector(name).unwrap()[0], s.vector(name).unwrap()[0]);
            assert!((vs - vf * a.powi(k)).abs() < 1e-12 * vf, "{name}: {vs} vs {vf}·{a}^{k}");
        }
        let smc = find("AGSOSMC-TDE").unwrap();
        let (f, s) = (
            Params::resolve(smc.name, smc.params, &[], &fast).unwrap(),
            Params::resolve(smc.name, smc.params, &[], &slow).unwrap(),
        );
        assert_eq!(f.vector("beta").unwrap(), s.vector("beta").unwrap(), "a pure number is not scaled");
        let k0 = (f.vector("k0").unwrap()[0], s.vector("k0").unwrap()[0]);
        assert!((k0.1 - k0.0 * a.powi(3)).abs() < 1e-15, "rad/s³ scales as the cube: {k0:?}");
        // A given value is never scaled.
        let given = [("k1".to_string(), Value::Scalar(15.0))];
        assert_eq!(Params::resolve(bitde.name, bitde.params, &given, &slow).unwrap().vector("k1").unwrap()[0], 15.0);
    }

    /// Every controller builds with its defaults on every robot, under its
    /// registry name, and configures there.
    #[test]
    fn every_controller_builds_with_defaults_on_every_robot() {
        for model in [robots::ets_marse(), robots::nuaa7(), robots::pam4()] {
            let q0 = vec![0.1; model.dof()];
            for velocity in [Velocity::Exact, Velocity::Differenced { cutoff_hz: 20.0 }] {
                let ctx = BuildContext {
                    model: &model,
                    control_rate_hz: 1000.0,
                    filter_cutoff: Some(30.0),
                    velocity,
                    q0: &q0,
                    actuator_lag_s: 0.005,
                };
                for spec in REGISTRY {
                    let mut c =
                        spec.instantiate(&[], &ctx).unwrap_or_else(|e| panic!("{} on {}: {e}", spec.name, model.name));
                    assert_eq!(c.name(), spec.name);
                    assert_eq!(c.needs(), spec.needs, "{}: the law's needs differ from its entry's", spec.name);
                    standalone(c.as_mut(), &model, 1e-3)
                        .unwrap_or_else(|e| panic!("{} on {}: {e}", spec.name, model.name));
                }
            }
        }
    }

    /// Names are unique; every parameter is documented, its default valid,
    /// its search range inside its bounds.
    #[test]
    fn every_parameter_is_declared_completely() {
        for (i, spec) in REGISTRY.iter().enumerate() {
            assert!(REGISTRY[..i].iter().all(|c| c.name != spec.name), "{} registered twice", spec.name);
            assert!(!spec.source.is_empty() && !spec.summary.is_empty(), "{}: source and summary", spec.name);
            for (j, p) in spec.params.iter().enumerate() {
                let what = format!("{} {}", spec.name, p.name);
                assert!(spec.params[..j].iter().all(|q| q.name != p.name), "{what} declared twice");
                assert!(!p.meaning.is_empty(), "{what}: no meaning");
                if let ParamDefault::Value(x) = p.default {
                    assert!(
                        p.shape == Shape::Flag || p.bounds.contains(x),
                        "{what}: default {x} outside {}",
                        p.bounds.describe()
                    );
                }
                if let ParamDefault::Rule { rule, .. } = p.default {
                    assert!(!rule.is_empty(), "{what}: a rule says how");
                }
                if let Some((lo, hi)) = p.search {
                    assert!(
                        lo > 0.0 && lo < hi,
                        "{what}: search ({lo}, {hi}) must be positive and ordered (log-uniform)"
                    );
                    assert!(
                        p.bounds.contains(lo) && p.bounds.contains(hi),
                        "{what}: search ({lo}, {hi}) outside {}",
                        p.bounds.describe()
                    );
                    assert!(matches!(p.shape, Shape::Scalar | Shape::PerJoint), "{what}: only numbers are tuned");
                }
            }
        }
    }

    /// Bad parameters are refused before anything runs, naming the
    /// controller, the parameter and the value.
    #[test]
    fn bad_parameters_are_errors_naming_them() {
        let model = robots::pam4();
        let q0 = vec![0.1; 4];
        let ctx = BuildContext {
            model: &model,
            control_rate_hz: 500.0,
            filter_cutoff: None,
            velocity: Velocity::Exact,
            q0: &q0,
            actuator_lag_s: 0.0,
        };
        let cases: [(&str, &str, Value, &str); 6] = [
            ("CTC", "kq", Value::Scalar(1.0), "unknown parameter 'kq'"),
            ("CTC", "kp", Value::Scalar(-1.0), "'kp' = -1 must be in [0, ∞)"),
            ("CTC", "kp", Value::Vector(vec![1.0; 3]), "'kp' has 3 values, expected 4"),
            ("NABSMC", "nodes", Value::Scalar(2.5), "'nodes' = 2.5 must be a whole number"),
            ("NABSMC", "gravity", Value::Scalar(1.0), "'gravity' must be true or false"),
            ("BFO", "k3", Value::Vector(vec![0.5, 0.5, 0.0, 0.5, 0.5, 0.5]), "'k3' value 2 = 0 must be in (0, ∞)"),
        ];
        for (name, param, value, expected) in cases {
            let e = build(name, &[(param.to_string(), value)], &ctx).err().expect("refused").to_string();
            assert!(e.contains(name) && e.contains(expected), "{name} {param}: {e}");
        }
        assert!(find("SOSMC-TDE").err().expect("unknown").to_string().contains("SOSMC"));
    }
}

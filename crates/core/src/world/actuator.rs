//! Actuators that are not torque sources. The pneumatic artificial muscle of
//! document 001 pulls its joint one way through a cable:
//! eq. (1) `F = π r0² P [α(1 − ε)² − β]`, ε = r θ / l0 the contraction, and
//! eq. (30) `τ = r F = f(θ)·u` with u the pressure command, u ∈ [0, u_max].
//!
//! Constants follow errata 001: r0 = 0.01 m (the printed "2 cm" is the
//! diameter of the Festo MAS-20), α = 3/tan²θ0, β = 1/sin²θ0 with θ0 = 25°
//! (α ≈ 13.8, β ≈ 5.60); the printed α = 480, β = 17.58 are kept as
//! [`PamMuscle::festo_mas20_printed`] for comparison. Pressures are in bar
//! (the regulator gives 1 bar per volt).

/// One pneumatic muscle driving one joint through a pulley.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PamMuscle {
    /// Joint pulley radius r_i, m.
    pub pulley_radius: f64,
    /// Muscle inner radius r0, m.
    pub r0: f64,
    /// Nominal (uncontracted) length l0, m.
    pub l0: f64,
    /// Constant α of eq. (1), 3/tan²θ0 (dimensionless).
    pub alpha: f64,
    /// Constant β of eq. (1), 1/sin²θ0 (dimensionless).
    pub beta: f64,
    /// Largest contraction ratio ε (0.25 for the MAS-20).
    pub max_contraction: f64,
    /// Largest pressure command, bar.
    pub u_max: f64,
}

const PA_PER_BAR: f64 = 1e5;

impl PamMuscle {
    /// Festo MAS-20-300N with the formula constants of eq. (1) (errata 001).
    pub fn festo_mas20(pulley_radius: f64) -> PamMuscle {
        let theta0 = 25f64.to_radians();
        PamMuscle {
            pulley_radius,
            r0: 0.01,
            l0: 0.30,
            alpha: 3.0 / theta0.tan().powi(2),
            beta: 1.0 / theta0.sin().powi(2),
            max_contraction: 0.25,
            u_max: 6.0,
        }
    }

    /// The same muscle with the constants as printed in document 001 (α = 480, β = 17.58).
    pub fn festo_mas20_printed(pulley_radius: f64) -> PamMuscle {
        PamMuscle { alpha: 480.0, beta: 17.58, ..PamMuscle::festo_mas20(pulley_radius) }
    }

    /// Contraction ε = r θ / l0, kept in [0, max_contraction].
    pub fn contraction(&self, theta: f64) -> f64 {
        (self.pulley_radius * theta / self.l0).clamp(0.0, self.max_contraction)
    }

    /// Torque per unit pressure f(θ) = r π r0² [α(1 − ε)² − β], N·m/bar, never negative
    /// (a muscle cannot push).
    pub fn torque_gain(&self, theta: f64) -> f64 {
        let eps = self.contraction(theta);
        let area = std::f64::consts::PI * self.r0 * self.r0;
        (self.pulley_radius * area * PA_PER_BAR * (self.alpha * (1.0 - eps).powi(2) - self.beta)).max(0.0)
    }

    /// The pressure command (bar, before saturation) for joint torque `torque`
    /// at angle `theta`: eq. (30)'s static inverse u = τ / f(θ), 0 where the
    /// muscle has no force left.
    pub fn pressure_for(&self, theta: f64, torque: f64) -> f64 {
        let f = self.torque_gain(theta);
        if f > 0.0 {
            torque / f
        } else {
            0.0
        }
    }

    /// Joint torque for pressure command `u` (bar), after saturating u to [0, u_max].
    pub fn torque(&self, theta: f64, u: f64) -> f64 {
        self.torque_gain(theta) * self.saturate(u)
    }

    /// The feasible command closest to `u`; NaN maps to 0 (no pressure).
    pub fn saturate(&self, u: f64) -> f64 {
        if u.is_nan() {
            0.0
        } else {
            u.clamp(0.0, self.u_max)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mas20_force_matches_rating() {
        // errata 001: at 6 bar and ε = 0 the force is ≈ 1.56 kN (MAS-20 rated 1500 N).
        let m = PamMuscle::festo_mas20(1.0);
        let force = m.torque(0.0, 6.0);
        assert!((force - 1545.0).abs() < 20.0, "{force}");
        assert!((m.alpha - 13.80).abs() < 0.01 && (m.beta - 5.60).abs() < 0.01);
    }

    #[test]
    fn one_way_and_saturated() {
        let m = PamMuscle::festo_mas20(0.06);
        assert_eq!(m.torque(0.3, -2.0), 0.0);
        assert_eq!(m.torque(0.3, f64::NAN), 0.0);
        assert_eq!(m.torque(0.3, 50.0), m.torque(0.3, m.u_max));
        // Force falls with contraction and contraction is bounded.
        assert!(m.torque_gain(1.0) < m.torque_gain(0.2));
        assert_eq!(m.contraction(10.0), 0.25);
        assert_eq!(m.contraction(-1.0), 0.0);
    }
}

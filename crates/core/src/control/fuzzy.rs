//! A small Mamdani fuzzy-inference engine with its sets, rule table and
//! methods as data (document 001's FSMC and adaptive gain, but not
//! specialised to one table).
//!
//! Inputs and output live on the normalised universe [−1, 1] (inputs are
//! clamped to it, so the outer sets act as shoulders). Each variable has N
//! triangular sets evenly spaced on [−1, 1] (errata 001: seven sets NB…PB;
//! the figures with the exact shapes are not in the text). A rule table
//! `rules[row][col]` gives the output set for input 2 in set `row` and
//! input 1 in set `col`. Firing strength: product (PROD) or minimum (MIN)
//! of the two memberships; implication: scaling (product inference) or
//! clipping (correlation-minimum) of the output set; aggregation: maximum;
//! defuzzification: centroid of the aggregated set, by the trapezoid rule
//! on `RESOLUTION` points (exact for symmetric tables up to round-off, and
//! symmetric itself, so an odd table gives an odd surface).

/// Points of the output universe used for the centroid.
pub const RESOLUTION: usize = 401;

/// How a rule's firing strength shapes its output set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Inference {
    /// Strength = product of memberships; output set scaled by it.
    Product,
    /// Strength = minimum of memberships; output set clipped at it (correlation-minimum).
    Minimum,
}

/// Evenly spaced triangular sets on [−1, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct TriangularSets {
    /// Number of sets (≥ 2); set 0 is centred at −1, set `count − 1` at +1.
    pub count: usize,
}

impl TriangularSets {
    /// Centre of set k on [−1, 1].
    pub fn centre(&self, k: usize) -> f64 {
        -1.0 + 2.0 * k as f64 / (self.count - 1) as f64
    }

    /// Half-width of every set's base: the spacing between adjacent centres.
    pub fn half_width(&self) -> f64 {
        2.0 / (self.count - 1) as f64
    }

    /// Membership of x (clamped to [−1, 1]) in set k.
    #[inline]
    pub fn membership(&self, k: usize, x: f64) -> f64 {
        let x = x.clamp(-1.0, 1.0);
        (1.0 - (x - self.centre(k)).abs() / self.half_width()).max(0.0)
    }
}

/// A two-input, one-output Mamdani system.
#[derive(Clone, Debug, PartialEq)]
pub struct FuzzySystem {
    /// The triangular sets shared by both inputs and the output.
    pub sets: TriangularSets,
    /// rules[row = input-2 set][col = input-1 set] = output set.
    pub rules: Vec<Vec<usize>>,
    /// Firing strength and implication method.
    pub inference: Inference,
    grid: Vec<f64>,
    out_mu: Vec<Vec<f64>>,
}

/// Document 001's Table 1 (and Table 2): rows ṡ (θ̃̇) NB…PB, columns s (θ̃)
/// NB…PB, outputs 0 = NB … 6 = PB; the second row printed "PM" is NM (errata 001).
pub const TABLE_001: [[usize; 7]; 7] = [
    [6, 6, 6, 6, 5, 4, 3],
    [6, 6, 6, 5, 4, 3, 2],
    [6, 6, 5, 3, 3, 2, 1],
    [6, 5, 4, 3, 2, 1, 0],
    [5, 4, 3, 3, 1, 0, 0],
    [4, 3, 2, 1, 0, 0, 0],
    [3, 2, 1, 0, 0, 0, 0],
];

impl FuzzySystem {
    /// A system of `count` sets with rule table `rules` (`count`×`count`,
    /// entries are output set indices < `count`); an error otherwise.
    pub fn new(count: usize, rules: Vec<Vec<usize>>, inference: Inference) -> crate::error::Result<FuzzySystem> {
        let bad = |m: String| Err(crate::error::Error::argument("fuzzy rules", m));
        if count < 2 {
            return bad(format!("need at least 2 sets, got {count}"));
        }
        if rules.len() != count || rules.iter().any(|r| r.len() != count) {
            return bad(format!("the rule table must be {count}×{count}"));
        }
        if let Some(v) = rules.iter().flatten().find(|v| **v >= count) {
            return bad(format!("output set {v} does not exist (sets 0..{count})"));
        }
        let sets = TriangularSets { count };
        let grid: Vec<f64> = (0..RESOLUTION).map(|k| -1.0 + 2.0 * k as f64 / (RESOLUTION - 1) as f64).collect();
        let out_mu = (0..count).map(|o| grid.iter().map(|y| sets.membership(o, *y)).collect()).collect();
        Ok(FuzzySystem { sets, rules, inference, grid, out_mu })
    }

    /// Document 001's Table 1 with seven sets.
    pub fn table_001(inference: Inference) -> FuzzySystem {
        let rules = TABLE_001.iter().map(|r| r.to_vec()).collect();
        FuzzySystem::new(7, rules, inference).expect("the built-in table is valid")
    }

    /// Crisp output for normalised inputs x1 (columns), x2 (rows), in [−1, 1].
    /// Allocation-free: the aggregated set is accumulated point by point.
    pub fn eval(&self, x1: f64, x2: f64) -> f64 {
        let n = self.sets.count;
        // Only two adjacent sets fire per input.
        let mut firing = [(0usize, 0usize, 0.0f64); 4];
        let mut m = 0;
        for row in 0..n {
            let a = self.sets.membership(row, x2);
            if a == 0.0 {
                continue;
            }
            for col in 0..n {
                let b = self.sets.membership(col, x1);
                if b == 0.0 {
                    continue;
                }
                let w = match self.inference {
                    Inference::Product => a * b,
                    Inference::Minimum => a.min(b),
                };
                if m < firing.len() {
                    firing[m] = (row, col, w);
                    m += 1;
                }
            }
        }
        let (mut num, mut den) = (0.0, 0.0);
        for (k, y) in self.grid.iter().enumerate() {
            let mut mu: f64 = 0.0;
            for &(row, col, w) in &firing[..m] {
                let base = self.out_mu[self.rules[row][col]][k];
                let v = match self.inference {
                    Inference::Product => w * base,
                    Inference::Minimum => w.min(base),
                };
                mu = mu.max(v);
            }
            // Trapezoid rule: half weight at the ends of the universe.
            let wgt = if k == 0 || k + 1 == self.grid.len() { 0.5 } else { 1.0 };
            num += wgt * mu * y;
            den += wgt * mu;
        }
        if den > 0.0 {
            num / den
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_points() {
        for inf in [Inference::Product, Inference::Minimum] {
            let f = FuzzySystem::table_001(inf);
            // Both inputs exactly at a set centre: one rule fires with strength 1;
            // the output is that set's centroid (its centre, inner sets; the
            // clipped shoulder triangle's centroid ±(1 − 1/9) for the end sets).
            assert!(f.eval(0.0, 0.0).abs() < 1e-12); // ZO, ZO → ZE
            let c = |k: usize| -1.0 + 2.0 * k as f64 / 6.0;
            // s = PS (col 4), ṡ = ZO (row 3) → NS (set 2): centre −1/3.
            assert!((f.eval(c(4), c(3)) - c(2)).abs() < 1e-4); // grid-sampled centroid
                                                               // s = NB, ṡ = NB → PB: right-angled triangle on [2/3, 1], centroid 1 − 1/9.
            let y = f.eval(-1.0, -1.0);
            assert!((y - (1.0 - 1.0 / 9.0)).abs() < 1e-3, "{y}");
        }
        // Halfway between ZO and PS on s, ṡ = ZO: rules ZE (w = ½) and NS (w = ½);
        // product: two half-height triangles at 0 and −1/3, centroid −1/6;
        // correlation-min: both clipped at ½: trapezoids, same symmetry, centroid −1/6.
        let h = 1.0 / 6.0;
        for inf in [Inference::Product, Inference::Minimum] {
            let y = FuzzySystem::table_001(inf).eval(h, 0.0);
            assert!((y + 1.0 / 6.0).abs() < 2e-3, "{inf:?}: {y}");
        }
    }

    #[test]
    fn surface_is_odd_bounded_and_opposes_s() {
        for inf in [Inference::Product, Inference::Minimum] {
            let f = FuzzySystem::table_001(inf);
            for i in 0..=40 {
                for j in 0..=40 {
                    let (x1, x2) = (-1.2 + 0.06 * i as f64, -1.2 + 0.06 * j as f64);
                    let y = f.eval(x1, x2);
                    assert!(y.abs() <= 1.0);
                    assert!((y + f.eval(-x1, -x2)).abs() < 1e-9, "odd at ({x1}, {x2})");
                }
                let s = -1.0 + 0.05 * i as f64;
                assert!(s * f.eval(s, 0.0) <= 1e-12, "s·FSMC(s, 0) ≤ 0 at {s}");
            }
        }
    }

    #[test]
    fn bad_tables_are_errors() {
        assert!(FuzzySystem::new(3, vec![vec![0, 1, 2]; 2], Inference::Product).is_err());
        assert!(FuzzySystem::new(3, vec![vec![0, 1, 5]; 3], Inference::Product).is_err());
    }
}

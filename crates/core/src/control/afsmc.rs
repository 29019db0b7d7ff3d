//! AFSMC, document 001: FSMC with the reaching gains k_r(i) from a second
//! fuzzy system on the normalised error and its rate (Table 2), see `fsmc.rs`.

use super::fsmc::Fsmc;

/// AFSMC with gain bounds `kr_max` (N·m) and error scales (rad, rad/s).
pub fn afsmc(lambda: Vec<f64>, kr_max: Vec<f64>, s_scale: f64, sd_scale: f64, e_scale: f64, ed_scale: f64) -> Fsmc {
    Fsmc::new(lambda, kr_max, s_scale, sd_scale, Some((e_scale, ed_scale)))
}

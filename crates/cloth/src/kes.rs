//! KES (Kawabata Evaluation System) values and their conversion to SI, done once, here.

use serde::{Deserialize, Serialize};

/// gf·cm²/cm → N·m (bending rigidity per unit width).
pub const BEND_KES_TO_NM: f64 = 9.80665e-5;
/// gf/(cm·deg) → N/m per radian (shear rigidity per unit width).
pub const SHEAR_KES_TO_N_M_RAD: f64 = 0.980665 * 180.0 / std::f64::consts::PI;
/// gf·cm/cm → N (bending hysteresis 2HB).
pub const BEND_HYST_KES_TO_N: f64 = 9.80665e-3;
/// gf/cm → N/m (shear hysteresis 2HG).
pub const SHEAR_HYST_KES_TO_N_M: f64 = 0.980665;
/// mg/cm² → kg/m² (areal density W).
pub const WEIGHT_KES_TO_KG_M2: f64 = 0.01;

/// A fabric's KES mechanics as measured, in KES units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KesValues {
    /// Bending rigidity B along the warp, gf·cm²/cm.
    pub bend_warp: f64,
    /// Bending rigidity B along the weft, gf·cm²/cm.
    pub bend_weft: f64,
    /// Shear rigidity G, gf/(cm·deg).
    pub shear: f64,
    /// Bending hysteresis 2HB, gf·cm/cm (optional).
    #[serde(default)]
    pub bend_hysteresis: Option<f64>,
    /// Shear hysteresis 2HG, gf/cm (optional).
    #[serde(default)]
    pub shear_hysteresis: Option<f64>,
    /// Areal density W, mg/cm² (1 mg/cm² = 10 g/m²).
    pub weight_mg_cm2: f64,
}

impl KesValues {
    /// Mean bending rigidity per unit width in N·m (KES B × 9.80665e-5).
    pub fn bend_rigidity_nm(&self) -> f64 {
        0.5 * (self.bend_warp + self.bend_weft) * BEND_KES_TO_NM
    }

    /// Shear rigidity per unit width in N/m per radian (KES G × 56.188).
    pub fn shear_rigidity_n_m(&self) -> f64 {
        self.shear * SHEAR_KES_TO_N_M_RAD
    }

    /// Areal density in kg/m² (KES W × 0.01).
    pub fn areal_density_kg_m2(&self) -> f64 {
        self.weight_mg_cm2 * WEIGHT_KES_TO_KG_M2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shear_factor_matches_design_value() {
        // docs/reference-values.md: 1 gf/(cm·deg) = 56.188 N/m per radian.
        assert!((SHEAR_KES_TO_N_M_RAD - 56.188).abs() < 5e-4);
    }
}

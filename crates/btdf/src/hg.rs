//! The Henyey–Greenstein phase function in the DESIGN.md convention (θ between the incident
//! propagation direction and the outgoing direction).

use std::f64::consts::PI;

/// A Henyey–Greenstein lobe with asymmetry `g` = ⟨cosθ⟩ ∈ [−1, 1].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HenyeyGreenstein {
    /// Asymmetry parameter, the mean cosine of the scattering angle.
    pub g: f64,
}

impl HenyeyGreenstein {
    pub fn new(g: f64) -> Self {
        Self { g }
    }

    /// Phase function value per steradian given `one_minus_cos` = 1 − cosθ ∈ [0, 2].
    ///
    /// Uses the cancellation-free denominator (1−g)² + 2g(1−cosθ) and the factor
    /// 1−g² = (1−g)(1+g). Finite for |g| < 1; see the module notes for |g| = 1.
    pub fn eval_one_minus_cos(&self, one_minus_cos: f64) -> f64 {
        let g = self.g;
        let denom = (1.0 - g) * (1.0 - g) + 2.0 * g * one_minus_cos;
        (1.0 - g) * (1.0 + g) / (4.0 * PI * denom * denom.sqrt())
    }
}

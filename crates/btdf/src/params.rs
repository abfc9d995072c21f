//! Parameter value types shared by the models, the fit, the fabric files and the analysis.

use serde::{Deserialize, Serialize};

/// Parameters of the paper's woven-fabric BTDF, eq. (3):
/// `I_out = I_D + k_d·I_in·e^{−τ}·ph(g_diff)·ρ + k_s·I_in·e^{−τ}·ph(g_spec)·ρ`.
///
/// Read (with I_in = 1) as a BTDF in 1/sr, see [`WovenBtdfParams::eval`] in `woven.rs` for the
/// exact interpretation, including that of the gap light `I_D`.
///
/// **Identifiability.** k_d, k_s, τ and ρ enter the baseline model only through the products
/// [`WovenBtdfParams::a_d`] = k_d·e^{−τ}·ρ and [`WovenBtdfParams::a_s`] = k_s·e^{−τ}·ρ: no data
/// can separate them (docs/reference-values.md, "Woven BTDF identifiability"). The gradient of
/// [`WovenBtdfParams::eval_with_gradient`] shows it: its k_d, k_s, τ, ρ columns are linearly
/// dependent. Fit the products (e.g. with [`WovenBtdfParams::from_products`], τ = 0, ρ = 1) or
/// fix τ and ρ from yarn measurements. Only the [`crate::PathLength::Secant`] extension, where
/// the attenuation depends on incidence, makes τ separable from k·ρ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WovenBtdfParams {
    /// `I_D`: light passing through the gaps between yarns, as the paper's additive constant: a
    /// BTDF value in 1/sr, the same for every transmitted direction (and, in the baseline, every
    /// incidence); it carries π·I_D of the incident power. See [`crate::GapModel`].
    pub gap_transmittance: f64,
    /// `k_d`: weight of the diffuse transmission lobe, dimensionless, ≥ 0.
    pub k_d: f64,
    /// `k_s`: weight of the directional (specular) transmission lobe, dimensionless, ≥ 0.
    pub k_s: f64,
    /// `τ`: optical thickness of the yarn, dimensionless, ≥ 0.
    pub tau: f64,
    /// `ρ`: yarn density / fill factor, dimensionless, ≥ 0.
    pub rho: f64,
    /// `g_diff`: Henyey–Greenstein asymmetry of the diffuse lobe, in (−1, 1).
    pub g_diff: f64,
    /// `g_spec`: Henyey–Greenstein asymmetry of the directional lobe, in (−1, 1).
    pub g_spec: f64,
}

impl WovenBtdfParams {
    /// Names of the fields in declaration order, the order of the gradient of
    /// [`WovenBtdfParams::eval_with_gradient`] and of [`WovenBtdfParams::to_array`].
    pub const PARAM_NAMES: [&'static str; 7] = [
        "gap_transmittance",
        "k_d",
        "k_s",
        "tau",
        "rho",
        "g_diff",
        "g_spec",
    ];

    /// The identifiable weight of the diffuse lobe, a_d = k_d·e^{−τ}·ρ.
    pub fn a_d(&self) -> f64 {
        self.k_d * (-self.tau).exp() * self.rho
    }

    /// The identifiable weight of the directional lobe, a_s = k_s·e^{−τ}·ρ.
    pub fn a_s(&self) -> f64 {
        self.k_s * (-self.tau).exp() * self.rho
    }

    /// Parameters from the identifiable products: τ = 0, ρ = 1, k_d = a_d, k_s = a_s.
    pub fn from_products(
        gap_transmittance: f64,
        a_d: f64,
        a_s: f64,
        g_diff: f64,
        g_spec: f64,
    ) -> Self {
        Self {
            gap_transmittance,
            k_d: a_d,
            k_s: a_s,
            tau: 0.0,
            rho: 1.0,
            g_diff,
            g_spec,
        }
    }

    /// The fields in declaration order.
    pub fn to_array(&self) -> [f64; 7] {
        [
            self.gap_transmittance,
            self.k_d,
            self.k_s,
            self.tau,
            self.rho,
            self.g_diff,
            self.g_spec,
        ]
    }

    /// Inverse of [`WovenBtdfParams::to_array`].
    pub fn from_array(p: [f64; 7]) -> Self {
        let [gap_transmittance, k_d, k_s, tau, rho, g_diff, g_spec] = p;
        Self {
            gap_transmittance,
            k_d,
            k_s,
            tau,
            rho,
            g_diff,
            g_spec,
        }
    }

    /// Checks that every field is finite and in its physical range (I_D, k, τ, ρ ≥ 0,
    /// g ∈ [−1, 1]); the error names the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (name, value) in Self::PARAM_NAMES.iter().zip(self.to_array()) {
            let ok = match *name {
                "g_diff" | "g_spec" => (-1.0..=1.0).contains(&value),
                _ => value >= 0.0 && value.is_finite(),
            };
            if !ok {
                return Err(ParamError::OutOfRange {
                    field: name,
                    value,
                    expected: if name.starts_with("g_") {
                        "a finite number in [-1, 1]"
                    } else {
                        "a finite number >= 0"
                    },
                });
            }
        }
        Ok(())
    }
}

/// A model parameter is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A field is NaN, infinite or outside its physical range.
    #[error("parameter `{field}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// Microfacet normal distribution of the specular BRDF lobe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MicrofacetDistribution {
    #[default]
    Ggx,
    Beckmann,
}

/// Reflection side of a fabric: Cook–Torrance microfacet specular + Lambert diffuse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrdfParams {
    /// Lambertian diffuse reflectance (albedo of the diffuse lobe), in [0, 1].
    pub diffuse_reflectance: f64,
    /// The paper's "specular reflection rate": weight of the microfacet lobe, in [0, 1].
    pub specular_rate: f64,
    /// Microfacet roughness α (GGX/Beckmann width), in (0, 1].
    pub roughness: f64,
    /// Normal distribution of the microfacet lobe.
    #[serde(default)]
    pub distribution: MicrofacetDistribution,
}

/// The scalar optical quantities the impression analysis and the optic→motion model use.
/// All are hemispherical fractions of incident power at normal incidence, dimensionless.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OpticalSummary {
    /// Fraction reflected by the specular (microfacet) lobe.
    pub specular_reflectance: f64,
    /// Fraction reflected diffusely.
    pub diffuse_reflectance: f64,
    /// Fraction transmitted in the directional lobe plus gap light (near straight-through).
    pub directional_transmittance: f64,
    /// Fraction transmitted by the diffuse lobe.
    pub diffuse_transmittance: f64,
}

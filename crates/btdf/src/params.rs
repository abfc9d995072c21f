//! Parameter value types shared by the models, the fit, the fabric files and the analysis.

use serde::{Deserialize, Serialize};

/// Parameters of the paper's woven-fabric BTDF, eq. (3):
/// `I_out = I_D + k_d·I_in·e^{−τ}·ph(g_diff)·ρ + k_s·I_in·e^{−τ}·ph(g_spec)·ρ`.
///
/// Only the products `a_d = k_d·e^{−τ}·ρ` and `a_s = k_s·e^{−τ}·ρ` are identifiable from
/// scattering data (see DESIGN.md, "Identifiability").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WovenBtdfParams {
    /// `I_D`: light passing through the gaps between yarns (see the woven model's docs for its
    /// exact interpretation), dimensionless.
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

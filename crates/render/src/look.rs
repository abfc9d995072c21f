//! A fabric's look: its measured optics (an area-averaged BTDF and BRDF) split between the lace
//! pattern's holes and its yarn so that no light is counted twice.
//!
//! # Sharing the gap light between the holes and I_D
//!
//! A goniometer sees the lace through a spot much larger than the pattern, so the measured BTDF
//! f = I_D·O(θi) + lobes and the BRDF are averages over holes and yarn. The renderer resolves the
//! pattern: a texel with yarn coverage c ∈ [0, 1] (mean over the pattern 1 − h, h the openness)
//! is drawn as a hole part (1 − c) that passes t_h(θ) straight through — the view continues to
//! what lies behind; the rest of the light falling on a hole is lost (the fine net of a real
//! lace opening scatters it too little to matter) — and a yarn part weighted c/(1 − h) that
//! scatters with the yarn BTDF f_y and the measured BRDF. What the holes pass straight through
//! is the fabric's see-through light, which the optics hold in one of two ways:
//!
//! * **A fitted direct term** ([`lacelab_btdf::DirectModel::Holes`]: T_dir(θ) of the incident
//!   power passes unscattered; I_D is then fitted beside it as the uniform part of the
//!   *scattered* light). The holes take it: t_h = min(1, T_dir(θ)/h). The yarn keeps the whole
//!   scattered BTDF and, where the pattern is less open than the fabric measured (T_dir > h),
//!   the direct light the holes cannot hold as a uniform term:
//!   f_y = f + max(0, T_dir(θi) − h)/π.
//! * **No direct term** (the paper's model: the see-through light is inside I_D). The holes
//!   take the gap light: t_h = min(1, π·I_D·O(θ)/h), and the yarn scatters with
//!   f_y = f − min(h/π, I_D·O(θi)) (the measured BTDF less the gap light the holes already
//!   carry).
//!
//! Both are f_y = f − s(θi), s = [`FabricLook::gap_carried_by_holes`] (negative in the first case
//! when the yarn receives direct light). Averaged over the pattern, light from wi leaves as hole
//! light h·t_h plus yarn light T_scattered(wi) − π·s: with a direct term
//! min(h, T_dir) + T_scattered + max(0, T_dir − h) = T_scattered + T_dir, without one
//! min(h, π·I_D·O) + T_model − min(h, π·I_D·O) = T_model — exactly the measured transmittance,
//! whatever h is: the see-through light is carried by the holes up to their area and by a uniform
//! yarn term beyond it, never twice. Without a pattern (h = 0) the yarn carries everything. The
//! tests `pattern_average_conserves_the_measured_transmittance` and
//! `pattern_average_conserves_direct_plus_scattered_transmittance` check both, and both render
//! paths are checked against L·(T + R) under a uniform surround.

use std::f64::consts::PI;

use glam::DVec3;
use lacelab_btdf::{BrdfParams, DirectModel, GapModel, HenyeyGreenstein, WovenModel};

use crate::error::RenderError;
use crate::pattern::LacePattern;

/// Optics and pattern of one fabric as the renderer draws it.
#[derive(Debug, Clone, PartialEq)]
pub struct FabricLook {
    pub btdf: WovenModel,
    pub brdf: BrdfParams,
    pattern: LacePattern,
    /// The pattern's mean hole fraction, computed once.
    openness: f64,
}

impl FabricLook {
    pub fn new(
        btdf: WovenModel,
        brdf: BrdfParams,
        pattern: LacePattern,
    ) -> Result<Self, RenderError> {
        btdf.validate().map_err(|e| RenderError::Invalid {
            field: "btdf",
            reason: e.to_string(),
        })?;
        let b = &brdf;
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !(ok(b.diffuse_reflectance, 0.0, 1.0)
            && ok(b.specular_rate, 0.0, 1.0)
            && ok(b.roughness, 0.0, 1.0))
        {
            return Err(RenderError::Invalid {
                field: "brdf",
                reason: format!("{b:?} has a value outside [0, 1]"),
            });
        }
        let h = pattern.openness();
        if h >= 0.999 {
            return Err(RenderError::Invalid {
                field: "pattern",
                reason: format!("openness {h:.4} leaves no yarn to draw"),
            });
        }
        Ok(Self {
            btdf,
            brdf,
            pattern,
            openness: h,
        })
    }

    pub fn pattern(&self) -> &LacePattern {
        &self.pattern
    }

    /// The pattern's hole fraction h.
    pub fn openness(&self) -> f64 {
        self.openness
    }

    /// Weight of the yarn part per unit coverage, 1/(1 − h).
    pub fn yarn_weight(&self) -> f64 {
        1.0 / (1.0 - self.openness())
    }

    /// I_D·O(θ) for |cosθ| = `mu`, 1/sr.
    pub fn gap_btdf(&self, mu: f64) -> f64 {
        self.btdf.params.gap_transmittance * self.btdf.gap_factor(mu).0
    }

    /// Whether the optics hold a fitted direct (see-through) term, which the holes then take.
    pub fn has_direct_term(&self) -> bool {
        matches!(self.btdf.direct, DirectModel::Holes { .. })
    }

    /// The see-through light of the optics for |cosθ| = `mu`, as a fraction of the incident
    /// power: the direct term T_dir(θ) when there is one, else the gap light π·I_D·O(θ).
    pub fn see_through(&self, mu: f64) -> f64 {
        if self.has_direct_term() {
            self.btdf.direct_transmittance(mu)
        } else {
            PI * self.gap_btdf(mu)
        }
    }

    /// Straight-through transmittance of a hole seen along a direction with |cosθ| = `mu`:
    /// min(1, see-through / h).
    pub fn hole_transmittance(&self, mu: f64) -> f64 {
        let h = self.openness();
        if h <= 0.0 {
            0.0
        } else {
            (self.see_through(mu) / h).min(1.0)
        }
    }

    /// What the yarn BTDF has less than the measured one, s(θi) (see the module doc): without a
    /// direct term the gap light the holes carry, min(h/π, I_D·O); with one
    /// −max(0, T_dir − h)/π, the direct light the holes cannot hold (≤ 0).
    pub fn gap_carried_by_holes(&self, mu: f64) -> f64 {
        let h = self.openness();
        if self.has_direct_term() {
            -(self.btdf.direct_transmittance(mu) - h).max(0.0) / PI
        } else {
            (h / PI).min(self.gap_btdf(mu))
        }
    }

    /// The yarn BTDF f_y(wi, wo) in 1/sr (local frame, normal +z); 0 for non-transmission pairs.
    pub fn yarn_btdf(&self, wi: DVec3, wo: DVec3) -> f64 {
        if wi.z * wo.z >= 0.0 {
            return 0.0;
        }
        (self.btdf.eval(wi, wo) - self.gap_carried_by_holes(wi.z.abs())).max(0.0)
    }

    /// The yarn's uniform BTDF I_D·O(θi) − s(θi), 1/sr ([`FabricLook::gap_carried_by_holes`]).
    pub fn residual_gap(&self, mu: f64) -> f64 {
        (self.gap_btdf(mu) - self.gap_carried_by_holes(mu)).max(0.0)
    }

    /// Weights of the yarn BTDF's three parts as they scale each sampled lobe: diffuse lobe
    /// k_d·ρ·e^{−τ·path}, directional lobe k_s·ρ·e^{−τ·path} for |cosθi| = `mu`.
    pub fn lobe_weights(&self, mu: f64) -> (f64, f64) {
        let p = &self.btdf.params;
        let att = (-p.tau * self.btdf.path_factor(mu)).exp() * p.rho;
        (p.k_d * att, p.k_s * att)
    }

    pub fn diffuse_lobe(&self) -> HenyeyGreenstein {
        HenyeyGreenstein::new(self.btdf.params.g_diff)
    }

    pub fn directional_lobe(&self) -> HenyeyGreenstein {
        HenyeyGreenstein::new(self.btdf.params.g_spec)
    }

    /// Aspect of the occluded gap model, 0 for the uniform one (for the shader).
    pub(crate) fn gap_aspect(&self) -> f64 {
        match self.btdf.gap {
            GapModel::Uniform => 0.0,
            GapModel::Occluded { aspect } => aspect,
        }
    }
}

/// ∫ f(w)|cosθ| dω over the back hemisphere (z < 0) by the midpoint rule on an `n_t` × `n_p`
/// grid in (|cos θ|, φ): the brute-force reference of the tests for the yarn's transmitted
/// fractions, either direction held fixed (a narrow lobe needs a finer grid, its rings near the
/// pole).
#[cfg(test)]
pub(crate) fn back_hemisphere_integral(n_t: usize, n_p: usize, f: impl Fn(DVec3) -> f64) -> f64 {
    let mut sum = 0.0;
    for i in 0..n_t {
        let mu = (i as f64 + 0.5) / n_t as f64;
        let s = (1.0 - mu * mu).sqrt();
        for j in 0..n_p {
            let phi = 2.0 * PI * (j as f64 + 0.5) / n_p as f64;
            sum += f(DVec3::new(s * phi.cos(), s * phi.sin(), -mu)) * mu;
        }
    }
    sum * (1.0 / n_t as f64) * (2.0 * PI / n_p as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pattern::Motif;
    use lacelab_btdf::{MicrofacetDistribution, WovenBtdfParams};

    pub(crate) fn middle() -> (WovenModel, BrdfParams) {
        (
            WovenModel::baseline(WovenBtdfParams {
                gap_transmittance: 0.057,
                k_d: 0.45,
                k_s: 0.30,
                tau: 0.8,
                rho: 0.70,
                g_diff: 0.25,
                g_spec: 0.85,
            }),
            BrdfParams {
                diffuse_reflectance: 0.38,
                specular_rate: 0.05,
                roughness: 0.35,
                distribution: MicrofacetDistribution::Ggx,
            },
        )
    }

    /// ∫ f_y(wi, wo)|cosθi| dωi over the back hemisphere by brute-force midpoint quadrature.
    fn yarn_transmittance(look: &FabricLook, wo: DVec3) -> f64 {
        back_hemisphere_integral(800, 200, |wi| look.yarn_btdf(wi, wo))
    }

    #[test]
    fn pattern_average_conserves_the_measured_transmittance() {
        let (btdf, brdf) = middle();
        // Openness below, at and above π·I_D = 0.179.
        for h in [0.0, 0.1, 0.179, 0.28, 0.6] {
            let pattern = LacePattern::procedural(Motif::Floral, h, 0.08).expect("pattern");
            let look = FabricLook::new(btdf, brdf, pattern).expect("look");
            let h = look.openness();
            for theta_deg in [0.0f64, 30.0, 60.0] {
                let t = theta_deg.to_radians();
                let wo = DVec3::new(t.sin(), 0.0, t.cos());
                let holes = h * look.hole_transmittance(wo.z);
                let yarn = (1.0 - h) * look.yarn_weight() * yarn_transmittance(&look, wo);
                // The baseline BTDF is symmetric in (wi, wo): T(wo) = T(wi = wo mirrored).
                let measured = btdf.hemispherical_transmittance(DVec3::new(-wo.x, 0.0, -wo.z));
                assert!(
                    ((holes + yarn) / measured - 1.0).abs() < 2e-3,
                    "h {h}, θ {theta_deg}: holes {holes} + yarn {yarn} vs {measured}"
                );
            }
        }
    }

    /// ∫ f_y(wi, wo)|cosθo| dωo over the back hemisphere for light from `wi`.
    fn yarn_transmittance_from(look: &FabricLook, wi: DVec3) -> f64 {
        back_hemisphere_integral(800, 200, |wo| look.yarn_btdf(wi, wo))
    }

    /// Optics with a fitted direct term beside the scattered part (occluded gaps too).
    fn with_direct() -> WovenModel {
        let (mut btdf, _) = middle();
        btdf.params.gap_transmittance = 0.012;
        btdf.gap = GapModel::Occluded { aspect: 0.2 };
        btdf.direct = DirectModel::Holes {
            openness: 0.14,
            aspect: 0.6,
        };
        btdf
    }

    #[test]
    fn pattern_average_conserves_direct_plus_scattered_transmittance() {
        let btdf = with_direct();
        let (_, brdf) = middle();
        // Openness below, near and above the direct term's 0.14 at normal incidence.
        for h in [0.0, 0.05, 0.14, 0.3] {
            let pattern = LacePattern::procedural(Motif::Floral, h, 0.08).expect("pattern");
            let look = FabricLook::new(btdf, brdf, pattern).expect("look");
            assert!(look.has_direct_term());
            let h = look.openness();
            for theta_deg in [0.0f64, 30.0, 60.0] {
                let t = theta_deg.to_radians();
                // Light from the front at θ; holes pass it straight through, the yarn scatters.
                let wi = DVec3::new(t.sin(), 0.0, t.cos());
                let holes = h * look.hole_transmittance(wi.z);
                let yarn = (1.0 - h) * look.yarn_weight() * yarn_transmittance_from(&look, wi);
                let direct = btdf.direct_transmittance(wi.z);
                let total = btdf.hemispherical_transmittance(wi);
                assert!(
                    ((holes + yarn) / total - 1.0).abs() < 2e-3,
                    "h {h}, θ {theta_deg}: holes {holes} + yarn {yarn} vs direct {direct} + \
                     scattered {}",
                    total - direct
                );
                // The holes carry the direct light up to their area, never the scattered I_D.
                assert!((holes - direct.min(h)).abs() < 1e-12, "{holes} vs {direct}");
            }
        }
        // A pattern at least as open as the fabric: the yarn is the scattered BTDF itself.
        let pattern = LacePattern::procedural(Motif::Net, 0.3, 0.05).expect("pattern");
        let look = FabricLook::new(btdf, brdf, pattern).expect("look");
        let wi = DVec3::new(0.3, 0.1, 0.9).normalize();
        let wo = DVec3::new(-0.2, 0.4, -0.8).normalize();
        assert_eq!(look.yarn_btdf(wi, wo), btdf.eval(wi, wo));
        assert_eq!(look.residual_gap(wi.z), look.gap_btdf(wi.z));
    }

    #[test]
    fn holes_never_pass_more_than_all_light() {
        let (btdf, brdf) = middle();
        for model in [btdf, with_direct()] {
            for h in [0.01, 0.05, 0.179, 0.5, 0.95] {
                let pattern = LacePattern::procedural(Motif::Net, h, 0.05).expect("pattern");
                let look = FabricLook::new(model, brdf, pattern).expect("look");
                for mu in [0.0, 0.3, 1.0] {
                    let t = look.hole_transmittance(mu);
                    assert!((0.0..=1.0).contains(&t));
                    assert!(look.residual_gap(mu) >= 0.0);
                }
            }
        }
    }

    #[test]
    fn solid_fabric_is_the_measured_model() {
        let (btdf, brdf) = middle();
        let look = FabricLook::new(btdf, brdf, LacePattern::solid()).expect("look");
        assert_eq!(look.openness(), 0.0);
        let wi = DVec3::new(0.3, 0.1, -0.9).normalize();
        let wo = DVec3::new(-0.2, 0.4, 0.8).normalize();
        assert_eq!(look.yarn_btdf(wi, wo), btdf.eval(wi, wo));
        assert_eq!(look.hole_transmittance(1.0), 0.0);
    }
}

//! The handful of scalar optical quantities the impression analysis and the optic→motion model
//! use: hemispherical fractions at normal incidence.

use std::f64::consts::PI;

use crate::hg::HenyeyGreenstein;
use crate::params::{BrdfParams, OpticalSummary, WovenBtdfParams};

/// Hemispherical fractions of the power arriving along the normal (θi = 0), each
/// ∫ f·|cosθo| dωo of one component over its hemisphere:
///
/// - `directional_transmittance` = π·I_D (the gap light, uniform in the baseline) +
///   a_s·C(g_spec), the directional lobe;
/// - `diffuse_transmittance` = a_d·C(g_diff), the diffuse lobe;
/// - `specular_reflectance` = k_s·(albedo of the microfacet lobe at normal incidence);
/// - `diffuse_reflectance` = ρ_d;
///
/// with C(g) = [`HenyeyGreenstein::forward_cosine_fraction`] and a_d, a_s the identifiable
/// products ([`WovenBtdfParams::a_d`]). Reflectances are 0 without a BRDF. The extensions of
/// [`crate::WovenModel`] do not change any of these at normal incidence.
pub fn optical_summary(btdf: &WovenBtdfParams, brdf: Option<&BrdfParams>) -> OpticalSummary {
    let c = |g: f64| HenyeyGreenstein::new(g).forward_cosine_fraction();
    let (specular_reflectance, diffuse_reflectance) = match brdf {
        Some(b) => (
            b.specular_rate * b.specular_albedo(1.0),
            b.diffuse_reflectance,
        ),
        None => (0.0, 0.0),
    };
    OpticalSummary {
        specular_reflectance,
        diffuse_reflectance,
        directional_transmittance: PI * btdf.gap_transmittance + btdf.a_s() * c(btdf.g_spec),
        diffuse_transmittance: btdf.a_d() * c(btdf.g_diff),
    }
}

impl OpticalSummary {
    /// Total transmittance at normal incidence.
    pub fn transmittance(&self) -> f64 {
        self.directional_transmittance + self.diffuse_transmittance
    }

    /// Total reflectance at normal incidence.
    pub fn reflectance(&self) -> f64 {
        self.specular_reflectance + self.diffuse_reflectance
    }

    /// 1 − T − R: what the fabric absorbs; negative means the parameters create energy.
    pub fn absorptance(&self) -> f64 {
        1.0 - self.transmittance() - self.reflectance()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::MicrofacetDistribution;
    use crate::quad;
    use glam::DVec3;

    fn btdf() -> WovenBtdfParams {
        WovenBtdfParams {
            gap_transmittance: 0.03,
            k_d: 0.35,
            k_s: 0.45,
            tau: 0.3,
            rho: 0.9,
            g_diff: 0.1,
            g_spec: 0.9,
        }
    }

    /// ∫ over a hemisphere of h(wo)·|cosθo| by 2D Gauss–Legendre, θo pieces refined toward 0.
    fn hemisphere(z_sign: f64, h: impl Fn(DVec3) -> f64) -> f64 {
        let mut edges = vec![PI / 2.0];
        let mut x = PI / 4.0;
        while x > 1e-7 {
            edges.push(x);
            x *= 0.25;
        }
        edges.push(0.0);
        edges
            .windows(2)
            .map(|w| {
                quad::integrate(w[1], w[0], |t| {
                    let (st, ct) = t.sin_cos();
                    quad::integrate_composite(0.0, 2.0 * PI, 4, |phi| {
                        h(DVec3::new(st * phi.cos(), st * phi.sin(), z_sign * ct))
                    }) * ct
                        * st
                })
            })
            .sum()
    }

    #[test]
    fn summary_matches_quadrature_of_each_component() {
        let p = btdf();
        let brdf = BrdfParams {
            diffuse_reflectance: 0.2,
            specular_rate: 0.05,
            roughness: 0.3,
            distribution: MicrofacetDistribution::Ggx,
        };
        let s = optical_summary(&p, Some(&brdf));
        let wi = DVec3::Z;
        let only = |gap, k_d, k_s| WovenBtdfParams {
            gap_transmittance: gap,
            k_d,
            k_s,
            ..p
        };
        let directional = only(p.gap_transmittance, 0.0, p.k_s);
        let diffuse = only(0.0, p.k_d, 0.0);
        let t_dir = hemisphere(-1.0, |wo| directional.eval(wi, wo));
        let t_diff = hemisphere(-1.0, |wo| diffuse.eval(wi, wo));
        assert!(
            (s.directional_transmittance - t_dir).abs() < 1e-8,
            "{s:?} vs {t_dir}"
        );
        assert!(
            (s.diffuse_transmittance - t_diff).abs() < 1e-8,
            "{s:?} vs {t_diff}"
        );
        let spec_only = BrdfParams {
            diffuse_reflectance: 0.0,
            ..brdf
        };
        let r_spec = hemisphere(1.0, |wo| spec_only.eval(wi, wo));
        assert!(
            (s.specular_reflectance - r_spec).abs() < 1e-6,
            "{s:?} vs {r_spec}"
        );
        assert_eq!(s.diffuse_reflectance, 0.2);
        // The fabric absorbs something and creates nothing.
        assert!(s.absorptance() > 0.0 && s.absorptance() < 1.0, "{s:?}");
        let t_total = hemisphere(-1.0, |wo| p.eval(wi, wo));
        assert!((s.transmittance() - t_total).abs() < 1e-8);
    }

    #[test]
    fn no_brdf_means_no_reflection() {
        let s = optical_summary(&btdf(), None);
        assert_eq!((s.specular_reflectance, s.diffuse_reflectance), (0.0, 0.0));
        assert!(s.directional_transmittance > 0.0);
    }
}

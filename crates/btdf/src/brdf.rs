//! The reflection side of a fabric: Cook–Torrance microfacet specular (GGX or Beckmann, Smith
//! height-correlated masking-shadowing) plus Lambert diffuse.
//!
//! f(wi, wo) = ρ_d/π + k_s·D(h)·G₂(wi, wo) / (4·|cosθi|·|cosθo|),  h = (wi + wo)/|wi + wo|,
//!
//! for wi, wo on the same side of the fabric (0 otherwise; either side works, only |z| enters).
//! ρ_d is `diffuse_reflectance`, k_s the paper's "specular reflection rate" (`specular_rate`):
//! it stands where the Fresnel factor would, as an angle-independent reflectance of the facets.
//! The single-scattering microfacet lobe loses the energy of inter-reflections, so its albedo is
//! ≤ 1 and the whole BRDF's albedo is ≤ ρ_d + k_s: with ρ_d + k_s ≤ 1 it conserves energy.
//! The model is reciprocal (D, G₂ and the denominator are symmetric in wi, wo).

use std::f64::consts::PI;

use glam::DVec3;

use crate::hg::Sample;
use crate::params::{BrdfParams, MicrofacetDistribution};
use crate::quad;

/// Roughness below this is raised to it (keeps D finite; α = 1e-4 is a mirror at any display).
const MIN_ROUGHNESS: f64 = 1e-4;

impl BrdfParams {
    fn alpha(&self) -> f64 {
        self.roughness.max(MIN_ROUGHNESS)
    }

    /// Microfacet normal distribution D(h) in 1/sr for a half vector with cosθh = `cos_h`
    /// (normalised so that ∫ D(h) cosθh dωh = 1).
    pub fn distribution_eval(&self, cos_h: f64) -> f64 {
        let a2 = self.alpha() * self.alpha();
        let c2 = (cos_h * cos_h).min(1.0);
        if c2 <= 0.0 {
            return 0.0;
        }
        match self.distribution {
            MicrofacetDistribution::Ggx => {
                let t = c2 * (a2 - 1.0) + 1.0;
                a2 / (PI * t * t)
            }
            MicrofacetDistribution::Beckmann => {
                let tan2 = (1.0 - c2) / c2;
                (-tan2 / a2).exp() / (PI * a2 * c2 * c2)
            }
        }
    }

    /// Smith Λ for a direction with |cosθ| = `cos_theta` (G₁ = 1/(1+Λ)).
    /// GGX: (√(1+α²tan²θ) − 1)/2. Beckmann (exact): with a = 1/(α tanθ),
    /// (e^{−a²}/(a√π) − erfc(a))/2; 0 beyond a = 8 where both terms are below 1e-28.
    pub fn smith_lambda(&self, cos_theta: f64) -> f64 {
        let c = cos_theta.abs().min(1.0);
        if c >= 1.0 {
            return 0.0;
        }
        if c <= 0.0 {
            return f64::INFINITY;
        }
        let tan = (1.0 - c * c).sqrt() / c;
        let alpha = self.alpha();
        match self.distribution {
            MicrofacetDistribution::Ggx => {
                let x = alpha * tan;
                // (√(1+x²) − 1)/2 written without cancellation for small x.
                0.5 * x * x / ((1.0 + x * x).sqrt() + 1.0)
            }
            MicrofacetDistribution::Beckmann => {
                let a = 1.0 / (alpha * tan);
                if a > 8.0 {
                    0.0
                } else {
                    0.5 * ((-a * a).exp() / (a * PI.sqrt()) - statrs::function::erf::erfc(a))
                }
            }
        }
    }

    /// Height-correlated Smith masking-shadowing G₂ = 1/(1 + Λ(wi) + Λ(wo)).
    pub fn masking_shadowing(&self, wi: DVec3, wo: DVec3) -> f64 {
        1.0 / (1.0 + self.smith_lambda(wi.z) + self.smith_lambda(wo.z))
    }

    /// The BRDF in 1/sr; 0 unless `wi`, `wo` (unit, pointing away from the surface) are on the
    /// same side.
    pub fn eval(&self, wi: DVec3, wo: DVec3) -> f64 {
        if wi.z * wo.z <= 0.0 {
            return 0.0;
        }
        let diffuse = self.diffuse_reflectance / PI;
        diffuse + self.specular_rate * self.specular_lobe(wi, wo)
    }

    /// D·G₂/(4|cosθi||cosθo|), the microfacet lobe without its weight.
    fn specular_lobe(&self, wi: DVec3, wo: DVec3) -> f64 {
        let sum = wi + wo;
        let len2 = sum.length_squared();
        if len2 <= 0.0 {
            return 0.0;
        }
        let cos_h = sum.z.abs() / len2.sqrt();
        self.distribution_eval(cos_h) * self.masking_shadowing(wi, wo)
            / (4.0 * wi.z.abs() * wo.z.abs())
    }

    /// Probability of choosing the specular lobe when sampling: k_s/(k_s + ρ_d).
    fn specular_choice(&self) -> Option<f64> {
        let total = self.specular_rate + self.diffuse_reflectance;
        (total > 0.0 && total.is_finite()).then(|| self.specular_rate / total)
    }

    /// Density of [`BrdfParams::sample`] for `wo`, 1/sr: the mixture
    /// P_s·D(h)cosθh/(4|wo·h|) + (1−P_s)·|cosθo|/π. 0 for opposite sides.
    pub fn pdf(&self, wi: DVec3, wo: DVec3) -> f64 {
        let Some(p_spec) = self.specular_choice() else {
            return 0.0;
        };
        if wi.z * wo.z <= 0.0 {
            return 0.0;
        }
        let sum = wi + wo;
        let len2 = sum.length_squared();
        let spec = if len2 > 0.0 {
            let h = sum / len2.sqrt();
            let cos_h = h.z.abs();
            self.distribution_eval(cos_h) * cos_h / (4.0 * wo.dot(h).abs())
        } else {
            0.0
        };
        p_spec * spec + (1.0 - p_spec) * wo.z.abs() / PI
    }

    /// Samples `wo` for light from `wi`: the specular lobe (half vector from D(h)cosθh) with
    /// probability k_s/(k_s + ρ_d), else cosine-weighted diffuse; `u[0]` is reused for the lobe
    /// choice. `None` when both weights are 0, `u` is out of [0, 1], or a specular half vector
    /// reflects `wi` below the surface.
    pub fn sample(&self, wi: DVec3, u: [f64; 2]) -> Option<Sample> {
        let p_spec = self.specular_choice()?;
        if !(0.0..=1.0).contains(&u[0]) || !(0.0..=1.0).contains(&u[1]) || wi.z == 0.0 {
            return None;
        }
        let side = 1.0_f64.copysign(wi.z);
        let phi = 2.0 * PI * u[1];
        let wo = if u[0] < p_spec {
            let v = u[0] / p_spec;
            let a2 = self.alpha() * self.alpha();
            let tan2 = match self.distribution {
                MicrofacetDistribution::Ggx => a2 * v / (1.0 - v).max(1e-300),
                MicrofacetDistribution::Beckmann => -a2 * (-v).ln_1p(),
            };
            let cos_h = 1.0 / (1.0 + tan2).sqrt();
            let sin_h = (tan2 / (1.0 + tan2)).sqrt();
            let h = DVec3::new(sin_h * phi.cos(), sin_h * phi.sin(), side * cos_h);
            2.0 * wi.dot(h) * h - wi
        } else {
            let v = ((u[0] - p_spec) / (1.0 - p_spec)).min(1.0);
            let r = v.sqrt();
            DVec3::new(
                r * phi.cos(),
                r * phi.sin(),
                side * (1.0 - v).max(0.0).sqrt(),
            )
        };
        if wo.z * wi.z <= 0.0 {
            return None;
        }
        let pdf = self.pdf(wi, wo);
        let value = self.eval(wi, wo);
        (pdf > 0.0 && pdf.is_finite() && value.is_finite()).then_some(Sample { wo, value, pdf })
    }

    /// Directional albedo of the specular lobe alone with weight 1,
    /// ∫ D·G₂/(4|cosθi||cosθo|)·|cosθo| dωo, for |cosθi| = `cos_theta_i`: ≤ 1, < 1 by the
    /// energy single scattering loses. Integrated over half vectors drawn from D(h)cosθh
    /// (dωo = 4|wo·h|dωh), where the integrand G₂·(wi·h)/(|cosθi|cosθh) is bounded, up to the
    /// half-vector angle where wo reaches the horizon: wo.z = R·cos(2θh − δ) with
    /// δ = atan2(sinθi cosφ, cosθi), so θh_max(φ) = (π/2 + δ)/2 (closed form, so the integrand
    /// has no kink inside the domain). Composite Gauss–Legendre in (u, φ).
    pub fn specular_albedo(&self, cos_theta_i: f64) -> f64 {
        let mu_i = cos_theta_i.abs().clamp(1e-6, 1.0);
        let sin_i = (1.0 - mu_i * mu_i).sqrt();
        let wi = DVec3::new(sin_i, 0.0, mu_i);
        let a2 = self.alpha() * self.alpha();
        let v_of_tan2 = |tan2: f64| match self.distribution {
            MicrofacetDistribution::Ggx => tan2 / (a2 + tan2),
            MicrofacetDistribution::Beckmann => -(-tan2 / a2).exp_m1(),
        };
        let over_v = |phi: f64| {
            let (sp, cp) = phi.sin_cos();
            let delta = (sin_i * cp).atan2(mu_i);
            let theta_max = 0.5 * (0.5 * PI + delta);
            let v_max = v_of_tan2(theta_max.tan().powi(2)).min(1.0);
            quad::integrate_composite(0.0, v_max, 4, |v| {
                let tan2 = match self.distribution {
                    MicrofacetDistribution::Ggx => a2 * v / (1.0 - v),
                    MicrofacetDistribution::Beckmann => -a2 * (-v).ln_1p(),
                };
                let cos_h = 1.0 / (1.0 + tan2).sqrt();
                let sin_h = (tan2 / (1.0 + tan2)).sqrt();
                let h = DVec3::new(sin_h * cp, sin_h * sp, cos_h);
                let wi_h = wi.dot(h);
                let wo = 2.0 * wi_h * h - wi;
                if wi_h <= 0.0 || wo.z <= 0.0 {
                    return 0.0;
                }
                self.masking_shadowing(wi, wo) * wi_h / (mu_i * cos_h)
            })
        };
        if sin_i == 0.0 {
            over_v(0.0)
        } else {
            // φ symmetric about the plane of incidence: integrate [0, π] and normalise by π.
            quad::integrate_composite(0.0, PI, 4, over_v) / PI
        }
    }

    /// Directional albedo ∫ f·|cosθo| dωo for |cosθi| = `cos_theta_i`: ρ_d + k_s·(specular
    /// albedo).
    pub fn albedo(&self, cos_theta_i: f64) -> f64 {
        self.diffuse_reflectance + self.specular_rate * self.specular_albedo(cos_theta_i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::woven::{Side, direction_from_angles};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brdf(distribution: MicrofacetDistribution, roughness: f64) -> BrdfParams {
        BrdfParams {
            diffuse_reflectance: 0.3,
            specular_rate: 0.6,
            roughness,
            distribution,
        }
    }

    const DISTRIBUTIONS: [MicrofacetDistribution; 2] = [
        MicrofacetDistribution::Ggx,
        MicrofacetDistribution::Beckmann,
    ];

    #[test]
    fn distribution_is_normalised() {
        for d in DISTRIBUTIONS {
            for alpha in [0.05, 0.2, 0.5, 1.0] {
                let b = brdf(d, alpha);
                // ∫ D cosθh dωh over θh in pieces refined toward 0 (the peak).
                let mut edges = vec![PI / 2.0];
                let mut x = PI / 4.0;
                while x > 1e-6 {
                    edges.push(x);
                    x *= 0.5;
                }
                edges.push(0.0);
                let total: f64 = edges
                    .windows(2)
                    .map(|w| {
                        quad::integrate(w[1], w[0], |t| {
                            2.0 * PI * b.distribution_eval(t.cos()) * t.cos() * t.sin()
                        })
                    })
                    .sum();
                assert!((total - 1.0).abs() < 1e-4, "{d:?} α {alpha}: {total}");
            }
        }
    }

    /// ∫ G₁(wo) max(0, wo·h) D(h) dωh = cosθo: the projected-area identity that ties Λ to D.
    #[test]
    fn smith_lambda_is_consistent_with_the_distribution() {
        for d in DISTRIBUTIONS {
            for alpha in [0.1, 0.4, 1.0] {
                let b = brdf(d, alpha);
                for theta_o in [0.0_f64, 30.0, 60.0, 80.0] {
                    let theta_o = theta_o.to_radians();
                    let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
                    let projected = quad::integrate_composite(0.0, PI / 2.0, 24, |t| {
                        let (st, ct) = t.sin_cos();
                        quad::integrate_composite(0.0, 2.0 * PI, 8, |phi| {
                            let h = DVec3::new(st * phi.cos(), st * phi.sin(), ct);
                            wo.dot(h).max(0.0)
                        }) * b.distribution_eval(ct)
                            * st
                    });
                    let g1 = 1.0 / (1.0 + b.smith_lambda(wo.z));
                    assert!(
                        (g1 * projected - wo.z).abs() < 2e-4,
                        "{d:?} α {alpha} θo {theta_o}: {} vs {}",
                        g1 * projected,
                        wo.z
                    );
                }
            }
        }
    }

    proptest! {
        #[test]
        fn brdf_is_reciprocal(ti in 0.0f64..89.0, pi in 0.0f64..360.0, to in 0.0f64..89.0,
                              po in 0.0f64..360.0, alpha in 0.01f64..1.0, which in 0usize..2) {
            let b = brdf(DISTRIBUTIONS[which], alpha);
            let wi = direction_from_angles(ti, pi, Side::Front);
            let wo = direction_from_angles(to, po, Side::Front);
            let (f1, f2) = (b.eval(wi, wo), b.eval(wo, wi));
            prop_assert!(f1.is_finite() && f1 >= 0.0);
            prop_assert!((f1 - f2).abs() <= 1e-12 * f1.max(1.0), "{f1} vs {f2}");
            prop_assert!((b.eval(-wi, -wo) - f1).abs() <= 1e-12 * f1.max(1.0));
            prop_assert_eq!(b.eval(wi, -wo), 0.0);
        }
    }

    /// Brute force ∫ f |cosθo| dωo in (θo, φo), for lobes wide enough to resolve.
    fn brute_albedo(b: &BrdfParams, theta_i: f64) -> f64 {
        let wi = DVec3::new(theta_i.sin(), 0.0, theta_i.cos());
        quad::integrate_composite(0.0, PI / 2.0, 16, |t| {
            let (st, ct) = t.sin_cos();
            quad::integrate_composite(0.0, 2.0 * PI, 8, |phi| {
                b.eval(wi, DVec3::new(st * phi.cos(), st * phi.sin(), ct))
            }) * ct
                * st
        })
    }

    #[test]
    fn albedo_matches_brute_force_quadrature() {
        for d in DISTRIBUTIONS {
            for alpha in [0.3, 0.6, 1.0] {
                let b = brdf(d, alpha);
                for theta_i in [0.0_f64, 40.0, 75.0] {
                    let t = theta_i.to_radians();
                    let semi = b.albedo(t.cos());
                    let brute = brute_albedo(&b, t);
                    assert!(
                        (semi - brute).abs() < 1e-4,
                        "{d:?} α {alpha} θi {theta_i}: {semi} vs {brute}"
                    );
                }
            }
        }
    }

    #[test]
    fn white_furnace_albedo_is_at_most_one() {
        for d in DISTRIBUTIONS {
            for alpha in [1e-3, 0.05, 0.2, 0.5, 1.0] {
                let spec_only = BrdfParams {
                    diffuse_reflectance: 0.0,
                    specular_rate: 1.0,
                    roughness: alpha,
                    distribution: d,
                };
                for mu in [1.0, 0.8, 0.5, 0.2, 0.05] {
                    let a = spec_only.specular_albedo(mu);
                    assert!(a <= 1.0 + 1e-6 && a > 0.3, "{d:?} α {alpha} μ {mu}: {a}");
                    // Smooth surfaces at normal incidence lose almost nothing.
                    if alpha <= 0.05 && mu >= 0.8 {
                        assert!(a > 0.99, "{d:?} α {alpha} μ {mu}: {a}");
                    }
                }
                let white = BrdfParams {
                    diffuse_reflectance: 1.0,
                    specular_rate: 0.0,
                    ..spec_only
                };
                assert!((white.albedo(0.6) - 1.0).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn sampled_pdf_equals_eval_pdf_and_estimates_the_albedo() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for d in DISTRIBUTIONS {
            for alpha in [0.05, 0.3, 0.8] {
                let b = brdf(d, alpha);
                for theta_i in [0.0_f64, 45.0, 80.0] {
                    let t = theta_i.to_radians();
                    let wi = DVec3::new(t.sin(), 0.0, t.cos());
                    let n = 40_000;
                    let mut sum = 0.0;
                    let mut sum2 = 0.0;
                    for _ in 0..n {
                        let u = [rng.random::<f64>(), rng.random::<f64>()];
                        if let Some(s) = b.sample(wi, u) {
                            let pdf = b.pdf(wi, s.wo);
                            assert!((pdf - s.pdf).abs() <= 1e-9 * pdf, "{pdf} vs {}", s.pdf);
                            assert!((b.eval(wi, s.wo) - s.value).abs() <= 1e-12 * s.value);
                            let w = s.value * s.wo.z.abs() / s.pdf;
                            sum += w;
                            sum2 += w * w;
                        }
                    }
                    let mean = sum / n as f64;
                    let se = ((sum2 / n as f64 - mean * mean).max(0.0) / n as f64).sqrt();
                    let exact = b.albedo(t.cos());
                    assert!(
                        (mean - exact).abs() < 5.0 * se + 1e-4,
                        "{d:?} α {alpha} θi {theta_i}: MC {mean} ± {se} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn pdf_integrates_to_the_fraction_of_valid_samples() {
        // ∫ pdf dωo over the hemisphere = 1 − P(sample returns None).
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for d in DISTRIBUTIONS {
            let b = brdf(d, 0.5);
            let t = 60.0_f64.to_radians();
            let wi = DVec3::new(t.sin(), 0.0, t.cos());
            let integral = quad::integrate_composite(0.0, PI / 2.0, 16, |th| {
                let (st, ct) = th.sin_cos();
                quad::integrate_composite(0.0, 2.0 * PI, 8, |phi| {
                    b.pdf(wi, DVec3::new(st * phi.cos(), st * phi.sin(), ct))
                }) * st
            });
            let n = 100_000;
            let valid = (0..n)
                .filter(|_| b.sample(wi, [rng.random(), rng.random()]).is_some())
                .count() as f64
                / n as f64;
            assert!(integral <= 1.0 + 1e-6, "{integral}");
            assert!(
                (integral - valid).abs() < 0.005,
                "{d:?}: {integral} vs {valid}"
            );
        }
        let black = BrdfParams {
            diffuse_reflectance: 0.0,
            specular_rate: 0.0,
            roughness: 0.5,
            distribution: MicrofacetDistribution::Ggx,
        };
        assert_eq!(black.sample(DVec3::Z, [0.5, 0.5]), None);
    }
}

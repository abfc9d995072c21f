//! The Henyey–Greenstein phase function in the project's convention (docs/formats.md,
//! "Directions"): θ is the angle between the incident *propagation* direction and the outgoing
//! direction (θ = 0 forward).
//!
//! p(θ) = (1−g²) / (4π (1+g²−2g cosθ)^{3/2}), ∫ p dω = 1, ⟨cosθ⟩ = g.
//!
//! Numerics, once and here:
//! - the denominator 1+g²−2g cosθ is evaluated as a sum of two non-negative terms: for g ≥ 0 as
//!   (1−g)² + 2g(1−cosθ), for g < 0 as (1+g)² + 2|g|(1+cosθ) (the same number; the other form
//!   would cancel at the backward peak, where it is 1e-18 at the clamp); 1−cosθ = |wi+wo|²/2 is
//!   taken from the unit vectors (no `1 − dot` cancellation near the forward peak), and 1−g² is
//!   (1−g)(1+g);
//! - sampling uses the cancellation-free pair 1∓cosθ with D = 1−g+2gu (no special case at g = 0);
//! - |g| = 1 is a Dirac delta, which has no density. We **clamp** |g| to [`G_MAX`] = 1 − 1e-9 in
//!   every method: the clamped lobe is a valid HG lobe (it still integrates to 1, `sample` and
//!   `pdf` stay consistent) whose forward peak is ~1e-9 rad wide — a delta at any instrument's
//!   resolution — and nothing returns NaN or ∞. The derivative with respect to g is 0 beyond the
//!   clamp, matching a finite difference of the clamped function.

use std::f64::consts::PI;

use glam::DVec3;

use crate::quad;

/// Largest |g| used; larger values are clamped (see the module notes on |g| = 1).
pub const G_MAX: f64 = 1.0 - 1e-9;

/// A sampled direction with the density it was drawn from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The sampled outgoing direction (unit vector, pointing away from the scattering point).
    pub wo: DVec3,
    /// The value of the sampled function for this direction: the phase function p (1/sr) for
    /// [`HenyeyGreenstein`], the BRDF f (1/sr) for [`crate::BrdfParams`].
    pub value: f64,
    /// Solid-angle density of `wo` under the sampling routine, 1/sr.
    pub pdf: f64,
}

/// A Henyey–Greenstein lobe with asymmetry `g` = ⟨cosθ⟩ ∈ [−1, 1].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HenyeyGreenstein {
    /// Asymmetry parameter, the mean cosine of the scattering angle. Values with |g| > [`G_MAX`]
    /// are clamped to ±[`G_MAX`] when evaluated.
    pub g: f64,
}

impl HenyeyGreenstein {
    pub fn new(g: f64) -> Self {
        Self { g }
    }

    /// The asymmetry actually used: `g` clamped to [−G_MAX, G_MAX].
    pub fn g_used(&self) -> f64 {
        self.g.clamp(-G_MAX, G_MAX)
    }

    /// Phase function value per steradian given `one_minus_cos` = 1 − cosθ ∈ [0, 2].
    ///
    /// Uses the cancellation-free denominator (1−g)² + 2g(1−cosθ) and the factor
    /// 1−g² = (1−g)(1+g).
    pub fn eval_one_minus_cos(&self, one_minus_cos: f64) -> f64 {
        let omc = one_minus_cos.clamp(0.0, 2.0);
        self.eval_pair(omc, 2.0 - omc)
    }

    /// p from both 1 − cosθ and 1 + cosθ (whichever the denominator of this g needs; the
    /// sampler has both exactly).
    fn eval_pair(&self, one_minus_cos: f64, one_plus_cos: f64) -> f64 {
        let g = self.g_used();
        let denom = denominator(g, one_minus_cos, one_plus_cos);
        (1.0 - g) * (1.0 + g) / (4.0 * PI * denom * denom.sqrt())
    }

    /// Phase function value and its derivative with respect to g, given 1 − cosθ.
    ///
    /// ∂p/∂g = p·(−2g/((1−g)(1+g)) − 3(x − (1−g))/d) with x = 1−cosθ, d the denominator; 0 when
    /// g is clamped.
    pub fn eval_and_dg_one_minus_cos(&self, one_minus_cos: f64) -> (f64, f64) {
        let g = self.g_used();
        let omc = one_minus_cos.clamp(0.0, 2.0);
        let opc = 2.0 - omc;
        let p = self.eval_pair(omc, opc);
        if self.g != g {
            return (p, 0.0);
        }
        let d = denominator(g, omc, opc);
        // ∂d/∂g = 2(x − (1−g)) = 2((1+g) − (1+cosθ)), written without cancellation at the peak.
        let half_dd = if g >= 0.0 {
            omc - (1.0 - g)
        } else {
            (1.0 + g) - opc
        };
        let dlog = -2.0 * g / ((1.0 - g) * (1.0 + g)) - 3.0 * half_dd / d;
        (p, p * dlog)
    }

    /// Phase function for light arriving from `wi` (pointing toward the light, so propagating
    /// along −wi) and leaving along `wo`: cosθ = −wi·wo, 1 − cosθ = |wi + wo|²/2. Both unit.
    pub fn eval(&self, wi: DVec3, wo: DVec3) -> f64 {
        self.eval_one_minus_cos(one_minus_cos(wi, wo))
    }

    /// Density of [`HenyeyGreenstein::sample_wo`], equal to [`HenyeyGreenstein::eval`].
    pub fn pdf(&self, wi: DVec3, wo: DVec3) -> f64 {
        self.eval(wi, wo)
    }

    /// Samples the lobe in its local frame, whose forward (propagation) axis is +z: the returned
    /// `wo.z` is cosθ. `u` ∈ [0, 1)². `None` only for `u` outside [0, 1].
    ///
    /// Cancellation-free form (docs/reference-values.md, "Henyey–Greenstein"): with D = 1−g+2gu,
    /// 1−cosθ = 2(1−g)²(1−u)(1+gu)/D², 1+cosθ = 2(1+g)²u(1−g+gu)/D². u = 1 is forward.
    pub fn sample(&self, u: [f64; 2]) -> Option<Sample> {
        if !(0.0..=1.0).contains(&u[0]) || !(0.0..=1.0).contains(&u[1]) {
            return None;
        }
        let g = self.g_used();
        let (omc, opc) = one_minus_and_plus_cos_from_u(g, u[0]);
        let cos_theta = if omc < 1.0 { 1.0 - omc } else { opc - 1.0 };
        let sin_theta = (omc * opc).max(0.0).sqrt();
        let phi = 2.0 * PI * u[1];
        let wo = DVec3::new(sin_theta * phi.cos(), sin_theta * phi.sin(), cos_theta);
        let value = self.eval_pair(omc, opc);
        (value.is_finite() && value > 0.0).then_some(Sample {
            wo,
            value,
            pdf: value,
        })
    }

    /// Samples an outgoing direction for light arriving from `wi` (pointing toward the light):
    /// the lobe is centred on the propagation direction −wi.
    pub fn sample_wo(&self, wi: DVec3, u: [f64; 2]) -> Option<Sample> {
        let local = self.sample(u)?;
        let (t, b) = orthonormal_basis(-wi);
        let wo = t * local.wo.x + b * local.wo.y - wi * local.wo.z;
        Some(Sample { wo, ..local })
    }

    /// Probability that the scattering cosine is at most `cos_theta` (the CDF in μ = cosθ, 0 at
    /// μ = −1 and 1 at μ = +1). Cancellation-free: u(μ) = (1−g)(1+μ)/(√d·(1+g+√d)),
    /// d = (1−g)² + 2g(1−μ). This is the inverse of the `u[0]` map of [`HenyeyGreenstein::sample`].
    pub fn cdf_cos(&self, cos_theta: f64) -> f64 {
        let g = self.g_used();
        let mu = cos_theta.clamp(-1.0, 1.0);
        let r = denominator(g, 1.0 - mu, 1.0 + mu).sqrt();
        (1.0 - g) * (1.0 + mu) / (r * (1.0 + g + r))
    }

    /// F(g): fraction of the lobe in the forward hemisphere (cosθ > 0), which at normal incidence
    /// is the transmitted fraction of the lobe's *power* (∫ p dω, no cosine weight).
    /// The textbook F(g) = 1 − (1−g²)/(2g)·(1/√(1+g²) − 1/(1+g)) (docs/reference-values.md),
    /// evaluated cancellation-free as
    /// 1 − (1−g)/(s(1+g+s)), s = √(1+g²); F(0) = 1/2.
    pub fn forward_fraction(&self) -> f64 {
        1.0 - self.cdf_cos(0.0)
    }

    /// C(g) = ∫_{cosθ>0} p(θ) cosθ dω, the cosine-weighted forward fraction: at normal incidence
    /// this is the transmittance ∫ f |cosθo| dωo of a BTDF lobe f = p. Closed form (derived by
    /// integrating μ(1+g²−2gμ)^{−3/2} and removing the cancellation):
    /// C(g) = (1+g)(g+s) / (2(1+s)), s = √(1+g²); C(0) = 1/4, C(1) = 1, C(−1) = 0.
    pub fn forward_cosine_fraction(&self) -> f64 {
        let g = self.g_used();
        let s = (1.0 + g * g).sqrt();
        (1.0 + g) * (g + s) / (2.0 * (1.0 + s))
    }

    /// ∫ p(−wi·wo) |cosθo| dωo over the hemisphere *opposite* to `wi`, for an incidence with
    /// |cosθi| = `cos_theta_i`: the transmittance of a BTDF lobe f = p centred on the
    /// straight-through direction. At normal incidence it equals
    /// [`HenyeyGreenstein::forward_cosine_fraction`].
    ///
    /// Computed semi-analytically: around the lobe axis the azimuthal average of the clipped
    /// cosine max(0, A + B cosψ) (A = cosθ·cosθi, B = sinθ·sinθi) is closed-form; what remains is
    /// a 1D integral over the HG CDF variable u, split where the cone of angle θ crosses the
    /// horizon (θ = 90° ∓ θi). The part entirely below the horizon has a closed form; the
    /// crossing part is integrated by Gauss–Legendre in u.
    pub fn transmitted_cosine_fraction(&self, cos_theta_i: f64) -> f64 {
        let g = self.g_used();
        let mu_i = cos_theta_i.abs().min(1.0);
        let sin_i = (1.0 - mu_i * mu_i).max(0.0).sqrt();
        // Cones with cosθ ≥ sinθi lie wholly in the transmitted hemisphere: ∫ μ·μi p dω in closed
        // form.
        let whole = mu_i * self.cosine_moment_above(sin_i);
        if sin_i == 0.0 {
            return whole;
        }
        let u_lo = self.cdf_cos(-sin_i);
        let u_hi = self.cdf_cos(sin_i);
        // The clipped-cosine mean has (·)^{3/2} endpoint singularities; the cosine map
        // u = lo + (hi−lo)(1−cos πt)/2 clusters nodes there and makes the integrand smooth.
        let half_width = 0.5 * (u_hi - u_lo);
        let crossing = quad::integrate(0.0, 1.0, |t| {
            let (st, ct) = (PI * t).sin_cos();
            let u = u_lo + half_width * (1.0 - ct);
            let jacobian = half_width * PI * st;
            let (omc, opc) = one_minus_and_plus_cos_from_u(g, u);
            let mu = if omc < 1.0 { 1.0 - omc } else { opc - 1.0 };
            let sin_theta = (omc * opc).max(0.0).sqrt();
            clipped_cosine_azimuth_mean(mu * mu_i, sin_theta * sin_i) * jacobian
        });
        whole + crossing
    }

    /// J(m) = ∫_{cosθ ≥ m} p cosθ dω (closed form, cancellation-free):
    /// J(m) = (1+g)(1−m) / (2(r_m + r_1) r_m) · [2g(1−m)²/(r_m + r_1)² + (1+m)],
    /// r_1 = 1−g, r_m = √((1−g)² + 2g(1−m)).
    fn cosine_moment_above(&self, m: f64) -> f64 {
        let g = self.g_used();
        let m = m.clamp(-1.0, 1.0);
        let r1 = 1.0 - g;
        let rm = denominator(g, 1.0 - m, 1.0 + m).sqrt();
        let sum = rm + r1;
        (1.0 + g) * (1.0 - m) / (2.0 * sum * rm)
            * (2.0 * g * (1.0 - m) * (1.0 - m) / (sum * sum) + (1.0 + m))
    }
}

/// 1 + g² − 2g·cosθ, the HG denominator base, as two non-negative terms: (1−g)² + 2g(1−cosθ)
/// for g ≥ 0 and (1+g)² + 2|g|(1+cosθ) for g < 0. ≥ (1−|g|)² > 0 for |g| ≤ [`G_MAX`].
fn denominator(g: f64, one_minus_cos: f64, one_plus_cos: f64) -> f64 {
    if g >= 0.0 {
        (1.0 - g) * (1.0 - g) + 2.0 * g * one_minus_cos.max(0.0)
    } else {
        (1.0 + g) * (1.0 + g) - 2.0 * g * one_plus_cos.max(0.0)
    }
}

/// (1 − cosθ, 1 + cosθ) of the HG sample for CDF value u (the cancellation-free form of
/// docs/reference-values.md).
fn one_minus_and_plus_cos_from_u(g: f64, u: f64) -> (f64, f64) {
    let d = 1.0 - g + 2.0 * g * u;
    let d2 = d * d;
    let omc = 2.0 * (1.0 - g) * (1.0 - g) * (1.0 - u) * (1.0 + g * u) / d2;
    let opc = 2.0 * (1.0 + g) * (1.0 + g) * u * (1.0 - g + g * u) / d2;
    (omc.clamp(0.0, 2.0), opc.clamp(0.0, 2.0))
}

/// 1 − cosθ for the BTDF/phase convention, cosθ = −wi·wo: |wi + wo|²/2, clamped to [0, 2].
pub(crate) fn one_minus_cos(wi: DVec3, wo: DVec3) -> f64 {
    (0.5 * (wi + wo).length_squared()).clamp(0.0, 2.0)
}

/// (1/2π)∫₀^{2π} max(0, A + B cosψ) dψ for B ≥ 0.
fn clipped_cosine_azimuth_mean(a: f64, b: f64) -> f64 {
    if a >= b {
        a
    } else if a <= -b {
        0.0
    } else {
        let psi0 = (-a / b).clamp(-1.0, 1.0).acos();
        (psi0 * a + b * psi0.sin()) / PI
    }
}

/// Two unit vectors completing `n` (unit) to a right-handed orthonormal basis (Duff et al. 2017,
/// branch on the sign of n.z so it is continuous except at n.z = 0).
pub fn orthonormal_basis(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1.0_f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// ∫ h(μ) p(μ) dω by brute force in μ = cosθ, composite Gauss–Legendre with pieces refined
    /// geometrically toward the forward peak (an independent route from the u-space code).
    fn brute_mu_integral(hg: &HenyeyGreenstein, h: impl Fn(f64) -> f64) -> f64 {
        // Split [−1, 1] in 1 − μ at 0, 1e-14, …, 0.5, 1, 1.5, …, 2 − 1e-14, 2 (both peaks).
        let mut small = Vec::new();
        let mut x: f64 = 0.5;
        while x > 1e-14 {
            small.push(x);
            x *= 0.5;
        }
        let mut edges = vec![2.0];
        edges.extend(small.iter().rev().map(|x| 2.0 - x));
        edges.push(1.0);
        edges.extend(small.iter().copied());
        edges.push(0.0);
        edges
            .windows(2)
            .map(|w| {
                quad::integrate(w[1], w[0], |omc| {
                    2.0 * PI * hg.eval_one_minus_cos(omc) * h(1.0 - omc)
                })
            })
            .sum()
    }

    const G_SWEEP: [f64; 11] = [
        -0.999, -0.9, -0.7, -0.3, -1e-6, 0.0, 1e-6, 0.3, 0.7, 0.9, 0.999,
    ];

    #[test]
    fn phase_function_integrates_to_one() {
        for g in G_SWEEP {
            let hg = HenyeyGreenstein::new(g);
            let total = brute_mu_integral(&hg, |_| 1.0);
            // 1e-9: for g → −1 the backward peak sits at 1−cosθ → 2, where an argument given as
            // 1−cosθ has lost ~1e-16 absolute (the quadrature here, not the formula, limits it).
            assert!((total - 1.0).abs() < 1e-9, "g = {g}: ∫p dω = {total}");
        }
    }

    #[test]
    fn mean_cosine_equals_g() {
        for g in G_SWEEP {
            let hg = HenyeyGreenstein::new(g);
            let mean = brute_mu_integral(&hg, |mu| mu);
            assert!((mean - g).abs() < 1e-9, "g = {g}: ⟨cosθ⟩ = {mean}");
        }
    }

    #[test]
    fn forward_fractions_match_quadrature() {
        for g in G_SWEEP {
            let hg = HenyeyGreenstein::new(g);
            let f = brute_mu_integral(&hg, |mu| if mu > 0.0 { 1.0 } else { 0.0 });
            assert!((hg.forward_fraction() - f).abs() < 1e-10, "F({g})");
            // The textbook form, away from g = 0 where it cancels.
            if g.abs() > 1e-3 {
                let s = (1.0 + g * g).sqrt();
                let design = 1.0 - (1.0 - g * g) / (2.0 * g) * (1.0 / s - 1.0 / (1.0 + g));
                assert!((hg.forward_fraction() - design).abs() < 1e-12, "F({g})");
            }
            let c = brute_mu_integral(&hg, |mu| mu.max(0.0));
            assert!(
                (hg.forward_cosine_fraction() - c).abs() < 1e-10,
                "C({g}) = {} vs {c}",
                hg.forward_cosine_fraction()
            );
        }
        assert_eq!(HenyeyGreenstein::new(0.0).forward_fraction(), 0.5);
        assert_eq!(HenyeyGreenstein::new(0.0).forward_cosine_fraction(), 0.25);
    }

    /// Brute-force 2D quadrature over the transmitted hemisphere in (θo, φo), in variables
    /// centred on the lobe so the peak is resolved: an independent check of the azimuthal
    /// closed form.
    fn brute_transmitted(hg: &HenyeyGreenstein, theta_i: f64) -> f64 {
        let wi = DVec3::new(theta_i.sin(), 0.0, theta_i.cos());
        let axis = -wi;
        let (t, b) = orthonormal_basis(axis);
        // Lobe-centred polar angle θ ∈ [0, π], pieces geometric toward 0 and split where the
        // cone crosses the horizon (θ = 90° ∓ θi); ψ ∈ [0, 2π] composite.
        let mut edges = vec![PI];
        if theta_i > 0.0 {
            edges.push(PI / 2.0 + theta_i);
        }
        edges.push(PI / 2.0 - theta_i);
        let mut x = edges[edges.len() - 1] * 0.5;
        while x > 1e-9 {
            edges.push(x);
            x *= 0.25;
        }
        edges.push(0.0);
        edges
            .windows(2)
            .map(|w| {
                quad::integrate(w[1], w[0], |theta| {
                    let (st, ct) = theta.sin_cos();
                    let omc = 2.0 * (0.5 * theta).sin().powi(2);
                    let p = hg.eval_one_minus_cos(omc);
                    quad::integrate_composite(0.0, 2.0 * PI, 16, |psi| {
                        let wo = axis * ct + (t * psi.cos() + b * psi.sin()) * st;
                        (-wo.z).max(0.0)
                    }) * p
                        * st
                })
            })
            .sum()
    }

    #[test]
    fn transmitted_cosine_fraction_matches_brute_force_quadrature() {
        for g in [-0.8, -0.2, 0.0, 0.3, 0.8, 0.97] {
            let hg = HenyeyGreenstein::new(g);
            for theta_i_deg in [0.0, 20.0, 45.0, 70.0, 85.0] {
                let theta_i = f64::to_radians(theta_i_deg);
                let semi = hg.transmitted_cosine_fraction(theta_i.cos());
                let brute = brute_transmitted(&hg, theta_i);
                assert!(
                    (semi - brute).abs() < 2e-6,
                    "g {g}, θi {theta_i_deg}: {semi} vs {brute}"
                );
            }
        }
    }

    #[test]
    fn isotropic_lobe_transmits_a_quarter_at_every_incidence() {
        let hg = HenyeyGreenstein::new(0.0);
        for mu in [1.0, 0.9, 0.5, 0.1, 0.0] {
            let t = hg.transmitted_cosine_fraction(mu);
            assert!((t - 0.25).abs() < 1e-8, "μi {mu}: {t}");
        }
    }

    #[test]
    fn normal_incidence_transmission_is_the_cosine_fraction() {
        for g in G_SWEEP {
            let hg = HenyeyGreenstein::new(g);
            let t = hg.transmitted_cosine_fraction(1.0);
            assert!((t - hg.forward_cosine_fraction()).abs() < 1e-12, "g {g}");
        }
    }

    #[test]
    fn sampling_inverts_the_cdf_and_pdf_matches_eval() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for g in G_SWEEP {
            let hg = HenyeyGreenstein::new(g);
            let wi = DVec3::new(0.3, -0.4, 0.5).normalize();
            for _ in 0..200 {
                let u = [rng.random::<f64>(), rng.random::<f64>()];
                let s = hg.sample(u).expect("u in range");
                assert!((s.wo.length() - 1.0).abs() < 1e-12);
                let back = hg.cdf_cos(s.wo.z);
                assert!((back - u[0]).abs() < 1e-9, "g {g}: u {} → {back}", u[0]);
                let sw = hg.sample_wo(wi, u).expect("u in range");
                let pdf = hg.pdf(wi, sw.wo);
                assert!(
                    (pdf - sw.pdf).abs() <= 1e-6 * pdf.max(1.0),
                    "g {g}: {pdf} vs {}",
                    sw.pdf
                );
                assert!((-wi.dot(sw.wo) - s.wo.z).abs() < 1e-9);
            }
        }
        assert_eq!(HenyeyGreenstein::new(0.5).sample([1.5, 0.0]), None);
    }

    /// χ² test of sampled cosines against the pdf integrated per bin (40 bins uniform in μ).
    #[test]
    fn sampled_histogram_matches_pdf() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n_bins = 40;
        let n = 40_000;
        for g in [-0.9, -0.3, 0.0, 0.4, 0.95] {
            let hg = HenyeyGreenstein::new(g);
            // Bin probabilities from the pdf integrated by quadrature (not from the code's CDF).
            let mut counts = vec![0usize; n_bins];
            let mu_edges: Vec<f64> = (0..=n_bins)
                .map(|k| -1.0 + 2.0 * k as f64 / n_bins as f64)
                .collect();
            for _ in 0..n {
                let s = hg
                    .sample([rng.random::<f64>(), rng.random::<f64>()])
                    .expect("u in range");
                let k = (((s.wo.z + 1.0) * 0.5 * n_bins as f64) as usize).min(n_bins - 1);
                counts[k] += 1;
            }
            let mut chi2 = 0.0;
            let mut dof = 0;
            for k in 0..n_bins {
                let (lo, hi) = (mu_edges[k], mu_edges[k + 1]);
                let prob = quad::integrate(1.0 - hi, 1.0 - lo, |omc| {
                    2.0 * PI * hg.eval_one_minus_cos(omc)
                });
                let expected = prob * n as f64;
                if expected >= 5.0 {
                    chi2 += (counts[k] as f64 - expected).powi(2) / expected;
                    dof += 1;
                }
            }
            // χ² with ≤ 39 dof: the 99.99 % point is below 80.
            assert!(chi2 < 80.0, "g {g}: χ² = {chi2} over {dof} bins");
        }
    }

    #[test]
    fn derivative_in_g_matches_finite_differences() {
        for g in [-0.9, -0.3, 0.0, 0.2, 0.8, 0.99] {
            for omc in [0.0, 1e-4, 0.1, 1.0, 1.9, 2.0] {
                let (_, d) = HenyeyGreenstein::new(g).eval_and_dg_one_minus_cos(omc);
                let h = 1e-6 * (1.0 - g.abs()).max(1e-3);
                let fd = (HenyeyGreenstein::new(g + h).eval_one_minus_cos(omc)
                    - HenyeyGreenstein::new(g - h).eval_one_minus_cos(omc))
                    / (2.0 * h);
                assert!(
                    (d - fd).abs() <= 1e-5 * fd.abs().max(1e-3),
                    "g {g}, 1−cos {omc}: {d} vs {fd}"
                );
            }
        }
    }

    /// Asymmetries at and beyond the clamp |g| > 1 − 1e-9 on the forward side (all evaluate as
    /// `G_MAX`); the backward side is their negatives.
    const CLAMPED_G: [f64; 5] = [G_MAX, 1.0 - 1e-10, 1.0 - 1e-15, 1.0, 2.0];

    /// ∫₀^{x_max} 2π p(x) dx over x = 1 − cosθ with dyadic pieces down to 2⁻¹²⁰·x_max, which
    /// resolves a forward peak of width (1−g)²/(2g) ≈ 5e-19 at the clamp; `h` weights by x.
    fn forward_peak_integral(hg: &HenyeyGreenstein, x_max: f64, h: impl Fn(f64) -> f64) -> f64 {
        let mut total = 0.0;
        let mut hi = x_max;
        for _ in 0..120 {
            let lo = 0.5 * hi;
            total += quad::integrate(lo, hi, |x| 2.0 * PI * hg.eval_one_minus_cos(x) * h(x));
            hi = lo;
        }
        total + quad::integrate(0.0, hi, |x| 2.0 * PI * hg.eval_one_minus_cos(x) * h(x))
    }

    /// The module doc's claims for the clamped lobe: it integrates to 1 and its mean cosine is
    /// the clamped g (an unclamped g = 1 − 1e-15 would have a peak 1e-30 wide that no f64
    /// quadrature in 1 − cosθ could see).
    #[test]
    fn clamped_lobes_integrate_to_one_with_mean_cosine_g_max() {
        for g in CLAMPED_G {
            let hg = HenyeyGreenstein::new(g);
            assert_eq!(hg.g_used(), G_MAX, "g = {g}");
            let total = forward_peak_integral(&hg, 2.0, |_| 1.0);
            assert!((total - 1.0).abs() < 1e-10, "g = {g}: ∫p dω = {total}");
            let mean = forward_peak_integral(&hg, 2.0, |x| 1.0 - x);
            assert!((mean - G_MAX).abs() < 1e-10, "g = {g}: ⟨cosθ⟩ = {mean}");
            // The hemispherical fractions of a (near-)delta lobe along the axis.
            // (Exactly 1 − O(1 − g): F(G_MAX) = 1 − 1.2e-9.)
            assert!((hg.forward_fraction() - 1.0).abs() < 1e-8, "F({g})");
            assert!((hg.forward_cosine_fraction() - 1.0).abs() < 1e-8, "C({g})");
            for mu_i in [1.0, 0.5, 0.1] {
                let t = hg.transmitted_cosine_fraction(mu_i);
                assert!((t - mu_i).abs() < 1e-8, "g {g}, μi {mu_i}: {t}");
            }
            let back = HenyeyGreenstein::new(-g);
            assert!(back.forward_fraction().abs() < 1e-8, "F({})", -g);
            assert!(
                back.transmitted_cosine_fraction(0.5).abs() < 1e-8,
                "T({})",
                -g
            );
        }
    }

    /// p for −g at 1 − cosθ = 2 − y is p for g at y (the lobe mirrored through the origin): at
    /// every exactly representable y down to 0, i.e. at the backward peak itself, where the
    /// one-sided denominator (1−g)² + 2g(1−cosθ) cancels to 0 and would give ∞. With the
    /// forward-side normalisation above this is the backward side's.
    #[test]
    fn negative_clamped_lobes_mirror_the_forward_ones_up_to_the_backward_peak() {
        for g in CLAMPED_G {
            let (fwd, back) = (HenyeyGreenstein::new(g), HenyeyGreenstein::new(-g));
            // 2 − y is exact for y = 2⁻ᵏ, k ≤ 52.
            for k in 0..=53 {
                let y = if k == 53 { 0.0 } else { 2.0f64.powi(-k) };
                let (a, b) = (back.eval_one_minus_cos(2.0 - y), fwd.eval_one_minus_cos(y));
                assert!(
                    a.is_finite() && (a - b).abs() <= 1e-12 * b,
                    "g {g}, y {y}: {a} vs {b}"
                );
                let (_, d) = back.eval_and_dg_one_minus_cos(2.0 - y);
                assert!(d.is_finite(), "g {}, y {y}", -g);
            }
            assert_eq!(back.cdf_cos(-1.0), 0.0, "g {}", -g);
            assert_eq!(back.cdf_cos(1.0), 1.0, "g {}", -g);
            // Sampling mirrors too: u for −g is 1 − u for g (dyadic u, so 1 − u is exact).
            for k in 0..=64 {
                let u = k as f64 / 64.0;
                let (sb, sf) = (
                    back.sample([u, 0.125]).expect("u in range"),
                    fwd.sample([1.0 - u, 0.125]).expect("u in range"),
                );
                assert!((sb.wo.z + sf.wo.z).abs() < 1e-15, "g {g}, u {u}");
                assert!((sb.wo.x - sf.wo.x).abs() <= 1e-12 * sf.wo.x.abs() + 1e-300);
                assert!(
                    (sb.pdf - sf.pdf).abs() <= 1e-12 * sf.pdf,
                    "g {g}, u {u}: {} vs {}",
                    sb.pdf,
                    sf.pdf
                );
            }
        }
    }

    /// Sampling and pdf stay consistent in the clamp region: the probability that 1 − cosθ is
    /// below the sampled value — the pdf integrated by quadrature — is 1 − u, and the sample's
    /// pdf is p at the sampled direction. The local direction keeps 1 − cosθ = (x²+y²)/(1+z)
    /// to full relative precision even where cosθ itself rounds to 1.
    #[test]
    fn clamped_lobes_sample_what_their_pdf_integrates_to() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for g in CLAMPED_G {
            let hg = HenyeyGreenstein::new(g);
            for _ in 0..30 {
                let u = [rng.random::<f64>(), rng.random::<f64>()];
                let s = hg.sample(u).expect("u in range");
                assert!((s.wo.length() - 1.0).abs() < 1e-12);
                let omc = (s.wo.x * s.wo.x + s.wo.y * s.wo.y) / (1.0 + s.wo.z);
                let below = forward_peak_integral(&hg, omc, |_| 1.0);
                assert!(
                    (below - (1.0 - u[0])).abs() < 1e-9,
                    "g {g}: P(1−cosθ < {omc:e}) = {below} vs 1 − u = {}",
                    1.0 - u[0]
                );
                let p = hg.eval_one_minus_cos(omc);
                assert!((s.pdf - p).abs() <= 1e-9 * p, "g {g}: {} vs {p}", s.pdf);
            }
        }
    }

    /// Beyond the clamp the derivative in g is 0, as is a finite difference of the clamped
    /// function whose both points lie beyond it.
    #[test]
    fn derivative_beyond_the_clamp_is_zero_like_the_finite_difference() {
        for g in [1.0 - 1e-10, 1.0, 2.0, -1.0 + 1e-10, -1.0, -2.0] {
            for omc in [0.0, 1e-19, 1e-3, 1.0, 2.0] {
                let (_, d) = HenyeyGreenstein::new(g).eval_and_dg_one_minus_cos(omc);
                let h = 1e-11;
                let fd = (HenyeyGreenstein::new(g + h).eval_one_minus_cos(omc)
                    - HenyeyGreenstein::new(g - h).eval_one_minus_cos(omc))
                    / (2.0 * h);
                assert_eq!((d, fd), (0.0, 0.0), "g {g}, 1−cos {omc}");
            }
        }
    }

    const EXTREME_G: [f64; 8] = [-1.0, -1.0 + 1e-12, -0.5, 0.0, 1e-12, 0.5, 1.0 - 1e-12, 1.0];

    proptest! {
        #[test]
        fn extreme_g_gives_no_nan(gi in 0usize..8, cos_theta in -1.0f64..=1.0, u in 0.0f64..=1.0) {
            let hg = HenyeyGreenstein::new(EXTREME_G[gi]);
            let p = hg.eval_one_minus_cos(1.0 - cos_theta);
            prop_assert!(p.is_finite() && p >= 0.0, "p = {p}");
            let (p2, d) = hg.eval_and_dg_one_minus_cos(1.0 - cos_theta);
            prop_assert!(p2.is_finite() && d.is_finite());
            let s = hg.sample([u, 0.25]);
            if let Some(s) = s {
                prop_assert!(s.wo.is_finite() && s.pdf.is_finite() && s.pdf > 0.0);
            }
            prop_assert!(hg.cdf_cos(cos_theta).is_finite());
            prop_assert!(hg.transmitted_cosine_fraction(cos_theta).is_finite());
            prop_assert!(hg.forward_cosine_fraction().is_finite());
        }

        #[test]
        fn vector_eval_matches_cosine_form(x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0,
                                           a in -1.0f64..1.0, b in -1.0f64..1.0, c in -1.0f64..1.0,
                                           g in -0.99f64..0.99) {
            let wi = DVec3::new(x, y, z);
            let wo = DVec3::new(a, b, c);
            prop_assume!(wi.length() > 0.1 && wo.length() > 0.1);
            let (wi, wo) = (wi.normalize(), wo.normalize());
            let hg = HenyeyGreenstein::new(g);
            let direct = hg.eval_one_minus_cos(1.0 + wi.dot(wo));
            let v = hg.eval(wi, wo);
            prop_assert!((v - direct).abs() <= 1e-9 * direct.max(1.0));
        }
    }
}

//! How an instrument sees a BSDF: each measured value is a weighted average of the model over
//! a few direction pairs ([`Probe`]s).
//!
//! - A goniometer sample with a negligible aperture is one probe at its nominal directions
//!   ([`Observation::point`]).
//! - A goniometer with a circular detector aperture of half-angle α averages over the cone
//!   around the nominal outgoing direction, weighted by projected solid angle
//!   ([`Observation::with_aperture`]: a ring of stratified sub-directions).
//! - A Klems matrix entry is the BSDF averaged over the outgoing patch (projected solid angle)
//!   for light spread over the incident patch (projected solid angle)
//!   ([`crate::KlemsMatrix::to_observations`]: stratified sub-samples uniform in sin²θ and φ,
//!   which is uniform in projected solid angle, in both patches).
//!
//! The direct (unscattered) transmission, a delta straight through ([`crate::DirectModel`]), is
//! not sampled by probes: an observation whose outgoing region holds the straight-through
//! direction −wi of one of its incident directions sees T_dir(θi)/Λ, Λ the region's projected
//! solid angle. Those terms are its [`DirectProbe`]s (none for a point sample, which cannot see
//! a delta).
//!
//! Stratified midpoints resolve a lobe that is wider than their spacing; a lobe much narrower
//! than a sub-patch (g ≳ 0.99 on a 5°-wide Klems patch) is aliased, and the probes see it only
//! where one happens to fall near straight-through.

use glam::DVec3;

use crate::gonio::{GonioSample, SampleKind, unit_from_angles};

/// One direction pair of an observation and its weight (the weights of an observation sum to 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    pub wi: DVec3,
    pub wo: DVec3,
    pub weight: f64,
}

/// An incident direction whose straight-through continuation falls in the observation's
/// outgoing region, with weight (share of the incidence) / (projected solid angle of the
/// region), 1/sr: the observation sees weight × T_dir(θi) of the direct term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectProbe {
    pub wi: DVec3,
    pub weight: f64,
}

/// A measured value and the probes whose weighted model average it measures.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Measured value, 1/sr.
    pub value: f64,
    pub kind: SampleKind,
    /// Nominal incidence polar angle (degrees), for per-incidence summaries.
    pub theta_i_deg: f64,
    /// Nominal incidence azimuth (degrees).
    pub phi_i_deg: f64,
    pub probes: Vec<Probe>,
    /// The direct term's share (empty when the observation cannot see straight through).
    pub direct: Vec<DirectProbe>,
}

impl Observation {
    /// A point sample at the nominal directions of `s`.
    pub fn point(s: &GonioSample) -> Self {
        Self {
            value: s.value,
            kind: s.kind,
            theta_i_deg: s.theta_i_deg,
            phi_i_deg: s.phi_i_deg,
            probes: vec![Probe {
                wi: s.wi(),
                wo: s.wo(),
                weight: 1.0,
            }],
            direct: Vec::new(),
        }
    }

    /// What `model` predicts: the probe average of the BTDF plus the direct term seen.
    pub fn predict(&self, model: &crate::WovenModel) -> f64 {
        let scattered: f64 = self
            .probes
            .iter()
            .map(|p| p.weight * model.eval(p.wi, p.wo))
            .sum();
        let direct: f64 = self
            .direct
            .iter()
            .map(|d| d.weight * model.direct_transmittance(d.wi.z))
            .sum();
        scattered + direct
    }

    /// A goniometer sample seen through a circular detector aperture of half-angle
    /// `half_angle_deg` around the nominal outgoing direction: `n_rings` rings of sub-directions
    /// at the midpoints of equal projected-solid-angle bands of the cap (approximately: the
    /// cap is small, so its own cosine weighting is taken as uniform), 6·k directions on ring k.
    /// A half-angle of 0 is [`Observation::point`]. When the straight-through direction lies in
    /// the cone the observation sees the direct term over the cone's projected solid angle
    /// π·sin²α·|cosθo| (exact while the cone stays above the horizon).
    pub fn with_aperture(s: &GonioSample, half_angle_deg: f64, n_rings: usize) -> Self {
        let mut o = Self::point(s);
        if half_angle_deg.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || n_rings == 0 {
            return o;
        }
        let wo = s.wo();
        let (t, b) = frame_around(wo);
        let c_max = half_angle_deg.to_radians().cos();
        let mut probes = Vec::new();
        // Equal-area bands of the cap in 1 − cosθ; midpoints in that variable.
        let total: usize = (1..=n_rings).map(|k| 6 * k).sum();
        for k in 1..=n_rings {
            let u = (k as f64 - 0.5) / n_rings as f64;
            let cos_a = 1.0 - u * (1.0 - c_max);
            let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
            let n_phi = 6 * k;
            // Each band holds an equal share of the cap; within it, n_phi directions.
            let w = 1.0 / (n_rings as f64 * n_phi as f64);
            for j in 0..n_phi {
                let phi = std::f64::consts::TAU * (j as f64 + 0.5 * (k % 2) as f64) / n_phi as f64;
                let dir = (t * phi.cos() + b * phi.sin()) * sin_a + wo * cos_a;
                probes.push(Probe {
                    wi: o.probes[0].wi,
                    wo: dir.normalize(),
                    weight: w,
                });
            }
        }
        debug_assert_eq!(probes.len(), total);
        let wi = o.probes[0].wi;
        if crate::hg::one_minus_cos(wi, wo) <= 1.0 - c_max {
            let sin_a = half_angle_deg.to_radians().sin();
            let lambda = std::f64::consts::PI * sin_a * sin_a * wo.z.abs();
            if lambda > 0.0 {
                o.direct.push(DirectProbe {
                    wi,
                    weight: 1.0 / lambda,
                });
            }
        }
        o.probes = probes;
        o
    }
}

/// Two unit vectors completing `n` to an orthonormal frame.
fn frame_around(n: DVec3) -> (DVec3, DVec3) {
    let helper = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let t = n.cross(helper).normalize();
    (t, n.cross(t))
}

/// Stratified directions in a Klems patch: `n_u` × `n_phi` midpoints, uniform in sin²θ over
/// [θ_lo, θ_hi] and in φ over the patch's azimuth cell (φ in Klems coordinates, degrees),
/// each of weight 1/(n_u·n_phi), as unit vectors on the +z side. Uniform in sin²θ and φ is
/// uniform in projected solid angle (dΛ = ½·d(sin²θ)·dφ).
pub(crate) fn patch_directions(
    theta_lo_deg: f64,
    theta_hi_deg: f64,
    phi_centre_deg: f64,
    phi_width_deg: f64,
    n_u: usize,
    n_phi: usize,
) -> Vec<(f64, f64, DVec3)> {
    let s_lo = theta_lo_deg.to_radians().sin().powi(2);
    let s_hi = theta_hi_deg.to_radians().sin().powi(2);
    let mut out = Vec::with_capacity(n_u * n_phi);
    for a in 0..n_u {
        let s2 = s_lo + (s_hi - s_lo) * (a as f64 + 0.5) / n_u as f64;
        let theta = s2.sqrt().asin();
        for c in 0..n_phi {
            let phi = phi_centre_deg + phi_width_deg * ((c as f64 + 0.5) / n_phi as f64 - 0.5);
            out.push((
                theta.to_degrees(),
                phi,
                unit_from_angles(theta, phi.to_radians()),
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aperture_probes_average_a_linear_function_to_its_centre_value() {
        let s = GonioSample::transmission(30.0, 0.0, 20.0, 200.0, 1.0);
        let o = Observation::with_aperture(&s, 3.0, 4);
        let wsum: f64 = o.probes.iter().map(|p| p.weight).sum();
        assert!((wsum - 1.0).abs() < 1e-12);
        // Symmetric ring: the mean direction points along the nominal one.
        let mean: DVec3 = o.probes.iter().map(|p| p.wo * p.weight).sum();
        assert!(mean.normalize().dot(s.wo()) > 1.0 - 1e-12);
        for p in &o.probes {
            assert!(p.wo.dot(s.wo()) >= 3f64.to_radians().cos() - 1e-12);
        }
    }

    #[test]
    fn patch_directions_integrate_projected_solid_angle_moments() {
        // ∫ sin²θ dΛ / Λ over a ring patch = (s_lo + s_hi)/2 exactly for midpoints in s.
        let d = patch_directions(15.0, 25.0, 0.0, 22.5, 4, 3);
        let mean_s2: f64 = d
            .iter()
            .map(|(t, _, _)| t.to_radians().sin().powi(2))
            .sum::<f64>()
            / d.len() as f64;
        let (a, b) = (
            15f64.to_radians().sin().powi(2),
            25f64.to_radians().sin().powi(2),
        );
        assert!((mean_s2 - 0.5 * (a + b)).abs() < 1e-12);
        assert!(
            d.iter()
                .all(|(t, p, _)| (15.0..=25.0).contains(t) && p.abs() <= 11.25)
        );
    }
}

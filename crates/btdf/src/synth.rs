//! A synthetic OGM-3-like goniophotometer: 2400 transmission samples of a model over a grid of
//! incidence × outgoing directions, with seeded noise, so the fit and the CLI can be exercised
//! without an instrument.
//!
//! # Grid
//!
//! Incidence θi ∈ {0, 12, 24, …, 84}° (8 angles) in the plane φi = 0; outgoing θo ∈ {0, 6, …,
//! 84}° (15 rings) × φo ∈ {0, 18, …, 342}° (20 azimuths): 8 × 15 × 20 = 2400 samples. Every
//! incidence has a sample exactly on its straight-through direction (θo = θi, φo = 180°). As on a
//! real instrument the 20 azimuths of the θo = 0 ring repeat the same direction (the repeated
//! readings differ only by noise).
//!
//! # Noise
//!
//! Multiplicative Gaussian: y = f·(1 + σ·ε), ε ~ N(0, 1) from a ChaCha8 stream seeded with
//! `seed`; σ = `relative_noise` (0.02 by default). Values are clamped at 0 (only
//! reachable for σ ≳ 0.3). Same model, options and seed ⇒ bitwise the same samples.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::gonio::{GonioSample, SampleKind};
use crate::woven::{Side, WovenModel, direction_from_angles};

/// Settings of the synthetic measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Incidence polar angles, degrees.
    pub theta_i_deg: Vec<f64>,
    /// Outgoing polar angles, degrees.
    pub theta_o_deg: Vec<f64>,
    /// Outgoing azimuths, degrees.
    pub phi_o_deg: Vec<f64>,
    /// Relative noise σ (standard deviation of the multiplicative factor), ≥ 0.
    pub relative_noise: f64,
    pub seed: u64,
}

impl Default for SynthOptions {
    /// The 2400-sample OGM-3-like grid of the module doc, 2 % noise, seed 1.
    fn default() -> Self {
        Self {
            theta_i_deg: (0..8).map(|k| 12.0 * k as f64).collect(),
            theta_o_deg: (0..15).map(|k| 6.0 * k as f64).collect(),
            phi_o_deg: (0..20).map(|k| 18.0 * k as f64).collect(),
            relative_noise: 0.02,
            seed: 1,
        }
    }
}

/// Noise-free model values on the grid, in sample order (θi, then θo, then φo).
pub fn synth_grid(model: &WovenModel, options: &SynthOptions) -> Vec<GonioSample> {
    let mut out = Vec::with_capacity(
        options.theta_i_deg.len() * options.theta_o_deg.len() * options.phi_o_deg.len(),
    );
    for &ti in &options.theta_i_deg {
        let wi = direction_from_angles(ti, 0.0, Side::Front);
        for &to in &options.theta_o_deg {
            for &po in &options.phi_o_deg {
                let wo = direction_from_angles(to, po, Side::Back);
                out.push(GonioSample {
                    theta_i_deg: ti,
                    phi_i_deg: 0.0,
                    theta_o_deg: to,
                    phi_o_deg: po,
                    value: model.eval(wi, wo),
                    channel: Some("Y".into()),
                    kind: SampleKind::Transmission,
                });
            }
        }
    }
    out
}

/// A synthetic measurement of `model`: the grid values with seeded multiplicative noise.
pub fn synth_measurement(model: &WovenModel, options: &SynthOptions) -> Vec<GonioSample> {
    with_relative_noise(
        synth_grid(model, options),
        options.relative_noise,
        options.seed,
    )
}

/// `samples` with the module's multiplicative noise (σ = `relative_noise`, stream `seed`), in
/// sample order: any layout (e.g. Klems patch samples) gets the same noise model.
pub fn with_relative_noise(
    mut samples: Vec<GonioSample>,
    relative_noise: f64,
    seed: u64,
) -> Vec<GonioSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for s in &mut samples {
        let eps: f64 = StandardNormal.sample(&mut rng);
        s.value = (s.value * (1.0 + relative_noise * eps)).max(0.0);
    }
    samples
}

/// A fabric-shade-like truth for tests and the demo: a fairly open weave whose gap light is
/// lost toward grazing incidence and whose yarn attenuation follows the slant path.
pub fn shade_like_truth() -> WovenModel {
    use crate::params::WovenBtdfParams;
    use crate::woven::{DirectModel, GapModel, PathLength};
    WovenModel {
        params: WovenBtdfParams {
            gap_transmittance: 0.05,
            k_d: 0.35,
            k_s: 0.6,
            tau: 0.4,
            rho: 0.8,
            g_diff: 0.3,
            g_spec: 0.9,
        },
        gap: GapModel::Occluded { aspect: 0.18 },
        path_length: PathLength::Secant,
        direct: DirectModel::None,
    }
}

/// The paper's model (no extensions) with the same yarn parameters as [`shade_like_truth`].
pub fn lace_like_truth() -> WovenModel {
    WovenModel::baseline(shade_like_truth().params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_grid_has_2400_samples_with_straight_through_for_every_incidence() {
        let truth = lace_like_truth();
        let s = synth_grid(&truth, &SynthOptions::default());
        assert_eq!(s.len(), 2400);
        for ti in SynthOptions::default().theta_i_deg {
            let peak = s
                .iter()
                .find(|x| x.theta_i_deg == ti && x.theta_o_deg == ti && x.phi_o_deg == 180.0)
                .expect("straight-through sample");
            assert!((peak.wo() + peak.wi()).length() < 1e-12);
            // The peak is the largest value of its incidence.
            let max = s
                .iter()
                .filter(|x| x.theta_i_deg == ti)
                .map(|x| x.value)
                .fold(0.0, f64::max);
            assert_eq!(peak.value, max);
        }
    }

    #[test]
    fn same_seed_same_bytes_other_seed_other_noise() {
        let truth = shade_like_truth();
        let o = SynthOptions::default();
        let a = synth_measurement(&truth, &o);
        let b = synth_measurement(&truth, &o);
        assert_eq!(a, b);
        let c = synth_measurement(
            &truth,
            &SynthOptions {
                seed: 2,
                ..o.clone()
            },
        );
        assert_ne!(a, c);
    }

    #[test]
    fn noise_has_the_stated_relative_spread() {
        let truth = shade_like_truth();
        let o = SynthOptions {
            relative_noise: 0.05,
            ..SynthOptions::default()
        };
        let clean = synth_grid(&truth, &o);
        let noisy = synth_measurement(&truth, &o);
        let rel: Vec<f64> = clean
            .iter()
            .zip(&noisy)
            .filter(|(c, _)| c.value > 0.0)
            .map(|(c, n)| n.value / c.value - 1.0)
            .collect();
        let n = rel.len() as f64;
        let mean = rel.iter().sum::<f64>() / n;
        let sd = (rel.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        // 2400 draws: the sample sd is within ~3 % of σ, the mean within ~3σ/√n of 0.
        assert!((sd - 0.05).abs() < 0.05 * 0.06, "sd {sd}");
        assert!(mean.abs() < 3.0 * 0.05 / n.sqrt(), "mean {mean}");
    }
}

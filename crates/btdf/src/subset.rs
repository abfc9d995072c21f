//! Choosing the ~40 of 2400 samples the paper fits: enough near the straight-through peak to pin
//! the directional lobe, and enough far from it to pin the diffuse lobe and the gap light.
//!
//! The paper gives no algorithm; this is our reading. Each sample's angular distance δ from the
//! straight-through direction −wi is computed from the geometry alone (no model, no values).
//! Half of the points come from the *directional* set δ < 25°, half from the *diffuse* set
//! δ ≥ 35° (the band between is left out: both lobes overlap there). In the directional set the
//! sample closest to straight-through at each incidence is taken first; the rest of each set is
//! filled by farthest-point sampling in the 6-D space of (wi, wo), which spreads the points over
//! incidences, outgoing polar angles and azimuths. Deterministic: ties go to the lower index.

use crate::gonio::GonioSample;

/// Angular distance (degrees) of each sample from its straight-through direction.
pub fn angle_from_straight_through_deg(s: &GonioSample) -> f64 {
    let (wi, wo) = (s.wi(), s.wo());
    // θ = 2·asin(|wo − (−wi)|/2): accurate near 0, where acos(dot) is not.
    let half_chord = 0.5 * (wo + wi).length();
    (2.0 * half_chord.min(1.0).asin()).to_degrees()
}

/// Directional set: δ below this, degrees.
pub const DIRECTIONAL_MAX_DEG: f64 = 25.0;
/// Diffuse set: δ at or above this, degrees.
pub const DIFFUSE_MIN_DEG: f64 = 35.0;

fn features(s: &GonioSample) -> [f64; 6] {
    let (wi, wo) = (s.wi(), s.wo());
    [wi.x, wi.y, wi.z, wo.x, wo.y, wo.z]
}

fn dist2(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Farthest-point sampling of `k` more indices from `candidates`, given those already chosen.
fn farthest_points(
    samples: &[GonioSample],
    candidates: &[usize],
    chosen: &mut Vec<usize>,
    k: usize,
) {
    let feats: Vec<[f64; 6]> = candidates.iter().map(|&i| features(&samples[i])).collect();
    let mut nearest: Vec<f64> = feats
        .iter()
        .map(|f| {
            chosen
                .iter()
                .map(|&c| dist2(f, &features(&samples[c])))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let target = chosen.len() + k;
    while chosen.len() < target {
        let mut best: Option<(usize, f64)> = None;
        for (j, &d) in nearest.iter().enumerate() {
            if d > 0.0 && best.is_none_or(|(_, bd)| d > bd) {
                best = Some((j, d));
            }
        }
        let Some((j, _)) = best else { break };
        chosen.push(candidates[j]);
        let fj = feats[j];
        for (n, f) in nearest.iter_mut().zip(&feats) {
            *n = n.min(dist2(f, &fj));
        }
    }
}

/// Indices of about `n_points` samples (fewer if the data have fewer distinct directions),
/// half directional and half diffuse, in ascending order. Only transmission samples are chosen.
pub fn select_subset(samples: &[GonioSample], n_points: usize) -> Vec<usize> {
    let delta: Vec<f64> = samples
        .iter()
        .map(angle_from_straight_through_deg)
        .collect();
    let transmission = |i: &usize| samples[*i].kind == crate::gonio::SampleKind::Transmission;
    let directional: Vec<usize> = (0..samples.len())
        .filter(transmission)
        .filter(|&i| delta[i] < DIRECTIONAL_MAX_DEG)
        .collect();
    let diffuse: Vec<usize> = (0..samples.len())
        .filter(transmission)
        .filter(|&i| delta[i] >= DIFFUSE_MIN_DEG)
        .collect();
    let n_dir = n_points / 2;
    let n_diff = n_points - n_dir;

    // Directional: first the straight-through sample of each incidence.
    let mut chosen: Vec<usize> = Vec::new();
    let mut incidences: Vec<(f64, f64)> = directional
        .iter()
        .map(|&i| (samples[i].theta_i_deg, samples[i].phi_i_deg))
        .collect();
    incidences.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    incidences.dedup();
    for (ti, pi) in incidences {
        if chosen.len() >= n_dir {
            break;
        }
        let best = directional
            .iter()
            .copied()
            .filter(|&i| samples[i].theta_i_deg == ti && samples[i].phi_i_deg == pi)
            .min_by(|&a, &b| delta[a].total_cmp(&delta[b]));
        if let Some(b) = best {
            chosen.push(b);
        }
    }
    let remaining = n_dir.saturating_sub(chosen.len());
    farthest_points(samples, &directional, &mut chosen, remaining);

    // Diffuse: start from the sample farthest from straight-through, then spread.
    let mut diff_chosen: Vec<usize> = Vec::new();
    if let Some(&start) = diffuse
        .iter()
        .max_by(|&&a, &&b| delta[a].total_cmp(&delta[b]).then(b.cmp(&a)))
        && n_diff > 0
    {
        diff_chosen.push(start);
        farthest_points(samples, &diffuse, &mut diff_chosen, n_diff - 1);
    }
    chosen.extend(diff_chosen);
    chosen.sort_unstable();
    chosen.dedup();
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{SynthOptions, lace_like_truth, synth_grid};

    #[test]
    fn forty_points_split_between_peak_and_diffuse() {
        let s = synth_grid(&lace_like_truth(), &SynthOptions::default());
        let idx = select_subset(&s, 40);
        assert_eq!(idx.len(), 40);
        let d: Vec<f64> = idx
            .iter()
            .map(|&i| angle_from_straight_through_deg(&s[i]))
            .collect();
        assert_eq!(d.iter().filter(|&&x| x < DIRECTIONAL_MAX_DEG).count(), 20);
        assert_eq!(d.iter().filter(|&&x| x >= DIFFUSE_MIN_DEG).count(), 20);
        // Every incidence contributes its straight-through sample.
        for ti in SynthOptions::default().theta_i_deg {
            assert!(
                idx.iter()
                    .any(|&i| s[i].theta_i_deg == ti
                        && angle_from_straight_through_deg(&s[i]) < 1e-6),
                "θi = {ti}"
            );
        }
        // Distinct directions (the repeated pole readings are not chosen twice).
        for (a, &i) in idx.iter().enumerate() {
            for &j in &idx[a + 1..] {
                assert!(dist2(&features(&s[i]), &features(&s[j])) > 0.0);
            }
        }
    }

    #[test]
    fn subset_is_deterministic_and_tolerates_small_inputs() {
        let s = synth_grid(&lace_like_truth(), &SynthOptions::default());
        assert_eq!(select_subset(&s, 40), select_subset(&s, 40));
        let few = &s[..30];
        let idx = select_subset(few, 40);
        assert!(idx.len() <= 30 && !idx.is_empty());
        assert!(select_subset(&[], 40).is_empty());
    }

    #[test]
    fn straight_through_distance_is_zero_and_grows() {
        let s = GonioSample::transmission(30.0, 0.0, 30.0, 180.0, 1.0);
        assert!(angle_from_straight_through_deg(&s) < 1e-6);
        let t = GonioSample::transmission(30.0, 0.0, 40.0, 180.0, 1.0);
        assert!((angle_from_straight_through_deg(&t) - 10.0).abs() < 1e-9);
        let u = GonioSample::transmission(30.0, 0.0, 30.0, 0.0, 1.0);
        assert!((angle_from_straight_through_deg(&u) - 60.0).abs() < 1e-9);
    }
}

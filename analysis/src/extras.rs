//! Beyond the textbooks: per-participant consistency and seeded bootstrap intervals of scale
//! values (resampling participants).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::analysis::{AnalysisOptions, analyse};
use crate::error::AnalysisError;
use crate::responses::{Judgement, Responses};

/// How one participant's judgements of one word pair relate to the group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParticipantConsistency {
    /// Participant id.
    pub participant: String,
    /// Pearson correlation of the participant's own scale values (their row sums, x_i.l − x_.il
    /// or the folded x_i.l) with the group's α̂; `None` when either is constant.
    pub correlation_with_group: Option<f64>,
    /// Circular triads i > j > k > i among the participant's strict pairwise preferences
    /// (pairs judged in both orders are summed; ties are not counted).
    pub circular_triads: usize,
    /// The most circular triads possible for the stimuli shown: t(t²−1)/24 (t odd) or
    /// t(t²−4)/24 (t even).
    pub max_circular_triads: usize,
    /// Flagged when the correlation is below 0.2 or more than a quarter of the possible
    /// triads are circular: look at this participant's data before trusting them.
    pub flagged: bool,
}

fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    (va > 0.0 && vb > 0.0).then(|| cov / (va * vb).sqrt())
}

/// Consistency of every participant on one word pair. `rows` are (participant, first, second,
/// rating) in local indices, `alpha` the group's scale values of the t shown stimuli.
pub(crate) fn participant_consistency(
    names: &[String],
    t: usize,
    rows: &[(u32, u32, u32, i32)],
    alpha: &[f64],
) -> Vec<ParticipantConsistency> {
    let n = names.len();
    // preference[(l·t + i)·t + j] = Σ ratings of i over j (antisymmetric).
    let mut preference = vec![0i32; n * t * t];
    for &(l, i, j, r) in rows {
        let (l, i, j) = (l as usize, i as usize, j as usize);
        preference[(l * t + i) * t + j] += r;
        preference[(l * t + j) * t + i] -= r;
    }
    let max_triads = if t % 2 == 1 {
        t * (t * t - 1) / 24
    } else {
        t * (t * t - 4) / 24
    };
    let words = t.div_ceil(64);
    (0..n)
        .map(|l| {
            let p = &preference[l * t * t..(l + 1) * t * t];
            let own: Vec<f64> = (0..t)
                .map(|i| p[i * t..(i + 1) * t].iter().map(|&v| f64::from(v)).sum())
                .collect();
            let correlation = pearson(&own, alpha);
            // Bitsets: beats[i] = {j : i strictly preferred to j}, beaten[i] = {j : j over i}.
            // A cyclic triad i→j→k→i is counted once from each of its three vertices.
            let mut beats = vec![0u64; t * words];
            let mut beaten = vec![0u64; t * words];
            for i in 0..t {
                for j in 0..t {
                    if p[i * t + j] > 0 {
                        beats[i * words + j / 64] |= 1 << (j % 64);
                        beaten[j * words + i / 64] |= 1 << (i % 64);
                    }
                }
            }
            let mut count = 0usize;
            for i in 0..t {
                for j in 0..t {
                    if p[i * t + j] > 0 {
                        count += (0..words)
                            .map(|w| {
                                (beats[j * words + w] & beaten[i * words + w]).count_ones() as usize
                            })
                            .sum::<usize>();
                    }
                }
            }
            let triads = count / 3;
            let flagged =
                correlation.is_some_and(|c| c < 0.2) || (max_triads > 0 && triads * 4 > max_triads);
            ParticipantConsistency {
                participant: names[l].clone(),
                correlation_with_group: correlation,
                circular_triads: triads,
                max_circular_triads: max_triads,
                flagged,
            }
        })
        .collect()
}

/// Bootstrap settings.
#[derive(Debug, Clone, Copy)]
pub struct BootstrapOptions {
    /// Resamples (1000 is a common choice).
    pub n_resamples: usize,
    /// Seed: same data + seed ⇒ the same intervals.
    pub seed: u64,
    /// Central coverage of the percentile interval, e.g. 0.95.
    pub level: f64,
}

/// A bootstrap percentile interval of one scale value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleInterval {
    /// Stimulus id.
    pub stimulus: String,
    /// Lower percentile bound.
    pub low: Option<f64>,
    /// Upper percentile bound.
    pub high: Option<f64>,
    /// Bootstrap standard error.
    pub se: Option<f64>,
}

/// Percentile intervals of every scale value, resampling participants with replacement (a
/// participant drawn twice counts as two). `options.method` should be set (the method of the
/// full analysis), so every resample is analysed the same way.
pub fn bootstrap_scale_values(
    responses: &Responses,
    options: &AnalysisOptions,
    boot: &BootstrapOptions,
) -> Result<Vec<(String, Vec<ScaleInterval>)>, AnalysisError> {
    if boot.n_resamples < 2 || !(boot.level > 0.0 && boot.level < 1.0) {
        return Err(AnalysisError::Invalid {
            name: "bootstrap".into(),
            message: "needs ≥ 2 resamples and a level in (0, 1)".into(),
        });
    }
    let n_participants = responses.participants.len();
    let mut by_participant: Vec<Vec<Judgement>> = vec![Vec::new(); n_participants];
    for j in &responses.judgements {
        by_participant[j.participant as usize].push(*j);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(boot.seed);
    let full = analyse(responses, options)?;
    // samples[w][stimulus] = values over resamples.
    let mut samples: Vec<Vec<Vec<f64>>> = full
        .scales
        .iter()
        .map(|w| vec![Vec::new(); w.stimuli.len()])
        .collect();
    let mut resample_options = options.clone();
    resample_options.method = Some(full.method);
    resample_options.stimuli = Some(
        full.scales
            .first()
            .map(|w| w.stimuli.clone())
            .unwrap_or_default(),
    );
    for _ in 0..boot.n_resamples {
        let mut judgements = Vec::with_capacity(responses.judgements.len());
        for draw in 0..n_participants {
            let source = rng.random_range(0..n_participants);
            judgements.extend(by_participant[source].iter().map(|j| Judgement {
                participant: draw as u32,
                ..*j
            }));
        }
        let resample = Responses {
            participants: (0..n_participants).map(|k| format!("b{k}")).collect(),
            judgements,
            notes: Vec::new(),
            ..responses.clone()
        };
        let Ok(analysis) = analyse(&resample, &resample_options) else {
            continue;
        };
        for (w, scale) in analysis.scales.iter().enumerate() {
            let Some(target) = full
                .scales
                .iter()
                .position(|f| f.word_pair == scale.word_pair)
            else {
                continue;
            };
            for (k, stimulus) in full.scales[target].stimuli.iter().enumerate() {
                if let Some(Some(v)) = scale.scale_values.get(stimulus) {
                    samples[target][k].push(*v);
                }
            }
            let _ = w;
        }
    }
    let tail = (1.0 - boot.level) / 2.0;
    Ok(full
        .scales
        .iter()
        .zip(samples)
        .map(|(w, per_stimulus)| {
            let intervals = w
                .stimuli
                .iter()
                .zip(per_stimulus)
                .map(|(stimulus, mut values)| {
                    if values.len() < 2 {
                        return ScaleInterval {
                            stimulus: stimulus.clone(),
                            low: None,
                            high: None,
                            se: None,
                        };
                    }
                    values.sort_by(f64::total_cmp);
                    let at = |q: f64| {
                        values[((q * (values.len() - 1) as f64).round() as usize)
                            .min(values.len() - 1)]
                    };
                    let n = values.len() as f64;
                    let mean = values.iter().sum::<f64>() / n;
                    let se =
                        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
                    ScaleInterval {
                        stimulus: stimulus.clone(),
                        low: Some(at(tail)),
                        high: Some(at(1.0 - tail)),
                        se: Some(se),
                    }
                })
                .collect();
            (w.word_pair.clone(), intervals)
        })
        .collect())
}

/// Estimated power: the fraction of `n_simulations` simulated experiments (design, noise and
/// true values from `spec`; its `n_replications` replaced by each entry of `replications`) in
/// which stimuli 0 and 1 differ significantly by the yardstick at `level` (0.05 or 0.01).
/// Set `spec.true_values[1] − spec.true_values[0]` to the difference to detect.
pub fn power_by_simulation(
    spec: &crate::simulate::SimulationSpec,
    replications: &[usize],
    level: f64,
    n_simulations: usize,
) -> Result<Vec<(usize, f64)>, AnalysisError> {
    let options = AnalysisOptions {
        method: Some(spec.method),
        ..Default::default()
    };
    replications
        .iter()
        .map(|&n| {
            let mut hits = 0usize;
            for k in 0..n_simulations {
                let mut s = spec.clone();
                s.n_replications = n;
                s.n_word_pairs = 1;
                s.seed = spec
                    .seed
                    .wrapping_add((n as u64) << 32)
                    .wrapping_add(k as u64);
                let analysis = analyse(&crate::simulate::simulate(&s)?, &options)?;
                let w = &analysis.scales[0];
                let d = w
                    .differences
                    .first()
                    .ok_or_else(|| AnalysisError::Invalid {
                        name: "spec".into(),
                        message: "needs at least two stimuli".into(),
                    })?;
                let significant = if level == 0.01 {
                    d.significant.at_01
                } else {
                    d.significant.at_05
                };
                hits += usize::from(significant == Some(true));
            }
            Ok((n, hits as f64 / n_simulations as f64))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bitset_triad_count_equals_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for t in [3usize, 7, 70] {
            let mut rows = Vec::new();
            for i in 0..t as u32 {
                for j in i + 1..t as u32 {
                    rows.push((0, i, j, rng.random_range(-2..=2)));
                }
            }
            let alpha = vec![0.0; t];
            let got = participant_consistency(&["p".into()], t, &rows, &alpha)[0].circular_triads;
            let mut p = vec![0i32; t * t];
            for &(_, i, j, r) in &rows {
                p[i as usize * t + j as usize] += r;
                p[j as usize * t + i as usize] -= r;
            }
            let beats = |a: usize, b: usize| p[a * t + b] > 0;
            let mut brute = 0;
            for i in 0..t {
                for j in i + 1..t {
                    for k in j + 1..t {
                        if (beats(i, j) && beats(j, k) && beats(k, i))
                            || (beats(j, i) && beats(k, j) && beats(i, k))
                        {
                            brute += 1;
                        }
                    }
                }
            }
            assert_eq!(got, brute, "t = {t}");
        }
    }
}

//! Built on the analysis: seeded bootstrap intervals of scale values (resampling participants)
//! and the power of a design by simulation. The methods in `scheffe` know nothing of this module.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::analysis::{AnalysisOptions, ScaleInterval, analyse};
use crate::error::AnalysisError;
use crate::responses::{Judgement, Responses};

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

//! Simulated experiments with known truth (for the recovery and type-I-error studies, the
//! power estimate and the benchmark): Thurstone-like observers who rate
//! round(α_i − α_j + δ + ε) clamped to the scale, ε ~ N(0, σ²) per judgement.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::AnalysisError;
use crate::responses::{Judgement, Responses, Scale};
use crate::scheffe::Method;

/// A simulated experiment design.
#[derive(Debug, Clone)]
pub struct SimulationSpec {
    /// The design to generate (which pairs, orders and participants).
    pub method: Method,
    /// True scale values α_i (one per stimulus); shifted to sum to zero is not required.
    pub true_values: Vec<f64>,
    /// Participants (Ura, Nakaya) or judges per ordered pair (original) / per pair (Haga).
    pub n_replications: usize,
    /// Word pairs, each simulated with the same truth and independent noise.
    pub n_word_pairs: usize,
    /// Standard deviation of the per-judgement noise, in scale units.
    pub noise_sd: f64,
    /// Order effect δ added to every judgement (in favour of the first stimulus).
    pub order_effect: f64,
    /// The rating scale; latent values are rounded and clamped to it.
    pub scale: Scale,
    /// Seed of the generator: same spec + seed ⇒ the same responses.
    pub seed: u64,
}

/// Generates the responses of `spec`.
pub fn simulate(spec: &SimulationSpec) -> Result<Responses, AnalysisError> {
    let t = spec.true_values.len();
    if t < 2 || spec.n_replications == 0 || spec.n_word_pairs == 0 {
        return Err(AnalysisError::Invalid {
            name: "simulation".into(),
            message: "needs ≥ 2 stimuli, ≥ 1 replication and ≥ 1 word pair".into(),
        });
    }
    let noise = Normal::new(0.0, spec.noise_sd).map_err(|e| AnalysisError::Invalid {
        name: "noise_sd".into(),
        message: e.to_string(),
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let h = spec.scale.half_width;
    let mut judgements = Vec::new();
    let mut n_participants = 0u32;
    let rate = |rng: &mut ChaCha8Rng, i: usize, j: usize| {
        let latent =
            spec.true_values[i] - spec.true_values[j] + spec.order_effect + noise.sample(rng);
        (latent.round() as i32).clamp(-h, h)
    };
    for w in 0..spec.n_word_pairs as u32 {
        let mut next_participant = 0u32;
        for l in 0..spec.n_replications {
            for i in 0..t {
                for j in 0..t {
                    if i == j {
                        continue;
                    }
                    let (first, second, participant) = match spec.method {
                        Method::Ura => (i, j, l as u32),
                        Method::Nakaya if i < j => {
                            // Each pair once, in a random order.
                            if rng.random::<bool>() {
                                (i, j, l as u32)
                            } else {
                                (j, i, l as u32)
                            }
                        }
                        Method::Original => {
                            next_participant += 1;
                            (i, j, next_participant - 1)
                        }
                        Method::Haga if i < j => {
                            next_participant += 1;
                            if rng.random::<bool>() {
                                (i, j, next_participant - 1)
                            } else {
                                (j, i, next_participant - 1)
                            }
                        }
                        _ => continue,
                    };
                    let rating = rate(&mut rng, first, second);
                    judgements.push(Judgement {
                        participant,
                        first: first as u32,
                        second: second as u32,
                        word_pair: w,
                        rating,
                    });
                }
            }
        }
        let used = if spec.method.models_individuals() {
            spec.n_replications as u32
        } else {
            next_participant
        };
        n_participants = n_participants.max(used);
    }
    Ok(Responses {
        source: format!("simulation (seed {})", spec.seed),
        participants: (0..n_participants).map(|l| format!("P{l:04}")).collect(),
        stimuli: (0..t).map(|i| format!("S{i:02}")).collect(),
        word_pairs: (0..spec.n_word_pairs).map(|w| format!("W{w:02}")).collect(),
        judgements,
        scale: spec.scale,
        notes: Vec::new(),
    })
}

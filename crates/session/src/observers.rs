//! Simulated observers: known latent impressions → the responses CSV a real session writes.
//!
//! Model, per word pair w, stimulus i, observer l (all normal draws independent):
//!
//! - features x_i: ln B, ln G (KES units) and the fabric's optics at normal incidence
//!   (`lacelab_btdf::optical_summary`: specular reflectance, directional and diffuse
//!   transmittance), each standardised over the experiment's stimuli (z_i, population SD; a
//!   constant feature gives 0);
//! - true scale value μ_wi = β_w·z_i, centred over i (β_w from the table in
//!   [`coefficients_for_reading`], keyed by the positive pole, or drawn N(0, 0.4²) for a word
//!   the table does not know; [`SpecularReading`] sets the sign of specular reflectance in the
//!   flexibility and weight impressions);
//! - the observer's latent value v_wil = μ_wi + a_wil, a ~ N(0, individual_sd²);
//! - a judgement of (first i, second j): d = s_l·(v_wil − v_wjl + δ_w + δ_wl) + ε, with an order
//!   bias δ_w ~ N(0, order_bias_sd²) (positive favours the first-presented stimulus), an
//!   individual order bias δ_wl ~ N(0, individual_order_sd²), a scale-usage factor
//!   s_l = exp(N(0, scale_usage_sd²)) and noise ε ~ N(0, noise_sd²);
//! - thresholds at ±½, ±1½, …: rating = clamp(round(d), −h, h), h = (points − 1)/2, unless
//!   the observers' [`ScaleUse`] moves them (compressed: the ends are never used; extreme:
//!   only 0 and the ends; shifted: every threshold moved by ±¾ step, the sign alternating
//!   between observers; mixed: the four uses in turn, observer by observer);
//! - a two-point forced choice (`points = 2`) has one threshold, at 0 (moved by the shift of a
//!   shifted observer): rating = +1 if d ≥ 0, else −1.
//!
//! Observers are `P001`, `P002`, … and follow exactly the schedules a real session of that id
//! would get. Each observer's draws come from a generator seeded by (seed, id), so adding
//! observers does not change the earlier ones.

use std::collections::BTreeMap;

use lacelab_btdf::{OpticalSummary, optical_summary};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::design::{ParticipantId, Schedule, derived_rng, judges_per_replicate};
use crate::error::SimulateError;
use crate::experiment::{Experiment, Method};
use crate::log::ResponseRow;

/// Names of the standardised features, in coefficient order.
pub const FEATURES: [&str; 5] = [
    "log_bend",
    "log_shear",
    "specular_reflectance",
    "directional_transmittance",
    "diffuse_transmittance",
];

/// Which of the paper's two readings sets the sign of specular reflectance in the flexibility
/// (pliable–stiff) and weight (heavy–light) impressions. The paper's text says specular
/// reflectance and directional transmittance fall with weft thickness, so the pliable, light
/// (thin) fabrics are the glossier ones; its Fig. 8 caption gives the stiff, heavy (thick weft)
/// fabric the high specular reflectance. The two readings give the specular coefficient of
/// these two impressions opposite signs; everything else is the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SpecularReading {
    /// The text (the bundled fabrics follow it): pliable rises, heavy falls with specular
    /// reflectance.
    #[default]
    Text,
    /// The Fig. 8 caption: stiff and heavy rise with specular reflectance.
    Caption,
}

impl SpecularReading {
    /// `text` or `caption`.
    pub fn name(self) -> &'static str {
        match self {
            SpecularReading::Text => "text",
            SpecularReading::Caption => "caption",
        }
    }
}

impl std::str::FromStr for SpecularReading {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "text" => Ok(SpecularReading::Text),
            "caption" => Ok(SpecularReading::Caption),
            _ => Err(format!("`{s}`: expected text or caption")),
        }
    }
}

/// How the simulated observers use the rating scale: where their category thresholds lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScaleUse {
    /// Thresholds at ±½, ±1½, …: every step of the scale is one latent unit.
    #[default]
    Even,
    /// The outermost thresholds at ±∞: the ends (±h) are never used; a forced choice as even.
    Compressed,
    /// Any |d| ≥ ½ goes to the end of its side: only 0 and ±h are used; a forced choice as
    /// even.
    Extreme,
    /// All thresholds moved by ¾ step: up (the observer says "first more" less readily) for
    /// odd-numbered observers, down for even-numbered ones.
    Shifted,
    /// Observer l uses even, compressed, extreme, shifted for l mod 4 = 1, 2, 3, 0.
    Mixed,
}

/// The shift of a shifted observer's thresholds, in scale steps.
pub const THRESHOLD_SHIFT: f64 = 0.75;

impl ScaleUse {
    pub const ALL: [ScaleUse; 5] = [
        ScaleUse::Even,
        ScaleUse::Compressed,
        ScaleUse::Extreme,
        ScaleUse::Shifted,
        ScaleUse::Mixed,
    ];

    /// `even`, `compressed`, `extreme`, `shifted` or `mixed`.
    pub fn name(self) -> &'static str {
        match self {
            ScaleUse::Even => "even",
            ScaleUse::Compressed => "compressed",
            ScaleUse::Extreme => "extreme",
            ScaleUse::Shifted => "shifted",
            ScaleUse::Mixed => "mixed",
        }
    }

    /// The use of observer number `l` (from 1): itself, or for `Mixed` one of the four in turn.
    pub fn of_observer(self, l: u64) -> ScaleUse {
        match (self, l % 4) {
            (ScaleUse::Mixed, 1) => ScaleUse::Even,
            (ScaleUse::Mixed, 2) => ScaleUse::Compressed,
            (ScaleUse::Mixed, 3) => ScaleUse::Extreme,
            (ScaleUse::Mixed, _) => ScaleUse::Shifted,
            (other, _) => other,
        }
    }
}

impl std::str::FromStr for ScaleUse {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ScaleUse::ALL
            .into_iter()
            .find(|u| u.name() == s)
            .ok_or_else(|| format!("`{s}`: expected even, compressed, extreme, shifted or mixed"))
    }
}

/// Settings of the simulated observers. The spreads are in latent units, where one scale step
/// is 1 (the thresholds sit at ±½, ±1½, …).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObserverConfig {
    pub n_observers: usize,
    pub seed: u64,
    /// SD of an observer's deviation from the true scale value, per stimulus and word pair.
    pub individual_sd: f64,
    /// SD of the judgement noise.
    pub noise_sd: f64,
    /// SD of the per-word-pair order bias (shared by all observers).
    pub order_bias_sd: f64,
    /// SD of each observer's own order bias.
    pub individual_order_sd: f64,
    /// SD of ln(scale-usage factor).
    pub scale_usage_sd: f64,
    /// The sign of specular reflectance in the flexibility and weight impressions.
    pub specular_reading: SpecularReading,
    /// How the observers use the scale (where their thresholds lie).
    pub scale_use: ScaleUse,
}

impl ObserverConfig {
    /// `n_observers` observers with the default spreads (individual 0.25, noise 0.4, order bias
    /// 0.15, individual order bias 0.1, scale usage 0.15) and the text's specular reading:
    /// noisy enough that ratings vary,
    /// quiet enough that ten observers recover the order of the scale values.
    pub fn new(n_observers: usize, seed: u64) -> ObserverConfig {
        ObserverConfig {
            n_observers,
            seed,
            individual_sd: 0.25,
            noise_sd: 0.4,
            order_bias_sd: 0.15,
            individual_order_sd: 0.1,
            scale_usage_sd: 0.15,
            specular_reading: SpecularReading::Text,
            scale_use: ScaleUse::Even,
        }
    }
}

/// Simulated responses and the truth behind them.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// Rows in the order a session writes them: by observer, trial, word pair.
    pub rows: Vec<ResponseRow>,
    pub truth: Truth,
}

/// Everything the simulation drew, so analyses can be checked against it (written as JSON).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truth {
    pub format: &'static str,
    pub experiment_id: String,
    pub experiment_hash: String,
    pub method: Method,
    pub config: ObserverConfig,
    /// Whether the observers form a complete, balanced design for the method (see
    /// `design_balance`).
    pub design_balanced: bool,
    pub design_note: String,
    pub features: Vec<&'static str>,
    pub stimuli: Vec<StimulusTruth>,
    pub word_pairs: Vec<WordPairTruth>,
    pub observers: Vec<ObserverTruth>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StimulusTruth {
    pub id: String,
    pub fabric: String,
    /// B, gf·cm²/cm.
    pub bend_kes: f64,
    /// G, gf/(cm·deg).
    pub shear_kes: f64,
    pub optics: OpticalSummary,
    /// Raw feature values, in [`FEATURES`] order.
    pub features: Vec<f64>,
    /// Standardised features.
    pub z: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WordPairTruth {
    pub id: String,
    pub positive: String,
    /// β_w in [`FEATURES`] order.
    pub coefficients: Vec<f64>,
    /// `"table"` (the built-in table) or `"drawn"` (an adjective the table does not know).
    pub coefficients_source: &'static str,
    pub order_bias: f64,
    /// True scale values μ_wi (centred), by stimulus id.
    pub scale_values: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObserverTruth {
    pub participant: String,
    pub scale_usage: f64,
    /// δ_wl by word pair id.
    pub order_bias: BTreeMap<String, f64>,
    /// a_wil by word pair id, then stimulus id.
    pub deviations: BTreeMap<String, BTreeMap<String, f64>>,
}

/// Coefficients β (latent units per feature SD, in [`FEATURES`] order) for a positive pole,
/// chosen to express the paper's findings: pliability and weight follow bend first, then
/// specular reflection and directional transmission; the appearance words follow the optics.
/// For the negative pole of a known word the signs flip. `None` for words not in the table.
/// This is the text's reading ([`SpecularReading::Text`]); see [`coefficients_for_reading`].
pub fn coefficients_for(positive: &str, negative: &str) -> Option<[f64; 5]> {
    coefficients_for_reading(positive, negative, SpecularReading::Text)
}

/// [`coefficients_for`] under a reading of the paper: [`SpecularReading::Caption`] flips the
/// specular-reflectance coefficient of the flexibility (pliable) and weight (heavy) words.
pub fn coefficients_for_reading(
    positive: &str,
    negative: &str,
    reading: SpecularReading,
) -> Option<[f64; 5]> {
    let mut c = text_coefficients(positive, negative)?;
    let motion_word = |w: &str| {
        ["pliable", "stiff", "heavy", "light"]
            .iter()
            .any(|m| m.eq_ignore_ascii_case(w))
    };
    if reading == SpecularReading::Caption && (motion_word(positive) || motion_word(negative)) {
        c[2] = -c[2];
    }
    Some(c)
}

fn text_coefficients(positive: &str, negative: &str) -> Option<[f64; 5]> {
    const TABLE: [(&str, [f64; 5]); 10] = [
        ("pliable", [-0.9, -0.35, 0.25, 0.2, 0.0]),
        ("heavy", [0.6, 0.2, -0.3, -0.45, 0.0]),
        ("soft", [-0.6, -0.3, -0.1, 0.1, 0.2]),
        ("thin", [-0.3, 0.0, 0.0, 0.7, 0.1]),
        ("transparent", [0.0, 0.0, 0.0, 0.9, 0.3]),
        ("glossy", [0.0, 0.0, 0.9, 0.1, 0.0]),
        ("smooth", [-0.1, -0.3, 0.4, 0.0, 0.0]),
        ("airy", [-0.4, -0.1, 0.0, 0.5, 0.0]),
        ("elegant", [-0.3, 0.0, 0.3, 0.2, 0.0]),
        ("cool", [0.0, 0.0, 0.3, 0.4, -0.1]),
    ];
    let find = |word: &str| {
        TABLE
            .iter()
            .find(|(w, _)| w.eq_ignore_ascii_case(word))
            .map(|(_, c)| *c)
    };
    find(positive).or_else(|| find(negative).map(|c| c.map(|x| -x)))
}

/// Whether `n` observers numbered 1..=n form a complete and balanced design, with a note.
pub fn design_balance(experiment: &Experiment, n: usize) -> (bool, String) {
    let t = experiment.stimuli().len();
    let k = experiment.pairs_per_judge() as usize;
    match experiment.method() {
        Method::Ura => (
            true,
            "Ura: every observer judges all ordered pairs".to_owned(),
        ),
        Method::Nakaya if n.is_multiple_of(2) => (
            true,
            "Nakaya: even number of observers, sides counterbalanced".to_owned(),
        ),
        Method::Nakaya => (
            false,
            format!("Nakaya: {n} observers is odd, so sides are not counterbalanced"),
        ),
        method => {
            let b = judges_per_replicate(method, t, k);
            // Haga balances sides over two replicates; the analysis needs only whole replicates.
            if n.is_multiple_of(b) {
                (
                    true,
                    format!(
                        "{method}: {n} observers = {} whole replicates of {b}",
                        n / b
                    ),
                )
            } else {
                (
                    false,
                    format!(
                        "{method}: {n} observers is not a multiple of the {b} judges per replicate"
                    ),
                )
            }
        }
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Simulate `config.n_observers` observers on `experiment`.
pub fn simulate_observers(
    experiment: &Experiment,
    config: &ObserverConfig,
) -> Result<Simulation, SimulateError> {
    if config.n_observers == 0 {
        return Err(SimulateError::NoObservers);
    }
    let stimuli = stimulus_features(experiment)?;
    let t = stimuli.len();
    let scale = experiment.scale();

    let word_pairs: Vec<WordPairTruth> = experiment
        .word_pairs()
        .iter()
        .map(|wp| {
            let mut rng = derived_rng(
                config.seed,
                "lacelab-observers-wordpair-v1",
                wp.id.as_bytes(),
            );
            let known =
                coefficients_for_reading(&wp.positive, &wp.negative, config.specular_reading);
            let drawn: [f64; 5] = std::array::from_fn(|_| 0.4 * normal(&mut rng));
            let coefficients = known.unwrap_or(drawn);
            let order_bias = config.order_bias_sd * normal(&mut rng);
            let raw: Vec<f64> = stimuli
                .iter()
                .map(|s| s.z.iter().zip(&coefficients).map(|(z, b)| z * b).sum())
                .collect();
            let mean = raw.iter().sum::<f64>() / t as f64;
            WordPairTruth {
                id: wp.id.clone(),
                positive: wp.positive.clone(),
                coefficients: coefficients.to_vec(),
                coefficients_source: if known.is_some() { "table" } else { "drawn" },
                order_bias,
                scale_values: stimuli
                    .iter()
                    .zip(&raw)
                    .map(|(s, v)| (s.id.clone(), v - mean))
                    .collect(),
            }
        })
        .collect();
    // μ by [word pair][stimulus] for the inner loop.
    let mu: Vec<Vec<f64>> = word_pairs
        .iter()
        .map(|w| stimuli.iter().map(|s| w.scale_values[&s.id]).collect())
        .collect();

    let mut rows = Vec::new();
    let mut observers = Vec::with_capacity(config.n_observers);
    for l in 1..=config.n_observers as u64 {
        let id = ParticipantId::numbered(l);
        let schedule = Schedule::new(experiment, &id)?;
        let mut rng = derived_rng(
            config.seed,
            "lacelab-observers-observer-v1",
            id.as_str().as_bytes(),
        );
        let scale_usage = (config.scale_usage_sd * normal(&mut rng)).exp();
        let thresholds = Thresholds::of(config.scale_use.of_observer(l), l, scale);
        let own_order: Vec<f64> = word_pairs
            .iter()
            .map(|_| config.individual_order_sd * normal(&mut rng))
            .collect();
        let deviation: Vec<Vec<f64>> = word_pairs
            .iter()
            .map(|_| {
                (0..t)
                    .map(|_| config.individual_sd * normal(&mut rng))
                    .collect()
            })
            .collect();
        for (index, trial) in schedule.trials().iter().enumerate() {
            for (w, wp) in word_pairs.iter().enumerate() {
                let vi = mu[w][trial.first] + deviation[w][trial.first];
                let vj = mu[w][trial.second] + deviation[w][trial.second];
                let d = scale_usage * (vi - vj + wp.order_bias + own_order[w])
                    + config.noise_sd * normal(&mut rng);
                rows.push(ResponseRow {
                    participant: id.to_string(),
                    trial: index + 1,
                    first: stimuli[trial.first].id.clone(),
                    second: stimuli[trial.second].id.clone(),
                    word_pair: wp.id.clone(),
                    rating: thresholds.rate(d),
                    session: 1,
                    response_ms: None,
                    timestamp: None,
                });
            }
        }
        observers.push(ObserverTruth {
            participant: id.to_string(),
            scale_usage,
            order_bias: word_pairs
                .iter()
                .zip(&own_order)
                .map(|(w, b)| (w.id.clone(), *b))
                .collect(),
            deviations: word_pairs
                .iter()
                .zip(&deviation)
                .map(|(w, dev)| {
                    (
                        w.id.clone(),
                        stimuli
                            .iter()
                            .zip(dev)
                            .map(|(s, a)| (s.id.clone(), *a))
                            .collect(),
                    )
                })
                .collect(),
        });
    }

    let (design_balanced, design_note) = design_balance(experiment, config.n_observers);
    Ok(Simulation {
        rows,
        truth: Truth {
            format: "lacelab-observers-truth-v1",
            experiment_id: experiment.id().to_owned(),
            experiment_hash: experiment.hash().to_owned(),
            method: experiment.method(),
            config: *config,
            design_balanced,
            design_note,
            features: FEATURES.to_vec(),
            stimuli,
            word_pairs,
            observers,
        },
    })
}

/// One observer's category thresholds on the experiment's scale.
#[derive(Debug, Clone, Copy)]
struct Thresholds {
    use_: ScaleUse,
    /// Largest rating h.
    max: i32,
    forced_choice: bool,
    /// Amount the thresholds are moved up, in steps.
    shift: f64,
}

impl Thresholds {
    /// The thresholds of observer number `l` using the scale as `use_` (never `Mixed`).
    fn of(use_: ScaleUse, l: u64, scale: &crate::experiment::Scale) -> Thresholds {
        let shift = match use_ {
            ScaleUse::Shifted if l % 2 == 1 => THRESHOLD_SHIFT,
            ScaleUse::Shifted => -THRESHOLD_SHIFT,
            _ => 0.0,
        };
        Thresholds {
            use_,
            max: scale.max(),
            forced_choice: scale.is_forced_choice(),
            shift,
        }
    }

    /// The rating of the latent difference `d`.
    fn rate(&self, d: f64) -> i32 {
        let d = d - self.shift;
        if self.forced_choice {
            return if d >= 0.0 { 1 } else { -1 };
        }
        let h = self.max;
        let nearest = (d.round() as i32).clamp(-h, h);
        match self.use_ {
            // With three points the ends are the only non-zero ratings: keep them.
            ScaleUse::Compressed if h >= 2 => nearest.clamp(1 - h, h - 1),
            ScaleUse::Extreme => nearest.signum() * h,
            _ => nearest,
        }
    }
}

fn stimulus_features(experiment: &Experiment) -> Result<Vec<StimulusTruth>, SimulateError> {
    let mut out = Vec::new();
    for (i, s) in experiment.stimuli().iter().enumerate() {
        let (bend, shear) = experiment.stimulus_kes(i);
        let bend = bend.ok_or_else(|| SimulateError::UnresolvedMechanics {
            stimulus: s.id.clone(),
            field: "bend",
        })?;
        let shear = shear.ok_or_else(|| SimulateError::UnresolvedMechanics {
            stimulus: s.id.clone(),
            field: "shear",
        })?;
        let fabric = experiment
            .fabric(&s.fabric)
            .expect("stimulus fabrics are checked at load");
        let optics = optical_summary(&fabric.optics.btdf, Some(&fabric.optics.brdf));
        let features = vec![
            bend.ln(),
            shear.ln(),
            optics.specular_reflectance,
            optics.directional_transmittance,
            optics.diffuse_transmittance,
        ];
        for (name, v) in FEATURES.iter().zip(&features) {
            if !v.is_finite() {
                return Err(SimulateError::BadFeature {
                    stimulus: s.id.clone(),
                    field: name,
                    value: *v,
                });
            }
        }
        out.push(StimulusTruth {
            id: s.id.clone(),
            fabric: s.fabric.clone(),
            bend_kes: bend,
            shear_kes: shear,
            optics,
            features,
            z: Vec::new(),
        });
    }
    let n = out.len() as f64;
    for f in 0..FEATURES.len() {
        let mean = out.iter().map(|s| s.features[f]).sum::<f64>() / n;
        let sd = (out
            .iter()
            .map(|s| (s.features[f] - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        // A feature that does not vary carries no information: z = 0 rather than 0/0.
        let scale = if sd > 1e-12 * mean.abs().max(1.0) {
            1.0 / sd
        } else {
            0.0
        };
        for s in &mut out {
            s.z.push((s.features[f] - mean) * scale);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bundled;
    use statrs::distribution::{ContinuousCDF as _, Normal};

    /// Scheffé (Ura) scale value estimates α̂_i = (x_i.. − x_.i.)/(2tN), computed here from rows.
    fn ura_alpha(rows: &[ResponseRow], e: &Experiment, word_pair: &str, n: usize) -> Vec<f64> {
        let t = e.stimuli().len();
        let mut x = vec![0.0; t];
        for r in rows.iter().filter(|r| r.word_pair == word_pair) {
            let i = e.stimulus_index(&r.first).expect("known");
            let j = e.stimulus_index(&r.second).expect("known");
            x[i] += f64::from(r.rating);
            x[j] -= f64::from(r.rating);
        }
        x.iter().map(|v| v / (2.0 * t as f64 * n as f64)).collect()
    }

    /// Pearson r of `a` and `b`, the least-squares slope of `a` on `b`, and the RMS of a − b.
    fn agreement(a: &[f64], b: &[f64]) -> (f64, f64, f64) {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        let rms = (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n).sqrt();
        (cov / (va * vb).sqrt(), cov / vb, rms)
    }

    /// E[clamp(round(μ + ε), −h, h)] for ε ~ N(0, σ²), the thresholds of the module doc.
    fn expected_rating(mu: f64, sd: f64, h: i32) -> f64 {
        let phi = |x: f64| Normal::standard().cdf(x);
        (1..=h)
            .map(|k| {
                let c = f64::from(k) - 0.5;
                phi((mu - c) / sd) - phi((-c - mu) / sd)
            })
            .sum()
    }

    /// The limit of Ura's α̂ for the drawn observers, in closed form from the model of the
    /// module doc and the draws recorded in the truth (deviations, biases, scale usage).
    fn ura_limit(truth: &Truth, wp: &WordPairTruth, ids: &[String], h: i32) -> Vec<f64> {
        let sd = truth.config.noise_sd;
        ids.iter()
            .map(|i| {
                let mut sum = 0.0;
                for o in &truth.observers {
                    let v = |s: &String| wp.scale_values[s] + o.deviations[&wp.id][s];
                    let bias = wp.order_bias + o.order_bias[&wp.id];
                    for j in ids.iter().filter(|j| *j != i) {
                        sum += expected_rating(o.scale_usage * (v(i) - v(j) + bias), sd, h)
                            - expected_rating(o.scale_usage * (v(j) - v(i) + bias), sd, h);
                    }
                }
                sum / (2.0 * ids.len() as f64 * truth.observers.len() as f64)
            })
            .collect()
    }

    #[test]
    fn scheffe_estimates_recover_the_true_scale_values() {
        let e = bundled::lace_curtain();
        let n = 10;
        let sim = simulate_observers(&e, &ObserverConfig::new(n, 7)).expect("simulate");
        let ids: Vec<String> = e.stimuli().iter().map(|s| s.id.clone()).collect();
        for wp in &sim.truth.word_pairs {
            let truth: Vec<f64> = ids.iter().map(|s| wp.scale_values[s]).collect();
            let alpha = ura_alpha(&sim.rows, &e, &wp.id, n);
            let (r, _, _) = agreement(&alpha, &truth);
            assert!(r > 0.9, "{}: r = {r}", wp.id);
            // r is blind to a scale error (2·truth correlates perfectly), and rounding to five
            // points really shrinks large differences: compare slope and absolute error with
            // the estimate's limit under the model instead (noise ≈ 0.04 per value here).
            let limit = ura_limit(&sim.truth, wp, &ids, e.scale().max());
            let (_, slope, rms) = agreement(&alpha, &limit);
            assert!((slope - 1.0).abs() < 0.1, "{}: slope {slope}", wp.id);
            assert!(rms < 0.08, "{}: rms error {rms}", wp.id);
        }
    }

    #[test]
    fn rating_sign_follows_the_first_presented_stimulus() {
        // Without noise or bias, S1 (pliable look, low bend/shear) first vs S8 second must be
        // rated towards "pliable" (positive), and the reverse order negative.
        let sim = simulate_observers(&bundled::lace_curtain(), &noiseless()).expect("simulate");
        assert_eq!(pliable_rating(&sim, "S1", "S8"), 2);
        assert_eq!(pliable_rating(&sim, "S8", "S1"), -2);
    }

    /// One observer without noise, bias or individual differences.
    fn noiseless() -> ObserverConfig {
        let mut config = ObserverConfig::new(1, 3);
        config.individual_sd = 0.0;
        config.noise_sd = 0.0;
        config.order_bias_sd = 0.0;
        config.individual_order_sd = 0.0;
        config.scale_usage_sd = 0.0;
        config
    }

    /// The pliable_stiff rating of the ordered pair (first, second).
    fn pliable_rating(sim: &Simulation, first: &str, second: &str) -> i32 {
        sim.rows
            .iter()
            .find(|r| r.first == first && r.second == second && r.word_pair == "pliable_stiff")
            .expect("Ura has every ordered pair")
            .rating
    }

    #[test]
    fn a_forced_choice_rates_minus_one_or_one_with_the_sign_of_the_difference() {
        let e = crate::experiment::load_edited(crate::experiment::forced_choice).expect("2 points");
        let sim = simulate_observers(&e, &ObserverConfig::new(6, 4)).expect("simulate");
        assert!(sim.rows.iter().all(|r| r.rating == 1 || r.rating == -1));
        assert!(sim.rows.iter().any(|r| r.rating == 1) && sim.rows.iter().any(|r| r.rating == -1));
        assert_eq!(
            sim,
            simulate_observers(&e, &ObserverConfig::new(6, 4)).expect("again")
        );
        let sim = simulate_observers(&e, &noiseless()).expect("simulate");
        assert_eq!(pliable_rating(&sim, "S1", "S8"), 1);
        assert_eq!(pliable_rating(&sim, "S8", "S1"), -1);
    }

    #[test]
    fn scale_use_moves_the_thresholds_as_stated_and_leaves_the_latent_draws_alone() {
        let e = bundled::lace_curtain();
        let run = |use_: ScaleUse| {
            let mut config = ObserverConfig::new(12, 5);
            config.scale_use = use_;
            simulate_observers(&e, &config).expect("simulate")
        };
        let used = |sim: &Simulation, who: Option<&str>| {
            let mut counts = [0usize; 5];
            for r in sim
                .rows
                .iter()
                .filter(|r| who.is_none_or(|w| r.participant == w))
            {
                counts[(r.rating + 2) as usize] += 1;
            }
            counts
        };
        let mean_of = |sim: &Simulation, who: &str| {
            let r: Vec<f64> = sim
                .rows
                .iter()
                .filter(|r| r.participant == who)
                .map(|r| f64::from(r.rating))
                .collect();
            r.iter().sum::<f64>() / r.len() as f64
        };
        let even = run(ScaleUse::Even);
        let c = used(&even, None);
        assert!(c.iter().all(|&n| n > 0), "even uses every point: {c:?}");
        // Compressed: never the ends, still both sides.
        let compressed = run(ScaleUse::Compressed);
        let c = used(&compressed, None);
        assert!(c[0] == 0 && c[4] == 0 && c[1] > 0 && c[3] > 0, "{c:?}");
        // Extreme: only 0 and the ends.
        let extreme = run(ScaleUse::Extreme);
        let c = used(&extreme, None);
        assert!(
            c[1] == 0 && c[3] == 0 && c[0] > 0 && c[2] > 0 && c[4] > 0,
            "{c:?}"
        );
        // Shifted: odd observers rate lower, even ones higher; with even thresholds the two
        // agree (Ura: every ordered pair, so the scale values cancel in an observer's mean).
        let shifted = run(ScaleUse::Shifted);
        let gap = mean_of(&shifted, "P002") - mean_of(&shifted, "P001");
        assert!(gap > 0.8, "shifted gap {gap}");
        let gap = mean_of(&even, "P002") - mean_of(&even, "P001");
        assert!(gap.abs() < 0.4, "even gap {gap}");
        // Mixed: observer by observer in turn.
        let mixed = run(ScaleUse::Mixed);
        let c = used(&mixed, Some("P002"));
        assert!(c[0] == 0 && c[4] == 0, "P002 compressed: {c:?}");
        let c = used(&mixed, Some("P003"));
        assert!(c[1] == 0 && c[3] == 0, "P003 extreme: {c:?}");
        assert_eq!(used(&mixed, Some("P001")), used(&even, Some("P001")));
        // The latent draws do not depend on the scale use, and a run repeats bitwise.
        for sim in [&compressed, &extreme, &shifted, &mixed] {
            assert_eq!(sim.truth.observers, even.truth.observers);
            assert_eq!(sim.truth.word_pairs, even.truth.word_pairs);
        }
        assert_eq!(compressed, run(ScaleUse::Compressed));
        assert_eq!("shifted".parse::<ScaleUse>(), Ok(ScaleUse::Shifted));
        assert!("wide".parse::<ScaleUse>().is_err());
    }

    #[test]
    fn order_bias_shows_as_the_mean_rating_of_a_word_pair() {
        // Over all ordered pairs of Ura the scale values cancel, so a word pair's mean rating
        // estimates its order bias: zero without one, its sign with a large one.
        let e = bundled::lace_curtain();
        let mean_of = |sim: &Simulation, wp: &str| {
            let r: Vec<f64> = sim
                .rows
                .iter()
                .filter(|r| r.word_pair == wp)
                .map(|r| f64::from(r.rating))
                .collect();
            r.iter().sum::<f64>() / r.len() as f64
        };
        let mut config = ObserverConfig::new(20, 11);
        config.order_bias_sd = 0.0;
        config.individual_order_sd = 0.0;
        let sim = simulate_observers(&e, &config).expect("simulate");
        for wp in &sim.truth.word_pairs {
            assert!(mean_of(&sim, &wp.id).abs() < 0.1, "{}", wp.id);
        }
        config.order_bias_sd = 1.0;
        let sim = simulate_observers(&e, &config).expect("simulate");
        let mut checked = 0;
        for wp in sim
            .truth
            .word_pairs
            .iter()
            .filter(|w| w.order_bias.abs() > 0.4)
        {
            assert_eq!(
                mean_of(&sim, &wp.id) > 0.0,
                wp.order_bias > 0.0,
                "{}",
                wp.id
            );
            checked += 1;
        }
        assert!(checked >= 3, "only {checked} word pairs with a large bias");
    }

    #[test]
    fn same_seed_same_output_and_earlier_observers_do_not_depend_on_n() {
        let e = bundled::lace_curtain();
        let a = simulate_observers(&e, &ObserverConfig::new(4, 99)).expect("simulate");
        let b = simulate_observers(&e, &ObserverConfig::new(4, 99)).expect("simulate");
        assert_eq!(a, b);
        let c = simulate_observers(&e, &ObserverConfig::new(6, 99)).expect("simulate");
        assert_eq!(&c.rows[..a.rows.len()], &a.rows[..]);
        let d = simulate_observers(&e, &ObserverConfig::new(4, 100)).expect("simulate");
        assert_ne!(a.rows, d.rows);
    }

    #[test]
    fn simulated_observers_follow_the_session_schedules() {
        let e = bundled::lace_curtain();
        let sim = simulate_observers(&e, &ObserverConfig::new(2, 1)).expect("simulate");
        let w = e.word_pairs().len();
        for l in 1..=2u64 {
            let id = ParticipantId::numbered(l);
            let schedule = Schedule::new(&e, &id).expect("schedule");
            let rows: Vec<&ResponseRow> = sim
                .rows
                .iter()
                .filter(|r| r.participant == id.as_str())
                .collect();
            assert_eq!(rows.len(), schedule.len() * w);
            for (k, r) in rows.iter().enumerate() {
                let t = schedule.trials()[k / w];
                assert_eq!(
                    (r.trial, r.first.as_str(), r.second.as_str()),
                    (
                        k / w + 1,
                        e.stimuli()[t.first].id.as_str(),
                        e.stimuli()[t.second].id.as_str()
                    )
                );
                assert_eq!(r.word_pair, e.word_pairs()[k % w].id);
            }
        }
    }

    #[test]
    fn bundled_fabrics_conserve_energy_and_follow_the_papers_relations() {
        let e = bundled::lace_curtain();
        let f = |id: &str| e.fabric(id).expect("bundled fabric");
        let order = ["stiff-heavy", "middle", "pliable-light"];
        let summaries: Vec<OpticalSummary> = order
            .iter()
            .map(|id| optical_summary(&f(id).optics.btdf, Some(&f(id).optics.brdf)))
            .collect();
        for (id, s) in order.iter().zip(&summaries) {
            let a = s.absorptance();
            assert!((0.0..0.5).contains(&a), "{id}: absorptance {a}");
        }
        for k in 0..2 {
            let (thick, thin) = (f(order[k]), f(order[k + 1]));
            assert!(thick.yarn.warp_thickness_mm > thin.yarn.warp_thickness_mm);
            assert!(thick.yarn.weft_thickness_mm > thin.yarn.weft_thickness_mm);
            assert!(
                thick.kes.bend_warp > thin.kes.bend_warp,
                "bend rises with warp thickness"
            );
            assert!(summaries[k].specular_reflectance < summaries[k + 1].specular_reflectance);
            assert!(
                summaries[k].directional_transmittance < summaries[k + 1].directional_transmittance
            );
        }
        for id in order {
            let k = f(id).kes;
            assert!((0.005..=0.1).contains(&k.bend_warp) && (0.005..=0.1).contains(&k.bend_weft));
            assert!((0.1..=1.0).contains(&k.shear) && (3.0..=15.0).contains(&k.weight_mg_cm2));
        }
    }

    #[test]
    fn model_mechanics_are_refused_clearly() {
        let e =
            crate::experiment::load_edited(|s| s.replacen("bend = 0.007", "bend = \"model\"", 1))
                .expect("loads");
        let err = simulate_observers(&e, &ObserverConfig::new(2, 1)).expect_err("model bend");
        assert!(
            matches!(
                err,
                SimulateError::UnresolvedMechanics { field: "bend", .. }
            ),
            "{err}"
        );
        assert!(matches!(
            simulate_observers(&bundled::lace_curtain(), &ObserverConfig::new(0, 1)),
            Err(SimulateError::NoObservers)
        ));
    }

    #[test]
    fn caption_reading_flips_only_the_specular_sign_of_flexibility_and_weight() {
        let e = bundled::lace_curtain();
        let text = simulate_observers(&e, &ObserverConfig::new(1, 5)).expect("simulate");
        let mut config = ObserverConfig::new(1, 5);
        config.specular_reading = SpecularReading::Caption;
        let caption = simulate_observers(&e, &config).expect("simulate");
        let specular = FEATURES
            .iter()
            .position(|f| *f == "specular_reflectance")
            .expect("a feature");
        for (t, c) in text.truth.word_pairs.iter().zip(&caption.truth.word_pairs) {
            let flipped = ["pliable_stiff", "heavy_light"].contains(&t.id.as_str());
            for (k, (a, b)) in t.coefficients.iter().zip(&c.coefficients).enumerate() {
                let expected = if flipped && k == specular { -a } else { *a };
                assert_eq!(*b, expected, "{} feature {k}", t.id);
            }
            assert!(!flipped || t.coefficients[specular] != 0.0, "{}", t.id);
        }
        assert_eq!(
            coefficients_for_reading("stiff", "pliable", SpecularReading::Caption).map(|c| c[2]),
            Some(0.25)
        );
        assert_eq!("caption".parse(), Ok(SpecularReading::Caption));
        assert!("figure".parse::<SpecularReading>().is_err());
    }

    #[test]
    fn unknown_adjectives_get_drawn_coefficients_and_known_negatives_flip() {
        assert_eq!(
            coefficients_for("stiff", "pliable").map(|c| c[0]),
            Some(0.9)
        );
        assert_eq!(coefficients_for("fluffy", "flat"), None);
        let e = crate::experiment::load_edited(|s| {
            s.replace("\"cool\", \"warm\"", "\"fluffy\", \"warm\"")
                .replace("positive = \"cool\"", "positive = \"fluffy\"")
        })
        .expect("loads");
        let sim = simulate_observers(&e, &ObserverConfig::new(1, 1)).expect("simulate");
        let wp = sim.truth.word_pairs.last().expect("ten word pairs");
        // "warm" is not in the table either, so the coefficients are drawn.
        assert_eq!(wp.coefficients_source, "drawn");
    }
}

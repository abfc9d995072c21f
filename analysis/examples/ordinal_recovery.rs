//! Recovery study of the scalings, and the speed of the random-effect ordinal model on a design of
//! the bundled experiment's size (8 stimuli: 56 ordered pairs × 10 word pairs × 20 participants).
//!
//! Simulated truth per word pair: α evenly spread over −1..1 (latent units, noise sd 1) in a
//! word-pair-specific order, a participant location effect b_p ~ N(0, 0.4²), optionally each
//! participant's own values a_ps = α_s + N(0, sd²) (individual differences, default sd 0), and a
//! judgement z = a_first − a_second + b_p + ε, ε ~ N(0, 1), cut into −2..+2 by the participant's
//! own thresholds; optionally each participant judges only a share of the ordered pairs. Scale use `even`: every participant has the cuts ±0.5, ±1.5; `uneven`: each
//! participant draws one of even, compressed (±1.0, ±3.0: the ends rarely used), extreme
//! (±0.15, ±0.5: mostly the ends) or shifted (even + 0.6).
//!
//! Per model: RMSE of the centred values against the centred truth, and the coverage of the
//! 95 % Wald intervals (value ± 1.96 se) of the centred values. Scheffé's values are in rating
//! units, so its RMSE is after the least-squares rescaling onto the truth and it has no per-value
//! interval; its Kendall τ with the truth is given beside the others'.
//!
//! `cargo run --release -p lacelab-analysis --example ordinal_recovery [SEEDS [MODEL-FILTER
//! [T,PARTICIPANTS,KEEP,INDIVIDUAL_SD [FIRST-SEED]]]]` (defaults 20, every model,
//! `8,20,1,0`, 0; the filter keeps the models whose name contains it, `""` all).
#![allow(clippy::print_stdout)]

use std::time::Instant;

use lacelab_analysis::{
    AnalysisOptions, Link, Method, Participants, Quadrature, ReadOptions, Responses, Scale,
    Scaling, ScalingOptions, Thresholds, analyse, fit_scaling, kendall_tau_b,
};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, Normal};

const WORD_PAIRS: usize = 10;

/// The simulated design: stimuli, participants, the share of ordered pairs each participant
/// judges (the rest left out at random: an incomplete design) and the sd of each participant's
/// own deviation from every true scale value (individual differences).
#[derive(Clone, Copy)]
struct Design {
    t: usize,
    participants: usize,
    keep: f64,
    individual_sd: f64,
}

struct Data {
    responses: Responses,
    /// Centred truth per word pair, by stimulus index.
    truth: Vec<Vec<f64>>,
    stimuli: Vec<String>,
}

fn simulate(seed: u64, uneven: bool, design: Design) -> Data {
    let Design {
        t: n_stim,
        participants: n_participants,
        keep,
        individual_sd,
    } = design;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 1.0).expect("valid");
    let person = Normal::new(0.0, 0.4).expect("valid");
    let individual = Normal::new(0.0, individual_sd).expect("valid");
    let stimuli: Vec<String> = (0..n_stim).map(|i| format!("S{i}")).collect();
    let word_pairs: Vec<String> = (0..WORD_PAIRS).map(|w| format!("W{w}")).collect();
    let participants: Vec<String> = (0..n_participants).map(|p| format!("P{p:02}")).collect();
    let mut truth = Vec::new();
    for _ in 0..WORD_PAIRS {
        let mut order: Vec<usize> = (0..n_stim).collect();
        for i in (1..n_stim).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let alpha: Vec<f64> = order
            .iter()
            .map(|&k| -1.0 + 2.0 * k as f64 / (n_stim - 1) as f64)
            .collect();
        truth.push(alpha);
    }
    let even = [-1.5, -0.5, 0.5, 1.5];
    let mut records = Vec::new();
    for p in &participants {
        let b: f64 = person.sample(&mut rng);
        let cuts: [f64; 4] = if uneven {
            match rng.random_range(0..4) {
                0 => even,
                1 => [-3.0, -1.0, 1.0, 3.0],
                2 => [-0.5, -0.15, 0.15, 0.5],
                _ => even.map(|c| c + 0.6),
            }
        } else {
            even
        };
        for (w, wp) in word_pairs.iter().enumerate() {
            let own: Vec<f64> = (0..n_stim)
                .map(|i| truth[w][i] + individual.sample(&mut rng))
                .collect();
            for i in 0..n_stim {
                for j in 0..n_stim {
                    if i == j || rng.random::<f64>() >= keep {
                        continue;
                    }
                    let z = own[i] - own[j] + b + noise.sample(&mut rng);
                    let rating = cuts.iter().filter(|&&c| z > c).count() as i32 - 2;
                    records.push((
                        p.clone(),
                        stimuli[i].clone(),
                        stimuli[j].clone(),
                        wp.clone(),
                        rating,
                    ));
                }
            }
        }
    }
    let responses = Responses::from_records(
        "simulated",
        records
            .iter()
            .map(|(p, a, b, w, r)| (p.as_str(), a.as_str(), b.as_str(), w.as_str(), *r)),
        &ReadOptions {
            scale: Some(Scale::FIVE_POINT),
            ..ReadOptions::default()
        },
    )
    .expect("valid responses");
    Data {
        responses,
        truth,
        stimuli,
    }
}

#[derive(Default)]
struct Tally {
    squared: f64,
    n: usize,
    covered: usize,
    n_intervals: usize,
    tau: f64,
    n_tau: usize,
    /// Σ value·truth and Σ truth²: the least-squares slope of the values on the truth.
    cross: f64,
    truth_squared: f64,
}

impl Tally {
    fn add(&mut self, values: &[f64], ses: Option<&[f64]>, truth: &[f64]) {
        for (k, (v, t)) in values.iter().zip(truth).enumerate() {
            self.squared += (v - t).powi(2);
            self.cross += v * t;
            self.truth_squared += t * t;
            self.n += 1;
            if let Some(ses) = ses {
                self.n_intervals += 1;
                if (v - t).abs() <= 1.96 * ses[k] {
                    self.covered += 1;
                }
            }
        }
        let pairs: Vec<(f64, f64)> = values.iter().copied().zip(truth.iter().copied()).collect();
        if let Some(tau) = kendall_tau_b(&pairs) {
            self.tau += tau;
            self.n_tau += 1;
        }
    }

    fn line(&self, name: &str) -> String {
        let coverage = if self.n_intervals > 0 {
            format!(
                "{:.1} %",
                100.0 * self.covered as f64 / self.n_intervals as f64
            )
        } else {
            "—".to_owned()
        };
        format!(
            "| {name} | {:.4} | {coverage} | {:.3} | {:.3} |",
            (self.squared / self.n as f64).sqrt(),
            self.cross / self.truth_squared,
            self.tau / self.n_tau as f64
        )
    }
}

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    // An optional second argument keeps only the models whose name contains it.
    let only = std::env::args().nth(2).unwrap_or_default();
    // An optional fourth, the first seed (default 0).
    let first_seed: u64 = std::env::args()
        .nth(4)
        .map(|s| s.parse().expect("first seed"))
        .unwrap_or(0);
    // An optional third, `T,PARTICIPANTS,KEEP,INDIVIDUAL_SD`, changes the design.
    let design = std::env::args()
        .nth(3)
        .map(|s| {
            let v: Vec<f64> = s
                .split(',')
                .map(|x| x.parse().expect("T,PARTICIPANTS,KEEP,INDIVIDUAL_SD"))
                .collect();
            assert_eq!(v.len(), 4, "T,PARTICIPANTS,KEEP,INDIVIDUAL_SD");
            Design {
                t: v[0] as usize,
                participants: v[1] as usize,
                keep: v[2],
                individual_sd: v[3],
            }
        })
        .unwrap_or(Design {
            t: 8,
            participants: 20,
            keep: 1.0,
            individual_sd: 0.0,
        });
    let Design {
        t: n_stim,
        participants: n_participants,
        keep,
        individual_sd,
    } = design;
    let models = [
        (
            "ordinal probit, common thresholds",
            Participants::None,
            Thresholds::Common,
        ),
        (
            "ordinal probit + (1|participant), Laplace",
            Participants::Location,
            Thresholds::Common,
        ),
        (
            "ordinal probit, per-participant thresholds (jackknife)",
            Participants::None,
            Thresholds::Participant,
        ),
        (
            "ordinal probit, per-participant thresholds (ML, no correction)",
            Participants::None,
            Thresholds::Participant,
        ),
        (
            "ordinal probit + random scale values and location, Laplace",
            Participants::ScaleValues,
            Thresholds::Common,
        ),
    ];
    let models: Vec<_> = models
        .into_iter()
        .filter(|m| m.0.contains(only.as_str()))
        .collect();
    for uneven in [false, true] {
        let mut scheffe = Tally::default();
        let mut tallies: Vec<Tally> = models.iter().map(|_| Tally::default()).collect();
        let mut seconds = vec![0.0; models.len()];
        for seed in first_seed..first_seed + seeds {
            let data = simulate(seed, uneven, design);
            let analysis = analyse(
                &data.responses,
                &AnalysisOptions {
                    method: Some(Method::Ura),
                    stimuli: Some(data.stimuli.clone()),
                    force_least_squares: false,
                },
            )
            .expect("Scheffé");
            for (w, scale) in analysis.scales.iter().enumerate() {
                let v: Vec<f64> = data
                    .stimuli
                    .iter()
                    .map(|s| scale.scale_values[s].expect("shown"))
                    .collect();
                // Least-squares rescaling onto the (centred) truth.
                let slope = v
                    .iter()
                    .zip(&data.truth[w])
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    / v.iter().map(|a| a * a).sum::<f64>();
                let rescaled: Vec<f64> = v.iter().map(|a| a * slope).collect();
                scheffe.add(&rescaled, None, &data.truth[w]);
            }
            for (m, (name, participants, thresholds)) in models.iter().enumerate() {
                let options = ScalingOptions {
                    link: Link::Probit,
                    participants: *participants,
                    thresholds: *thresholds,
                    quadrature: Quadrature::Laplace,
                    profile: false,
                    bias_correction: !name.contains("no correction"),
                    ..ScalingOptions::default()
                };
                let start = Instant::now();
                let (fits, left_out) =
                    fit_scaling(&data.responses, &data.stimuli, Scaling::Ordinal, &options)
                        .expect("fits");
                seconds[m] += start.elapsed().as_secs_f64();
                assert!(left_out.is_empty(), "{left_out:?}");
                for (w, fit) in fits.iter().enumerate() {
                    let v: Vec<f64> = fit
                        .stimuli
                        .iter()
                        .map(|s| s.value.expect("shown"))
                        .collect();
                    let se: Vec<f64> = fit.stimuli.iter().map(|s| s.se.expect("se")).collect();
                    tallies[m].add(&v, Some(&se), &data.truth[w]);
                }
            }
        }
        println!(
            "\nscale use {}: {seeds} seeds from {first_seed} × {WORD_PAIRS} word pairs × {n_stim} stimuli, {n_participants} \
             participants, share of pairs judged {keep}, individual sd {individual_sd}",
            if uneven { "uneven" } else { "even" }
        );
        println!("| model | RMSE | 95 % coverage | slope on truth | Kendall τ with truth |");
        println!("|---|---|---|---|---|");
        println!("{}", scheffe.line("Scheffé (Ura), rescaled"));
        for (m, (name, _, _)) in models.iter().enumerate() {
            println!("{}", tallies[m].line(name));
        }
        for (m, (name, _, _)) in models.iter().enumerate() {
            println!(
                "time {name}: {:.3} s per data set (about {:.0} judgements, {WORD_PAIRS} word pairs)",
                seconds[m] / seeds as f64,
                (n_stim * (n_stim - 1) * WORD_PAIRS * n_participants) as f64 * keep
            );
        }
    }
}

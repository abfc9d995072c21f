//! Property sweeps over arbitrary complete designs of all four methods: the ANOVA partitions
//! S_T, scale values sum to zero, the two solve paths agree, and nothing is NaN — plus the
//! extremes pinned explicitly (all ratings at one end of the scale, all zero, two stimuli, one
//! participant or judge), which a random draw reaches only by chance.

use lacelab_analysis::{AnalysisOptions, Method, Responses, Scale, SolvePath, analyse};
use proptest::prelude::*;

/// A complete design of `method` with `t` stimuli and `n` replications (participants for Ura
/// and Nakaya, judges per ordered pair for original, per pair for Haga), ratings taken in turn
/// from `ratings`. Nakaya and Haga alternate the presentation order.
fn design(method: Method, t: usize, n: usize, ratings: &[i32]) -> Responses {
    let mut judgements = Vec::new();
    let mut k = 0;
    let mut next_judge = 0u32;
    for l in 0..n {
        for i in 0..t {
            for j in 0..t {
                let take = match method {
                    Method::Ura | Method::Original => i != j,
                    Method::Nakaya | Method::Haga => i < j,
                };
                if !take {
                    continue;
                }
                let swap = matches!(method, Method::Nakaya | Method::Haga) && (l + i + j) % 2 == 0;
                let (first, second) = if swap { (j, i) } else { (i, j) };
                let participant = if method.models_individuals() {
                    l as u32
                } else {
                    next_judge += 1;
                    next_judge - 1
                };
                judgements.push(lacelab_analysis::Judgement {
                    participant,
                    first: first as u32,
                    second: second as u32,
                    word_pair: 0,
                    rating: ratings[k % ratings.len()],
                });
                k += 1;
            }
        }
    }
    let n_participants = if method.models_individuals() {
        n as u32
    } else {
        next_judge
    };
    Responses {
        source: "prop".into(),
        participants: (0..n_participants).map(|l| format!("P{l}")).collect(),
        stimuli: (0..t).map(|i| format!("S{i}")).collect(),
        word_pairs: vec!["w".into()],
        judgements,
        scale: Scale::SEVEN_POINT,
        notes: Vec::new(),
    }
}

/// The properties every complete design must have; returns the closed-form analysis.
fn check(method: Method, t: usize, n: usize, ratings: &[i32]) -> lacelab_analysis::Analysis {
    let responses = design(method, t, n, ratings);
    let opts = |force_least_squares| AnalysisOptions {
        method: Some(method),
        force_least_squares,
        ..Default::default()
    };
    let closed = analyse(&responses, &opts(false)).expect("analyses");
    let ls = analyse(&responses, &opts(true)).expect("analyses");
    let (c, l) = (&closed.scales[0], &ls.scales[0]);
    let case = format!("{method} t={t} n={n} ratings={ratings:?}");
    assert_eq!(c.path, SolvePath::ClosedForm, "{case}: complete design");
    let total = c.anova.last().expect("total").ss;
    let parts: f64 = c
        .anova
        .iter()
        .filter(|r| r.term != "total")
        .map(|r| r.ss)
        .sum();
    assert!(
        (parts - total).abs() <= 1e-9 * (1.0 + total),
        "{case}: {parts} vs {total}"
    );
    let sum: f64 = c.scale_values.values().map(|v| v.expect("shown")).sum();
    assert!(sum.abs() < 1e-12, "{case}: Σα̂ = {sum}");
    assert_eq!(c.anova.len(), l.anova.len(), "{case}");
    for (a, b) in c.anova.iter().zip(&l.anova) {
        assert_eq!((&a.term, a.df), (&b.term, b.df), "{case}");
        assert!(
            (a.ss - b.ss).abs() <= 1e-8 * (1.0 + total),
            "{case}: {} {} {}",
            a.term,
            a.ss,
            b.ss
        );
        assert!(
            a.ss.is_finite() && a.ss >= -1e-9 * (1.0 + total),
            "{case}: {a:?}"
        );
        for v in [a.ms, a.f, a.p].into_iter().flatten() {
            assert!(v.is_finite() && v >= 0.0, "{case}: {a:?}");
        }
        if let Some(p) = a.p {
            assert!(p <= 1.0, "{case}: {a:?}");
        }
    }
    for (s, v) in &c.scale_values {
        let (v, w) = (v.expect("shown"), l.scale_values[s].expect("shown"));
        assert!(
            v.is_finite() && (v - w).abs() <= 1e-10 * (1.0 + v.abs()),
            "{case}: {s} {v} {w}"
        );
    }
    for v in [c.yardstick.at_05, c.yardstick.at_01, c.error_variance]
        .into_iter()
        .flatten()
    {
        assert!(v.is_finite() && v >= 0.0, "{case}");
    }
    closed
}

#[test]
fn the_extremes_of_every_method_partition_and_give_no_nan() {
    for method in Method::ALL {
        for t in [2, 5] {
            for n in [1, 3] {
                for ratings in [vec![3], vec![-3], vec![0], vec![3, -3]] {
                    let a = check(method, t, n, &ratings);
                    let w = &a.scales[0];
                    // Where the order is modelled, constant ratings are pure order effect:
                    // α̂ = 0, the error term is exactly zero, so F, p and yardsticks are
                    // undefined (None), never ∞ or NaN.
                    let order_modelled = matches!(method, Method::Ura | Method::Original);
                    if ratings.len() == 1 && order_modelled {
                        assert!(w.scale_values.values().all(|v| *v == Some(0.0)));
                        let error = w.anova.iter().find(|r| r.term == "error").expect("error");
                        assert!(
                            error.ss.abs() < 1e-9,
                            "{method} t={t} n={n} {ratings:?}: {error:?}"
                        );
                        assert!(
                            w.anova.iter().all(|r| r.f.is_none() && r.p.is_none()),
                            "{method} {ratings:?}"
                        );
                        assert!(w.yardstick.at_05.is_none(), "{method} {ratings:?}");
                    }
                    if ratings == [0] {
                        assert!(w.scale_values.values().all(|v| *v == Some(0.0)));
                    }
                }
            }
        }
    }
}

fn any_method() -> impl Strategy<Value = Method> {
    prop_oneof![
        Just(Method::Original),
        Just(Method::Ura),
        Just(Method::Nakaya),
        Just(Method::Haga)
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn anova_partitions_the_total_and_paths_agree(
        method in any_method(),
        t in 2usize..6,
        n in 1usize..5,
        ratings in prop::collection::vec(-3i32..=3, 1..40),
    ) {
        check(method, t, n, &ratings);
    }
}

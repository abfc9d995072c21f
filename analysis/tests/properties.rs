//! Property sweeps over arbitrary complete designs: the ANOVA partitions S_T, scale values sum
//! to zero, the two solve paths agree, and nothing is NaN — including the extremes (all ratings
//! at one end of the scale, two stimuli, one participant).

use lacelab_analysis::{AnalysisOptions, Method, Responses, Scale, analyse};
use proptest::prelude::*;

fn design(method: Method, t: usize, n: usize, ratings: &[i32]) -> Responses {
    let mut judgements = Vec::new();
    let mut k = 0;
    for l in 0..n {
        for i in 0..t {
            for j in 0..t {
                let take = match method {
                    Method::Ura => i != j,
                    _ => i < j,
                };
                if take {
                    let (first, second) = if method == Method::Nakaya && (l + i + j) % 2 == 0 {
                        (j, i)
                    } else {
                        (i, j)
                    };
                    judgements.push(lacelab_analysis::Judgement {
                        participant: l as u32,
                        first: first as u32,
                        second: second as u32,
                        word_pair: 0,
                        rating: ratings[k % ratings.len()],
                    });
                    k += 1;
                }
            }
        }
    }
    Responses {
        source: "prop".into(),
        participants: (0..n).map(|l| format!("P{l}")).collect(),
        stimuli: (0..t).map(|i| format!("S{i}")).collect(),
        word_pairs: vec!["w".into()],
        judgements,
        scale: Scale::SEVEN_POINT,
        notes: Vec::new(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn anova_partitions_the_total_and_paths_agree(
        t in 2usize..6,
        n in 1usize..5,
        ura in any::<bool>(),
        ratings in prop::collection::vec(-3i32..=3, 1..40),
    ) {
        let method = if ura { Method::Ura } else { Method::Nakaya };
        let responses = design(method, t, n, &ratings);
        let closed = analyse(&responses, &AnalysisOptions { method: Some(method), ..Default::default() }).expect("analyses");
        let ls = analyse(&responses, &AnalysisOptions { method: Some(method), force_least_squares: true, ..Default::default() }).expect("analyses");
        let (c, l) = (&closed.scales[0], &ls.scales[0]);
        let total = c.anova.last().expect("total").ss;
        let parts: f64 = c.anova.iter().filter(|r| r.term != "total").map(|r| r.ss).sum();
        prop_assert!((parts - total).abs() <= 1e-9 * (1.0 + total));
        let sum: f64 = c.scale_values.values().map(|v| v.expect("shown")).sum();
        prop_assert!(sum.abs() < 1e-12);
        for (a, b) in c.anova.iter().zip(&l.anova) {
            prop_assert_eq!(a.df, b.df);
            prop_assert!((a.ss - b.ss).abs() <= 1e-8 * (1.0 + total), "{} {} {}", a.term, a.ss, b.ss);
            for v in [a.ms, a.f, a.p].into_iter().flatten() {
                prop_assert!(v.is_finite() && v >= 0.0);
            }
        }
        for v in c.scale_values.values().flatten() {
            prop_assert!(v.is_finite());
        }
    }
}

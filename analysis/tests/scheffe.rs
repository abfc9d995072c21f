//! The Scheffé methods against hand-computed values, against each other (closed form vs least
//! squares; the shared terms across methods) and against known truth (simulation studies).

use lacelab_analysis::{
    AnalysisOptions, DuplicatePolicy, Method, ReadOptions, Responses, Scale, SimulationSpec,
    SolvePath, WordPairAnalysis, analyse, parse_responses_csv, simulate,
};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn term<'a>(w: &'a WordPairAnalysis, name: &str) -> &'a lacelab_analysis::AnovaRow {
    w.anova
        .iter()
        .find(|r| r.term == name)
        .unwrap_or_else(|| panic!("no term {name}"))
}

fn options(method: Method) -> AnalysisOptions {
    AnalysisOptions {
        method: Some(method),
        ..Default::default()
    }
}

fn from_csv(text: &str) -> Responses {
    parse_responses_csv(text.as_bytes(), "test.csv", &ReadOptions::default()).expect("valid csv")
}

/// Nakaya, t = 3, N = 2, worked by hand:
/// P1: (A,B)=2, (A,C)=1, (B,C)=−1; P2: (A,B)=1, (C,A)=−2 (= A over C by 2), (B,C)=0.
/// Folded x_AB.=3, x_AC.=3, x_BC.=−1 ⇒ x_A..=6, x_B..=−4, x_C..=−2, α̂ = x/(tN) = 1, −2/3, −1/3.
/// S_α = 56/6; x_i.l: P1 (3,−3,0), P2 (3,−1,−2) ⇒ S_α(B) = 32/3 − 56/6 = 4/3 (df 2);
/// S_γ = (9+9+1)/2 − 56/6 = 1/6 (df 1); S_T = 11 (df 6); S_E = 1/6 (df 1).
const NAKAYA_BY_HAND: &str = "participant,trial,first,second,word_pair,rating
P1,1,A,B,soft,2
P1,2,A,C,soft,1
P1,3,B,C,soft,-1
P2,1,A,B,soft,1
P2,2,C,A,soft,-2
P2,3,B,C,soft,0
";

#[test]
fn nakaya_matches_the_hand_computation() {
    let analysis = analyse(&from_csv(NAKAYA_BY_HAND), &options(Method::Nakaya)).expect("analyses");
    let w = &analysis.scales[0];
    assert_eq!(w.path, SolvePath::ClosedForm);
    let sv = |s: &str| w.scale_values[s].expect("shown");
    assert!(close(sv("A"), 1.0, 1e-14) && close(sv("B"), -2.0 / 3.0, 1e-14));
    assert!(close(sv("C"), -1.0 / 3.0, 1e-14));
    for (name, ss, df) in [
        ("main", 56.0 / 6.0, 2),
        ("main_x_individual", 4.0 / 3.0, 2),
        ("combination", 1.0 / 6.0, 1),
        ("error", 1.0 / 6.0, 1),
        ("total", 11.0, 6),
    ] {
        let row = term(w, name);
        assert!(close(row.ss, ss, 1e-13) && row.df == df, "{name}: {row:?}");
    }
    let main = term(w, "main");
    assert!(close(
        main.f.expect("F defined"),
        (56.0 / 12.0) / (1.0 / 6.0),
        1e-12
    ));
    // σ̂² = 1/6, q(0.05; 3, 1) — the yardstick is q·√(σ̂²/(tN)).
    let q = lacelab_analysis::studentized_range::quantile(0.05, 3, 1.0).expect("q");
    let y = w.yardstick.at_05.expect("defined");
    assert!(close(y, q * (1.0 / 6.0 / 6.0f64).sqrt(), 1e-12));
}

#[test]
fn winning_first_gives_a_positive_scale_value() {
    // Sign convention (docs/formats.md): r > 0 means the first-presented stimulus shows more.
    let text =
        "participant,trial,first,second,word_pair,rating\nP,1,A,B,stiff,2\nP,2,B,A,stiff,-2\n";
    let a = analyse(&from_csv(text), &options(Method::Ura)).expect("analyses");
    assert!(a.scales[0].scale_values["A"].expect("shown") > 0.0);
}

fn spec(method: Method, n: usize, seed: u64) -> SimulationSpec {
    SimulationSpec {
        method,
        true_values: vec![-0.8, -0.3, 0.1, 0.4, 0.6],
        n_replications: n,
        n_word_pairs: 1,
        noise_sd: 0.9,
        order_effect: 0.2,
        scale: Scale::FIVE_POINT,
        seed,
    }
}

#[test]
fn closed_form_and_least_squares_agree_on_complete_data() {
    for method in Method::ALL {
        let responses = simulate(&spec(method, 4, 11)).expect("simulates");
        let closed = analyse(&responses, &options(method)).expect("closed");
        let ls = analyse(
            &responses,
            &AnalysisOptions {
                method: Some(method),
                force_least_squares: true,
                ..Default::default()
            },
        )
        .expect("least squares");
        let (c, l) = (&closed.scales[0], &ls.scales[0]);
        assert_eq!(
            (c.path, l.path),
            (SolvePath::ClosedForm, SolvePath::LeastSquares),
            "{method}"
        );
        assert_eq!(c.anova.len(), l.anova.len());
        for (a, b) in c.anova.iter().zip(&l.anova) {
            assert_eq!((&a.term, a.df), (&b.term, b.df), "{method}");
            assert!(
                close(a.ss, b.ss, 1e-9),
                "{method} {}: {} vs {}",
                a.term,
                a.ss,
                b.ss
            );
        }
        for (s, v) in &c.scale_values {
            assert!(
                close(v.expect("shown"), l.scale_values[s].expect("shown"), 1e-10),
                "{method}"
            );
        }
        let (yc, yl) = (c.yardstick.at_05.expect("y"), l.yardstick.at_05.expect("y"));
        assert!(close(yc, yl, 1e-9), "{method}: yardstick {yc} vs {yl}");
    }
}

#[test]
fn shared_terms_are_identical_across_methods_for_the_same_cells() {
    // Ura data analysed as original (participants ignored): α̂, S_α, S_γ, S_T are the same
    // functions of the cells; likewise Nakaya data analysed as Haga.
    for (data_method, other) in [
        (Method::Ura, Method::Original),
        (Method::Nakaya, Method::Haga),
    ] {
        let responses = simulate(&spec(data_method, 6, 5)).expect("simulates");
        let a = analyse(&responses, &options(data_method)).expect("a");
        let b = analyse(&responses, &options(other)).expect("b");
        let (a, b) = (&a.scales[0], &b.scales[0]);
        assert_eq!(
            b.path,
            SolvePath::ClosedForm,
            "{other} closed form on {data_method} data"
        );
        for name in ["main", "combination", "total"] {
            let (x, y) = (term(a, name), term(b, name));
            assert!(
                close(x.ss, y.ss, 1e-12) && x.df == y.df,
                "{data_method}/{other} {name}"
            );
        }
        assert_eq!(a.scale_values, b.scale_values);
    }
}

#[test]
fn degrees_of_freedom_follow_the_method_formulas() {
    let (t, n) = (5usize, 4usize);
    for (method, expected) in [
        (
            Method::Ura,
            vec![
                t - 1,
                (t - 1) * (n - 1),
                (t - 1) * (t - 2) / 2,
                1,
                n - 1,
                t * (t - 1) * n - (t - 1) * n - (t - 1) * (t - 2) / 2 - n,
                t * (t - 1) * n,
            ],
        ),
        (
            Method::Nakaya,
            vec![
                t - 1,
                (t - 1) * (n - 1),
                (t - 1) * (t - 2) / 2,
                (t - 1) * (t - 2) * (n - 1) / 2,
                t * (t - 1) * n / 2,
            ],
        ),
        (
            Method::Original,
            vec![
                t - 1,
                (t - 1) * (t - 2) / 2,
                1,
                t * (t - 1) / 2 - 1,
                t * (t - 1) * (n - 1),
                t * (t - 1) * n,
            ],
        ),
        (
            Method::Haga,
            vec![
                t - 1,
                (t - 1) * (t - 2) / 2,
                t * (t - 1) * (n - 1) / 2,
                t * (t - 1) * n / 2,
            ],
        ),
    ] {
        let a = analyse(
            &simulate(&spec(method, n, 3)).expect("sim"),
            &options(method),
        )
        .expect("a");
        let dfs: Vec<usize> = a.scales[0].anova.iter().map(|r| r.df).collect();
        assert_eq!(dfs, expected, "{method}");
        let w = &a.scales[0];
        let sum: f64 = w
            .anova
            .iter()
            .filter(|r| r.term != "total")
            .map(|r| r.ss)
            .sum();
        assert!(
            close(sum, term(w, "total").ss, 1e-12),
            "{method}: SS add up to S_T"
        );
    }
}

/// E[clamp(round(μ + ε), −h, h)] for ε ~ N(0, σ²): the simulated observer's expected rating
/// (clamp∘round = Σ_{k=1..h} [x > k − ½] − [x < −(k − ½)]; ties have probability zero).
fn expected_rating(mu: f64, sd: f64, h: i32) -> f64 {
    let phi = |x: f64| 0.5 * libm::erfc(-x / std::f64::consts::SQRT_2);
    (1..=h)
        .map(|k| {
            let c = f64::from(k) - 0.5;
            (1.0 - phi((c - mu) / sd)) - phi((-c - mu) / sd)
        })
        .sum()
}

/// What Nakaya's α̂_i = x_i../(tN) converges to for the simulation's observers, in closed form:
/// each pair is shown once in a random order, so the folded rating of i over j has mean
/// ½[m(α_i − α_j + δ) + m(α_i − α_j − δ)], m the expected rating above.
fn nakaya_limit(s: &SimulationSpec) -> Vec<f64> {
    let t = s.true_values.len();
    let m = |mu: f64| expected_rating(mu, s.noise_sd, s.scale.half_width);
    (0..t)
        .map(|i| {
            (0..t)
                .filter(|&j| j != i)
                .map(|j| {
                    let d = s.true_values[i] - s.true_values[j];
                    0.5 * (m(d + s.order_effect) + m(d - s.order_effect))
                })
                .sum::<f64>()
                / t as f64
        })
        .collect()
}

#[test]
fn scale_values_converge_to_the_truth_as_participants_grow() {
    // The truth is the simulation's own: rounding to the five-point scale shrinks differences,
    // so the limit is E[x_i..]/(tN) of the rounded observer, computed in closed form above (not
    // estimated by the code under test). The RMS error must fall as 1/√N with no floor, and the
    // mean over repeats at the largest N must sit on the limit within its standard error.
    let limit = nakaya_limit(&spec(Method::Nakaya, 1, 0));
    let n_repeats = 20;
    let mut rms = Vec::new();
    let mut last = Vec::new();
    for n in [10, 40, 160] {
        let mut total = 0.0;
        last.clear();
        for seed in 0..n_repeats {
            let a = analyse(
                &simulate(&spec(Method::Nakaya, n, 1000 + seed)).expect("sim"),
                &options(Method::Nakaya),
            )
            .expect("a");
            let values: Vec<f64> = a.scales[0]
                .scale_values
                .values()
                .map(|v| v.expect("shown"))
                .collect();
            total += values
                .iter()
                .zip(&limit)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / 5.0;
            last.push(values);
        }
        rms.push((total / n_repeats as f64).sqrt());
    }
    // Quadrupling N halves the RMS error (within sampling noise of 20 repeats).
    for k in 0..2 {
        let ratio = rms[k] / rms[k + 1];
        assert!((1.6..2.5).contains(&ratio), "rms {rms:?}");
    }
    for (i, &expected) in limit.iter().enumerate() {
        let xs: Vec<f64> = last.iter().map(|v| v[i]).collect();
        let mean = xs.iter().sum::<f64>() / n_repeats as f64;
        let sd =
            (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n_repeats - 1) as f64).sqrt();
        let se = sd / (n_repeats as f64).sqrt();
        assert!(
            (mean - expected).abs() < 4.0 * se,
            "stimulus {i}: mean {mean:.4} vs limit {expected:.4} (SE {se:.4})"
        );
    }
    // And the limit keeps the true order.
    assert!(limit.windows(2).all(|w| w[0] < w[1]), "{limit:?}");
}

#[test]
fn main_effect_f_test_holds_its_size_under_the_null() {
    // 1200 simulated Nakaya experiments with all α equal: the main-effect F test at 5 % must
    // reject in 5 % ± 1.5 % of them.
    let n_experiments = 1200;
    let mut rejections = 0;
    for seed in 0..n_experiments {
        let spec = SimulationSpec {
            method: Method::Nakaya,
            true_values: vec![0.0; 5],
            n_replications: 8,
            n_word_pairs: 1,
            noise_sd: 1.0,
            order_effect: 0.0,
            scale: Scale::FIVE_POINT,
            seed,
        };
        let a = analyse(&simulate(&spec).expect("sim"), &options(Method::Nakaya)).expect("a");
        if term(&a.scales[0], "main").p.expect("p defined") < 0.05 {
            rejections += 1;
        }
    }
    let rate = f64::from(rejections) / n_experiments as f64;
    assert!((0.035..=0.065).contains(&rate), "type-I error rate {rate}");
}

#[test]
fn incomplete_data_fall_back_to_least_squares_and_say_so() {
    let mut responses = simulate(&spec(Method::Ura, 5, 8)).expect("sim");
    // Participant 0 stopped early: drop the last 7 of their judgements.
    let mut dropped = 0;
    responses.judgements.retain(|j| {
        let drop = j.participant == 0 && dropped < 7 && j.first > 2;
        dropped += usize::from(drop);
        !drop
    });
    let a = analyse(&responses, &options(Method::Ura)).expect("analyses");
    let w = &a.scales[0];
    assert_eq!(w.path, SolvePath::LeastSquares);
    assert!(w.notes.iter().any(|n| n.contains("least squares")));
    let sum: f64 = w
        .anova
        .iter()
        .filter(|r| r.term != "total")
        .map(|r| r.ss)
        .sum();
    assert!(close(sum, term(w, "total").ss, 1e-10));
    assert_eq!(term(w, "total").df, 5 * 20 - 7);
}

#[test]
fn seven_point_data_analyse_as_is() {
    let mut s = spec(Method::Nakaya, 10, 4);
    s.scale = Scale::SEVEN_POINT;
    s.noise_sd = 1.5;
    let responses = simulate(&s).expect("sim");
    assert!(responses.judgements.iter().any(|j| j.rating.abs() == 3));
    let a = analyse(&responses, &options(Method::Nakaya)).expect("analyses");
    assert_eq!(a.scale, Scale::SEVEN_POINT);
    // The ±3 ratings count as 3 (nothing is clamped to five points): α̂_i = x_i../(tN) and
    // S_α = Σ x_i..²/(tN) from the judgements directly.
    let (t, n) = (5usize, 10usize);
    let mut x = vec![0.0; t];
    for j in &responses.judgements {
        x[j.first as usize] += f64::from(j.rating);
        x[j.second as usize] -= f64::from(j.rating);
    }
    let w = &a.scales[0];
    for (i, xi) in x.iter().enumerate() {
        let alpha = w.scale_values[&format!("S{i:02}")].expect("shown");
        assert!(close(alpha, xi / (t * n) as f64, 1e-13), "S{i:02}: {alpha}");
    }
    let main = term(w, "main");
    let s_alpha: f64 = x.iter().map(|v| v * v).sum::<f64>() / (t * n) as f64;
    assert!(close(main.ss, s_alpha, 1e-12), "{} vs {s_alpha}", main.ss);
    let error = term(w, "error");
    let f = (main.ss / 4.0) / (error.ss / error.df as f64);
    assert!(close(main.f.expect("F defined"), f, 1e-12));
    // True values spread 1.4 scale steps with noise 1.5: the main effect is plain at N = 10.
    assert!(main.p.expect("p defined") < 0.01, "{main:?}");
}

#[test]
fn method_is_inferred_from_the_design() {
    for method in Method::ALL {
        let responses = simulate(&spec(method, 3, 21)).expect("sim");
        let a = analyse(&responses, &AnalysisOptions::default()).expect("analyses");
        assert_eq!(a.method, method, "data simulated as {method}");
        assert!(a.notes.iter().any(|n| n.starts_with("method inferred")));
    }
}

/// serde_json writes a NaN as null, so a NaN would hide in the JSON: check the values
/// themselves, then that the JSON parses.
fn json_has_no_nan(a: &lacelab_analysis::Analysis) -> serde_json::Value {
    for w in &a.scales {
        let mut values: Vec<f64> = w.scale_values.values().flatten().copied().collect();
        for r in &w.anova {
            values.extend([Some(r.ss), r.ms, r.f, r.p].into_iter().flatten());
        }
        values.extend(
            [w.yardstick.at_05, w.yardstick.at_01, w.error_variance]
                .into_iter()
                .flatten(),
        );
        for d in &w.differences {
            values.extend(
                [Some(d.difference), d.ci95_low, d.ci95_high]
                    .into_iter()
                    .flatten(),
            );
        }
        assert!(
            values.iter().all(|v| v.is_finite()),
            "{}: {values:?}",
            w.word_pair
        );
    }
    serde_json::from_str(&serde_json::to_string(a).expect("serialises")).expect("valid JSON")
}

#[test]
fn all_equal_ratings_give_null_f_and_a_note() {
    let mut text = String::from("participant,trial,first,second,word_pair,rating\n");
    for p in ["P1", "P2", "P3"] {
        for (k, (a, b)) in [("A", "B"), ("A", "C"), ("B", "C")].iter().enumerate() {
            text.push_str(&format!("{p},{k},{a},{b},w,0\n"));
        }
    }
    let a = analyse(&from_csv(&text), &options(Method::Nakaya)).expect("analyses");
    let w = &a.scales[0];
    assert_eq!(term(w, "error").ss, 0.0);
    assert!(term(w, "main").f.is_none() && w.yardstick.at_05.is_none());
    assert!(
        w.notes
            .iter()
            .any(|n| n.contains("error sum of squares is zero"))
    );
    assert!(w.scale_values.values().all(|v| *v == Some(0.0)));
    let json = json_has_no_nan(&a);
    assert!(json["scales"][0]["anova"][0]["f"].is_null());
}

#[test]
fn one_participant_two_stimuli_and_unseen_stimuli_are_clear() {
    // One participant in Nakaya: error df = 0 ⇒ null F and yardstick, with a note.
    let one = simulate(&spec(Method::Nakaya, 1, 2)).expect("sim");
    let a = analyse(&one, &options(Method::Nakaya)).expect("analyses");
    assert_eq!(term(&a.scales[0], "error").df, 0);
    assert!(a.scales[0].yardstick.at_05.is_none());
    json_has_no_nan(&a);
    // Two stimuli: the combination term has df 0 and is reported as such.
    let mut two = spec(Method::Ura, 6, 2);
    two.true_values = vec![0.0, 1.0];
    let a = analyse(&simulate(&two).expect("sim"), &options(Method::Ura)).expect("analyses");
    let comb = term(&a.scales[0], "combination");
    assert_eq!((comb.df, comb.ss, comb.ms), (0, 0.0, None));
    assert!(a.scales[0].scale_values["S01"].expect("shown") > 0.0);
    json_has_no_nan(&a);
    // A declared stimulus never shown: null scale value and a note; the rest analysed.
    let responses = from_csv(NAKAYA_BY_HAND);
    let declared = AnalysisOptions {
        method: Some(Method::Nakaya),
        stimuli: Some(vec!["A".into(), "B".into(), "C".into(), "D".into()]),
        ..Default::default()
    };
    let a = analyse(&responses, &declared).expect("analyses");
    assert_eq!(a.scales[0].scale_values["D"], None);
    assert!(close(
        a.scales[0].scale_values["A"].expect("shown"),
        1.0,
        1e-14
    ));
    assert!(
        a.scales[0]
            .notes
            .iter()
            .any(|n| n.contains("`D` was never shown"))
    );
    let json = json_has_no_nan(&a);
    assert!(json["scales"][0]["scale_values"]["D"].is_null());
}

#[test]
fn duplicates_kept_are_analysed_by_least_squares() {
    let text = format!("{NAKAYA_BY_HAND}P1,4,A,B,soft,1\n");
    let all = ReadOptions {
        duplicates: DuplicatePolicy::KeepAll,
        ..Default::default()
    };
    let r = parse_responses_csv(text.as_bytes(), "d.csv", &all).expect("reads");
    let a = analyse(&r, &options(Method::Nakaya)).expect("analyses");
    assert_eq!(a.scales[0].path, SolvePath::LeastSquares);
    assert_eq!(term(&a.scales[0], "total").df, 7);
}

#[test]
fn anova_table_snapshot() {
    let a = analyse(
        &simulate(&spec(Method::Ura, 3, 42)).expect("sim"),
        &options(Method::Ura),
    )
    .expect("a");
    let rows: Vec<String> = a.scales[0]
        .anova
        .iter()
        .map(|r| {
            let opt = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.4}"));
            format!(
                "{:<20} {:>10.4} {:>4} {:>9} {:>9} {:>8}",
                r.term,
                r.ss,
                r.df,
                opt(r.ms),
                opt(r.f),
                opt(r.p)
            )
        })
        .collect();
    insta::assert_snapshot!(rows.join("\n"));
}

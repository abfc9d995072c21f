//! Model choice: the aliasing report on constructed collinear designs (exact relations), VIF,
//! AICc against an independently computed Gaussian likelihood, the leave-one-out error against
//! explicit refits, and recovery of a known sparse model.

use lacelab_analysis::{alias_report, fit_linear, select_model};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use statrs::distribution::{Continuous, Normal as StatNormal};

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| (*s).to_owned()).collect()
}

fn labels(n: usize) -> Vec<String> {
    (0..n).map(|i| format!("S{i}")).collect()
}

/// A 2 × 2 × 2 design (bend, shear, look) with four optical features that depend on the look
/// only, as in the bundled lace-curtain experiment.
fn two_look_design() -> (Vec<String>, Vec<Vec<f64>>) {
    let mut columns = vec![Vec::new(); 6];
    for i in 0..8 {
        let (bend, shear, look) = (i & 1, (i >> 1) & 1, (i >> 2) & 1);
        let l = look as f64;
        columns[0].push([0.007, 0.0525][bend]);
        columns[1].push([0.2, 0.8][shear]);
        columns[2].push(0.073 - 0.051 * l); // specular reflectance
        columns[3].push(0.397 - 0.265 * l); // directional transmittance
        columns[4].push(0.050 + 0.001 * l); // diffuse transmittance
        columns[5].push(0.22 + 0.33 * l); // diffuse reflectance
    }
    (
        names(&["bend", "shear", "spec", "dir_t", "diff_t", "diff_r"]),
        columns,
    )
}

#[test]
fn two_looks_alias_every_optical_feature_with_the_first() {
    let (n, c) = two_look_design();
    let report = alias_report(&n, &c).expect("report");
    assert_eq!(report.identifiable, names(&["bend", "shear", "spec"]));
    let aliased: Vec<&str> = report.aliased.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(aliased, ["dir_t", "diff_t", "diff_r"]);
    // dir_t = 0.397 − 0.265·l and spec = 0.073 − 0.051·l ⇒ dir_t = a + (0.265/0.051)·spec.
    let dir = &report.aliased[0];
    assert_eq!(dir.combination.len(), 1);
    assert_eq!(dir.combination[0].name, "spec");
    let slope = 0.265 / 0.051;
    assert!((dir.combination[0].coefficient - slope).abs() < 1e-9 * slope);
    assert!((dir.intercept - (0.397 - slope * 0.073)).abs() < 1e-9);
    let diff = &report.aliased[1];
    assert!((diff.combination[0].coefficient + 0.001 / 0.051).abs() < 1e-9);
    assert_eq!(report.aliases_of("spec"), ["dir_t", "diff_t", "diff_r"]);
    // A full factorial: the kept predictors are orthogonal.
    for v in &report.vif {
        assert!((v.vif - 1.0).abs() < 1e-12, "{v:?}");
    }
}

#[test]
fn the_candidate_order_decides_which_aliased_predictor_stands_for_the_group() {
    let (n, c) = two_look_design();
    let order = [4, 0, 1, 2, 3, 5];
    let n: Vec<String> = order.iter().map(|&k| n[k].clone()).collect();
    let c: Vec<Vec<f64>> = order.iter().map(|&k| c[k].clone()).collect();
    let report = alias_report(&n, &c).expect("report");
    assert_eq!(report.identifiable, names(&["diff_t", "bend", "shear"]));
    assert_eq!(report.aliases_of("diff_t"), ["spec", "dir_t", "diff_r"]);
}

#[test]
fn vif_equals_one_over_one_minus_r_squared_on_a_constructed_design() {
    // x1 ⟂ x2 (both centred), x3 = x1 + x2: corr(x1, x3) = 1/√2.
    let x1 = vec![1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0];
    let x2 = vec![1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0];
    let x3: Vec<f64> = x1.iter().zip(&x2).map(|(a, b)| a + b).collect();
    let report = alias_report(&names(&["x1", "x3"]), &[x1.clone(), x3.clone()]).expect("report");
    for v in &report.vif {
        assert!((v.vif - 2.0).abs() < 1e-12, "{v:?}");
    }
    // With all three, x3 is exactly x1 + x2: aliased, and the rest orthogonal.
    let report = alias_report(&names(&["x1", "x2", "x3"]), &[x1, x2, x3]).expect("report");
    assert_eq!(report.identifiable, names(&["x1", "x2"]));
    let a = &report.aliased[0];
    assert!(a.intercept.abs() < 1e-12);
    assert!(
        a.combination
            .iter()
            .all(|t| (t.coefficient - 1.0).abs() < 1e-12)
    );
}

#[test]
fn a_nearly_but_not_exactly_collinear_predictor_is_kept_with_its_vif() {
    let x1: Vec<f64> = (0..10).map(f64::from).collect();
    let wiggle = [1.0, -1.0, 0.0, 1.0, -1.0, 0.0, 1.0, -1.0, 0.0, 0.0];
    let x2: Vec<f64> = x1
        .iter()
        .zip(wiggle)
        .map(|(a, w)| 2.0 * a + 1e-4 * w)
        .collect();
    let report = alias_report(&names(&["x1", "x2"]), &[x1, x2]).expect("report");
    assert_eq!(report.identifiable.len(), 2);
    assert!(report.vif[0].vif > 1e6, "{:?}", report.vif);
}

/// Independent AICc: −2 Σ ln φ(e_i; 0, σ̂) with the ML σ̂² = RSS/n, plus 2K + 2K(K+1)/(n−K−1).
fn reference_aicc(residuals: &[f64], p: usize) -> f64 {
    let n = residuals.len() as f64;
    let sigma = (residuals.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let normal = StatNormal::new(0.0, sigma).expect("σ > 0");
    let log_l: f64 = residuals.iter().map(|&e| normal.ln_pdf(e)).sum();
    let k = (p + 2) as f64;
    -2.0 * log_l + 2.0 * k + 2.0 * k * (k + 1.0) / (n - k - 1.0)
}

fn noisy_data(seed: u64) -> (Vec<f64>, Vec<String>, Vec<Vec<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.3).expect("sd");
    let n = 12;
    let x1: Vec<f64> = (0..n).map(|i| f64::from(i % 4)).collect();
    let x2: Vec<f64> = (0..n).map(|i| f64::from((i * 7) % 5)).collect();
    let x3: Vec<f64> = (0..n).map(|i| f64::from((i * 5) % 3)).collect();
    let y: Vec<f64> = (0..n as usize)
        .map(|i| 1.0 + 2.0 * x1[i] + noise.sample(&mut rng))
        .collect();
    (y, names(&["x1", "x2", "x3"]), vec![x1, x2, x3])
}

#[test]
fn aicc_and_loo_match_independent_computations_for_every_subset() {
    let (y, n, c) = noisy_data(3);
    let choice = select_model("y", &y, &n, &c, &labels(y.len()), None).expect("choice");
    assert_eq!(choice.ranking.len(), 8); // all subsets of 3, n − 4 = 8 allows all
    for m in &choice.ranking {
        let cols: Vec<Vec<f64>> = m
            .predictors
            .iter()
            .map(|p| c[n.iter().position(|q| q == p).expect("known")].clone())
            .collect();
        let fit = fit_linear("y", &y, &m.predictors, &cols, &labels(y.len())).expect("fit");
        let aicc = reference_aicc(&fit.residuals, m.predictors.len());
        let got = m.aicc.expect("defined");
        assert!(
            (got - aicc).abs() < 1e-9 * aicc.abs(),
            "{m:?}: {got} vs {aicc}"
        );
        // Leave-one-out by explicit refits.
        let mut press = 0.0;
        for i in 0..y.len() {
            let keep: Vec<usize> = (0..y.len()).filter(|&j| j != i).collect();
            let yk: Vec<f64> = keep.iter().map(|&j| y[j]).collect();
            let ck: Vec<Vec<f64>> = cols
                .iter()
                .map(|col| keep.iter().map(|&j| col[j]).collect())
                .collect();
            let lk: Vec<String> = keep.iter().map(|j| format!("S{j}")).collect();
            let f = fit_linear("y", &yk, &m.predictors, &ck, &lk).expect("refit");
            let predicted = f
                .predict(|name| {
                    let k = m.predictors.iter().position(|p| p == name)?;
                    Some(cols[k][i])
                })
                .expect("all inputs");
            press += (y[i] - predicted).powi(2);
        }
        let loo = (press / y.len() as f64).sqrt();
        let got = m.loo_rmse.expect("defined");
        assert!((got - loo).abs() < 1e-9 * loo, "{m:?}: {got} vs {loo}");
    }
    let weights: f64 = choice.ranking.iter().filter_map(|m| m.akaike_weight).sum();
    assert!((weights - 1.0).abs() < 1e-12);
    assert_eq!(choice.ranking[0].delta_aicc, Some(0.0));
    for w in choice.ranking.windows(2) {
        assert!(w[0].aicc <= w[1].aicc);
    }
}

#[test]
fn the_known_sparse_model_is_chosen_in_most_noisy_replications() {
    let mut exact = 0;
    for seed in 0..40 {
        let (y, n, c) = noisy_data(seed);
        let choice = select_model("y", &y, &n, &c, &labels(y.len()), None).expect("choice");
        exact += usize::from(choice.chosen_predictors() == ["x1"]);
        assert!(choice.chosen_predictors().contains(&"x1"), "seed {seed}");
    }
    // Two null candidates; AICc at n = 12 admits a null one far less often than a 5 % test.
    assert!(exact >= 32, "{exact} of 40");
}

#[test]
fn collinear_candidates_are_reported_and_the_choice_runs_on_the_identifiable_set() {
    let (y, _, c) = noisy_data(1);
    let tripled: Vec<f64> = c[0].iter().map(|v| 3.0 * v - 2.0).collect();
    let n = names(&["x1", "x1_again", "x2"]);
    let columns = vec![c[0].clone(), tripled, c[1].clone()];
    let choice = select_model("y", &y, &n, &columns, &labels(y.len()), None).expect("choice");
    assert_eq!(choice.aliasing.identifiable, names(&["x1", "x2"]));
    let a = &choice.aliasing.aliased[0];
    assert_eq!(a.relation(), "x1_again = -2.000000 +3.000000·x1");
    assert_eq!(choice.ranking.len(), 4);
    assert!(
        choice
            .notes
            .iter()
            .any(|n| n.contains("x1_again is aliased with x1"))
    );
    assert!(!choice.chosen_predictors().contains(&"x1_again"));
}

#[test]
fn subsets_stop_where_aicc_is_defined_and_bad_input_is_refused() {
    let (y, n, c) = noisy_data(2);
    let (y6, c6): (Vec<f64>, Vec<Vec<f64>>) = (
        y[..6].to_vec(),
        c.iter().map(|col| col[..6].to_vec()).collect(),
    );
    let choice = select_model("y", &y6, &n, &c6, &labels(6), None).expect("choice");
    assert_eq!(choice.max_predictors, 2); // n − 4
    assert!(choice.ranking.iter().all(|m| m.predictors.len() <= 2));
    assert!(
        choice
            .notes
            .iter()
            .any(|n| n.contains("subsets limited to 2"))
    );
    let limited = select_model("y", &y, &n, &c, &labels(12), Some(1)).expect("choice");
    assert_eq!(limited.ranking.len(), 4);
    let err = select_model(
        "y",
        &y[..3],
        &n,
        &[c[0][..3].to_vec(), c[1][..3].to_vec(), c[2][..3].to_vec()],
        &labels(3),
        None,
    )
    .expect_err("n = 3");
    assert!(err.to_string().contains("at least 4"), "{err}");
    let mut bad = c.clone();
    bad[1][4] = f64::NAN;
    let err = select_model("y", &y, &n, &bad, &labels(12), None).expect_err("NaN");
    assert!(err.to_string().contains("predictor `x2`"), "{err}");
}

#[test]
fn an_exact_fit_has_no_aicc_and_is_said_so() {
    let x: Vec<f64> = (0..6).map(f64::from).collect();
    let y: Vec<f64> = x.iter().map(|v| 1.0 + 2.0 * v).collect();
    let choice = select_model("y", &y, &names(&["x"]), &[x], &labels(6), None).expect("choice");
    // The intercept-only model has a residual; the exact one has no AICc and ranks last.
    assert_eq!(choice.ranking[0].predictors.len(), 0);
    assert_eq!(choice.ranking[1].aicc, None);
    assert!(choice.notes.iter().any(|n| n.contains("fit exactly")));
}

#[test]
fn factor_power_is_high_for_a_real_effect_and_near_alpha_for_a_null_one() {
    use lacelab_analysis::{
        AnalysisOptions, FeatureTable, Method, PowerOptions, Scale, SimulationSpec, factor_power,
        simulate,
    };
    // Eight stimuli; x1 drives the truth, x2 is orthogonal to it and inert, x3 = 2·x1 − 1.
    let x1: Vec<f64> = (0..8)
        .map(|i| if i % 2 == 0 { -1.0 } else { 1.0 })
        .collect();
    let x2: Vec<f64> = (0..8)
        .map(|i| if (i / 2) % 2 == 0 { -1.0 } else { 1.0 })
        .collect();
    let x3: Vec<f64> = x1.iter().map(|v| 2.0 * v - 1.0).collect();
    let table = FeatureTable {
        source: "constructed".into(),
        ids: (0..8).map(|i| format!("S{i:02}")).collect(),
        names: names(&["x1", "x2", "x3"]),
        columns: vec![x1.clone(), x2, x3],
    };
    let spec = SimulationSpec {
        method: Method::Ura,
        true_values: x1.iter().map(|v| 0.15 * v).collect(),
        n_replications: 1,
        n_word_pairs: 1,
        noise_sd: 1.0,
        order_effect: 0.0,
        scale: Scale { half_width: 2 },
        seed: 0,
    };
    let settings = PowerOptions {
        participants: vec![1, 8],
        n_replications: 60,
        alpha: 0.05,
        target: 0.8,
    };
    let options = AnalysisOptions {
        method: Some(Method::Ura),
        ..AnalysisOptions::default()
    };
    let study = factor_power(
        &table,
        &names(&["x1", "x2", "x3"]),
        &settings,
        &options,
        |n, r| {
            simulate(&SimulationSpec {
                n_replications: n,
                seed: 1000 * n as u64 + r as u64,
                ..spec.clone()
            })
        },
    )
    .expect("study");
    assert_eq!(study.aliasing.identifiable, names(&["x1", "x2"]));
    let f1 = &study.factors[0];
    assert_eq!(
        (f1.predictor.as_str(), f1.aliases.clone()),
        ("x1", names(&["x3"]))
    );
    assert!(f1.power[1].1 >= 0.95, "{f1:?}");
    assert!(f1.power[0].1 < f1.power[1].1, "{f1:?}");
    assert_eq!(f1.needed, Some(8));
    let f2 = &study.factors[1];
    // 60 draws at α = 0.05: P(more than 9 rejections) < 0.3 %.
    for (_, p) in &f2.power {
        assert!(*p <= 9.0 / 60.0, "{f2:?}");
    }
    assert_eq!(f2.needed, None);
}

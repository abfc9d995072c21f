//! Impression models end to end: simulated observers with known truth → `lacelab analyze
//! --experiment` → the chosen model per word pair, on both bundled designs; the aliasing report
//! of the two-look design; stimuli whose mechanics come from the optic→motion model.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

fn experiment(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("experiments")
        .join(name)
}

fn run(command: &mut Command) -> String {
    let output = command.output().expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// Simulates `n` observers on `experiment` and returns the analysis JSON and the truth JSON.
fn simulate_and_analyse(
    dir: &Path,
    experiment: &Path,
    n: usize,
    seed: u64,
    extra: &[&str],
) -> (Value, Value) {
    let csv = dir.join(format!("responses-{seed}.csv"));
    run(lacelab()
        .args(["observers", "simulate"])
        .arg(experiment)
        .args(["-n", &n.to_string(), "--seed", &seed.to_string(), "-o"])
        .arg(&csv));
    let json = dir.join(format!("analysis-{seed}.json"));
    run(lacelab()
        .arg("analyze")
        .arg(&csv)
        .arg("--experiment")
        .arg(experiment)
        .args(extra)
        .arg("--json")
        .arg(&json));
    let read = |p: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(p).expect("file")).expect("json")
    };
    (read(&json), read(&csv.with_extension("truth.json")))
}

/// The analysis names of the observers' five features (`FEATURES` of lacelab-session).
const FEATURE_NAMES: [&str; 5] = [
    "bend_gf_cm2_per_cm",
    "shear_gf_per_cm_deg",
    "specular_reflectance",
    "directional_transmittance",
    "diffuse_transmittance",
];

fn chosen(analysis: &Value, word_pair: &str) -> (Vec<String>, f64) {
    let r = analysis["regressions"]
        .as_array()
        .expect("regressions")
        .iter()
        .find(|r| r["response"] == word_pair)
        .expect("a regression per word pair");
    let names = r["coefficients"].as_array().expect("coefficients")[1..]
        .iter()
        .map(|c| c["name"].as_str().expect("name").to_owned())
        .collect();
    (names, r["r_squared"].as_f64().expect("R²"))
}

/// P(X ≤ k) for X ~ Binomial(n, p).
fn binomial_cdf(k: usize, n: usize, p: f64) -> f64 {
    let mut term = (1.0 - p).powi(n as i32);
    let mut sum = term;
    for i in 0..k {
        term *= (n - i) as f64 / (i + 1) as f64 * p / (1.0 - p);
        sum += term;
    }
    sum
}

#[test]
fn chosen_models_recover_the_truth_on_the_optics_separating_design() {
    let dir = tempfile::tempdir().expect("tempdir");
    let design = experiment("lace-curtain-optics");
    let (mut recovered, mut word_pairs) = (0, 0);
    let (mut false_inclusions, mut null_slots) = (0, 0);
    for seed in 1..=4 {
        let (analysis, truth) = simulate_and_analyse(dir.path(), &design, 40, seed, &["--predictors", "all"]);
        // Every feature is identifiable and the design is orthogonal in them.
        let choice = &analysis["model_choice"][0]["aliasing"];
        let identifiable: Vec<&str> = choice["identifiable"]
            .as_array()
            .expect("list")
            .iter()
            .map(|v| v.as_str().expect("name"))
            .collect();
        for f in FEATURE_NAMES {
            assert!(identifiable.contains(&f), "{f}: {identifiable:?}");
        }
        for v in choice["vif"].as_array().expect("vif") {
            assert!(v["vif"].as_f64().expect("vif") < 1.0 + 1e-9, "{v}");
        }
        for w in truth["word_pairs"].as_array().expect("word pairs") {
            let id = w["id"].as_str().expect("id");
            let beta: Vec<f64> = w["coefficients"]
                .as_array()
                .expect("β")
                .iter()
                .map(|b| b.as_f64().expect("number"))
                .collect();
            let (model, _) = chosen(&analysis, id);
            let drivers: Vec<&str> = FEATURE_NAMES
                .iter()
                .zip(&beta)
                .filter(|(_, b)| **b != 0.0)
                .map(|(f, _)| *f)
                .collect();
            word_pairs += 1;
            recovered += usize::from(drivers.iter().all(|d| model.iter().any(|m| m == d)));
            for (f, b) in FEATURE_NAMES.iter().zip(&beta) {
                if *b == 0.0 {
                    null_slots += 1;
                    false_inclusions += usize::from(model.iter().any(|m| m == f));
                }
            }
        }
    }
    assert!(
        recovered * 10 >= word_pairs * 8,
        "{recovered} of {word_pairs} word pairs contain every feature of their truth"
    );
    // No more false inclusions than a 5 % rate would give in 99 % of experiments.
    let mut bound = 0;
    while binomial_cdf(bound, null_slots, 0.05) < 0.99 {
        bound += 1;
    }
    assert!(
        false_inclusions <= bound,
        "{false_inclusions} of {null_slots} null features chosen (bound {bound})"
    );
}

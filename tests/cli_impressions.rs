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
        let (analysis, truth) =
            simulate_and_analyse(dir.path(), &design, 40, seed, &["--predictors", "all"]);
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

#[test]
fn the_two_look_design_reports_aliasing_and_explains_appearance_by_the_look() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (analysis, _) = simulate_and_analyse(dir.path(), &experiment("lace-curtain"), 20, 1, &[]);
    let aliasing = &analysis["model_choice"][0]["aliasing"];
    assert_eq!(
        aliasing["identifiable"],
        serde_json::json!([
            "bend_gf_cm2_per_cm",
            "shear_gf_per_cm_deg",
            "specular_reflectance"
        ])
    );
    let aliased = &aliasing["aliased"][0];
    assert_eq!(aliased["name"], "diffuse_transmittance");
    assert_eq!(aliased["combination"][0]["name"], "specular_reflectance");
    for word_pair in ["transparent_opaque", "glossy_matte", "cool_warm"] {
        let (model, r2) = chosen(&analysis, word_pair);
        assert!(
            model.iter().any(|m| m == "specular_reflectance"),
            "{word_pair}: {model:?}"
        );
        assert!(r2 > 0.8, "{word_pair}: R² = {r2}");
    }
    // The motion word follows bend.
    let (model, _) = chosen(&analysis, "pliable_stiff");
    assert!(model.iter().any(|m| m == "bend_gf_cm2_per_cm"), "{model:?}");
}

#[test]
fn a_model_mechanics_stimulus_is_named_and_left_out_or_predicted_never_zero() {
    let dir = tempfile::tempdir().expect("tempdir");
    let copy = dir.path().join("exp");
    let source = experiment("lace-curtain");
    for sub in ["", "fabrics", "scenes"] {
        std::fs::create_dir_all(copy.join(sub)).expect("mkdir");
        for entry in std::fs::read_dir(source.join(sub)).expect("dir") {
            let path = entry.expect("entry").path();
            if path.is_file() {
                std::fs::copy(&path, copy.join(sub).join(path.file_name().expect("name")))
                    .expect("copy");
            }
        }
    }
    let toml = copy.join("experiment.toml");
    let text = std::fs::read_to_string(&toml).expect("toml");
    // S3 is the first stimulus with bend 0.0525.
    let text = text.replacen("bend = 0.0525", "bend = \"model\"", 1);
    std::fs::write(&toml, text).expect("write");
    let csv = dir.path().join("r.csv");
    run(lacelab()
        .args(["observers", "simulate"])
        .arg(&source)
        .args(["-n", "6", "-o"])
        .arg(&csv));
    let json = dir.path().join("a.json");
    let stdout = run(lacelab()
        .arg("analyze")
        .arg(&csv)
        .arg("--experiment")
        .arg(&copy)
        .arg("--json")
        .arg(&json));
    assert!(
        stdout.contains("stimulus S3: bend_gf_cm2_per_cm is \"model\" in the experiment and no --model was given")
            && stdout.contains("stimulus S3 is left out of the impression models"),
        "{stdout}"
    );
    let analysis: Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let labels = &analysis["regressions"][0]["labels"];
    assert_eq!(labels.as_array().expect("labels").len(), 7, "{labels}");
    assert!(
        !labels
            .as_array()
            .expect("labels")
            .contains(&Value::from("S3"))
    );
    // With the optic→motion model the stimulus gets its predicted bend; the catalogue spans the
    // bundled looks, so the prediction interpolates and no out-of-range note is printed.
    let model = dir.path().join("model.json");
    run(lacelab()
        .args(["model", "export", "--fabrics"])
        .arg(source.join("fabric-catalog.csv"))
        .arg("-o")
        .arg(&model));
    let stdout = run(lacelab()
        .arg("analyze")
        .arg(&csv)
        .arg("--experiment")
        .arg(&copy)
        .arg("--model")
        .arg(&model)
        .arg("--json")
        .arg(&json));
    assert!(
        !stdout.contains("left out of the impression models"),
        "{stdout}"
    );
    assert!(!stdout.contains("outside the fitted range"), "{stdout}");
    let analysis: Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    assert_eq!(
        analysis["regressions"][0]["labels"]
            .as_array()
            .expect("labels")
            .len(),
        8
    );
}

#[test]
fn model_export_keeps_the_chosen_impression_models_and_predict_uses_them() {
    let dir = tempfile::tempdir().expect("tempdir");
    let design = experiment("lace-curtain-optics");
    let (_, _) = simulate_and_analyse(dir.path(), &design, 20, 3, &[]);
    let model = dir.path().join("model.json");
    run(lacelab()
        .args(["model", "export", "--fabrics"])
        .arg(experiment("lace-curtain").join("fabric-catalog.csv"))
        .arg("--impressions")
        .arg(dir.path().join("analysis-3.json"))
        .arg("--experiment")
        .arg(&design)
        .args(["--predictors", "all", "-o"])
        .arg(&model));
    let value: Value =
        serde_json::from_str(&std::fs::read_to_string(&model).expect("model")).expect("json");
    let glossy = value["impressions"]
        .as_array()
        .expect("impressions")
        .iter()
        .find(|m| m["word_pair"] == "glossy_matte")
        .expect("glossy_matte");
    assert!(
        glossy["coefficients"]["specular_reflectance"]
            .as_f64()
            .expect("β")
            > 0.0
    );
    assert_eq!(glossy["selection"]["criterion"], "AICc");
    assert!(glossy["standardized_betas"]["specular_reflectance"].is_number());
    let stdout = run(lacelab()
        .args(["model", "predict"])
        .arg(&model)
        .arg("--optics")
        .arg(design.join("fabrics/look-HHH.toml")));
    assert!(stdout.contains("impression glossy_matte = "), "{stdout}");
    assert!(stdout.contains("bend = "), "{stdout}");
}

#[test]
fn the_optics_design_tells_the_two_specular_readings_apart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let design = experiment("lace-curtain-optics");
    let specular_betas = |reading: &str| -> Vec<Option<f64>> {
        let sub = dir.path().join(reading);
        std::fs::create_dir_all(&sub).expect("mkdir");
        let csv = sub.join("r.csv");
        run(lacelab()
            .args(["observers", "simulate"])
            .arg(&design)
            .args(["-n", "20", "--specular-reading", reading, "-o"])
            .arg(&csv));
        let json = sub.join("a.json");
        run(lacelab()
            .arg("analyze")
            .arg(&csv)
            .arg("--experiment")
            .arg(&design)
            .args(["--predictors", "all", "--json"])
            .arg(&json));
        let analysis: Value =
            serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("json");
        ["pliable_stiff", "heavy_light"]
            .iter()
            .map(|word_pair| {
                let r = analysis["regressions"]
                    .as_array()
                    .expect("regressions")
                    .iter()
                    .find(|r| r["response"] == *word_pair)
                    .expect("word pair");
                r["coefficients"]
                    .as_array()
                    .expect("coefficients")
                    .iter()
                    .find(|c| c["name"] == "specular_reflectance")
                    .map(|c| c["estimate"].as_f64().expect("number"))
            })
            .collect()
    };
    // Text: the pliable, light fabrics are the glossy ones; caption: the stiff, heavy ones.
    let text = specular_betas("text");
    let caption = specular_betas("caption");
    assert!(text[0].expect("chosen") > 0.0 && caption[0].expect("chosen") < 0.0);
    assert!(text[1].expect("chosen") < 0.0 && caption[1].expect("chosen") > 0.0);
}

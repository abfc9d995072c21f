//! End-to-end tests of `lacelab analyze` and `lacelab model` (owned by the analysis crate).

use std::path::Path;
use std::process::Command;

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

/// A complete Nakaya design: 4 stimuli, 6 participants, 2 word pairs; D > C > B > A on "stiff".
fn write_responses(path: &Path) {
    let stimuli = ["A", "B", "C", "D"];
    let mut text = String::from("participant,trial,first,second,word_pair,rating\n");
    for p in 0..6 {
        let mut trial = 0;
        for (i, a) in stimuli.iter().enumerate() {
            for (j, b) in stimuli.iter().enumerate().skip(i + 1) {
                for word_pair in ["stiff", "heavy"] {
                    // b is stiffer than a by (j − i); alternate the presentation order.
                    let d = (j - i) as i32;
                    let noise = [(0), (1), (-1)][(p + i + j) % 3];
                    let r = (d + noise).clamp(-2, 2);
                    let (first, second, rating) = if (p + i) % 2 == 0 {
                        (b, a, r)
                    } else {
                        (a, b, -r)
                    };
                    trial += 1;
                    text.push_str(&format!(
                        "P{p},{trial},{first},{second},{word_pair},{rating}\n"
                    ));
                }
            }
        }
    }
    std::fs::write(path, text).expect("write csv");
}

#[test]
fn analyze_writes_the_documented_json_and_the_report_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("responses.csv");
    write_responses(&csv);
    let json = dir.path().join("a.json");
    let out = dir.path().join("out");
    let output = lacelab()
        .args(["analyze", csv.to_str().expect("utf8"), "--json"])
        .arg(&json)
        .arg("-o")
        .arg(&out)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("method inferred: nakaya"), "{stdout}");
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    assert_eq!(value["method"], "nakaya");
    let stiff = &value["scales"][0];
    assert_eq!(stiff["word_pair"], "stiff");
    assert_eq!(stiff["stimuli"], serde_json::json!(["A", "B", "C", "D"]));
    let sv = |s: &str| stiff["scale_values"][s].as_f64().expect("number");
    assert!(sv("D") > sv("C") && sv("C") > sv("B") && sv("B") > sv("A"));
    let terms: Vec<&str> = stiff["anova"]
        .as_array()
        .expect("array")
        .iter()
        .map(|r| r["term"].as_str().expect("term"))
        .collect();
    assert_eq!(
        terms,
        ["main", "main_x_individual", "combination", "error", "total"]
    );
    for key in ["ss", "df", "ms", "f", "p"] {
        assert!(stiff["anova"][0].get(key).is_some(), "{key}");
    }
    assert!(stiff["yardstick"]["0.05"].as_f64().expect("y") > 0.0);
    assert!(
        stiff["yardstick"]["0.01"].as_f64().expect("y")
            > stiff["yardstick"]["0.05"].as_f64().expect("y")
    );
    for file in [
        "report.md",
        "analysis.json",
        "scale_stiff.png",
        "scale_stiff.svg",
        "scale_heavy.png",
    ] {
        assert!(out.join(file).is_file(), "{file}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    assert!(report.contains("| main |") && report.contains("Yardsticks"));
}

#[test]
fn analyze_names_file_line_and_field_on_bad_input() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("bad.csv");
    std::fs::write(
        &csv,
        "participant,trial,first,second,word_pair,rating\nP1,1,A,B,stiff,two\n",
    )
    .expect("write");
    let output = lacelab().arg("analyze").arg(&csv).output().expect("runs");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("bad.csv:2: field `rating`"), "{stderr}");
}

#[test]
fn model_export_and_predict_round_trip_with_range_warnings() {
    let dir = tempfile::tempdir().expect("tempdir");
    let catalog =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lace-curtain/fabric-catalog.csv");
    let model = dir.path().join("model.json");
    let output = lacelab()
        .args(["model", "export", "--fabrics"])
        .arg(&catalog)
        .arg("-o")
        .arg(&model)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).expect("model")).expect("json");
    assert_eq!(value["outputs"][0]["name"], "bend");
    assert_eq!(value["outputs"][0]["unit"], "gf·cm²/cm");
    assert!(value["outputs"][0]["inputs"][0]["min"].is_number());
    let inside = dir.path().join("inside.json");
    std::fs::write(
        &inside,
        r#"{"specular_reflectance": 0.04, "diffuse_transmittance": 0.051}"#,
    )
    .expect("write");
    let output = lacelab()
        .args(["model", "predict"])
        .arg(&model)
        .arg("--optics")
        .arg(&inside)
        .output()
        .expect("runs");
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("bend = ")
            && stdout.contains("gf·cm²/cm")
            && stdout.contains("gf/(cm·deg)"),
        "{stdout}"
    );
    assert!(!String::from_utf8_lossy(&output.stderr).contains("outside the fitted range"));
    let outside = dir.path().join("outside.json");
    std::fs::write(
        &outside,
        r#"{"specular_reflectance": 0.5, "diffuse_transmittance": 0.051}"#,
    )
    .expect("write");
    let output = lacelab()
        .args(["model", "predict"])
        .arg(&model)
        .arg("--optics")
        .arg(&outside)
        .output()
        .expect("runs");
    assert!(output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("outside the fitted range"));
}

#[test]
fn analyze_takes_method_stimuli_and_kes_from_the_bundled_experiment() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("ura.csv");
    // Ura: 3 participants judge all 56 ordered pairs of S1..S8 on one word pair.
    let mut text = String::from("participant,trial,first,second,word_pair,rating\n");
    for p in 0..3 {
        let mut trial = 0;
        for a in 1..=8 {
            for b in 1..=8 {
                if a != b {
                    trial += 1;
                    let rating = (a - b).clamp(-2, 2) + if (p + a + b) % 4 == 0 { -1 } else { 0 };
                    text.push_str(&format!(
                        "P{p},{trial},S{a},S{b},pliable_stiff,{}\n",
                        rating.clamp(-2, 2)
                    ));
                }
            }
        }
    }
    std::fs::write(&csv, text).expect("write");
    let experiment = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lace-curtain");
    let json = dir.path().join("a.json");
    let output = lacelab()
        .arg("analyze")
        .arg(&csv)
        .arg("--experiment")
        .arg(&experiment)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    assert_eq!(value["method"], "ura");
    assert_eq!(value["method_source"], "given");
    assert_eq!(value["scales"][0]["path"], "closed_form");
    assert_eq!(value["regressions"][0]["response"], "pliable_stiff");
}

/// `--scaling all`: the ordinal, Thurstone and Bradley–Terry values beside Scheffé's, each with
/// its documented JSON fields, the rank agreement per word pair, and the regression on the
/// ordinal values; the default run's JSON keeps its shape (no scaling keys).
#[test]
fn analyze_scaling_all_reports_the_ordinal_models_beside_scheffe() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("responses.csv");
    write_responses(&csv);
    let json = dir.path().join("all.json");
    let output = lacelab()
        .args(["analyze", csv.to_str().expect("utf8"), "--scaling", "all"])
        .args([
            "--participants",
            "location",
            "--quadrature",
            "agq:5",
            "--json",
        ])
        .arg(&json)
        .arg("-o")
        .arg(dir.path().join("out"))
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains("Kendall τ(scheffe, ordinal)"), "{stdout}");
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let fits = value["scalings"].as_array().expect("scalings");
    // Ordinal, Thurstone, Bradley–Terry for each of the two word pairs.
    assert_eq!(fits.len(), 6);
    for fit in fits {
        for key in [
            "word_pair",
            "scaling",
            "link",
            "constraint",
            "reference",
            "scale_values",
            "stimuli",
            "thresholds",
            "log_likelihood",
            "aic",
            "bic",
            "participants",
        ] {
            assert!(fit.get(key).is_some(), "{key} in {fit}");
        }
        assert_eq!(fit["participants"]["quadrature"], "agq:5");
        let sum: f64 = fit["stimuli"]
            .as_array()
            .expect("stimuli")
            .iter()
            .map(|s| s["value"].as_f64().expect("value"))
            .sum();
        assert!(sum.abs() < 1e-9, "{fit}");
        if fit["word_pair"] == "stiff" {
            let v = |s: &str| fit["scale_values"][s].as_f64().expect("number");
            assert!(v("D") > v("A"), "{fit}");
        }
    }
    let comparisons = value["scaling_comparisons"]
        .as_array()
        .expect("comparisons");
    // Four scalings: six pairs per word pair.
    assert_eq!(comparisons.len(), 12);
    let tau = comparisons
        .iter()
        .find(|c| c["word_pair"] == "stiff" && c["a"] == "scheffe" && c["b"] == "ordinal")
        .expect("scheffe vs ordinal")["kendall_tau"]
        .as_f64()
        .expect("tau");
    assert!(tau > 0.6, "{tau}");
    let report = std::fs::read_to_string(dir.path().join("out/report.md")).expect("report");
    assert!(
        report.contains("| stimulus | Scheffé | ordinal (probit) ± se |"),
        "{report}"
    );
    assert!(
        report.contains("Kendall τ(scheffe, bradley-terry)"),
        "{report}"
    );

    // The default JSON has none of it.
    let plain = dir.path().join("plain.json");
    let output = lacelab()
        .args(["analyze", csv.to_str().expect("utf8"), "--json"])
        .arg(&plain)
        .output()
        .expect("runs");
    assert!(output.status.success());
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plain).expect("json")).expect("parses");
    assert!(value.get("scalings").is_none());
    assert!(value.get("scaling_comparisons").is_none());

    // Bad option values are refused by name.
    let output = lacelab()
        .args([
            "analyze",
            csv.to_str().expect("utf8"),
            "--quadrature",
            "agq:0",
        ])
        .output()
        .expect("runs");
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("agq:N"));
}

/// `--participants scale-values` reports both variance components with the log-likelihood,
/// AIC and BIC in the JSON and the report; `--thresholds participant` gives each participant
/// their own thresholds (and refuses a location effect beside them).
#[test]
fn analyze_fits_participant_scale_values_and_thresholds() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("responses.csv");
    write_responses(&csv);
    let json = dir.path().join("sv.json");
    let output = lacelab()
        .args([
            "analyze",
            csv.to_str().expect("utf8"),
            "--scaling",
            "ordinal",
        ])
        .args([
            "--participants",
            "scale-values",
            "--profile-random",
            "--json",
        ])
        .arg(&json)
        .arg("-o")
        .arg(dir.path().join("out"))
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    for fit in value["scalings"].as_array().expect("scalings") {
        let effect = &fit["participants"];
        assert_eq!(effect["kind"], "scale-values", "{fit}");
        for key in ["sd", "variance", "scale_values_sd", "scale_values_variance"] {
            assert!(
                effect[key].as_f64().is_some_and(|v| v >= 0.0),
                "{key}: {effect}"
            );
        }
        assert_eq!(
            effect["scale_value_modes"]
                .as_object()
                .expect("modes")
                .len(),
            6
        );
        let ll = fit["log_likelihood"].as_f64().expect("ll");
        let k = fit["n_parameters"].as_f64().expect("k");
        // Thresholds, three contrasts and two variance components.
        assert_eq!(
            k,
            fit["thresholds"].as_array().expect("t").len() as f64 + 5.0
        );
        assert!((fit["aic"].as_f64().expect("aic") - (-2.0 * ll + 2.0 * k)).abs() < 1e-9);
        assert!(fit["bic"].as_f64().is_some());
        // Profile intervals under the random effects, around every non-reference contrast.
        for s in &fit["stimuli"].as_array().expect("stimuli")[1..] {
            let c = s["contrast"].as_f64().expect("contrast");
            let low = s["profile_low"].as_f64().expect("low");
            let high = s["profile_high"].as_f64().expect("high");
            assert!(low < c && c < high, "{s}");
        }
    }
    let report = std::fs::read_to_string(dir.path().join("out/report.md")).expect("report");
    assert!(report.contains("scale-value σ_a"), "{report}");

    let output = lacelab()
        .args([
            "analyze",
            csv.to_str().expect("utf8"),
            "--scaling",
            "ordinal",
        ])
        .args(["--thresholds", "participant", "--json"])
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let fit = &value["scalings"][0];
    assert_eq!(fit["threshold_kind"], "participant");
    assert_eq!(
        fit["participant_thresholds"]
            .as_object()
            .expect("per participant")
            .len(),
        6
    );
    let output = lacelab()
        .args([
            "analyze",
            csv.to_str().expect("utf8"),
            "--scaling",
            "ordinal",
        ])
        .args(["--thresholds", "participant", "--participants", "location"])
        .output()
        .expect("runs");
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("part of per-participant thresholds"));
}

/// `--regress-on ordinal` with attributes regresses the ordinal model's values.
#[test]
fn analyze_regresses_on_the_chosen_scaling() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("responses.csv");
    write_responses(&csv);
    let attributes = dir.path().join("attributes.csv");
    std::fs::write(
        &attributes,
        "stimulus,stiffness\nA,1\nB,2.2\nC,2.9\nD,4.1\n",
    )
    .expect("write");
    let json = dir.path().join("r.json");
    let output = lacelab()
        .args([
            "analyze",
            csv.to_str().expect("utf8"),
            "--regress-on",
            "ordinal",
        ])
        .arg("--stimulus-attributes")
        .arg(&attributes)
        .args([
            "--max-predictors",
            "1",
            "--predictors",
            "stiffness",
            "--json",
        ])
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let fit = value["scalings"]
        .as_array()
        .expect("scalings")
        .iter()
        .find(|f| f["word_pair"] == "stiff")
        .expect("stiff")
        .clone();
    let regression = value["regressions"]
        .as_array()
        .expect("regressions")
        .iter()
        .find(|r| r["response"] == "stiff")
        .expect("stiff regression")
        .clone();
    assert!(value["notes"].as_array().expect("notes").iter().any(|n| {
        n.as_str()
            .is_some_and(|n| n.contains("ordinal scale values"))
    }));
    // The regression's response is the ordinal model's values, not Scheffé's.
    let labels = regression["labels"].as_array().expect("labels");
    let observed = regression["observed"].as_array().expect("observed");
    assert_eq!(labels.len(), 4);
    let scheffe = &value["scales"][0]["scale_values"];
    for (label, y) in labels.iter().zip(observed) {
        let s = label.as_str().expect("label");
        let y = y.as_f64().expect("number");
        let ordinal = fit["scale_values"][s].as_f64().expect("number");
        assert!((y - ordinal).abs() < 1e-12, "{s}: {y} vs {ordinal}");
        assert!((y - scheffe[s].as_f64().expect("number")).abs() > 1e-6);
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).expect("copy");
        }
    }
}

/// A two-point forced choice (ratings ±1): Thurstone scales it with the stimuli in their true
/// order, and Scheffé's analysis (the default) is refused naming the alternatives.
#[test]
fn a_forced_choice_experiment_is_scaled_by_thurstone_and_refused_by_scheffe() {
    let dir = tempfile::tempdir().expect("tempdir");
    let experiment = dir.path().join("fc");
    copy_dir(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lace-curtain"),
        &experiment,
    );
    let toml_path = experiment.join("experiment.toml");
    let toml = std::fs::read_to_string(&toml_path).expect("toml");
    let start = toml.find("[scale]").expect("[scale]");
    let end = start
        + toml[start..]
            .find("[presentation]")
            .expect("[presentation]");
    let edited = format!(
        "{}[scale]\npoints = 2\nlabels = [\"right more\", \"left more\"]\n\n{}",
        &toml[..start],
        &toml[end..]
    );
    std::fs::write(&toml_path, edited).expect("write toml");
    // Ura: 4 participants judge all 56 ordered pairs of S1..S8; the higher-numbered stimulus
    // wins except for a deterministic scatter of reversals.
    let csv = dir.path().join("fc.csv");
    let mut text = String::from("participant,trial,first,second,word_pair,rating\n");
    for p in 0..4 {
        let mut trial = 0;
        for a in 1..=8i32 {
            for b in 1..=8i32 {
                if a != b {
                    trial += 1;
                    let flip = (p * 3 + a * 5 + b * 7) % 6 == 0;
                    let rating = (a - b).signum() * if flip { -1 } else { 1 };
                    text.push_str(&format!("P{p},{trial},S{a},S{b},pliable_stiff,{rating}\n"));
                }
            }
        }
    }
    std::fs::write(&csv, text).expect("write");
    let json = dir.path().join("fc.json");
    let output = lacelab()
        .arg("analyze")
        .arg(&csv)
        .arg("--experiment")
        .arg(&experiment)
        .args(["--scaling", "thurstone", "--json"])
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let fit = &value["scalings"][0];
    assert_eq!(fit["scaling"], "thurstone", "{fit}");
    let v: Vec<f64> = (1..=8)
        .map(|k| {
            fit["scale_values"][format!("S{k}")]
                .as_f64()
                .expect("number")
        })
        .collect();
    // Kendall τ between the scale values and the true order (1 = the same order).
    let mut concordant = 0i32;
    let mut discordant = 0i32;
    for i in 0..8 {
        for j in i + 1..8 {
            if v[j] > v[i] {
                concordant += 1;
            } else {
                discordant += 1;
            }
        }
    }
    let tau = f64::from(concordant - discordant) / 28.0;
    assert!(tau >= 0.8 && v[7] > v[0], "τ = {tau}: {v:?}");
    assert!(value["notes"].as_array().expect("notes").iter().any(|n| {
        n.as_str()
            .is_some_and(|n| n.contains("two-point forced choice"))
    }));
    let refused = lacelab()
        .arg("analyze")
        .arg(&csv)
        .arg("--experiment")
        .arg(&experiment)
        .output()
        .expect("runs");
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("forced choice") && stderr.contains("--scaling thurstone"),
        "{stderr}"
    );
}

/// `observers simulate` on a forced-choice copy of the bundled experiment writes only ±1,
/// which `analyze --scaling bradley-terry` scales; on the five-point original
/// `--scale-use compressed` never writes the ends.
#[test]
fn simulated_forced_choice_and_compressed_observers_write_what_the_options_say() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lace-curtain");
    let experiment = dir.path().join("fc");
    copy_dir(&bundled, &experiment);
    let toml_path = experiment.join("experiment.toml");
    let toml = std::fs::read_to_string(&toml_path).expect("toml");
    let start = toml.find("[scale]").expect("[scale]");
    let end = start
        + toml[start..]
            .find("[presentation]")
            .expect("[presentation]");
    let edited = format!(
        "{}[scale]\npoints = 2\nlabels = [\"right more\", \"left more\"]\n\n{}",
        &toml[..start],
        &toml[end..]
    );
    std::fs::write(&toml_path, edited).expect("write toml");
    let ratings = |csv: &Path| -> Vec<i32> {
        std::fs::read_to_string(csv)
            .expect("csv")
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(5).expect("rating").parse().expect("int"))
            .collect()
    };
    let simulate = |experiment: &Path, csv: &Path, scale_use: &str| {
        let out = lacelab()
            .args(["observers", "simulate"])
            .arg(experiment)
            .args(["-n", "6", "--seed", "2", "--scale-use", scale_use, "-o"])
            .arg(csv)
            .output()
            .expect("runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let fc = dir.path().join("fc.csv");
    simulate(&experiment, &fc, "shifted");
    let r = ratings(&fc);
    assert!(r.iter().all(|&x| x == 1 || x == -1), "{r:?}");
    assert!(r.contains(&1) && r.contains(&-1));
    let json = dir.path().join("fc.json");
    let out = lacelab()
        .arg("analyze")
        .arg(&fc)
        .arg("--experiment")
        .arg(&experiment)
        .args(["--scaling", "bradley-terry", "--json"])
        .arg(&json)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    assert_eq!(value["scalings"][0]["scaling"], "bradley-terry");
    let compressed = dir.path().join("compressed.csv");
    simulate(&bundled, &compressed, "compressed");
    let r = ratings(&compressed);
    assert!(r.iter().all(|x| x.abs() <= 1) && r.contains(&1) && r.contains(&-1));
    let even = dir.path().join("even.csv");
    simulate(&bundled, &even, "even");
    assert!(ratings(&even).iter().any(|x| x.abs() == 2));
}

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

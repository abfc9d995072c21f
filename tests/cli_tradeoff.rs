//! `lacelab tradeoff --quick` measures every stage's knob and writes the report; the measured
//! errors shrink as quality rises (real properties of the LUT, the fit and the cloth presets).

use std::process::Command;

use serde_json::Value;

/// Every number under `v` is finite; returns how many there were.
fn count_finite(v: &Value, path: &str) -> usize {
    match v {
        Value::Number(n) => {
            let x = n.as_f64().expect("a number");
            assert!(x.is_finite(), "{path} = {x}");
            1
        }
        Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, x)| count_finite(x, &format!("{path}[{i}]")))
            .sum(),
        Value::Object(o) => o
            .iter()
            .map(|(k, x)| count_finite(x, &format!("{path}.{k}")))
            .sum(),
        _ => 0,
    }
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn quick_tradeoff_writes_the_report_and_errors_shrink_with_quality() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args(["tradeoff", "--quick", "-o"])
        .arg(out.path())
        .output()
        .expect("run lacelab tradeoff");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "tradeoff failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("curtain reference"), "{stdout}");

    let md = std::fs::read_to_string(out.path().join("tradeoff.md")).expect("tradeoff.md");
    assert!(md.contains("nproc = "), "{md}");
    assert!(md.contains("only ratios within one run compare"), "{md}");
    for heading in [
        "## 1. BTDF LUT",
        "## 2. BTDF fit",
        "## 3. Cloth presets",
        "## 4. Scheffé analysis",
    ] {
        assert!(md.contains(heading), "{heading} missing:\n{md}");
    }

    let json: Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("tradeoff.json")).expect("tradeoff.json"),
    )
    .expect("valid JSON");
    assert!(count_finite(&json, "report") > 50);
    assert!(num(&json, "nproc") >= 1.0);

    // LUT: both truths at N = 32 and 128; the larger table is more accurate on the curtain set.
    let lut = json["lut"]["rows"].as_array().expect("lut rows");
    for truth in ["lace-like", "shade-like"] {
        let row = |n: f64| {
            lut.iter()
                .find(|r| r["truth"] == truth && num(r, "size") == n)
                .unwrap_or_else(|| panic!("{truth} N = {n} missing"))
        };
        let (small, large) = (row(32.0), row(128.0));
        for key in ["curtain_max_rel", "curtain_mean_rel", "uniform_max_rel"] {
            assert!(
                num(large, key) < num(small, key),
                "{truth} {key}: N=128 {} not below N=32 {}",
                num(large, key),
                num(small, key)
            );
        }
        assert!(num(large, "bytes") > num(small, "bytes"));
    }

    // Fit: 40 points and all 2400; every identifiable quantity reported, the full fit closer
    // to the truth, both residuals at the 2 % noise floor.
    let fit = json["fit"]["rows"].as_array().expect("fit rows");
    assert_eq!(fit.len(), 2);
    assert_eq!(num(&fit[1], "points"), 2400.0);
    for row in fit {
        assert_eq!(row["params"].as_array().expect("params").len(), 5);
        let rmse = num(row, "rmse_rel_vs_data");
        assert!((rmse - 0.02).abs() < 0.006, "RMSE vs data {rmse}");
        assert!(row["converged"].as_bool().expect("converged"));
    }
    assert!(num(&fit[1], "rmse_rel_vs_truth") < num(&fit[0], "rmse_rel_vs_truth"));

    // Cloth: the reference cantilever is closer to the exact elastica than the draft one, and
    // the reference curtain is the costliest per simulated second.
    let cloth = &json["cloth"];
    let cant = cloth["cantilever"].as_array().expect("cantilever rows");
    let err = |p: &str| {
        num(
            cant.iter().find(|r| r["preset"] == p).expect("preset row"),
            "error_deg",
        )
        .abs()
    };
    assert!(err("reference") < err("draft"), "{cant:?}");
    assert!(err("reference") < 1.0);
    let curtain = cloth["curtain"].as_array().expect("curtain rows");
    assert_eq!(curtain.len(), 3);
    let by = |p: &str| {
        curtain
            .iter()
            .find(|r| r["preset"] == p)
            .expect("preset row")
    };
    // The coarser presets against the reference at the 20 tracked material points: a positive
    // distance, max ≥ rms, rms below 0.1 m and max below 0.2 m (the lattice points are 0.27 m
    // apart across the 1.2 m rod span and 0.5 m down the 2 m drop, so points mismatched between
    // the presets' grids would show; measured at 0.5 s: draft 35 / 91 mm, standard 27 / 64 mm),
    // no per-vertex figure across different grids, and the standard preset closer to the
    // reference than the draft one (each preset really ran at its own resolution).
    let tracked = |p: &str| {
        let (rms, max) = (
            num(by(p), "tracked_rms_vs_reference_m"),
            num(by(p), "tracked_max_vs_reference_m"),
        );
        assert!(
            rms > 0.0 && rms <= max && rms < 0.1 && max < 0.2,
            "{p}: rms {rms} m, max {max} m"
        );
        assert!(
            by(p)["vertex_rms_vs_reference_m"].is_null(),
            "{p}: grids differ"
        );
        rms
    };
    assert!(tracked("standard") < tracked("draft"), "{curtain:?}");
    assert!(num(by("reference"), "wall_per_sim_s") > num(by("draft"), "wall_per_sim_s"));

    // Analysis: at the bundled size the closed form and least squares agree to rounding.
    let analysis = json["analysis"]["rows"].as_array().expect("analysis rows");
    assert_eq!(analysis.len(), 2);
    let diff = num(&analysis[0], "max_scale_value_difference");
    assert!(diff < 1e-9, "closed form vs least squares differ by {diff}");

    // The renderer: more accurate-path samples come closer to the reference, and with an
    // adapter (required on CI) the realtime rows are there and within a stated distance.
    let render = &json["render"];
    let acc = render["accurate"].as_array().expect("accurate rows");
    assert_eq!(acc.len(), 2);
    let err = |row: &Value| num(&row["difference"], "mean_relative_linear");
    assert!(
        err(&acc[1]) < err(&acc[0]),
        "2×2 spp ({}) not closer than 1×1 ({})",
        err(&acc[1]),
        err(&acc[0])
    );
    let rt = render["realtime"].as_array().expect("realtime rows");
    if lacelab_render::require_adapter() || !rt.is_empty() {
        assert_eq!(rt.len(), 2, "{render}");
        for row in rt {
            assert!(
                err(row) < 0.2,
                "realtime LUT {} is {} from the reference",
                row["lut_size"],
                err(row)
            );
        }
    }
}

/// `lacelab plan` measures this machine's curves once into its cache, chooses per stage the
/// cheapest setting meeting the tolerances, never a cheaper one for a tighter tolerance, and
/// names a tolerance nothing meets; the chosen settings, measured again, meet their tolerances.
#[test]
fn plan_chooses_settings_that_meet_the_tolerances_when_measured_again() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let plan = |tolerance: &str, json: &str| {
        Command::new(env!("CARGO_BIN_EXE_lacelab"))
            .env("XDG_CACHE_HOME", tmp.path().join("cache"))
            .args(["plan", "--tolerance", tolerance, "--json"])
            .arg(tmp.path().join(json))
            .output()
            .expect("run lacelab plan")
    };
    let loose = "cantilever_deg=3,stretch=0.05,image=0.1,lut=0.01,fit=0.1";
    let first = plan(loose, "loose.json");
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        first.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(
        stdout.contains("measuring this machine's trade-off curves"),
        "{stdout}"
    );
    let tight = plan(
        "cantilever_deg=1,stretch=0.05,image=0.1,lut=0.003,fit=0.1",
        "tight.json",
    );
    let stdout = String::from_utf8_lossy(&tight.stdout);
    assert!(tight.status.success(), "{stdout}");
    assert!(
        !stdout.contains("measuring"),
        "the second plan reads the cache: {stdout}"
    );

    let read = |name: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join(name)).expect("plan json"))
            .expect("plan json parses")
    };
    let (loose_plan, tight_plan) = (read("loose.json"), read("tight.json"));
    let cost = |plan: &Value, stage: &str| {
        plan["choices"]
            .as_array()
            .and_then(|c| c.iter().find(|c| c["stage"] == stage))
            .map(|c| num(c, "cost"))
            .unwrap_or_else(|| panic!("no {stage} choice in {plan}"))
    };
    for stage in ["cloth", "lut"] {
        assert!(
            cost(&tight_plan, stage) >= cost(&loose_plan, stage),
            "{stage}: tighter tolerance chose a cheaper setting"
        );
    }

    // Measure again and check each chosen setting's errors against its tolerances.
    let again = tmp.path().join("again");
    let run = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args(["tradeoff", "--quick", "-o"])
        .arg(&again)
        .output()
        .expect("run lacelab tradeoff");
    assert!(run.status.success());
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(again.join("tradeoff.json")).expect("tradeoff.json"),
    )
    .expect("parses");
    let measured = lacelab_pipeline::plan::candidates(&report).expect("candidates");
    for plan in [&loose_plan, &tight_plan] {
        let tolerances = plan["tolerances"].as_object().expect("tolerances");
        for choice in plan["choices"].as_array().expect("choices") {
            let setting = choice["setting"].as_str().expect("setting");
            let candidate = measured
                .iter()
                .find(|c| c.setting == setting)
                .unwrap_or_else(|| panic!("{setting} not measured again"));
            for (key, error) in &candidate.errors {
                if let Some(tol) = tolerances.get(key.name()).and_then(Value::as_f64) {
                    assert!(
                        *error <= tol,
                        "{setting}: {key} measured again {error} > {tol}"
                    );
                }
            }
        }
    }

    let none = plan("cantilever_deg=0.001", "none.json");
    assert!(!none.status.success());
    let stderr = String::from_utf8_lossy(&none.stderr);
    assert!(
        stderr.contains("cantilever_deg = 0.001") && stderr.contains("best reachable"),
        "{stderr}"
    );
}

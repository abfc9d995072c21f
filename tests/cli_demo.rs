//! `lacelab demo --quick` runs the bundled experiment end to end and leaves every stage's
//! results where the README says.

use std::process::Command;

#[test]
fn quick_demo_writes_every_stage() {
    let out = tempfile::tempdir().expect("temp dir");
    let status = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args(["demo", "--quick", "--out"])
        .arg(out.path())
        .output()
        .expect("run lacelab demo");
    let stdout = String::from_utf8_lossy(&status.stdout);
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "demo failed:\n{stdout}\n{stderr}");

    for file in [
        "experiment/experiment.toml",
        "experiment/fabrics/middle.toml",
        "experiment/scenes/curtain.toml",
        "experiment/fabric-catalog.csv",
        "optics/middle.gonio.csv",
        "optics/middle.fit.json",
        "optics/middle.fit.png",
        "optics/middle.lut.png",
        "optics/middle.optics.json",
        "motion/S1.anim",
        "motion/S8.last.obj",
        "ratings/responses.csv",
        "ratings/responses.truth.json",
        "analysis/report.md",
        "analysis/analysis.json",
        "analysis/scale_pliable_stiff.png",
        "model/model.json",
    ] {
        let path = out.path().join(file);
        let len = std::fs::metadata(&path)
            .unwrap_or_else(|e| panic!("{file} missing: {e}\n{stdout}"))
            .len();
        assert!(len > 0, "{file} is empty");
    }

    // The analysis covers all ten word pairs of the bundled experiment, with finite values.
    let analysis: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("analysis/analysis.json")).expect("read"),
    )
    .expect("analysis.json parses");
    let scales = analysis["scales"].as_array().expect("scales");
    assert_eq!(scales.len(), 10);
    for scale in scales {
        let values = scale["scale_values"].as_object().expect("scale_values");
        assert_eq!(values.len(), 8, "{scale}");
        assert!(
            values
                .values()
                .all(|v| v.as_f64().is_some_and(f64::is_finite))
        );
    }

    // Every animation has the frames the quick setting asks for, and the prediction ran.
    let cache = std::fs::File::open(out.path().join("motion/S1.anim")).expect("open cache");
    let anim = lacelab_cloth::read_cache(std::io::BufReader::new(cache)).expect("read cache");
    assert_eq!(anim.frames.len(), 30, "1 s at 30 Hz");
    assert!(
        stdout.contains("bend = "),
        "no prediction printed:\n{stdout}"
    );
}

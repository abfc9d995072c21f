//! End-to-end: the built `lacelab` binary measures, fits and summarises optics data.

use std::path::Path;
use std::process::Command;

use lacelab_btdf::{
    BrdfParams, KlemsBasis, KlemsBsdf, KlemsDirection, KlemsLayout, KlemsMatrix,
    MicrofacetDistribution, WovenBtdfParams, lace_like_truth, write_klems_xml,
};

fn lacelab(args: &[&str], dir: &Path) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run lacelab");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read json")).expect("valid json")
}

#[test]
fn measure_synth_then_fit_recovers_the_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (ok, _, err) = lacelab(
        &["measure", "synth", "--seed", "7", "-o", "m.csv"],
        dir.path(),
    );
    assert!(ok, "measure synth failed: {err}");
    let csv = std::fs::read_to_string(dir.path().join("m.csv")).expect("csv");
    assert!(csv.starts_with("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value"));
    assert_eq!(csv.lines().count(), 2401);

    let (ok, out, err) = lacelab(
        &["fit", "m.csv", "--points", "40", "-o", "fabric.json"],
        dir.path(),
    );
    assert!(ok, "fit failed: {err}\n{out}");
    let doc = read_json(&dir.path().join("fabric.json"));
    let btdf = &doc["btdf"];
    for field in [
        "gap_transmittance",
        "k_d",
        "k_s",
        "tau",
        "rho",
        "g_diff",
        "g_spec",
    ] {
        assert!(btdf[field].is_f64(), "btdf.{field} missing: {doc}");
    }
    let fit = &doc["fit"];
    assert_eq!(fit["converged"], true);
    assert_eq!(fit["n_points"], 40);
    assert!(
        fit["termination"]
            .as_str()
            .expect("termination")
            .starts_with("converged")
    );
    for key in ["rss", "rmse", "rmse_rel", "iterations", "evaluations"] {
        assert!(fit[key].is_number(), "fit.{key} missing");
    }
    assert_eq!(fit["parameters"].as_array().map(Vec::len), Some(5));
    assert!(fit["parameters"][0]["standard_error"].is_f64());
    assert!(doc["model"]["params"].is_object());

    // Near the truth: the identifiable quantities within 4 standard errors.
    let truth = lace_like_truth().params;
    let near = |value: &serde_json::Value, want: f64| {
        let v = value["value"].as_f64().expect("value");
        let se = value["standard_error"].as_f64().expect("se");
        assert!((v - want).abs() < 4.0 * se, "{value} vs truth {want}");
    };
    near(&fit["products"]["a_d"], truth.a_d());
    near(&fit["products"]["a_s"], truth.a_s());
    let params = fit["parameters"].as_array().expect("parameters");
    let by_name = |n: &str| {
        params
            .iter()
            .find(|p| p["name"] == n)
            .unwrap_or_else(|| panic!("{n} missing"))
    };
    near(by_name("gap_transmittance"), truth.gap_transmittance);
    near(by_name("g_diff"), truth.g_diff);
    near(by_name("g_spec"), truth.g_spec);

    // The plot is a PNG next to the JSON.
    let png = std::fs::read(dir.path().join("fabric.png")).expect("png written");
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
}

#[test]
fn bsdf_info_json_on_a_generated_klems_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let truth = lace_like_truth();
    let basis = KlemsBasis::full();
    let bsdf = KlemsBsdf {
        basis: basis.clone(),
        matrices: vec![
            KlemsMatrix::from_fn(
                "Visible",
                KlemsDirection::TransmissionFront,
                &basis,
                |a, b| truth.eval(a, b),
            ),
            KlemsMatrix::from_fn("Solar", KlemsDirection::ReflectionBack, &basis, |_, _| {
                0.1 / std::f64::consts::PI
            }),
        ],
    };
    std::fs::write(
        dir.path().join("shade.xml"),
        write_klems_xml(&bsdf, KlemsLayout::Columns, ", "),
    )
    .expect("write xml");
    let (ok, out, err) = lacelab(&["bsdf-info", "shade.xml", "--json"], dir.path());
    assert!(ok, "bsdf-info failed: {err}");
    let json: serde_json::Value = serde_json::from_str(&out).expect("stdout is JSON");
    assert_eq!(json["basis"], "LBNL/Klems Full");
    assert_eq!(json["n_patches"], 145);
    let m = json["matrices"].as_array().expect("matrices");
    assert_eq!(m.len(), 2);
    assert_eq!(m[0]["wavelength"], "Visible");
    assert_eq!(m[0]["direction"], "Transmission Front");
    let expected = bsdf.matrices[0].hemispherical(0);
    assert!((m[0]["normal_hemispherical"].as_f64().expect("number") - expected).abs() < 1e-12);
    assert_eq!(m[1]["direction"], "Reflection Back");
    assert!((m[1]["normal_hemispherical"].as_f64().expect("number") - 0.1).abs() < 1e-12);

    // Text output names the basis; a broken file is an error naming it.
    let (ok, out, _) = lacelab(&["bsdf-info", "shade.xml"], dir.path());
    assert!(ok && out.contains("LBNL/Klems Full") && out.contains("Transmission Front"));
    std::fs::write(dir.path().join("bad.xml"), "<WindowElement><Optical>").expect("write");
    let (ok, _, err) = lacelab(&["bsdf-info", "bad.xml"], dir.path());
    assert!(!ok && err.contains("bad.xml"), "{err}");
}

#[test]
fn fit_reads_a_klems_transmission_matrix() {
    let dir = tempfile::tempdir().expect("tempdir");
    let truth = lace_like_truth();
    let basis = KlemsBasis::quarter();
    let bsdf = KlemsBsdf {
        basis: basis.clone(),
        matrices: vec![KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::TransmissionFront,
            &basis,
            |a, b| truth.eval(a, b),
        )],
    };
    std::fs::write(
        dir.path().join("q.xml"),
        write_klems_xml(&bsdf, KlemsLayout::Rows, " "),
    )
    .expect("write xml");
    // Patch-centre values are fitted exactly by the centre observation model…
    let (ok, out, err) = lacelab(
        &[
            "fit",
            "q.xml",
            "--points",
            "all",
            "--no-plot",
            "--klems-observation",
            "centre",
        ],
        dir.path(),
    );
    assert!(ok, "fit failed: {err}\n{out}");
    let doc = read_json(&dir.path().join("q.fit.json"));
    assert_eq!(doc["fit"]["n_points"], 41 * 41);
    let g_spec = doc["btdf"]["g_spec"].as_f64().expect("g_spec");
    assert!((g_spec - truth.params.g_spec).abs() < 1e-6, "{g_spec}");

    // …and patch averages of the truth by the default (patch) observation model.
    let centre = &bsdf.matrices[0];
    let obs = centre.to_observations(2, 3);
    let mut averaged = centre.clone();
    let n_in = centre.n_in();
    for (k, o) in obs.iter().enumerate() {
        let (i, out_patch) = (k / centre.n_out(), k % centre.n_out());
        averaged.values[out_patch * n_in + i] = o
            .probes
            .iter()
            .map(|p| p.weight * truth.eval(p.wi, p.wo))
            .sum();
    }
    let bsdf = KlemsBsdf {
        basis: basis.clone(),
        matrices: vec![averaged],
    };
    std::fs::write(
        dir.path().join("p.xml"),
        write_klems_xml(&bsdf, KlemsLayout::Columns, ","),
    )
    .expect("write xml");
    let (ok, out, err) = lacelab(
        &["fit", "p.xml", "--points", "all", "--no-plot"],
        dir.path(),
    );
    assert!(ok, "fit failed: {err}\n{out}");
    let doc = read_json(&dir.path().join("p.fit.json"));
    let g_spec = doc["btdf"]["g_spec"].as_f64().expect("g_spec");
    assert!((g_spec - truth.params.g_spec).abs() < 1e-5, "{g_spec}");
    assert!(
        doc["fit"]["rmse_rel"].as_f64().expect("rmse") < 1e-5,
        "{doc}"
    );
}

#[test]
fn fit_both_sides_writes_a_fabric_that_lut_reads() {
    let dir = tempfile::tempdir().expect("tempdir");
    let truth = lace_like_truth();
    let brdf = BrdfParams {
        diffuse_reflectance: 0.3,
        specular_rate: 0.15,
        roughness: 0.25,
        distribution: MicrofacetDistribution::Ggx,
    };
    let basis = KlemsBasis::quarter();
    let bsdf = KlemsBsdf {
        basis: basis.clone(),
        matrices: vec![
            KlemsMatrix::from_fn(
                "Visible",
                KlemsDirection::TransmissionFront,
                &basis,
                |a, b| truth.eval(a, b),
            ),
            KlemsMatrix::from_fn(
                "Visible",
                KlemsDirection::ReflectionFront,
                &basis,
                |a, b| brdf.eval(a, b),
            ),
        ],
    };
    std::fs::write(
        dir.path().join("b.xml"),
        write_klems_xml(&bsdf, KlemsLayout::Columns, " "),
    )
    .expect("write xml");
    let (ok, out, err) = lacelab(
        &[
            "fit",
            "b.xml",
            "--side",
            "both",
            "--points",
            "all",
            "--klems-observation",
            "centre",
            "-o",
            "fabric.json",
        ],
        dir.path(),
    );
    assert!(ok, "fit failed: {err}\n{out}");
    let doc = read_json(&dir.path().join("fabric.json"));
    let fitted: BrdfParams = serde_json::from_value(doc["brdf"].clone()).expect("brdf record");
    assert!((fitted.roughness - 0.25).abs() < 1e-6, "{fitted:?}");
    assert!((fitted.specular_rate - 0.15).abs() < 1e-6, "{fitted:?}");
    let _: WovenBtdfParams = serde_json::from_value(doc["btdf"].clone()).expect("btdf record");
    assert!(doc["brdf_fit"]["hemispherical_reflectance"]["measured"].is_f64());
    assert!(dir.path().join("fabric.brdf.png").exists());
    let (ok, out, err) = lacelab(
        &["lut", "fabric.json", "--size", "32", "-o", "l.png"],
        dir.path(),
    );
    assert!(ok, "lut failed on the fabric JSON: {err}\n{out}");

    // A file without the requested block names the file and the block.
    let (ok, _, err) = lacelab(&["fit", "m.xml", "--side", "reflection"], dir.path());
    assert!(!ok);
    let t_only = KlemsBsdf {
        basis: basis.clone(),
        matrices: vec![bsdf.matrices[0].clone()],
    };
    std::fs::write(
        dir.path().join("t.xml"),
        write_klems_xml(&t_only, KlemsLayout::Columns, " "),
    )
    .expect("write xml");
    let (ok, _, err2) = lacelab(&["fit", "t.xml", "--side", "reflection"], dir.path());
    assert!(!ok, "{err}");
    assert!(
        err2.contains("t.xml") && err2.contains("Reflection Front"),
        "{err2}"
    );
}

#[test]
fn fit_rejects_negative_nan_and_all_zero_values_naming_where() {
    let dir = tempfile::tempdir().expect("tempdir");
    let head = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n";
    let mut ok_rows = String::new();
    for k in 0..10 {
        ok_rows.push_str(&format!("0,0,{},180,0.5\n", 5 * k));
    }
    std::fs::write(
        dir.path().join("neg.csv"),
        format!("{head}{ok_rows}0,0,60,180,-0.2\n"),
    )
    .expect("write");
    let (ok, _, err) = lacelab(&["fit", "neg.csv"], dir.path());
    assert!(!ok);
    assert!(
        err.contains("neg.csv") && err.contains("line 12") && err.contains("negative"),
        "{err}"
    );
    let zeros: String = (0..10).map(|k| format!("0,0,{},180,0\n", 5 * k)).collect();
    std::fs::write(dir.path().join("zero.csv"), format!("{head}{zeros}")).expect("write");
    let (ok, _, err) = lacelab(&["fit", "zero.csv"], dir.path());
    assert!(!ok);
    assert!(
        err.contains("zero.csv") && err.contains("all 10 values are zero"),
        "{err}"
    );

    // Klems: a negative value names the block and the patch pair (a NaN is already refused by
    // the reader, with file, line and field).
    let basis = KlemsBasis::quarter();
    let mut m = KlemsMatrix::from_fn(
        "Visible",
        KlemsDirection::TransmissionFront,
        &basis,
        |a, b| lace_like_truth().eval(a, b),
    );
    m.values[3 * 41 + 5] = -0.01;
    let bsdf = KlemsBsdf {
        basis,
        matrices: vec![m],
    };
    std::fs::write(
        dir.path().join("neg.xml"),
        write_klems_xml(&bsdf, KlemsLayout::Columns, " "),
    )
    .expect("write xml");
    let (ok, _, err) = lacelab(&["fit", "neg.xml"], dir.path());
    assert!(!ok);
    assert!(
        err.contains("neg.xml")
            && err.contains("negative")
            && err.contains("Transmission Front")
            && err.contains("outgoing patch 4 × incident patch 6"),
        "{err}"
    );
}

#[test]
fn fit_rejects_a_bad_csv_naming_line_and_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(
        dir.path().join("bad.csv"),
        "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n0,0,10,180,0.5\n0,0,95,180,0.5\n",
    )
    .expect("write");
    let (ok, _, err) = lacelab(&["fit", "bad.csv"], dir.path());
    assert!(!ok);
    assert!(
        err.contains("bad.csv") && err.contains("line 3") && err.contains("theta_o_deg"),
        "{err}"
    );
}

/// The shared real Klems files, or None (with a message) when the folder is absent and
/// `LACELAB_REQUIRE_SHARED` is not 1.
#[allow(clippy::print_stderr)]
fn shared_klems_files() -> Option<Vec<std::path::PathBuf>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/klems");
    if !dir.is_dir() {
        assert!(
            std::env::var("LACELAB_REQUIRE_SHARED").as_deref() != Ok("1"),
            "LACELAB_REQUIRE_SHARED=1 but {} is absent (the real Klems files)",
            dir.display()
        );
        eprintln!(
            "skipped: {} is absent (the real Klems files; LACELAB_REQUIRE_SHARED=1 fails instead)",
            dir.display()
        );
        return None;
    }
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("read the shared folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".xml.gz"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no .xml.gz in {}", dir.display());
    Some(files)
}

#[test]
fn default_fit_of_every_real_klems_file_exits_0_on_every_side() {
    let Some(files) = shared_klems_files() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    for (i, file) in files.iter().enumerate() {
        let data = file.to_string_lossy().into_owned();
        // `both` runs the same two fits as `transmission` and `reflection` alone (and the
        // reflection fit of 21 025 patch averages is most of the time), so `reflection` alone
        // is run on the first file only.
        let sides: &[&str] = if i == 0 {
            &["transmission", "reflection", "both"]
        } else {
            &["transmission", "both"]
        };
        for &side in sides {
            let (ok, out, err) = lacelab(
                &["fit", &data, "--side", side, "--no-plot", "-o", "f.json"],
                dir.path(),
            );
            assert!(ok, "{data} --side {side} failed:\n{err}\n{out}");
            let doc = read_json(&dir.path().join("f.json"));
            for key in ["fit", "brdf_fit"] {
                let j = &doc[key];
                if j.is_null() {
                    continue;
                }
                // Both relative error measures are there, each under its own name.
                assert!(j["rmse_rel"].is_f64(), "{data} {side}: {key}.rmse_rel: {j}");
                assert!(
                    j["rms_rel_floored"].is_f64(),
                    "{data} {side}: {key}.rms_rel_floored: {j}"
                );
                assert!(j["optimality"]["predicted_reduction"].is_f64(), "{j}");
                assert_ne!(j["optimality_status"], "not_optimal", "{data} {side}: {j}");
            }
            assert_eq!(doc["fit"].is_null(), side == "reflection", "{data} {side}");
            assert_eq!(
                doc["brdf_fit"].is_null(),
                side == "transmission",
                "{data} {side}"
            );
        }
    }
}

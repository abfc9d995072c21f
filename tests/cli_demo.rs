//! `lacelab demo --quick` runs the bundled experiment end to end, leaves every stage's results
//! where the README says, and writes an `index.html` that a browser shows without a server:
//! every file it refers to exists, nothing it refers to is remote, and headless Chromium draws
//! it with the stimuli and plots in colour.
//!
//! The browser half needs Chromium (`chromium`, Debian's package); without it the test says it
//! skipped that half, unless `LACELAB_REQUIRE_BROWSER=1` (CI) makes that a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn quick_demo_writes_every_stage_and_a_page_that_shows_them() {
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
        "stimuli/manifest.json",
        "stimuli/S1/motion.anim",
        "stimuli/S8/preview.png",
        "stimuli/S8/frame-0029.png",
        "ratings/responses.csv",
        "ratings/responses.truth.json",
        "analysis/report.md",
        "analysis/analysis.json",
        "analysis/scale_pliable_stiff.png",
        "model/model.json",
        "model/prediction.json",
        "held-out/stimuli/manifest.json",
        "held-out/stimuli/measured/preview.png",
        "held-out/stimuli/predicted/preview.png",
        "index.html",
    ] {
        let path = out.path().join(file);
        let len = std::fs::metadata(&path)
            .unwrap_or_else(|e| panic!("{file} missing: {e}\n{stdout}"))
            .len();
        assert!(len > 0, "{file} is empty");
    }

    // The analysis covers all ten word pairs of the bundled experiment, with finite values.
    let analysis = read_json(&out.path().join("analysis/analysis.json"));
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

    // The ordinal values stand beside Scheffé's, in the JSON and on the page.
    let fits = analysis["scalings"].as_array().expect("scalings");
    assert_eq!(fits.len(), 10);
    assert!(fits.iter().all(|f| f["scaling"] == "ordinal"));
    let page = std::fs::read_to_string(out.path().join("index.html")).expect("page");
    assert!(page.contains("<th>ordinal (probit)</th>"), "{page}");
    assert!(page.contains("Kendall τ between Scheffé"), "{page}");

    // Every animation has the frames the quick setting asks for.
    let cache = std::fs::File::open(out.path().join("stimuli/S1/motion.anim")).expect("open");
    let anim = lacelab_cloth::read_cache(std::io::BufReader::new(cache)).expect("read cache");
    assert_eq!(anim.frames.len(), 30, "1 s at 30 Hz");

    // The held-out fabric is predicted inside the fitted range, each motion output within two
    // leave-one-out errors of its known KES value (middle: B = 0.019, G = 0.45).
    let model = read_json(&out.path().join("model/model.json"));
    let prediction = read_json(&out.path().join("model/prediction.json"));
    assert_eq!(
        prediction["warnings"].as_array().map(Vec::len),
        Some(0),
        "the held-out fabric lies outside the fitted range: {prediction}"
    );
    for (name, known) in [("bend", 0.019), ("shear", 0.45)] {
        let predicted = prediction["outputs"]
            .as_array()
            .and_then(|o| o.iter().find(|o| o["name"] == name))
            .and_then(|o| o["value"].as_f64())
            .unwrap_or_else(|| panic!("no predicted {name}: {prediction}"));
        let loo = model["outputs"]
            .as_array()
            .and_then(|o| o.iter().find(|o| o["name"] == name))
            .and_then(|o| o["loo_rmse"].as_f64())
            .unwrap_or_else(|| panic!("no LOO error of {name}: {model}"));
        assert!(
            (predicted - known).abs() <= 2.0 * loo,
            "{name}: predicted {predicted}, known {known}, LOO RMSE {loo}"
        );
    }
    let last = stdout.lines().last().unwrap_or_default();
    assert!(last.contains("index.html"), "last line: {last}");

    check_page(out.path(), "index.html", 10);
}

/// `lacelab catalog` on the bundled fabrics with a model fitted on the bundled catalogue: a
/// card per fabric with its animation, given and predicted KES values, and a page that draws.
#[test]
fn the_catalogue_shows_every_fabric_with_given_and_predicted_mechanics() {
    let out = tempfile::tempdir().expect("temp dir");
    let model = out.path().join("model.json");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lace-curtain");
    let export = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args(["model", "export", "--fabrics"])
        .arg(repo.join("fabric-catalog.csv"))
        .arg("-o")
        .arg(&model)
        .output()
        .expect("run model export");
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let pages = out.path().join("catalog");
    // One row of the fabric table beside two fabric files.
    let table = out.path().join("rows.csv");
    let catalog = std::fs::read_to_string(repo.join("fabric-catalog.csv")).expect("catalogue");
    let mut lines = catalog.lines();
    let header = lines.next().expect("header");
    let f05 = lines.find(|l| l.starts_with("F05,")).expect("row F05");
    std::fs::write(&table, format!("{header}\n{f05}\n")).expect("write rows");
    let run = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .arg("catalog")
        .args(["middle", "stiff-heavy"].map(|f| repo.join(format!("fabrics/{f}.toml"))))
        .arg("--catalog")
        .arg(&table)
        .arg("--model")
        .arg(&model)
        .args(["--quick", "-o"])
        .arg(&pages)
        .output()
        .expect("run catalog");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let html = std::fs::read_to_string(pages.join("index.html")).expect("index.html");
    for id in ["middle", "stiff-heavy", "F05"] {
        assert!(html.contains(&format!("<h2>{id}: ")), "no card for {id}");
        // One light by default, the experiment's, in its own folder.
        assert!(html.contains(&format!(
            "src=\"stimuli/window-noon/{id}/preview.png\" alt=\"Light: window-noon\">"
        )));
    }
    assert!(html.contains("predicted from the optics"), "{html}");
    assert!(
        html.contains("drawn with the look and weight of the bundled middle fabric"),
        "a table row says its look is a stand-in: {html}"
    );
    // The bundled fabrics lie inside the catalogue the model was fitted on.
    assert!(!html.contains("outside the fitted range"), "{html}");
    check_page(&pages, "index.html", 3);

    // A table without the mechanics columns is refused with the column named.
    let bad = out.path().join("bad.csv");
    std::fs::write(&bad, "fabric,specular_reflectance\nX,0.03\nY,0.04\n").expect("write");
    let refused = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .arg("catalog")
        .arg("--catalog")
        .arg(&bad)
        .arg("-o")
        .arg(out.path().join("bad"))
        .output()
        .expect("run catalog");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success()
            && stderr.contains("bad.csv")
            && stderr.contains("bend_gf_cm2_per_cm"),
        "{stderr}"
    );

    // One fabric is not a catalogue worth baking a paired-comparison set for: a clear error.
    let one = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .arg("catalog")
        .arg(repo.join("fabrics/middle.toml"))
        .arg("-o")
        .arg(out.path().join("one"))
        .output()
        .expect("run catalog");
    assert!(!one.status.success());
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every `src="…"` and `href="…"` value of an HTML text.
fn references(html: &str) -> Vec<String> {
    let mut found = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').expect("closing quote");
            found.push(rest[..end].to_owned());
            rest = &rest[end..];
        }
    }
    found
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).expect("hex");
            out.push(u8::from_str_radix(hex, 16).expect("hex digit"));
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).expect("utf-8 path")
}

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|name| std::env::split_paths(&path).map(move |d| d.join(name)))
        .find(|p| p.is_file())
}

/// Checks the page `name` in `dir`: at least `previews` animated previews, every reference a
/// file beside it, no script; and, where Chromium exists, that its images draw.
#[allow(clippy::print_stderr)] // the skip is said where the test runner shows it
fn check_page(dir: &Path, name: &str, previews: usize) {
    let html = std::fs::read_to_string(dir.join(name)).expect("page");
    let refs = references(&html);
    assert!(
        refs.iter().filter(|r| r.ends_with("preview.png")).count() >= previews,
        "fewer than {previews} animations: {refs:?}"
    );
    for r in &refs {
        assert!(
            !r.contains(':') && !r.starts_with('/') && !r.starts_with("//"),
            "{r}: the page must refer only to files beside it"
        );
        let path = dir.join(percent_decode(r));
        assert!(path.is_file(), "index.html refers to {r}, which is missing");
    }
    assert!(!html.contains("<script"), "the page needs no script");

    let Some(browser) = chromium() else {
        assert!(
            std::env::var("LACELAB_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "LACELAB_REQUIRE_BROWSER=1 but no chromium on PATH"
        );
        eprintln!(
            "skipped the browser check: no chromium on PATH (set LACELAB_REQUIRE_BROWSER=1 to make this a failure)"
        );
        return;
    };
    // The page as the run wrote it, and the same HTML alone in an empty folder (every image
    // broken): if the images drew, the two screenshots differ over a good part of the window.
    let bare = tempfile::tempdir().expect("bare dir");
    std::fs::copy(dir.join("index.html"), bare.path().join("index.html")).expect("copy page");
    let shot = screenshot(
        &browser,
        &dir.join("index.html"),
        &dir.join("index-screenshot.png"),
    );
    let broken = screenshot(
        &browser,
        &bare.path().join("index.html"),
        &bare.path().join("screenshot.png"),
    );
    let n = (shot.width() * shot.height()) as f64;
    let mean = shot.pixels().map(|p| f64::from(p.0[1])).sum::<f64>() / n;
    let var = shot
        .pixels()
        .map(|p| (f64::from(p.0[1]) - mean).powi(2))
        .sum::<f64>()
        / n;
    assert!(
        var.sqrt() > 10.0,
        "the screenshot is blank (sd {:.1})",
        var.sqrt()
    );
    let differ = shot
        .pixels()
        .zip(broken.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 24))
        .count() as f64
        / n;
    assert!(
        differ > 0.05,
        "only {:.1} % of the screenshot changes when the images are missing: they did not draw ({})",
        100.0 * differ,
        dir.join("index-screenshot.png").display()
    );
}

/// A 1200×1400 screenshot of `page` by headless Chromium, written to `png` and decoded.
fn screenshot(browser: &Path, page: &Path, png: &Path) -> image::RgbImage {
    let profile = tempfile::tempdir().expect("profile dir");
    let url = format!("file://{}", page.canonicalize().expect("path").display());
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--window-size=1200,1400",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--screenshot={}", png.display()))
        .arg(&url)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromium");
    let deadline = Instant::now() + Duration::from_secs(120);
    while child.try_wait().expect("wait").is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("chromium did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    image::open(png)
        .unwrap_or_else(|e| panic!("no screenshot {}: {e}", png.display()))
        .to_rgb8()
}

/// The synthetic catalogue is calibrated on the bundled fabrics: its anchors are their yarn
/// thicknesses and optical summaries, and its range of every optical feature contains theirs,
/// so the model fitted on it predicts them by interpolation.
#[test]
fn the_catalogue_spans_the_bundled_fabrics_and_is_anchored_on_them() {
    let experiment = lacelab_session::bundled::lace_curtain();
    let catalog = lacelab_analysis::parse_feature_table(
        include_str!("../experiments/lace-curtain/fabric-catalog.csv").as_bytes(),
        "fabric-catalog.csv",
    )
    .expect("catalogue parses");
    for anchor in lacelab_analysis::BUNDLED_ANCHORS {
        let fabric = experiment.fabric(anchor.name).expect("bundled fabric");
        assert_eq!(fabric.yarn.warp_thickness_mm, anchor.warp_thickness_mm);
        assert_eq!(fabric.yarn.weft_thickness_mm, anchor.weft_thickness_mm);
        let s = lacelab_btdf::optical_summary(&fabric.optics.btdf, Some(&fabric.optics.brdf));
        for (name, value, anchored) in [
            (
                "specular_reflectance",
                s.specular_reflectance,
                anchor.specular_reflectance,
            ),
            (
                "diffuse_reflectance",
                s.diffuse_reflectance,
                anchor.diffuse_reflectance,
            ),
            (
                "directional_transmittance",
                s.directional_transmittance,
                anchor.directional_transmittance,
            ),
            (
                "diffuse_transmittance",
                s.diffuse_transmittance,
                anchor.diffuse_transmittance,
            ),
        ] {
            assert!(
                (value - anchored).abs() <= 5e-6,
                "{}: {name} is {value:.6}, the anchor says {anchored}",
                anchor.name
            );
            let column = catalog.column(name).expect("catalogue column");
            let (lo, hi) = column
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                    (l.min(v), h.max(v))
                });
            assert!(
                lo < value && value < hi,
                "{}: {name} = {value:.5} outside the catalogue's [{lo}, {hi}]",
                anchor.name
            );
        }
    }
}

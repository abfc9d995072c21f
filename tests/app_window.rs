//! The rating window as a participant's machine runs it: `lacelab session --preview` opens a
//! real window under Xvfb (eframe's wgpu renderer on the software adapter), plays the practice
//! pair, saves a screenshot and closes. The screenshot must not be blank, must show two
//! curtain views side by side, and the left one must be a baked frame of its stimulus exactly. Needs `xvfb-run` (Debian xvfb + xauth, installed by .ci/run);
//! without it the test says it was skipped, unless LACELAB_REQUIRE_ADAPTER=1 (CI) makes that a
//! failure.

use std::path::Path;
use std::process::Command;

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

fn have_xvfb() -> bool {
    Command::new("xvfb-run")
        .arg("--help")
        .output()
        .is_ok_and(|o| o.status.success() || !o.stdout.is_empty() || !o.stderr.is_empty())
}

/// Column runs where many pixels are bright (mean channel > 90): the curtain frames (a lit wall,
/// window and curtain). The window's dark theme is near black, and its text lines are thin, so
/// no column of text reaches 40 bright pixels.
fn bright_column_runs(image: &image::RgbaImage) -> Vec<(u32, u32)> {
    let (w, h) = image.dimensions();
    let bright_in_column = |x: u32| {
        (0..h)
            .filter(|&y| {
                let p = image.get_pixel(x, y).0;
                (u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2])) / 3 > 90
            })
            .count()
    };
    let mut runs = Vec::new();
    let mut start = None;
    for x in 0..w {
        let on = bright_in_column(x) > 40;
        match (on, start) {
            (true, None) => start = Some(x),
            (false, Some(s)) => {
                runs.push((s, x));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, w));
    }
    runs.into_iter().filter(|(a, b)| b - a >= 40).collect()
}

#[test]
#[allow(clippy::print_stderr)] // a skipped test says why
fn the_real_window_shows_two_curtain_views_under_xvfb() {
    if !have_xvfb() {
        assert!(
            std::env::var("LACELAB_REQUIRE_ADAPTER").as_deref() != Ok("1"),
            "xvfb-run is missing although .ci/run installs xvfb"
        );
        eprintln!("skipped: xvfb-run is not installed (Debian packages xvfb, xauth)");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let exp = dir.path().join("experiment");
    let data = dir.path().join("data");
    lacelab_session::bundled::write_to(&exp).expect("bundled");
    // Small, short stimuli so the bake takes seconds.
    let bake = lacelab()
        .args(["bake"])
        .arg(&exp)
        .args([
            "--quick", "--path", "accurate", "--size", "96x72", "--loop-s", "1.6",
        ])
        .output()
        .expect("bake");
    assert!(
        bake.status.success(),
        "{}",
        String::from_utf8_lossy(&bake.stderr)
    );
    let shot = dir.path().join("window.png");
    let stats = dir.path().join("frames.json");
    let out = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1400x1000x24"])
        .arg(env!("CARGO_BIN_EXE_lacelab"))
        .arg("session")
        .arg(&exp)
        .arg("--data")
        .arg(&data)
        .arg("--preview")
        .arg("--screenshot")
        .arg(&shot)
        .arg("--frame-stats")
        .arg(&stats)
        .env("XDG_RUNTIME_DIR", dir.path())
        .output()
        .expect("xvfb-run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "window failed: {stderr}");
    assert!(shot.is_file(), "no screenshot; stderr: {stderr}");
    if let Ok(keep) = std::env::var("LACELAB_KEEP_SCREENSHOT") {
        let _ = std::fs::copy(&shot, Path::new(&keep));
    }
    let image = image::open(&shot).expect("png").to_rgba8();
    // Not blank: the pixel values vary.
    let lum: Vec<f64> = image
        .pixels()
        .map(|p| f64::from(p.0[0]) + f64::from(p.0[1]) + f64::from(p.0[2]))
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64;
    assert!(
        var.sqrt() > 10.0,
        "screenshot looks blank (σ = {:.1})",
        var.sqrt()
    );
    let runs = bright_column_runs(&image);
    assert_eq!(
        runs.len(),
        2,
        "expected two curtain views side by side, found column runs {runs:?}"
    );
    let (a, b) = (runs[0].1 - runs[0].0, runs[1].1 - runs[1].0);
    assert!(a.abs_diff(b) <= 4, "views of different widths: {runs:?}");
    // The left view holds one baked frame of the first practice stimulus exactly: 96×72 fits
    // twice over, so each stimulus pixel is a uniform 2×2 block of the very bytes baked (no
    // resampling, no dithering, no colour conversion).
    let panel = image.get_pixel(image.width() - 5, image.height() - 5).0;
    let mid_x = (runs[0].0 + runs[0].1) / 2;
    let y0 = (30..image.height())
        .find(|&y| image.get_pixel(mid_x, y).0 != panel)
        .expect("left view top");
    let x0 = (0..mid_x)
        .find(|&x| image.get_pixel(x, y0 + 10).0 != panel)
        .expect("left view");
    let shown: Vec<[u8; 3]> = (0..72u32)
        .flat_map(|y| (0..96u32).map(move |x| (x, y)))
        .map(|(x, y)| {
            let at = |dx, dy| {
                let p = image.get_pixel(x0 + 2 * x + dx, y0 + 2 * y + dy).0;
                [p[0], p[1], p[2]]
            };
            assert!(
                at(1, 0) == at(0, 0) && at(0, 1) == at(0, 0) && at(1, 1) == at(0, 0),
                "stimulus pixel ({x}, {y}) is not a uniform 2×2 block at ({x0}, {y0})"
            );
            at(0, 0)
        })
        .collect();
    let baked = exp.join("baked/S1");
    let matches = (0..)
        .map(|k| baked.join(format!("frame-{k:04}.png")))
        .take_while(|p| p.is_file())
        .filter(|p| {
            let frame = image::open(p).expect("frame").to_rgba8();
            frame
                .pixels()
                .zip(&shown)
                .all(|(f, s)| [f.0[0], f.0[1], f.0[2]] == *s)
        })
        .count();
    assert!(
        matches >= 1,
        "the left view at ({x0}, {y0}) is no baked frame of S1 byte for byte"
    );
    // Frame statistics were written at close.
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("json");
    assert!(stats["frames"].as_u64().is_some_and(|n| n > 0), "{stats}");
    // Preview records nothing.
    assert!(!data.join("P01.csv").exists());
}

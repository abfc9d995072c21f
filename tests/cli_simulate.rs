//! `lacelab simulate` end to end: cache and OBJ written and readable, errors name the file.

use std::path::Path;
use std::process::Command;

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn simulate_writes_cache_and_obj_for_the_bundled_curtain() {
    let dir = tempfile::tempdir().expect("tempdir");
    let anim = dir.path().join("curtain.anim");
    let obj = dir.path().join("last.obj");
    let out = lacelab()
        .arg("simulate")
        .arg(root().join("experiments/lace-curtain/scenes/curtain.toml"))
        .args(["--preset", "draft", "--duration-s", "0.5"])
        .arg("-o")
        .arg(&anim)
        .arg("--obj-last")
        .arg(&obj)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("stretch residual"), "{stdout}");
    assert!(stdout.contains("real time"), "{stdout}");
    let cache =
        lacelab_cloth::read_cache(std::fs::File::open(&anim).expect("cache")).expect("reads");
    // 0.5 s at 30 Hz plus the initial frame.
    assert_eq!(cache.frames.len(), 16);
    let n = (cache.header.n_across * cache.header.n_along) as usize;
    assert!(
        cache
            .frames
            .iter()
            .all(|f| f.positions.len() == n && f.normals.len() == n)
    );
    let obj_text = std::fs::read_to_string(&obj).expect("obj");
    assert_eq!(obj_text.lines().filter(|l| l.starts_with("v ")).count(), n);
    // Both were written under temporary names and renamed: only the two files are left.
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .expect("lists")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["curtain.anim", "last.obj"]);
    assert_eq!(
        obj_text.lines().filter(|l| l.starts_with("f ")).count(),
        cache.header.triangles.len()
    );
    // The OBJ holds the last frame, in the cache's vertex order.
    let first_v: Vec<f32> = obj_text
        .lines()
        .find(|l| l.starts_with("v "))
        .expect("a vertex")
        .split_whitespace()
        .skip(1)
        .map(|t| t.parse::<f64>().expect("number") as f32)
        .collect();
    assert_eq!(
        first_v,
        cache.frames.last().expect("frames").positions[0].to_vec()
    );
}

#[test]
fn simulate_reports_scene_errors_with_file_and_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("bad.toml");
    std::fs::write(
        &scene,
        "[cloth]\nwidth_m = 0.025\nlength_m = 0.06\norientation = \"sideways\"\n\
         [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n",
    )
    .expect("write");
    let out = lacelab()
        .arg("simulate")
        .arg(&scene)
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("bad.toml:4"), "{stderr}");
    assert!(stderr.contains("cloth.orientation"), "{stderr}");
}

#[test]
fn static_mode_writes_the_equilibrium_as_the_last_frame_and_says_how_settled_it_is() {
    let dir = tempfile::tempdir().expect("tempdir");
    let anim = dir.path().join("strip.anim");
    let out = lacelab()
        .arg("simulate")
        .arg(root().join("experiments/lace-curtain/scenes/cantilever-strip.toml"))
        .arg("-o")
        .arg(&anim)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("static mode"), "{stdout}");
    assert!(stdout.contains("static equilibrium: settled"), "{stdout}");
    assert!(stdout.contains("residual force"), "{stdout}");
    let cache =
        lacelab_cloth::read_cache(std::fs::File::open(&anim).expect("cache")).expect("reads");
    // The flat start and the equilibrium; the tip has drooped.
    assert_eq!(cache.frames.len(), 2);
    let tip = |f: &lacelab_cloth::CacheFrame| f.positions.last().expect("vertices")[1];
    assert!(tip(&cache.frames[1]) < tip(&cache.frames[0]) - 0.01);
}

#[test]
fn a_run_over_the_work_budget_is_refused_before_it_starts_with_its_estimate() {
    let out = lacelab()
        .arg("simulate")
        .arg(root().join("experiments/lace-curtain/scenes/curtain.toml"))
        .args(["--preset", "reference", "--budget-s", "60"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("curtain.toml"), "{stderr}");
    assert!(stderr.contains("would take about"), "{stderr}");
    assert!(stderr.contains("over the budget of 60 s"), "{stderr}");
}

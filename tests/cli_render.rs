//! `lacelab render` and `lacelab bake` end to end: frames and manifest from a short simulation,
//! and clear errors for a missing or corrupt cache, a cache whose vertex count does not match
//! its grid, a bad fabric, and an output folder that cannot be written.

use std::path::Path;
use std::process::{Command, Output};

fn lacelab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args(args)
        .output()
        .expect("run lacelab")
}

fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(rel)
        .display()
        .to_string()
}

fn simulate(dir: &Path) -> String {
    let anim = dir.join("c.anim").display().to_string();
    let out = lacelab(&[
        "simulate",
        &repo("experiments/lace-curtain/scenes/curtain.toml"),
        "--preset",
        "draft",
        "--duration-s",
        "0.1",
        "-o",
        &anim,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    anim
}

#[test]
fn render_writes_frames_and_a_manifest_on_the_accurate_path() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let anim = simulate(tmp.path());
    let out_dir = tmp.path().join("frames").display().to_string();
    let out = lacelab(&[
        "render",
        &anim,
        "--fabric",
        &repo("experiments/lace-curtain/fabrics/middle.toml"),
        "--path",
        "accurate",
        "--size",
        "40x30",
        "--spp-axis",
        "1",
        "--lobe-samples",
        "1",
        "--frames",
        "1..3",
        "-o",
        &out_dir,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = Path::new(&out_dir);
    assert!(dir.join("frame-0001.png").is_file() && dir.join("frame-0002.png").is_file());
    assert!(
        !dir.join("frame-0000.png").exists(),
        "--frames 1..3 rendered frame 0"
    );
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("manifest.json")).expect("manifest"),
    )
    .expect("json");
    assert_eq!(manifest["path"], "accurate");
    assert_eq!(manifest["adapter"], "cpu");
    assert_eq!(manifest["frames"].as_array().map(Vec::len), Some(2));
    assert!((manifest["openness"].as_f64().expect("openness") - 0.28).abs() < 2e-3);
    // The PNG is the stated size and not one flat colour.
    let bytes = std::fs::read(dir.join("frame-0002.png")).expect("png");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png data");
    assert_eq!((info.width, info.height), (40, 30));
    let first = &buf[..4];
    assert!(buf.chunks(4).any(|px| px != first), "a blank frame");
}

#[test]
fn render_refuses_bad_input_with_the_file_named() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let anim = simulate(tmp.path());
    let middle = repo("experiments/lace-curtain/fabrics/middle.toml");
    let out_dir = tmp.path().join("out").display().to_string();
    // Renders with `extra` flags and returns stderr, which a failure must have.
    let run_with = |anim: &str, fabric: &str, out: &str, extra: &[&str]| {
        let mut args = vec![
            "render", anim, "--fabric", fabric, "--path", "accurate", "--size", "8x6", "-o", out,
        ];
        args.extend_from_slice(extra);
        let o = lacelab(&args);
        assert!(!o.status.success(), "succeeded on bad input {extra:?}");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let run = |anim: &str, fabric: &str, out: &str| run_with(anim, fabric, out, &[]);
    // Missing cache.
    let missing = tmp.path().join("none.anim").display().to_string();
    assert!(run(&missing, &middle, &out_dir).contains("none.anim"));
    // Corrupt cache.
    let corrupt = tmp.path().join("corrupt.anim");
    std::fs::write(&corrupt, b"not a cache at all").expect("write");
    let err = run(&corrupt.display().to_string(), &middle, &out_dir);
    assert!(err.contains("corrupt.anim"), "{err}");
    // A cache whose grid does not match its vertex count: bump n_across in the header.
    let mut bytes = std::fs::read(&anim).expect("cache");
    let n_across = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    bytes[20..24].copy_from_slice(&(n_across + 1).to_le_bytes());
    let wrong = tmp.path().join("wrong-grid.anim");
    std::fs::write(&wrong, &bytes).expect("write");
    let err = run(&wrong.display().to_string(), &middle, &out_dir);
    assert!(
        err.contains("wrong-grid.anim") && err.contains("grid"),
        "{err}"
    );
    // A fabric file with a bad value.
    let bad_fabric = tmp.path().join("bad.toml");
    let text = std::fs::read_to_string(&middle).expect("fabric");
    std::fs::write(&bad_fabric, text.replace("g_spec = 0.85", "g_spec = 1.5")).expect("write");
    let err = run(&anim, &bad_fabric.display().to_string(), &out_dir);
    assert!(err.contains("bad.toml") && err.contains("g_spec"), "{err}");
    // An output folder that cannot be created (a file is in the way).
    let blocker = tmp.path().join("blocker");
    std::fs::write(&blocker, b"x").expect("write");
    let err = run(
        &anim,
        &middle,
        &blocker.join("frames").display().to_string(),
    );
    assert!(err.contains("blocker"), "{err}");
    // A light that is neither a preset nor a readable image, and a corrupt pattern image.
    let bad_image = tmp.path().join("sky.hdr");
    std::fs::write(&bad_image, b"#?RADIANCE\ngarbage").expect("write");
    let bad_image = bad_image.display().to_string();
    let err = run_with(&anim, &middle, &out_dir, &["--light", &bad_image]);
    assert!(err.contains("sky.hdr"), "{err}");
    let err = run_with(&anim, &middle, &out_dir, &["--light", "no-such-preset"]);
    assert!(err.contains("window-noon"), "{err}");
    let bad_pattern = tmp.path().join("lace.png");
    std::fs::write(&bad_pattern, b"\x89PNG not really").expect("write");
    let bad_pattern = bad_pattern.display().to_string();
    let err = run_with(&anim, &middle, &out_dir, &["--pattern", &bad_pattern]);
    assert!(err.contains("lace.png"), "{err}");
}

/// The shipped Slurm script, run with a stand-in `sbatch` that executes each array task and then
/// the manifest job on this machine: together they write a complete stimulus set, identical to
/// one `lacelab bake`.
#[test]
fn the_slurm_job_array_script_bakes_the_whole_set() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let bin = tmp.path().join("bin");
    std::fs::create_dir_all(&bin).expect("mkdir");
    // Runs `--wrap` once per array index (with SLURM_ARRAY_TASK_ID set), or once; prints a job id.
    let sbatch = bin.join("sbatch");
    std::fs::write(
        &sbatch,
        r#"#!/usr/bin/env bash
set -euo pipefail
array=""; wrap=""
for a in "$@"; do
    case "$a" in
        --array=*) array="${a#--array=}" ;;
        --wrap=*) wrap="${a#--wrap=}" ;;
    esac
done
if [ -n "$array" ]; then
    for k in $(seq "${array%-*}" "${array#*-}"); do
        SLURM_ARRAY_TASK_ID=$k bash -c "$wrap" >>"$SBATCH_LOG" 2>&1
    done
else
    bash -c "$wrap" >>"$SBATCH_LOG" 2>&1
fi
echo 4242
"#,
    )
    .expect("write sbatch");
    let status = Command::new("chmod")
        .arg("+x")
        .arg(&sbatch)
        .status()
        .expect("chmod");
    assert!(status.success());
    let experiment = repo("experiments/lace-curtain");
    let (out, cache, whole) = (
        tmp.path().join("out"),
        tmp.path().join("cache"),
        tmp.path().join("whole"),
    );
    let bake_args = "--quick --path accurate --size 24x18 --loop-s 0.1";
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let log = tmp.path().join("sbatch.log");
    let run = Command::new("bash")
        .arg(repo("docs/cluster/slurm-bake.sh"))
        .current_dir(tmp.path())
        .env("PATH", path)
        .env("N", "3")
        .env("EXPERIMENT", &experiment)
        .env("OUT", &out)
        .env("CACHE", &cache)
        .env("LACELAB", env!("CARGO_BIN_EXE_lacelab"))
        .env("BAKE_ARGS", bake_args)
        .env("SBATCH_LOG", &log)
        .output()
        .expect("run slurm-bake.sh");
    let log_text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        run.status.success(),
        "{}\n{}\n{log_text}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(
        log_text.matches("belong to other shards").count(),
        3,
        "{log_text}"
    );
    assert!(out.join("manifest.json").is_file(), "{log_text}");

    let mut args = vec!["bake", &experiment, "-o"];
    let whole_s = whole.display().to_string();
    args.push(&whole_s);
    args.extend(bake_args.split(' '));
    let one = lacelab(&args);
    assert!(
        one.status.success(),
        "{}",
        String::from_utf8_lossy(&one.stderr)
    );
    for name in [
        "manifest.json",
        "S1/stimulus.json",
        "S5/frame-0002.png",
        "S8/preview.png",
    ] {
        assert_eq!(
            std::fs::read(out.join(name)).expect("sharded"),
            std::fs::read(whole.join(name)).expect("whole"),
            "{name}"
        );
    }
}

//! The bake on the bundled experiment at a tiny size: complete output, reuse of unchanged
//! stimuli, redo of changed ones alone, byte-identical frames from a second bake, and no
//! stimulus that looks finished after an interrupted one.

use std::path::{Path, PathBuf};

use lacelab_render::{AccurateSettings, RenderPath};
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeSettings, bake};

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

fn bundled_copy(dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
    let dst = dir.join("lace-curtain");
    copy_dir(&src, &dst);
    dst
}

fn tiny(experiment: &Experiment) -> BakeSettings {
    BakeSettings {
        loop_s: 0.1,
        width: 24,
        height: 18,
        path: RenderPath::Accurate,
        accurate: AccurateSettings {
            samples_per_axis: 1,
            lobe_samples: 1,
            max_layers: 2,
            seed: 1,
        },
        preview_max_px: 12,
        ..BakeSettings::quick(experiment)
    }
}

#[test]
fn bake_writes_every_stimulus_and_reuses_unchanged_ones() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = bundled_copy(tmp.path());
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let settings = tiny(&experiment);
    let out = tmp.path().join("baked");
    let first = bake(&experiment, &dir, &out, &settings, None, &mut |_| {}).expect("bake");
    assert_eq!(first.baked.len(), experiment.stimuli().len());
    assert!(first.reused.is_empty());
    for s in experiment.stimuli() {
        let d = out.join(&s.id);
        for k in 0..3 {
            assert!(
                d.join(format!("frame-{k:04}.png")).is_file(),
                "{} frame {k}",
                s.id
            );
        }
        let preview = std::fs::read(d.join("preview.png")).expect("preview");
        assert!(
            preview.windows(4).any(|w| w == b"acTL"),
            "preview of {} is not animated",
            s.id
        );
        assert!(d.join("motion.anim").is_file());
    }
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("manifest.json")).expect("manifest"),
    )
    .expect("json");
    assert_eq!(
        manifest["stimuli"].as_array().map(Vec::len),
        Some(experiment.stimuli().len())
    );
    let keys: std::collections::BTreeSet<_> = first
        .manifest
        .stimuli
        .iter()
        .map(|e| e.content_key.clone())
        .collect();
    assert_eq!(
        keys.len(),
        experiment.stimuli().len(),
        "content keys must differ between stimuli"
    );

    // Unchanged: everything reused.
    let again = bake(&experiment, &dir, &out, &settings, None, &mut |_| {}).expect("bake");
    assert_eq!(again.reused.len(), experiment.stimuli().len());
    assert!(again.baked.is_empty());

    // A complete, current set passes the check (whatever settings it was baked with).
    let checked = lacelab_stimuli::check_baked(&experiment, &dir, &out).expect("complete set");
    assert_eq!(checked.stimuli.len(), experiment.stimuli().len());

    // One fabric changed: the check names a stale stimulus; only its stimuli are redone.
    let fabric = dir.join("fabrics/stiff-heavy.toml");
    let text = std::fs::read_to_string(&fabric).expect("fabric");
    std::fs::write(&fabric, text.replace("openness = 0.15", "openness = 0.16")).expect("write");
    let changed = Experiment::load_dir(&dir).expect("experiment");
    let third = bake(&changed, &dir, &out, &settings, None, &mut |_| {}).expect("bake");
    let redone: Vec<_> = changed
        .stimuli()
        .iter()
        .filter(|s| s.fabric == "stiff-heavy")
        .map(|s| s.id.clone())
        .collect();
    assert_eq!(third.baked, redone);
    assert_eq!(third.reused.len(), changed.stimuli().len() - redone.len());
}

#[test]
fn check_baked_names_what_is_missing_or_stale() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = bundled_copy(tmp.path());
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let out = tmp.path().join("baked");
    let missing = lacelab_stimuli::check_baked(&experiment, &dir, &out).expect_err("nothing baked");
    assert!(
        missing.contains("manifest.json") && missing.contains("not baked"),
        "{missing}"
    );
    bake(
        &experiment,
        &dir,
        &out,
        &tiny(&experiment),
        None,
        &mut |_| {},
    )
    .expect("bake");
    lacelab_stimuli::check_baked(&experiment, &dir, &out).expect("complete");

    // A frame removed: incomplete, naming the stimulus.
    std::fs::remove_file(out.join("S3/frame-0001.png")).expect("remove");
    let incomplete = lacelab_stimuli::check_baked(&experiment, &dir, &out).expect_err("incomplete");
    assert!(
        incomplete.contains("S3") && incomplete.contains("incomplete"),
        "{incomplete}"
    );
    bake(
        &experiment,
        &dir,
        &out,
        &tiny(&experiment),
        None,
        &mut |_| {},
    )
    .expect("rebake");

    // The scene edited: every stimulus that uses it is out of date.
    let scene = dir.join("scenes/curtain.toml");
    let text = std::fs::read_to_string(&scene).expect("scene");
    std::fs::write(&scene, format!("{text}\n# edited\n")).expect("write");
    let stale = lacelab_stimuli::check_baked(&experiment, &dir, &out).expect_err("stale");
    assert!(stale.contains("out of date"), "{stale}");
}

#[test]
fn a_second_bake_gives_byte_identical_frames_and_partial_stimuli_are_redone() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = bundled_copy(tmp.path());
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let settings = tiny(&experiment);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    bake(&experiment, &dir, &a, &settings, None, &mut |_| {}).expect("bake a");
    bake(&experiment, &dir, &b, &settings, None, &mut |_| {}).expect("bake b");
    for s in experiment.stimuli() {
        for k in 0..3 {
            let name = format!("{}/frame-{k:04}.png", s.id);
            assert_eq!(
                std::fs::read(a.join(&name)).expect("a"),
                std::fs::read(b.join(&name)).expect("b"),
                "{name}"
            );
        }
    }
    // A stimulus folder missing a frame (as after a kill before the rename, or damage) is not
    // taken as finished.
    std::fs::remove_file(a.join("S3/frame-0001.png")).expect("remove");
    let redo = bake(&experiment, &dir, &a, &settings, None, &mut |_| {}).expect("bake");
    assert_eq!(redo.baked, vec!["S3".to_string()]);
}

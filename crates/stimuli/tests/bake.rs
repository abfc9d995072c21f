//! The bake on the bundled experiment at a tiny size: complete output, reuse of unchanged
//! stimuli, redo of changed ones alone, byte-identical frames from a second bake, and no
//! stimulus that looks finished after an interrupted one; N shards (and the whole run that
//! writes their manifest) give the same bytes as one whole bake, and so does a bake from the
//! shared cache.

use std::path::{Path, PathBuf};

use lacelab_render::{AccurateSettings, RenderPath};
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeScope, BakeSettings, Shard, bake, bake_shard};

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

    // The manifest's entry no longer that of the stimulus folder (here a frame count the app
    // would size its frame list by): it differs, whatever the content key says.
    let manifest_path = out.join("manifest.json");
    let good = std::fs::read_to_string(&manifest_path).expect("manifest");
    let mut manifest: serde_json::Value = serde_json::from_str(&good).expect("json");
    manifest["stimuli"][0]["frames"] = serde_json::json!(u64::MAX);
    std::fs::write(&manifest_path, manifest.to_string()).expect("write");
    let differs = lacelab_stimuli::check_baked(&experiment, &dir, &out).expect_err("differs");
    assert!(differs.contains("differs from the manifest"), "{differs}");
    std::fs::write(&manifest_path, good).expect("restore");
    lacelab_stimuli::check_baked(&experiment, &dir, &out).expect("complete again");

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

/// Every file under `dir` (relative path → bytes) but the runs' speed records
/// (`speed*.json`), which say how fast each run drew and so differ between runs.
fn tree(dir: &Path) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    let mut files = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("read_dir") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(dir).expect("prefix").to_path_buf();
                let name = rel.to_string_lossy();
                if name.starts_with("speed") && name.ends_with(".json") {
                    continue;
                }
                files.insert(rel, std::fs::read(&path).expect("read"));
            }
        }
    }
    files
}

#[test]
fn shards_split_by_content_key_and_together_equal_one_whole_bake() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = bundled_copy(tmp.path());
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let settings = tiny(&experiment);
    let whole = tmp.path().join("whole");
    bake(&experiment, &dir, &whole, &settings, None, &mut |_| {}).expect("whole bake");

    let shared = tmp.path().join("shared");
    let n = 3;
    let mut owners = std::collections::BTreeMap::new();
    for k in 1..=n {
        let shard = Shard::parse(&format!("{k}/{n}")).expect("shard");
        let part = bake_shard(
            &experiment,
            &dir,
            &shared,
            &settings,
            None,
            BakeScope { shard, cache: None },
            &mut |_| {},
        )
        .expect("shard bake");
        assert_eq!(part.baked.len() + part.other_shards.len(), 8);
        for id in &part.baked {
            assert!(
                owners.insert(id.clone(), k).is_none(),
                "{id} baked by two shards"
            );
        }
        assert!(
            !shared.join("manifest.json").exists(),
            "a shard writes no manifest"
        );
    }
    assert_eq!(
        owners.len(),
        8,
        "every stimulus belongs to exactly one shard: {owners:?}"
    );
    assert!(
        owners
            .values()
            .collect::<std::collections::BTreeSet<_>>()
            .len()
            > 1,
        "eight stimuli over three shards use more than one: {owners:?}"
    );
    let finish = bake(&experiment, &dir, &shared, &settings, None, &mut |_| {}).expect("finish");
    assert_eq!(
        finish.reused.len(),
        8,
        "the last step only writes the manifest"
    );
    assert!(finish.baked.is_empty());
    assert_eq!(
        tree(&whole),
        tree(&shared),
        "shards + manifest differ from one whole bake"
    );
}

#[test]
fn a_bake_from_the_shared_cache_equals_a_fresh_one_and_renders_nothing() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = bundled_copy(tmp.path());
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let settings = tiny(&experiment);
    let cache = tmp.path().join("cache");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let first = bake_shard(
        &experiment,
        &dir,
        &a,
        &settings,
        None,
        BakeScope {
            shard: Shard::ALL,
            cache: Some(&cache),
        },
        &mut |_| {},
    )
    .expect("first");
    assert_eq!(first.baked.len(), 8);
    let mut frames = 0;
    let second = bake_shard(
        &experiment,
        &dir,
        &b,
        &settings,
        None,
        BakeScope {
            shard: Shard::ALL,
            cache: Some(&cache),
        },
        &mut |p| {
            if p == lacelab_stimuli::Progress::Frame {
                frames += 1;
            }
        },
    )
    .expect("second");
    assert_eq!(second.from_cache.len(), 8, "{second:?}");
    assert_eq!(frames, 0, "nothing rendered");
    assert_eq!(tree(&a), tree(&b));
    // The cache holds one folder per content key, nothing half-written.
    let keys: Vec<_> = std::fs::read_dir(&cache)
        .expect("cache")
        .map(|e| e.expect("e").file_name())
        .collect();
    assert_eq!(keys.len(), 8, "{keys:?}");
    assert!(keys.iter().all(|k| k.len() == 64), "{keys:?}");
}

#[test]
fn a_shard_is_k_of_n() {
    assert_eq!(Shard::parse("2/8"), Ok(Shard { index: 1, count: 8 }));
    assert_eq!(Shard::parse("1/1"), Ok(Shard::ALL));
    for bad in ["0/3", "4/3", "3", "a/b", "1/0", ""] {
        let e = Shard::parse(bad).expect_err(bad);
        assert!(e.contains("K/N"), "{e}");
    }
    assert_eq!(Shard { index: 1, count: 8 }.to_string(), "2/8");
    // The whole set owns everything, even a malformed key.
    assert!(Shard::ALL.owns("zz"));
}

#[test]
fn a_bake_records_its_frames_per_second_beside_the_manifest() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = bundled_copy(tmp.path());
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let settings = tiny(&experiment);
    let out = tmp.path().join("baked");
    let outcome = bake(&experiment, &dir, &out, &settings, None, &mut |_| {}).expect("bake");
    let speed: lacelab_stimuli::BakeSpeed =
        serde_json::from_str(&std::fs::read_to_string(out.join("speed.json")).expect("speed.json"))
            .expect("parses");
    // The file holds the outcome's record (its floats to JSON's round trip).
    assert_eq!(speed.paths.len(), outcome.speed.len());
    for (a, b) in speed.paths.iter().zip(&outcome.speed) {
        assert_eq!(
            (a.path, &a.adapter, a.stimuli, a.frames),
            (b.path, &b.adapter, b.stimuli, b.frames)
        );
        for (x, y) in [
            (a.simulate_s, b.simulate_s),
            (a.render_s, b.render_s),
            (a.render_frames_per_s, b.render_frames_per_s),
            (a.frames_per_s, b.frames_per_s),
        ] {
            assert!((x - y).abs() <= 1e-12 * y.abs(), "{x} vs {y}");
        }
    }
    let [p] = speed.paths.as_slice() else {
        panic!("one path and adapter: {:?}", speed.paths)
    };
    assert_eq!((p.path, p.adapter.as_str()), (RenderPath::Accurate, "cpu"));
    assert_eq!(p.stimuli, 8);
    let frames: usize = outcome.manifest.stimuli.iter().map(|e| e.frames).sum();
    assert_eq!(p.frames, frames);
    let render_s: f64 = outcome.timings.iter().map(|t| t.render_s).sum();
    assert!((p.render_s - render_s).abs() < 1e-9 * render_s);
    assert!(
        (p.render_frames_per_s - frames as f64 / render_s).abs() < 1e-6 * p.render_frames_per_s
    );
    assert!(p.frames_per_s > 0.0 && p.frames_per_s < p.render_frames_per_s);
    // A run that bakes nothing leaves the last record as it was.
    let before = std::fs::read(out.join("speed.json")).expect("read");
    let again = bake(&experiment, &dir, &out, &settings, None, &mut |_| {}).expect("bake");
    assert!(again.speed.is_empty());
    assert_eq!(std::fs::read(out.join("speed.json")).expect("read"), before);
}

//! A baked stimulus set as `check_baked` reads it before a session, for the bundled
//! experiment: the input up to its first NUL byte is `manifest.json`, the rest is the first
//! stimulus's `stimulus.json` (its folder holds an empty preview and two empty frames).
#![no_main]
#[path = "common.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use lacelab_session::Experiment;
use libfuzzer_sys::fuzz_target;

fn bundled() -> &'static (PathBuf, Experiment) {
    static BUNDLED: OnceLock<(PathBuf, Experiment)> = OnceLock::new();
    BUNDLED.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/lace-curtain");
        let experiment = Experiment::load_dir(&dir).expect("bundled experiment");
        (dir, experiment)
    })
}

fuzz_target!(|data: &[u8]| {
    let (dir, experiment) = bundled();
    let (manifest, entry) = match data.iter().position(|&b| b == 0) {
        Some(nul) => (&data[..nul], &data[nul + 1..]),
        None => (data, &[][..]),
    };
    let id = &experiment.stimuli()[0].id;
    let out = common::scratch("baked/manifest.json", manifest)
        .parent()
        .expect("folder")
        .to_owned();
    common::scratch(&format!("baked/{id}/stimulus.json"), entry);
    for file in ["preview.png", "frame-0000.png", "frame-0001.png"] {
        common::scratch(&format!("baked/{id}/{file}"), b"");
    }
    if let Ok(m) = lacelab_stimuli::check_baked(experiment, dir, &out) {
        assert_eq!(m.stimuli.len(), experiment.stimuli().len());
    }
});

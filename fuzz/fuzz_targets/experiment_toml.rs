//! `experiment.toml` (with the bundled experiment's fabrics and scenes beside it):
//! `Experiment::load_dir` answers with an experiment or an error, never a panic.
#![no_main]
#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("experiment/experiment.toml.tmp", b"");
    let dir = path.parent().expect("folder").to_owned();
    std::fs::create_dir_all(dir.join("fabrics")).expect("fabrics");
    std::fs::create_dir_all(dir.join("scenes")).expect("scenes");
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/../experiments/lace-curtain");
    for sub in ["fabrics", "scenes"] {
        for entry in std::fs::read_dir(format!("{src}/{sub}"))
            .expect("bundled")
            .flatten()
        {
            let to = dir.join(sub).join(entry.file_name());
            if !to.exists() {
                std::fs::copy(entry.path(), to).expect("copy");
            }
        }
    }
    std::fs::write(dir.join("experiment.toml"), data).expect("write");
    if let Ok(e) = lacelab_session::Experiment::load_dir(&dir) {
        assert!(!e.stimuli().is_empty());
        let _ = e.hash();
    }
});

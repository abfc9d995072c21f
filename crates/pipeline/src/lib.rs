//! lacelab-pipeline: what spans the stages of an experiment. The orchestration the `lacelab`
//! binary and the app call: the stages a researcher also runs one by one (the synthetic
//! measurement [`measure`], the BTDF / BRDF [`fit`] with its plots, the LUT bake [`lut`],
//! simulated observers [`observers`], the analysis of ratings [`analyze`] on the stimuli's
//! [`attributes`], the optic→motion [`model`]), baking an experiment's stimuli ([`bake`]), the
//! curtain catalogue ([`catalog`], under one light or several: [`catalog_light`]), the demo's own steps ([`demo`]), the trade-off measurements
//! of every stage's quality knob ([`tradeoff`]) and the planner that chooses settings from them
//! ([`plan`] on a report, [`planner`] on this machine's cached one); the static HTML pages that
//! show a run's results ([`html`], [`demo_page`], [`catalog_page`]); and writing outputs so that
//! a killed run never leaves a file that looks complete ([`write_atomic`]).
//!
//! Nothing here prints or draws progress: long runs report through a callback, results come
//! back as values, and the binary shows them.

pub mod analyze;
pub mod attributes;
pub mod bake;
pub mod catalog;
pub mod catalog_light;
pub mod catalog_page;
pub mod demo;
pub mod demo_page;
pub mod features;
pub mod fit;
mod fit_plot;
pub mod html;
pub mod lut;
pub mod measure;
pub mod model;
pub mod observers;
pub mod plan;
pub mod planner;
pub mod tradeoff;

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// A file that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Writes `bytes` to `path` through a temporary file in the same folder that is flushed to disk
/// and then renamed over `path`: a reader sees the old file or the whole new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| err(std::io::Error::other("no file name")))?;
    let tmp = dir.join(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_replaces_the_whole_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("test");
        let path = dir.path().join("index.html");
        std::fs::write(&path, "old and longer").expect("test");
        write_atomic(&path, b"new").expect("test");
        assert_eq!(std::fs::read_to_string(&path).expect("test"), "new");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .expect("test")
            .map(|e| e.expect("test").file_name())
            .collect();
        assert_eq!(names, ["index.html"]);
    }

    #[test]
    fn write_atomic_into_a_missing_folder_names_the_file() {
        let dir = tempfile::tempdir().expect("test");
        let path = dir.path().join("missing").join("index.html");
        let e = write_atomic(&path, b"x").expect_err("test");
        assert!(e.to_string().contains("index.html"), "{e}");
    }
}

//! What a bake writes about itself: each stimulus's `stimulus.json` ([`StimulusEntry`]) and the
//! set's `manifest.json` ([`Manifest`]), and reading an entry back from a finished folder.

use std::io::Write;
use std::path::Path;

use lacelab_render::RenderPath;
use serde::{Deserialize, Serialize};

use crate::error::io_err;
use crate::{BakeError, BakeSettings};

/// One stimulus as recorded in the manifest and in `DIR/<id>/stimulus.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StimulusEntry {
    pub id: String,
    pub content_key: String,
    pub fabric: String,
    pub bend_kes: Option<f64>,
    pub shear_kes: Option<f64>,
    pub seed: u64,
    pub frames: usize,
    pub frame_rate_hz: f64,
    pub width: u32,
    pub height: u32,
    /// The path that drew it ("realtime" or "accurate").
    pub path: RenderPath,
    /// The adapter that drew it (realtime), or "cpu".
    pub adapter: String,
    pub settings: BakeSettings,
}

/// The whole set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub lacelab_version: String,
    pub experiment: String,
    pub stimuli: Vec<StimulusEntry>,
}

pub(crate) fn read_entry(dir: &Path) -> Option<StimulusEntry> {
    let text = std::fs::read_to_string(dir.join("stimulus.json")).ok()?;
    let entry: StimulusEntry = serde_json::from_str(&text).ok()?;
    // Complete only if every frame and the preview are there.
    let complete = (0..entry.frames).all(|k| dir.join(format!("frame-{k:04}.png")).is_file())
        && dir.join("preview.png").is_file();
    complete.then_some(entry)
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), BakeError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| BakeError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut f = std::fs::File::create(path).map_err(io_err(path))?;
    f.write_all(text.as_bytes()).map_err(io_err(path))?;
    f.write_all(b"\n").map_err(io_err(path))?;
    f.sync_all().map_err(io_err(path))?;
    Ok(())
}

/// Writes the set's `manifest.json` under a temporary name and renames it into place.
pub(crate) fn write_manifest(out: &Path, manifest: &Manifest) -> Result<(), BakeError> {
    let manifest_path = out.join("manifest.json");
    let tmp = out.join(format!(".manifest.json.partial-{}", std::process::id()));
    write_json(&tmp, manifest)?;
    std::fs::rename(&tmp, &manifest_path).map_err(io_err(&manifest_path))?;
    Ok(())
}

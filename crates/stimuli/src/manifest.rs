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

/// How fast one run of the bake drew, per path and adapter: `DIR/speed.json` (for shard K of N
/// `DIR/speed-K-of-N.json`), written by a run that baked something. It is kept out of
/// `manifest.json` and `stimulus.json`, which depend only on the inputs (two bakes of the same
/// inputs, or N shards and one whole run, write the same bytes there).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BakeSpeed {
    pub lacelab_version: String,
    pub experiment: String,
    pub paths: Vec<PathSpeed>,
}

/// The stimuli one run baked on one path and adapter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathSpeed {
    pub path: RenderPath,
    /// The adapter (realtime), or "cpu".
    pub adapter: String,
    pub stimuli: usize,
    pub frames: usize,
    /// Cloth simulation, s, summed over the stimuli.
    pub simulate_s: f64,
    /// Drawing and writing the frames, preview and motion, s (renderer setup included).
    pub render_s: f64,
    /// frames / render_s.
    pub render_frames_per_s: f64,
    /// frames / (simulate_s + render_s).
    pub frames_per_s: f64,
}

impl PathSpeed {
    /// One record per path and adapter of `entries`, from their timings (entries without one,
    /// reused or taken from the cache, are left out).
    pub fn of(entries: &[StimulusEntry], timings: &[crate::StimulusTiming]) -> Vec<PathSpeed> {
        let mut out: Vec<PathSpeed> = Vec::new();
        for t in timings {
            let Some(e) = entries.iter().find(|e| e.id == t.id) else {
                continue;
            };
            let slot = match out
                .iter_mut()
                .position(|p| p.path == e.path && p.adapter == e.adapter)
            {
                Some(k) => k,
                None => {
                    out.push(PathSpeed {
                        path: e.path,
                        adapter: e.adapter.clone(),
                        stimuli: 0,
                        frames: 0,
                        simulate_s: 0.0,
                        render_s: 0.0,
                        render_frames_per_s: 0.0,
                        frames_per_s: 0.0,
                    });
                    out.len() - 1
                }
            };
            let p = &mut out[slot];
            p.stimuli += 1;
            p.frames += e.frames;
            p.simulate_s += t.simulate_s;
            p.render_s += t.render_s;
        }
        for p in &mut out {
            let per = |s: f64| if s > 0.0 { p.frames as f64 / s } else { 0.0 };
            p.render_frames_per_s = per(p.render_s);
            p.frames_per_s = per(p.simulate_s + p.render_s);
        }
        out
    }
}

/// Writes `speed` as `speed.json` (a whole bake) or `speed-K-of-N.json` (a shard) in `out`.
pub(crate) fn write_speed(
    out: &Path,
    shard: crate::Shard,
    speed: &BakeSpeed,
) -> Result<(), BakeError> {
    let name = if shard.count <= 1 {
        "speed.json".to_string()
    } else {
        format!("speed-{}-of-{}.json", shard.index + 1, shard.count)
    };
    let path = out.join(&name);
    let tmp = out.join(format!(".{name}.partial-{}", std::process::id()));
    write_json(&tmp, speed)?;
    std::fs::rename(&tmp, &path).map_err(io_err(&path))?;
    Ok(())
}

//! The check of a baked set before a session: complete and up to date.

use std::path::Path;

use lacelab_session::Experiment;

use crate::manifest::read_entry;
use crate::{Manifest, content_key};

/// Checks that `out` holds a complete, up-to-date bake of `experiment` (loaded from
/// `experiment_dir`): the manifest lists every stimulus, each stimulus folder is complete, and
/// each content key matches what the experiment, its scene files and the settings the stimulus
/// was baked with give now. Whatever settings the set was baked with are accepted (a quick bake
/// stays usable); a changed fabric, scene or stimulus makes it stale. The error says which
/// stimulus and why, in words for the person running the session.
pub fn check_baked(
    experiment: &Experiment,
    experiment_dir: &Path,
    out: &Path,
) -> Result<Manifest, String> {
    let manifest_path = out.join("manifest.json");
    let text = std::fs::read_to_string(&manifest_path).map_err(|e| {
        format!(
            "{}: {e} (the stimuli are not baked yet)",
            manifest_path.display()
        )
    })?;
    let manifest: Manifest = serde_json::from_str(&text)
        .map_err(|e| format!("{}: does not parse: {e}", manifest_path.display()))?;
    let mut scenes = std::collections::BTreeMap::new();
    for (index, stimulus) in experiment.stimuli().iter().enumerate() {
        let dir = out.join(&stimulus.id);
        let listed = manifest
            .stimuli
            .iter()
            .find(|e| e.id == stimulus.id)
            .ok_or_else(|| {
                format!(
                    "{}: stimulus {} is not baked",
                    manifest_path.display(),
                    stimulus.id
                )
            })?;
        let entry = read_entry(&dir).ok_or_else(|| {
            format!(
                "{}: stimulus {} is incomplete (frames or stimulus.json missing)",
                dir.display(),
                stimulus.id
            )
        })?;
        // The whole entry, not only its key: the app sizes and reads the frames by what the
        // manifest lists.
        if entry != *listed {
            return Err(format!(
                "{}: stimulus {} differs from the manifest (baked twice without finishing?)",
                dir.display(),
                stimulus.id
            ));
        }
        let scene_name = stimulus
            .scene
            .as_deref()
            .ok_or_else(|| format!("stimulus {} names no cloth scene", stimulus.id))?;
        if !scenes.contains_key(scene_name) {
            let path = experiment_dir.join(scene_name);
            let text =
                std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            scenes.insert(scene_name, text);
        }
        let key = content_key(
            experiment,
            index,
            &scenes[scene_name],
            &entry.settings,
            entry.path,
            &entry.adapter,
        );
        if key != entry.content_key {
            return Err(format!(
                "{}: stimulus {} is out of date (its fabric, mechanics, scene or the lacelab \
                 version changed since it was baked)",
                dir.display(),
                stimulus.id
            ));
        }
    }
    Ok(manifest)
}

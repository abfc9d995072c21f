//! Content keys: what a stimulus's pixels depend on, hashed.

use lacelab_render::RenderPath;
use lacelab_session::{Experiment, Fabric};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::BakeSettings;

/// The content key of stimulus `index` (see the crate doc for what it covers).
pub fn content_key(
    experiment: &Experiment,
    index: usize,
    scene_text: &str,
    settings: &BakeSettings,
    path: RenderPath,
    adapter: &str,
) -> String {
    let s = &experiment.stimuli()[index];
    let (bend, shear) = experiment.stimulus_kes(index);
    #[derive(Serialize)]
    struct Key<'a> {
        version: &'a str,
        scene: &'a str,
        fabric: Option<&'a Fabric>,
        bend: Option<f64>,
        shear: Option<f64>,
        seed: u64,
        settings: &'a BakeSettings,
        path: RenderPath,
        adapter: &'a str,
    }
    let key = Key {
        version: env!("CARGO_PKG_VERSION"),
        scene: scene_text,
        fabric: experiment.fabric(&s.fabric),
        bend,
        shear,
        seed: s.seed,
        settings,
        path,
        adapter: if path == RenderPath::Realtime {
            adapter
        } else {
            "cpu"
        },
    };
    let json = serde_json::to_vec(&key).unwrap_or_default();
    let digest = Sha256::digest(&json);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

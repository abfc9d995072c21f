//! Content keys: what a stimulus's pixels depend on, hashed.

use lacelab_render::{REALTIME_METHOD, RealtimeMethod, RenderPath};
use lacelab_session::{Experiment, Fabric};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::BakeSettings;

/// The content key of stimulus `index` (see the crate doc for what it covers); for the realtime
/// path it covers the path's method too ([`REALTIME_METHOD`]), so a change that changes its
/// frames re-bakes every realtime stimulus.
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
        /// The realtime path's method (its revision and shader); absent for the accurate path,
        /// whose keys are those of the bakes made before the realtime method was keyed.
        #[serde(skip_serializing_if = "Option::is_none")]
        realtime_method: Option<RealtimeMethod>,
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
        realtime_method: (path == RenderPath::Realtime).then_some(REALTIME_METHOD),
    };
    let json = serde_json::to_vec(&key).unwrap_or_default();
    let digest = Sha256::digest(&json);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The key as bakes wrote it before the realtime method was part of it.
    fn key_without_method(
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
        let json = Key {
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
        let digest = Sha256::digest(serde_json::to_vec(&json).expect("json"));
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn realtime_keys_change_with_the_method_and_accurate_keys_stay() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let scene = "[cloth]\nwidth_m = 1.0\n";
        let adapter = "llvmpipe (Vulkan)";
        // Settings as bakes wrote them before the fitted framing (the frontal preset).
        let settings = BakeSettings {
            camera: lacelab_render::CameraChoice::Frontal,
            ..BakeSettings::quick(&experiment)
        };
        for index in 0..experiment.stimuli().len() {
            let key = |path| content_key(&experiment, index, scene, &settings, path, adapter);
            let old =
                |path| key_without_method(&experiment, index, scene, &settings, path, adapter);
            // A bake made before the method was keyed is stale on the realtime path (its frames
            // came from the per-fragment tracing) and still current on the accurate path.
            assert_ne!(key(RenderPath::Realtime), old(RenderPath::Realtime));
            assert_eq!(key(RenderPath::Accurate), old(RenderPath::Accurate));
            // The fitted framing (the new default) is a different key: such bakes are redone.
            let fitted = BakeSettings::quick(&experiment);
            for path in [RenderPath::Realtime, RenderPath::Accurate] {
                assert_ne!(
                    content_key(&experiment, index, scene, &fitted, path, adapter),
                    key(path)
                );
            }
        }
    }
}

//! Content keys: what a stimulus's pixels depend on, hashed.

use lacelab_render::{ACCURATE_METHOD, REALTIME_METHOD, RealtimeMethod, RenderPath};
use lacelab_session::{Experiment, Fabric};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::BakeSettings;

/// The content key of stimulus `index` (see the crate doc for what it covers); it covers the
/// path's method too ([`REALTIME_METHOD`], [`ACCURATE_METHOD`]), so a change that changes a
/// path's frames re-bakes every stimulus it drew.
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
        /// The accurate path's method revision; absent for the realtime path.
        #[serde(skip_serializing_if = "Option::is_none")]
        accurate_method: Option<u32>,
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
        accurate_method: (path == RenderPath::Accurate).then_some(ACCURATE_METHOD),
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
    fn keys_change_with_each_paths_method() {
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
            // A bake made before the methods were keyed is stale on both paths: the realtime
            // frames came from the per-fragment tracing, the accurate ones had no curtain
            // shadow.
            assert_ne!(key(RenderPath::Realtime), old(RenderPath::Realtime));
            assert_ne!(key(RenderPath::Accurate), old(RenderPath::Accurate));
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

//! Content keys: what a stimulus's pixels depend on, hashed.

use lacelab_render::{ACCURATE_METHOD, REALTIME_METHOD, RealtimeMethod, RenderPath};
use lacelab_session::{Experiment, Fabric};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::BakeSettings;

/// The content key of stimulus `index` (see the crate doc for what it covers); it covers the
/// path's method too ([`REALTIME_METHOD`], [`ACCURATE_METHOD`]), so a change that changes a
/// path's frames re-bakes every stimulus it drew, and when the light is a sky image, that
/// image's bytes, so an image changed in place is re-baked.
pub fn content_key(
    experiment: &Experiment,
    index: usize,
    scene_text: &str,
    settings: &BakeSettings,
    path: RenderPath,
    adapter: &str,
) -> String {
    content_key_with(
        experiment,
        index,
        scene_text,
        settings,
        path,
        adapter,
        REALTIME_METHOD,
    )
}

/// SHA-256 of the sky image a light names (`None` for a preset, or a file that cannot be read,
/// which the bake then refuses when it loads the light).
fn light_image_digest(light: &str) -> Option<String> {
    if lacelab_render::LightPreset::from_name(light).is_some() {
        return None;
    }
    let bytes = std::fs::read(light).ok()?;
    Some(
        Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect(),
    )
}

fn content_key_with(
    experiment: &Experiment,
    index: usize,
    scene_text: &str,
    settings: &BakeSettings,
    path: RenderPath,
    adapter: &str,
    realtime: RealtimeMethod,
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
        /// The sky image's digest; absent for a preset light.
        #[serde(skip_serializing_if = "Option::is_none")]
        light_image: Option<String>,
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
        realtime_method: (path == RenderPath::Realtime).then_some(realtime),
        accurate_method: (path == RenderPath::Accurate).then_some(ACCURATE_METHOD),
        light_image: light_image_digest(&settings.light),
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

    #[test]
    fn realtime_keys_change_with_the_realtime_method() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let settings = BakeSettings::quick(&experiment);
        let key = |method| {
            content_key_with(
                &experiment,
                0,
                "",
                &settings,
                RenderPath::Realtime,
                "llvmpipe (Vulkan)",
                method,
            )
        };
        // The method before the sun's shadow map: its frames are stale.
        let earlier = RealtimeMethod {
            revision: REALTIME_METHOD.revision - 1,
            shader: include_str!("../../render/src/shaders/curtain.wgsl"),
        };
        assert_ne!(key(earlier), key(REALTIME_METHOD));
        assert_eq!(
            key(REALTIME_METHOD),
            content_key(
                &experiment,
                0,
                "",
                &settings,
                RenderPath::Realtime,
                "llvmpipe (Vulkan)"
            )
        );
        // And bakes without the map (shadow_map = 0) are keyed apart from those with it.
        let mut unshadowed = settings.clone();
        unshadowed.realtime.shadow_map = 0;
        assert_ne!(
            content_key(
                &experiment,
                0,
                "",
                &unshadowed,
                RenderPath::Realtime,
                "llvmpipe (Vulkan)"
            ),
            key(REALTIME_METHOD)
        );
    }

    #[test]
    fn a_sky_image_changed_in_place_changes_the_key() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let dir = tempfile::tempdir().expect("tempdir");
        let sky = dir.path().join("sky.png");
        let mut settings = BakeSettings::quick(&experiment);
        settings.light = sky.to_string_lossy().into_owned();
        let key = || content_key(&experiment, 0, "", &settings, RenderPath::Accurate, "cpu");
        image::RgbImage::from_pixel(8, 4, image::Rgb([120, 160, 220]))
            .save(&sky)
            .expect("png");
        let blue = key();
        assert_eq!(blue, key(), "the same image, the same key");
        image::RgbImage::from_pixel(8, 4, image::Rgb([220, 140, 90]))
            .save(&sky)
            .expect("png");
        assert_ne!(blue, key(), "the image changed under the same path");
    }
}

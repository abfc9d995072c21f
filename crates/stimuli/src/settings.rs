//! How to bake: [`BakeSettings`], with the standard and quick presets.

use lacelab_cloth::Preset;
use lacelab_render::{
    AccurateSettings, CameraChoice, Display, LightPreset, RealtimeSettings, RenderPath,
};
use lacelab_session::Experiment;
use serde::{Deserialize, Serialize};

/// How to bake.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BakeSettings {
    /// Cloth quality preset (by name in files).
    #[serde(with = "preset_name")]
    pub cloth_preset: Preset,
    /// Length of the loop, s (the experiment's `presentation.loop_s` unless overridden).
    pub loop_s: f64,
    pub width: u32,
    pub height: u32,
    /// Preferred path; realtime falls back to accurate where no adapter exists.
    pub path: RenderPath,
    /// A light preset name or an equirectangular image path.
    pub light: String,
    /// The framing: fitted to the scene's own animation, one camera for all its stimuli
    /// ([`crate::stimulus_camera`]; the default; a scene file's
    /// `[camera]` table replaces it), a named preset, or a custom camera.
    pub camera: CameraChoice,
    pub display: Display,
    /// Side of one lace-pattern tile on the fabric, m.
    pub pattern_tile_m: f64,
    pub realtime: RealtimeSettings,
    pub accurate: AccurateSettings,
    /// Widest side of the animated preview, pixels.
    pub preview_max_px: u32,
}

impl BakeSettings {
    /// Full quality: the experiment's loop at 640×480, standard cloth, realtime.
    pub fn standard(experiment: &Experiment) -> Self {
        Self {
            cloth_preset: Preset::Standard,
            loop_s: experiment.presentation().loop_s,
            width: 640,
            height: 480,
            path: RenderPath::Realtime,
            light: LightPreset::WindowNoon.name().into(),
            camera: CameraChoice::Fit,
            display: Display::default(),
            pattern_tile_m: 0.06,
            realtime: RealtimeSettings::default(),
            accurate: AccurateSettings::default(),
            preview_max_px: 320,
        }
    }

    /// Seconds, for tests and the demo: draft cloth, a 1 s loop, 160×120, light sampling.
    pub fn quick(experiment: &Experiment) -> Self {
        Self {
            cloth_preset: Preset::Draft,
            loop_s: 1.0_f64.min(experiment.presentation().loop_s),
            width: 160,
            height: 120,
            accurate: AccurateSettings {
                samples_per_axis: 1,
                lobe_samples: 2,
                max_layers: 3,
                seed: 1,
            },
            realtime: RealtimeSettings {
                lut_size: 64,
                msaa: 4,
                prefilter: lacelab_render::PrefilterSettings {
                    broad_face: 16,
                    narrow_face: 32,
                    samples: 64,
                },
                shadow_map: 128,
            },
            ..Self::standard(experiment)
        }
    }
}

/// The cloth preset as its name ("draft", "standard", "reference").
pub(crate) mod preset_name {
    use lacelab_cloth::Preset;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Preset, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(p.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Preset, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

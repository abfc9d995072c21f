//! The renderer's knobs measured on one frame: cost against the difference from a reference.

use std::time::Instant;

use lacelab_cloth::{Preset, Scene};
use lacelab_render::{
    AccurateSettings, CameraPreset, CurtainMesh, Display, FabricSize, GpuContext, LightPreset,
    Lighting, LinearImage, RealtimeRenderer, RealtimeSettings, SceneSetup, render_accurate,
};
use lacelab_session::Experiment;
use serde::{Deserialize, Serialize};

use crate::{BakeError, fabric_look, room_of, simulate};

/// One accurate-path setting against the reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccurateRow {
    pub samples_per_axis: u32,
    pub lobe_samples: u32,
    pub seconds_per_frame: f64,
    pub difference: lacelab_render::ImageDifference,
}

/// One realtime-path setting against the accurate reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealtimeRow {
    pub lut_size: usize,
    pub msaa: u32,
    pub seconds_per_frame: f64,
    pub setup_s: f64,
    pub lut_bytes: usize,
    pub difference: lacelab_render::ImageDifference,
}

/// The renderer's knobs measured on one frame of the bundled curtain (middle fabric,
/// window-noon): cost against the difference from a high-sample accurate reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderTradeoff {
    pub width: u32,
    pub height: u32,
    /// The reference: accurate path at this many samples per axis and lobe samples.
    pub reference_samples: (u32, u32),
    pub reference_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
    pub accurate: Vec<AccurateRow>,
    pub realtime: Vec<RealtimeRow>,
    /// Seconds per 1280×720 frame: realtime (when an adapter exists) and accurate at 1×1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hd_realtime_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hd_accurate_s: Option<f64>,
    /// Error map of the default realtime setting against the reference (8-bit RGBA).
    #[serde(skip)]
    pub error_map: Vec<u8>,
}

/// Measures the renderer's knobs (see [`RenderTradeoff`]); `quick` uses a smaller frame and
/// fewer settings.
pub fn render_tradeoff(
    experiment: &Experiment,
    scene: &Scene,
    quick: bool,
    gpu: Option<&GpuContext>,
) -> Result<RenderTradeoff, BakeError> {
    let fabric = experiment
        .fabric("middle")
        .or_else(|| experiment.fabrics().values().next())
        .ok_or_else(|| BakeError::Stimulus {
            stimulus: "tradeoff".into(),
            reason: "the experiment has no fabric".into(),
        })?;
    let cache = simulate(scene, Preset::Draft, if quick { 0.3 } else { 1.0 })?;
    let size = FabricSize {
        width_m: scene.width_m,
        length_m: scene.length_m,
    };
    let last = cache.frames.len() - 1;
    let mesh = CurtainMesh::from_cache_frame(&cache.header, &cache.frames[last], size);
    let (width, height) = if quick { (96, 72) } else { (320, 240) };
    let setup = SceneSetup {
        lighting: Lighting::preset(LightPreset::WindowNoon, room_of(scene)),
        camera: CameraPreset::Frontal.camera(scene.top_m, scene.length_m),
        look: fabric_look(fabric, 0.06)?,
        width,
        height,
        display: Display::default(),
    };
    let reference_samples = if quick { (4, 8) } else { (8, 16) };
    let t = Instant::now();
    let reference = render_accurate(
        &setup,
        &mesh,
        &AccurateSettings {
            samples_per_axis: reference_samples.0,
            lobe_samples: reference_samples.1,
            max_layers: 4,
            seed: 99,
        },
        0,
    );
    let reference_s = t.elapsed().as_secs_f64();
    let mut accurate = Vec::new();
    let grid: &[(u32, u32)] = if quick {
        &[(1, 1), (2, 2)]
    } else {
        &[(1, 1), (2, 2), (3, 4), (4, 8)]
    };
    for &(s, l) in grid {
        let t = Instant::now();
        let img = render_accurate(
            &setup,
            &mesh,
            &AccurateSettings {
                samples_per_axis: s,
                lobe_samples: l,
                max_layers: 4,
                seed: 1,
            },
            0,
        );
        let seconds_per_frame = t.elapsed().as_secs_f64();
        accurate.push(AccurateRow {
            samples_per_axis: s,
            lobe_samples: l,
            seconds_per_frame,
            difference: lacelab_render::compare_images(&img, &reference, &setup.display).0,
        });
    }
    let mut realtime = Vec::new();
    let mut error_map = Vec::new();
    if let Some(ctx) = gpu {
        let sizes: &[(usize, u32)] = if quick {
            &[(32, 4), (128, 4)]
        } else {
            &[(32, 4), (64, 4), (128, 4), (256, 4), (512, 4), (128, 1)]
        };
        for &(lut_size, msaa) in sizes {
            let settings = RealtimeSettings {
                lut_size,
                msaa,
                ..RealtimeSettings::default()
            };
            let mut r = RealtimeRenderer::new(ctx, &setup, &settings)?;
            r.render(ctx, &mesh)?; // warm-up: pipeline compilation happens on first use
            let n = 3;
            let t = Instant::now();
            let mut img = None;
            for _ in 0..n {
                img = Some(r.render(ctx, &mesh)?);
            }
            let seconds_per_frame = t.elapsed().as_secs_f64() / f64::from(n);
            let img = img.unwrap_or_else(|| LinearImage::new(width, height));
            let (difference, map) =
                lacelab_render::compare_images(&img, &reference, &setup.display);
            if lut_size == 128 && msaa == 4 {
                error_map = map;
            }
            realtime.push(RealtimeRow {
                lut_size,
                msaa,
                seconds_per_frame,
                setup_s: r.setup_s,
                lut_bytes: r.lut_bytes,
                difference,
            });
        }
    }
    let (mut hd_realtime_s, mut hd_accurate_s) = (None, None);
    if !quick {
        let hd = SceneSetup {
            width: 1280,
            height: 720,
            ..setup.clone()
        };
        if let Some(ctx) = gpu {
            let mut r = RealtimeRenderer::new(ctx, &hd, &RealtimeSettings::default())?;
            r.render(ctx, &mesh)?;
            let t = Instant::now();
            r.render(ctx, &mesh)?;
            hd_realtime_s = Some(t.elapsed().as_secs_f64());
        }
        let t = Instant::now();
        render_accurate(
            &hd,
            &mesh,
            &AccurateSettings {
                samples_per_axis: 1,
                lobe_samples: 1,
                max_layers: 4,
                seed: 1,
            },
            0,
        );
        hd_accurate_s = Some(t.elapsed().as_secs_f64());
    }
    Ok(RenderTradeoff {
        width,
        height,
        reference_samples,
        reference_s,
        adapter: gpu.map(|g| g.adapter.clone()),
        accurate,
        realtime,
        hd_realtime_s,
        hd_accurate_s,
        error_map,
    })
}

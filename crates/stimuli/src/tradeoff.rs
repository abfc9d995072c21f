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
    /// Texels per side of the sun's shadow map (0: no shadow).
    #[serde(default)]
    pub shadow_map: u32,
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
    /// The accurate path at the bake's own settings, tiled over one thread and over all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tiled: Option<TiledAccurate>,
    /// Error map of the default realtime setting against the reference (8-bit RGBA).
    #[serde(skip)]
    pub error_map: Vec<u8>,
}

/// Seconds per frame of the accurate path at the bake's settings (the README's: 640×480, 3×3
/// supersamples, 4 lobe samples) with its 16×16 tiles on one thread and on every core, beside
/// the realtime path's at the same size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TiledAccurate {
    pub width: u32,
    pub height: u32,
    pub samples_per_axis: u32,
    pub lobe_samples: u32,
    pub one_thread_s: f64,
    pub threads: usize,
    pub all_threads_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime_s: Option<f64>,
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
        let shadow = RealtimeSettings::default().shadow_map;
        let sizes: &[(usize, u32, u32)] = if quick {
            &[(32, 4, shadow), (128, 4, shadow)]
        } else {
            &[
                (32, 4, shadow),
                (64, 4, shadow),
                (128, 4, shadow),
                (256, 4, shadow),
                (512, 4, shadow),
                (128, 1, shadow),
                (128, 4, 0),
                (128, 4, 256),
                (128, 4, 1024),
                (128, 4, 2048),
            ]
        };
        for &(lut_size, msaa, shadow_map) in sizes {
            let settings = RealtimeSettings {
                lut_size,
                msaa,
                shadow_map,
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
            if settings == RealtimeSettings::default() {
                error_map = map;
            }
            realtime.push(RealtimeRow {
                lut_size,
                msaa,
                shadow_map,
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
    let tiled = if quick {
        None
    } else {
        Some(tiled_accurate(&setup, &mesh, gpu)?)
    };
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
        tiled,
        error_map,
    })
}

/// See [`TiledAccurate`].
fn tiled_accurate(
    setup: &SceneSetup,
    mesh: &CurtainMesh,
    gpu: Option<&GpuContext>,
) -> Result<TiledAccurate, BakeError> {
    let setup = SceneSetup {
        width: 640,
        height: 480,
        ..setup.clone()
    };
    let settings = AccurateSettings::default();
    let pool = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| BakeError::Stimulus {
                stimulus: "tradeoff".into(),
                reason: format!("a pool of {threads} threads: {e}"),
            })
    };
    let time = |threads: usize| -> Result<f64, BakeError> {
        let pool = pool(threads)?;
        let t = Instant::now();
        pool.install(|| render_accurate(&setup, mesh, &settings, 0));
        Ok(t.elapsed().as_secs_f64())
    };
    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    let one_thread_s = time(1)?;
    let all_threads_s = time(threads)?;
    let realtime_s = match gpu {
        Some(ctx) => {
            let mut r = RealtimeRenderer::new(ctx, &setup, &RealtimeSettings::default())?;
            r.render(ctx, mesh)?;
            let t = Instant::now();
            r.render(ctx, mesh)?;
            Some(t.elapsed().as_secs_f64())
        }
        None => None,
    };
    Ok(TiledAccurate {
        width: setup.width,
        height: setup.height,
        samples_per_axis: settings.samples_per_axis,
        lobe_samples: settings.lobe_samples,
        one_thread_s,
        threads,
        all_threads_s,
        realtime_s,
    })
}

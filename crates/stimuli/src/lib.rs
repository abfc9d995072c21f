//! lacelab-stimuli: an experiment's stimuli, simulated and rendered into a baked stimulus set.
//!
//! [`bake`] takes an [`Experiment`] and [`BakeSettings`] and writes, per stimulus,
//! `DIR/<id>/frame-NNNN.png`, `DIR/<id>/preview.png` (an animated PNG), `DIR/<id>/motion.anim`
//! (the cloth cache the frames were drawn from) and `DIR/<id>/stimulus.json`, and
//! `DIR/manifest.json` for the whole set. Each stimulus has a [`content_key`]: SHA-256 over
//! everything that changes its pixels (scene file, fabric, mechanics, seed, cloth preset, loop,
//! render path and settings, adapter for the realtime path, lacelab version). An unchanged
//! stimulus is reused, a changed one is redone alone. A stimulus is written under a temporary
//! name and renamed when complete, so a killed bake never leaves one that looks finished.
//!
//! [`stimulus_scene`] is the one place where a stimulus's mechanics override its cloth scene
//! (bend with the fabric's warp/weft ratio kept, shear, the fabric's weight, the seed).
//!
//! [`read_frame`] reads one frame back (the app's decode), refusing one larger than its entry
//! states before decoding it.
//!
//! Nothing here prints: progress goes to a callback.

mod frame;

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use frame::{decode_frame, read_frame};
use lacelab_btdf::WovenModel;
use lacelab_cloth::{
    AnimationCache, BEND_KES_TO_NM, CacheFrame, CacheHeader, CacheWriter, Preset,
    SHEAR_KES_TO_N_M_RAD, Scene, step, vertex_normals,
};
use lacelab_render::{
    AccurateSettings, CameraPreset, CurtainMesh, Display, FabricLook, FabricSize, GpuContext,
    LacePattern, LightPreset, Lighting, LinearImage, Motif, RealtimeRenderer, RealtimeSettings,
    RenderPath, Room, SceneSetup, render_accurate, write_png,
};
use lacelab_session::{Experiment, Fabric};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// What can go wrong while baking.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    #[error("stimulus {stimulus}: {reason}")]
    Stimulus { stimulus: String, reason: String },
    #[error(transparent)]
    Scene(#[from] lacelab_cloth::SceneError),
    #[error(transparent)]
    Render(#[from] lacelab_render::RenderError),
    #[error("{}: {reason}", file.display())]
    Io { file: PathBuf, reason: String },
}

fn io_err(file: &Path) -> impl FnOnce(std::io::Error) -> BakeError + '_ {
    move |e| BakeError::Io {
        file: file.to_path_buf(),
        reason: e.to_string(),
    }
}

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
    pub camera: CameraPreset,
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
            camera: CameraPreset::Frontal,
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
            },
            ..Self::standard(experiment)
        }
    }
}

/// A stimulus's cloth scene: `base` with the stimulus's bend (the fabric's warp/weft ratio
/// kept), shear, its fabric's areal density and its seed.
pub fn stimulus_scene(
    experiment: &Experiment,
    index: usize,
    base: &Scene,
) -> Result<Scene, BakeError> {
    let stimulus = &experiment.stimuli()[index];
    let fail = |reason: String| BakeError::Stimulus {
        stimulus: stimulus.id.clone(),
        reason,
    };
    let fabric = experiment.fabric(&stimulus.fabric).ok_or_else(|| {
        fail(format!(
            "names fabric {:?}, which the experiment lacks",
            stimulus.fabric
        ))
    })?;
    let (bend, shear) = experiment.stimulus_kes(index);
    let bend = bend.ok_or_else(|| fail("bend from the optic→motion model: predict it first (lacelab model predict) and give the value".into()))?;
    let shear = shear.ok_or_else(|| {
        fail("shear from the optic→motion model: predict it first and give the value".into())
    })?;
    let kes = &fabric.kes;
    let mean_bend = 0.5 * (kes.bend_warp + kes.bend_weft);
    let mut scene = base.clone();
    scene.material.bend_along_nm = bend * kes.bend_warp / mean_bend * BEND_KES_TO_NM;
    scene.material.bend_across_nm = bend * kes.bend_weft / mean_bend * BEND_KES_TO_NM;
    scene.material.shear_n_m = shear * SHEAR_KES_TO_N_M_RAD;
    scene.material.areal_density_kg_m2 = kes.areal_density_kg_m2();
    scene.seed = stimulus.seed;
    Ok(scene)
}

/// The renderer's room from a cloth scene: its wall and floor planes and the wind's window.
pub fn room_of(scene: &Scene) -> Room {
    let mut room = Room::bundled();
    if let Some(z) = scene.wall_z_m {
        room.wall_z_m = z;
    }
    if let Some(y) = scene.floor_y_m {
        room.floor_y_m = y;
    }
    if let Some(w) = scene.wind.as_ref().and_then(|w| w.window) {
        room.window_x_m = [w.x_min_m, w.x_max_m];
        room.window_y_m = [w.y_min_m, w.y_max_m];
    }
    room
}

/// A fabric's look for the renderer: its optics and a procedural pattern with its openness.
pub fn fabric_look(
    fabric: &Fabric,
    tile_m: f64,
) -> Result<FabricLook, lacelab_render::RenderError> {
    let pattern = LacePattern::procedural(
        Motif::for_pattern_name(&fabric.lace.pattern),
        fabric.lace.openness,
        tile_m,
    )?;
    FabricLook::new(
        WovenModel::baseline(fabric.optics.btdf),
        fabric.optics.brdf,
        pattern,
    )
}

/// Simulates `scene` at `preset` for `loop_s` and returns the cache in memory.
pub fn simulate(scene: &Scene, preset: Preset, loop_s: f64) -> Result<AnimationCache, BakeError> {
    let mut built = scene.build(preset)?;
    let frame_dt_s = 1.0 / scene.frame_rate_hz;
    let n_frames = ((loop_s * scene.frame_rate_hz).round() as usize).max(1);
    let model = &built.params.model;
    let header = CacheHeader {
        n_across: built.resolution.n_across as u32,
        n_along: built.resolution.n_along as u32,
        frame_dt_s,
        triangles: model.triangles.clone(),
    };
    let to32 = |v: &glam::DVec3| [v.x as f32, v.y as f32, v.z as f32];
    let mut frames = Vec::with_capacity(n_frames);
    for _ in 0..n_frames {
        step(&mut built.state, &built.params, frame_dt_s);
        let normals = vertex_normals(&built.state.positions, &built.params.model.triangles);
        frames.push(CacheFrame {
            time_s: built.state.time_s,
            positions: built.state.positions.iter().map(to32).collect(),
            normals: normals.iter().map(to32).collect(),
        });
    }
    Ok(AnimationCache { header, frames })
}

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

/// Wall time of one stimulus baked in this run, s. Kept out of the written files, which depend
/// only on the inputs, so that two bakes of the same inputs (or N shards and one whole run)
/// write the same bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct StimulusTiming {
    pub id: String,
    pub simulate_s: f64,
    pub render_s: f64,
}

/// One of `count` parts of a stimulus set, for baking on several machines at once: a stimulus
/// belongs to shard `index` (0-based) when the first 64 bits of its content key, modulo
/// `count`, equal `index`. The assignment depends on nothing but the content key, so every
/// machine agrees on it without talking to the others, and a stimulus keeps its shard until
/// its content changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole set (one shard).
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` (1 ≤ K ≤ N, K 1-based as in a job array's task number).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("shard {text:?}: expected K/N with 1 ≤ K ≤ N, e.g. 2/8");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: u32 = k.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || n == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard {
            index: k - 1,
            count: n,
        })
    }

    /// Whether the stimulus with this content key (hex SHA-256) is this shard's.
    pub fn owns(&self, content_key: &str) -> bool {
        if self.count <= 1 {
            return true;
        }
        let head = content_key.get(..16).unwrap_or(content_key);
        let value = u64::from_str_radix(head, 16).unwrap_or(0);
        value % u64::from(self.count) == u64::from(self.index)
    }
}

/// Which part of a set a bake makes and where it may take finished stimuli from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BakeScope<'a> {
    pub shard: Shard,
    /// Shared cache of finished stimuli by content key (`CACHE/<key>/`).
    pub cache: Option<&'a Path>,
}

impl BakeScope<'_> {
    /// The whole set, no cache.
    pub const WHOLE: BakeScope<'static> = BakeScope {
        shard: Shard::ALL,
        cache: None,
    };
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index + 1, self.count)
    }
}

/// The whole set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub lacelab_version: String,
    pub experiment: String,
    pub stimuli: Vec<StimulusEntry>,
}

/// What [`bake`] did with each stimulus.
#[derive(Debug, Clone, PartialEq)]
pub struct BakeOutcome {
    pub manifest: Manifest,
    /// Ids reused unchanged.
    pub reused: Vec<String>,
    /// Ids (re)made.
    pub baked: Vec<String>,
    /// Ids copied from the shared cache (baked before, by this or another experiment or shard).
    pub from_cache: Vec<String>,
    /// Ids left to the other shards (empty for a whole bake).
    pub other_shards: Vec<String>,
    /// How long each stimulus baked in this run took.
    pub timings: Vec<StimulusTiming>,
    /// Why the realtime path was not used, when it was asked for and not available.
    pub fallback: Option<String>,
}

/// Progress reports.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// Starting stimulus `index` of `total` with `frames` frames (reused ones are skipped).
    Stimulus {
        id: String,
        index: usize,
        total: usize,
        frames: usize,
    },
    /// One more frame of the current stimulus rendered.
    Frame,
    Reused {
        id: String,
    },
    /// A stimulus copied from the shared cache.
    FromCache {
        id: String,
    },
}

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

/// Writes an animated PNG of the frames (downscaled by a box filter to at most `max_px` wide).
pub fn write_preview(
    path: &Path,
    frames: &[Vec<u8>],
    width: u32,
    height: u32,
    fps: f64,
    max_px: u32,
) -> Result<(), BakeError> {
    let factor = width.div_ceil(max_px.max(1)).max(1);
    let (pw, ph) = ((width / factor).max(1), (height / factor).max(1));
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let png_err = |e: png::EncodingError| BakeError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    };
    let mut encoder = png::Encoder::new(BufWriter::new(file), pw, ph);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder
        .set_animated(frames.len() as u32, 0)
        .map_err(png_err)?;
    let delay_ms = (1000.0 / fps).round().clamp(1.0, 65535.0) as u16;
    encoder.set_frame_delay(delay_ms, 1000).map_err(png_err)?;
    let mut writer = encoder.write_header().map_err(png_err)?;
    for rgba in frames {
        let mut small = Vec::with_capacity((pw * ph * 4) as usize);
        for y in 0..ph {
            for x in 0..pw {
                let mut sum = [0u32; 4];
                for dy in 0..factor {
                    for dx in 0..factor {
                        let k = (((y * factor + dy) * width + x * factor + dx) * 4) as usize;
                        for c in 0..4 {
                            sum[c] += u32::from(rgba[k + c]);
                        }
                    }
                }
                let n = factor * factor;
                small.extend(sum.map(|s| ((s + n / 2) / n) as u8));
            }
        }
        writer.write_image_data(&small).map_err(png_err)?;
    }
    writer.finish().map_err(png_err)?;
    Ok(())
}

fn read_entry(dir: &Path) -> Option<StimulusEntry> {
    let text = std::fs::read_to_string(dir.join("stimulus.json")).ok()?;
    let entry: StimulusEntry = serde_json::from_str(&text).ok()?;
    // Complete only if every frame and the preview are there.
    let complete = (0..entry.frames).all(|k| dir.join(format!("frame-{k:04}.png")).is_file())
        && dir.join("preview.png").is_file();
    complete.then_some(entry)
}

/// Bakes every stimulus of `experiment` (loaded from `experiment_dir`) into `out`.
/// `gpu`: the adapter for the realtime path (`None`: the accurate path, said in the outcome).
pub fn bake(
    experiment: &Experiment,
    experiment_dir: &Path,
    out: &Path,
    settings: &BakeSettings,
    gpu: Option<&GpuContext>,
    progress: &mut dyn FnMut(Progress),
) -> Result<BakeOutcome, BakeError> {
    bake_shard(
        experiment,
        experiment_dir,
        out,
        settings,
        gpu,
        BakeScope::WHOLE,
        progress,
    )
}

/// Bakes the stimuli of one [`Shard`] (`scope.shard`) into `out`, which the shards may share (each writes only
/// its own stimulus folders). A shard of several writes no manifest: a whole [`bake`] of the
/// same inputs afterwards finds every stimulus complete, reuses them all and writes it, so N
/// shards and that last step give the same files as one whole bake.
pub fn bake_shard(
    experiment: &Experiment,
    experiment_dir: &Path,
    out: &Path,
    settings: &BakeSettings,
    gpu: Option<&GpuContext>,
    scope: BakeScope<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<BakeOutcome, BakeError> {
    let BakeScope {
        shard,
        cache: cache_dir,
    } = scope;
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let (path, fallback) = match (settings.path, gpu) {
        (RenderPath::Realtime, None) => (
            RenderPath::Accurate,
            Some("no GPU adapter found: rendered on the CPU (accurate path) instead".to_string()),
        ),
        (p, _) => (p, None),
    };
    // The accurate path does not depend on the adapter: its key names the CPU either way.
    let adapter = match (path, gpu) {
        (RenderPath::Realtime, Some(g)) => g.adapter.clone(),
        _ => "cpu".to_string(),
    };
    let total = experiment.stimuli().len();
    let mut entries = Vec::with_capacity(total);
    let (mut reused, mut baked, mut other_shards) = (Vec::new(), Vec::new(), Vec::new());
    let (mut timings, mut from_cache) = (Vec::new(), Vec::new());
    if let Some(dir) = cache_dir {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    for (index, stimulus) in experiment.stimuli().iter().enumerate() {
        let fail = |reason: String| BakeError::Stimulus {
            stimulus: stimulus.id.clone(),
            reason,
        };
        let scene_name = stimulus.scene.as_deref().ok_or_else(|| {
            fail("names no cloth scene (`scene = ...` in experiment.toml)".into())
        })?;
        let scene_path = experiment_dir.join(scene_name);
        let scene_text = std::fs::read_to_string(&scene_path).map_err(io_err(&scene_path))?;
        let key = content_key(experiment, index, &scene_text, settings, path, &adapter);
        if !shard.owns(&key) {
            other_shards.push(stimulus.id.clone());
            continue;
        }
        let final_dir = out.join(&stimulus.id);
        if let Some(entry) = read_entry(&final_dir)
            && entry.content_key == key
        {
            progress(Progress::Reused {
                id: stimulus.id.clone(),
            });
            reused.push(stimulus.id.clone());
            entries.push(entry);
            continue;
        }
        if let Some(dir) = cache_dir
            && let Some(entry) = copy_from_cache(dir, &key, &stimulus.id, out, &final_dir)?
        {
            progress(Progress::FromCache {
                id: stimulus.id.clone(),
            });
            from_cache.push(stimulus.id.clone());
            entries.push(entry);
            continue;
        }
        let base = Scene::from_toml_str(&scene_text, &scene_path.display().to_string())?;
        let scene = stimulus_scene(experiment, index, &base)?;
        let fabric = experiment.fabric(&stimulus.fabric).ok_or_else(|| {
            fail(format!(
                "names fabric {:?}, which the experiment lacks",
                stimulus.fabric
            ))
        })?;
        let t0 = Instant::now();
        let cache = simulate(&scene, settings.cloth_preset, settings.loop_s)?;
        let simulate_s = t0.elapsed().as_secs_f64();
        progress(Progress::Stimulus {
            id: stimulus.id.clone(),
            index,
            total,
            frames: cache.frames.len(),
        });

        let room = room_of(&scene);
        let setup = SceneSetup {
            lighting: Lighting::from_arg(&settings.light, room)?,
            camera: settings.camera.camera(scene.top_m, scene.length_m),
            look: fabric_look(fabric, settings.pattern_tile_m)?,
            width: settings.width,
            height: settings.height,
            display: settings.display,
        };
        let size = FabricSize {
            width_m: scene.width_m,
            length_m: scene.length_m,
        };
        let tmp = out.join(format!(".{}.partial-{}", stimulus.id, std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        let t1 = Instant::now();
        let mut realtime = match (path, gpu) {
            (RenderPath::Realtime, Some(ctx)) => {
                Some(RealtimeRenderer::new(ctx, &setup, &settings.realtime)?)
            }
            _ => None,
        };
        let mut rgba_frames = Vec::with_capacity(cache.frames.len());
        for (k, frame) in cache.frames.iter().enumerate() {
            let mesh = CurtainMesh::from_cache_frame(&cache.header, frame, size);
            let image: LinearImage = match (&mut realtime, gpu) {
                (Some(r), Some(ctx)) => r.render(ctx, &mesh)?,
                _ => render_accurate(&setup, &mesh, &settings.accurate, k as u64),
            };
            let rgba = image.to_rgba8(&setup.display);
            write_png(
                &tmp.join(format!("frame-{k:04}.png")),
                settings.width,
                settings.height,
                &rgba,
            )?;
            rgba_frames.push(rgba);
            progress(Progress::Frame);
        }
        let fps = 1.0 / cache.header.frame_dt_s;
        write_preview(
            &tmp.join("preview.png"),
            &rgba_frames,
            settings.width,
            settings.height,
            fps,
            settings.preview_max_px,
        )?;
        let anim = tmp.join("motion.anim");
        {
            let file = std::fs::File::create(&anim).map_err(io_err(&anim))?;
            let mut w = CacheWriter::new(BufWriter::new(file), &cache.header).map_err(|e| {
                BakeError::Io {
                    file: anim.clone(),
                    reason: e.to_string(),
                }
            })?;
            for f in &cache.frames {
                let to64 = |v: &[f32; 3]| {
                    glam::DVec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
                };
                let p: Vec<_> = f.positions.iter().map(to64).collect();
                let n: Vec<_> = f.normals.iter().map(to64).collect();
                w.write_frame(f.time_s, &p, &n).map_err(|e| BakeError::Io {
                    file: anim.clone(),
                    reason: e.to_string(),
                })?;
            }
            w.finish().map_err(|e| BakeError::Io {
                file: anim.clone(),
                reason: e.to_string(),
            })?;
        }
        let (bend_kes, shear_kes) = experiment.stimulus_kes(index);
        let entry = StimulusEntry {
            id: stimulus.id.clone(),
            content_key: key,
            fabric: stimulus.fabric.clone(),
            bend_kes,
            shear_kes,
            seed: stimulus.seed,
            frames: cache.frames.len(),
            frame_rate_hz: fps,
            width: settings.width,
            height: settings.height,
            path,
            adapter: if path == RenderPath::Realtime {
                adapter.clone()
            } else {
                "cpu".into()
            },
            settings: settings.clone(),
        };
        timings.push(StimulusTiming {
            id: stimulus.id.clone(),
            simulate_s,
            render_s: t1.elapsed().as_secs_f64(),
        });
        write_json(&tmp.join("stimulus.json"), &entry)?;
        if final_dir.exists() {
            std::fs::remove_dir_all(&final_dir).map_err(io_err(&final_dir))?;
        }
        std::fs::rename(&tmp, &final_dir).map_err(io_err(&final_dir))?;
        if let Some(dir) = cache_dir {
            store_in_cache(dir, &entry.content_key, &final_dir)?;
        }
        baked.push(stimulus.id.clone());
        entries.push(entry);
    }
    let manifest = Manifest {
        lacelab_version: env!("CARGO_PKG_VERSION").into(),
        experiment: experiment.id().into(),
        stimuli: entries,
    };
    if shard.count <= 1 {
        let manifest_path = out.join("manifest.json");
        let tmp = out.join(format!(".manifest.json.partial-{}", std::process::id()));
        write_json(&tmp, &manifest)?;
        std::fs::rename(&tmp, &manifest_path).map_err(io_err(&manifest_path))?;
    }
    Ok(BakeOutcome {
        manifest,
        reused,
        baked,
        from_cache,
        other_shards,
        timings,
        fallback,
    })
}

/// The cloth preset as its name ("draft", "standard", "reference").
mod preset_name {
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

/// Copies every file of `from` into the new folder `to`.
fn copy_dir(from: &Path, to: &Path) -> Result<(), BakeError> {
    std::fs::create_dir_all(to).map_err(io_err(to))?;
    for item in std::fs::read_dir(from).map_err(io_err(from))? {
        let item = item.map_err(io_err(from))?;
        let target = to.join(item.file_name());
        std::fs::copy(item.path(), &target).map_err(io_err(&target))?;
    }
    Ok(())
}

/// The shared cache holds finished stimulus folders by content key (`CACHE/<key>/`). A hit is
/// copied into `final_dir` under a temporary name (its `stimulus.json` naming this stimulus's
/// id, exactly as a fresh bake writes it) and renamed; returns its entry, or `None` on a miss.
fn copy_from_cache(
    cache: &Path,
    key: &str,
    id: &str,
    out: &Path,
    final_dir: &Path,
) -> Result<Option<StimulusEntry>, BakeError> {
    let source = cache.join(key);
    let Some(mut entry) = read_entry(&source).filter(|e| e.content_key == key) else {
        return Ok(None);
    };
    entry.id = id.to_owned();
    let tmp = out.join(format!(".{id}.partial-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    copy_dir(&source, &tmp)?;
    write_json(&tmp.join("stimulus.json"), &entry)?;
    if final_dir.exists() {
        std::fs::remove_dir_all(final_dir).map_err(io_err(final_dir))?;
    }
    std::fs::rename(&tmp, final_dir).map_err(io_err(final_dir))?;
    Ok(Some(entry))
}

/// Puts a finished stimulus folder into the cache under its key, through a temporary name. When
/// another shard stored the same key first, its copy stays (the contents are the same).
fn store_in_cache(cache: &Path, key: &str, finished: &Path) -> Result<(), BakeError> {
    let target = cache.join(key);
    if read_entry(&target).is_some_and(|e| e.content_key == key) {
        return Ok(());
    }
    let tmp = cache.join(format!(
        ".{key}.partial-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    ));
    copy_dir(finished, &tmp)?;
    if target.exists() {
        // An incomplete folder left by a killed run: replace it.
        let _ = std::fs::remove_dir_all(&target);
    }
    if std::fs::rename(&tmp, &target).is_err() {
        // Another process renamed its copy into place in between: keep that one.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(())
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), BakeError> {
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

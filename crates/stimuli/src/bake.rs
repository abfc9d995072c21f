//! The bake: every stimulus of an experiment (or of one shard) simulated, rendered and written.

use std::io::BufWriter;
use std::path::Path;
use std::time::Instant;

use lacelab_cloth::{AnimationCache, CacheWriter, Scene};
use lacelab_render::{
    Camera, CurtainMesh, FabricSize, GpuContext, Lighting, RealtimeRenderer, RenderPath,
    SceneSetup, camera_from_scene, render_accurate, write_png,
};
use lacelab_session::Experiment;

use crate::cache::{copy_from_cache, store_in_cache};
use crate::error::io_err;
use crate::manifest::{BakeSpeed, PathSpeed, read_entry, write_json, write_manifest, write_speed};
use crate::{
    BakeError, BakeScope, BakeSettings, Manifest, StimulusEntry, content_key, fabric_look, room_of,
    simulate, stimulus_camera, stimulus_scene, write_preview,
};

/// Wall time of one stimulus baked in this run, s. Kept out of the written files, which depend
/// only on the inputs, so that two bakes of the same inputs (or N shards and one whole run)
/// write the same bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct StimulusTiming {
    pub id: String,
    pub simulate_s: f64,
    pub render_s: f64,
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
    /// Frames per second of the stimuli baked in this run, per path and adapter (also written
    /// to `speed.json` when not empty).
    pub speed: Vec<PathSpeed>,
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

/// Bakes the stimuli of one [`Shard`](crate::Shard) (`scope.shard`) into `out`, which the shards
/// may share (each writes only its own stimulus folders). A shard of several writes no manifest:
/// a whole [`bake`] of the same inputs afterwards finds every stimulus complete, reuses them all
/// and writes it, so N shards and that last step give the same files as one whole bake.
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
    if let Some(dir) = cache_dir {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let (renderer, fallback) = Renderer::choose(settings.path, gpu);
    // The realtime renderer of the last stimulus, kept while the next one draws the same scene
    // setup: its LUT, prefiltered environment and pipelines are a second or more of CPU time.
    let mut kept: Option<KeptRenderer> = None;
    let total = experiment.stimuli().len();
    // The camera of each scene text met so far.
    let mut cameras: Vec<(String, Camera)> = Vec::new();
    let mut outcome = BakeOutcome {
        manifest: Manifest {
            lacelab_version: env!("CARGO_PKG_VERSION").into(),
            experiment: experiment.id().into(),
            stimuli: Vec::with_capacity(total),
        },
        reused: Vec::new(),
        baked: Vec::new(),
        from_cache: Vec::new(),
        other_shards: Vec::new(),
        timings: Vec::new(),
        fallback,
        speed: Vec::new(),
    };
    for (index, stimulus) in experiment.stimuli().iter().enumerate() {
        let id = stimulus.id.clone();
        let scene_name = stimulus
            .scene
            .as_deref()
            .ok_or_else(|| BakeError::Stimulus {
                stimulus: id.clone(),
                reason: "names no cloth scene (`scene = ...` in experiment.toml)".into(),
            })?;
        let scene_path = experiment_dir.join(scene_name);
        let scene_text = std::fs::read_to_string(&scene_path).map_err(io_err(&scene_path))?;
        let key = content_key(
            experiment,
            index,
            &scene_text,
            settings,
            renderer.path(),
            &renderer.adapter(),
        );
        if !shard.owns(&key) {
            outcome.other_shards.push(id);
            continue;
        }
        let final_dir = out.join(&id);
        if let Some(entry) = read_entry(&final_dir).filter(|e| e.content_key == key) {
            progress(Progress::Reused { id: id.clone() });
            outcome.reused.push(id);
            outcome.manifest.stimuli.push(entry);
            continue;
        }
        if let Some(dir) = cache_dir
            && let Some(entry) = copy_from_cache(dir, &key, &id, out, &final_dir)?
        {
            progress(Progress::FromCache { id: id.clone() });
            outcome.from_cache.push(id);
            outcome.manifest.stimuli.push(entry);
            continue;
        }
        let scene = Scene::from_toml_str(&scene_text, &scene_path.display().to_string())?;
        // One camera per scene (its fitted framing simulates the scene once).
        let camera = match cameras.iter().find(|(text, _)| *text == scene_text) {
            Some((_, camera)) => *camera,
            None => {
                let scene_camera = camera_from_scene(&scene_text, &scene_path)?;
                let camera = stimulus_camera(&scene, scene_camera, settings)?;
                cameras.push((scene_text.clone(), camera));
                camera
            }
        };
        let job = StimulusJob {
            camera,
            setup_key: (stimulus.fabric.clone(), scene_text.clone()),
            experiment,
            index,
            scene: stimulus_scene(experiment, index, &scene)?,
            key,
            settings,
            renderer,
        };
        let (entry, timing) = job.bake(out, &final_dir, &mut kept, progress)?;
        if let Some(dir) = cache_dir {
            store_in_cache(dir, &entry.content_key, &final_dir)?;
        }
        outcome.timings.push(timing);
        outcome.baked.push(id);
        outcome.manifest.stimuli.push(entry);
    }
    if shard.count <= 1 {
        write_manifest(out, &outcome.manifest)?;
    }
    outcome.speed = PathSpeed::of(&outcome.manifest.stimuli, &outcome.timings);
    if !outcome.speed.is_empty() {
        let speed = BakeSpeed {
            lacelab_version: outcome.manifest.lacelab_version.clone(),
            experiment: outcome.manifest.experiment.clone(),
            paths: outcome.speed.clone(),
        };
        write_speed(out, shard, &speed)?;
    }
    Ok(outcome)
}

/// The path a bake draws with: the realtime path on an adapter, or the accurate path on the CPU.
#[derive(Clone, Copy)]
enum Renderer<'a> {
    Realtime(&'a GpuContext),
    Accurate,
}

impl<'a> Renderer<'a> {
    /// The preferred path where it can run; the realtime path falls back to the accurate one
    /// without an adapter, and says why.
    fn choose(preferred: RenderPath, gpu: Option<&'a GpuContext>) -> (Self, Option<String>) {
        match (preferred, gpu) {
            (RenderPath::Realtime, Some(ctx)) => (Renderer::Realtime(ctx), None),
            (RenderPath::Realtime, None) => (
                Renderer::Accurate,
                Some(
                    "no GPU adapter found: rendered on the CPU (accurate path) instead".to_string(),
                ),
            ),
            (RenderPath::Accurate, _) => (Renderer::Accurate, None),
        }
    }

    fn path(self) -> RenderPath {
        match self {
            Renderer::Realtime(_) => RenderPath::Realtime,
            Renderer::Accurate => RenderPath::Accurate,
        }
    }

    /// The adapter's name, or "cpu": the accurate path does not depend on the adapter, so its
    /// key names the CPU either way.
    fn adapter(self) -> String {
        match self {
            Renderer::Realtime(ctx) => ctx.adapter.clone(),
            Renderer::Accurate => "cpu".to_string(),
        }
    }
}

/// A realtime renderer and what its scene setup was made from: the fabric's name and the cloth
/// scene's text (the bake's settings are the same for every stimulus, and so is the camera of
/// one scene; it is compared all the same). A stimulus's own scene differs from its file only in
/// mechanics and seed, which the setup does not use.
struct KeptRenderer {
    setup_key: (String, String),
    camera: Camera,
    renderer: RealtimeRenderer,
}

/// One stimulus to bake afresh.
struct StimulusJob<'a> {
    /// What its scene setup is made from (see [`KeptRenderer`]).
    setup_key: (String, String),
    experiment: &'a Experiment,
    index: usize,
    /// The stimulus's own cloth scene ([`stimulus_scene`]).
    scene: Scene,
    /// The camera of its scene ([`stimulus_camera`]).
    camera: Camera,
    key: String,
    settings: &'a BakeSettings,
    renderer: Renderer<'a>,
}

impl StimulusJob<'_> {
    /// Simulates, renders and writes the stimulus into a temporary folder, then renames it to
    /// `final_dir`.
    fn bake(
        &self,
        out: &Path,
        final_dir: &Path,
        kept: &mut Option<KeptRenderer>,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<(StimulusEntry, StimulusTiming), BakeError> {
        let stimulus = &self.experiment.stimuli()[self.index];
        let settings = self.settings;
        let t0 = Instant::now();
        let cache = simulate(&self.scene, settings.cloth_preset, settings.loop_s)?;
        let simulate_s = t0.elapsed().as_secs_f64();
        progress(Progress::Stimulus {
            id: stimulus.id.clone(),
            index: self.index,
            total: self.experiment.stimuli().len(),
            frames: cache.frames.len(),
        });
        let tmp = out.join(format!(".{}.partial-{}", stimulus.id, std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
        let t1 = Instant::now();
        let rgba_frames = self.render_frames(&cache, &tmp, kept, progress)?;
        let fps = 1.0 / cache.header.frame_dt_s;
        write_preview(
            &tmp.join("preview.png"),
            &rgba_frames,
            settings.width,
            settings.height,
            fps,
            settings.preview_max_px,
        )?;
        write_motion(&tmp.join("motion.anim"), &cache)?;
        let (bend_kes, shear_kes) = self.experiment.stimulus_kes(self.index);
        let entry = StimulusEntry {
            id: stimulus.id.clone(),
            content_key: self.key.clone(),
            fabric: stimulus.fabric.clone(),
            bend_kes,
            shear_kes,
            seed: stimulus.seed,
            frames: cache.frames.len(),
            frame_rate_hz: fps,
            width: settings.width,
            height: settings.height,
            path: self.renderer.path(),
            adapter: self.renderer.adapter(),
            settings: settings.clone(),
        };
        let timing = StimulusTiming {
            id: stimulus.id.clone(),
            simulate_s,
            render_s: t1.elapsed().as_secs_f64(),
        };
        write_json(&tmp.join("stimulus.json"), &entry)?;
        if final_dir.exists() {
            std::fs::remove_dir_all(final_dir).map_err(io_err(final_dir))?;
        }
        std::fs::rename(&tmp, final_dir).map_err(io_err(final_dir))?;
        Ok((entry, timing))
    }

    /// The scene the renderer draws: the stimulus's room, light, camera and fabric.
    fn setup(&self) -> Result<SceneSetup, BakeError> {
        let stimulus = &self.experiment.stimuli()[self.index];
        let fabric =
            self.experiment
                .fabric(&stimulus.fabric)
                .ok_or_else(|| BakeError::Stimulus {
                    stimulus: stimulus.id.clone(),
                    reason: format!(
                        "names fabric {:?}, which the experiment lacks",
                        stimulus.fabric
                    ),
                })?;
        let settings = self.settings;
        Ok(SceneSetup {
            lighting: Lighting::from_arg(&settings.light, room_of(&self.scene))?,
            camera: self.camera,
            look: fabric_look(fabric, settings.pattern_tile_m)?,
            width: settings.width,
            height: settings.height,
            display: settings.display,
        })
    }

    /// Renders every frame of `cache` into `dir/frame-NNNN.png`; returns the 8-bit frames.
    fn render_frames(
        &self,
        cache: &AnimationCache,
        dir: &Path,
        kept: &mut Option<KeptRenderer>,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<Vec<Vec<u8>>, BakeError> {
        let settings = self.settings;
        let setup = self.setup()?;
        let size = FabricSize {
            width_m: self.scene.width_m,
            length_m: self.scene.length_m,
        };
        let mut realtime = match self.renderer {
            Renderer::Realtime(ctx) => {
                if kept
                    .as_ref()
                    .is_none_or(|k| k.setup_key != self.setup_key || k.camera != setup.camera)
                {
                    *kept = Some(KeptRenderer {
                        setup_key: self.setup_key.clone(),
                        camera: setup.camera,
                        renderer: RealtimeRenderer::new(ctx, &setup, &settings.realtime)?,
                    });
                }
                kept.as_mut().map(|k| (ctx, &mut k.renderer))
            }
            Renderer::Accurate => None,
        };
        // The PNGs are encoded and written on a second thread while the next frame draws, so
        // the renderer's threads do not wait for them; the files are the same either way.
        let (width, height) = (settings.width, settings.height);
        let (tx, rx) = std::sync::mpsc::channel::<Vec<u8>>();
        std::thread::scope(|scope| {
            let writer = scope.spawn(move || -> Result<Vec<Vec<u8>>, BakeError> {
                let mut frames = Vec::new();
                for rgba in rx {
                    let k = frames.len();
                    write_png(&dir.join(format!("frame-{k:04}.png")), width, height, &rgba)?;
                    frames.push(rgba);
                }
                Ok(frames)
            });
            let drawn = (|| -> Result<(), BakeError> {
                for (k, frame) in cache.frames.iter().enumerate() {
                    let mesh = CurtainMesh::from_cache_frame(&cache.header, frame, size);
                    let rgba = match &mut realtime {
                        Some((ctx, r)) => r.render_rgba8(ctx, &mesh, &setup.display)?,
                        None => render_accurate(&setup, &mesh, &settings.accurate, k as u64)
                            .to_rgba8(&setup.display),
                    };
                    if tx.send(rgba).is_err() {
                        // The writer stopped on an error, which its result reports.
                        break;
                    }
                    progress(Progress::Frame);
                }
                Ok(())
            })();
            drop(tx);
            let written = writer.join().unwrap_or_else(|_| {
                Err(BakeError::Io {
                    file: dir.to_path_buf(),
                    reason: "the frame writer panicked".into(),
                })
            });
            drawn?;
            written
        })
    }
}

/// Writes the cloth cache the frames were drawn from (`motion.anim`).
fn write_motion(path: &Path, cache: &AnimationCache) -> Result<(), BakeError> {
    let fail = |e: lacelab_cloth::CacheError| BakeError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(io_err(path))?;
    let mut w = CacheWriter::new(BufWriter::new(file), &cache.header).map_err(fail)?;
    let to64 = |v: &[f32; 3]| glam::DVec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
    for f in &cache.frames {
        let p: Vec<_> = f.positions.iter().map(to64).collect();
        let n: Vec<_> = f.normals.iter().map(to64).collect();
        w.write_frame(f.time_s, &p, &n).map_err(fail)?;
    }
    w.finish().map_err(fail)?;
    Ok(())
}

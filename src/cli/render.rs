//! `lacelab render ANIM --fabric FABRIC -o DIR`: draws a cloth animation cache with a fabric's
//! look, on the realtime (wgpu) or accurate (CPU) path; writes `DIR/frame-NNNN.png` and
//! `DIR/manifest.json` (settings, adapter, timings).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use lacelab_btdf::BrdfParams;
use lacelab_cloth::{Scene, read_cache};
use lacelab_render::{
    AccurateSettings, Bounds, Camera, CameraChoice, CurtainMesh, Display, FabricLook, FabricSize,
    GpuContext, LacePattern, Lighting, RealtimeRenderer, RealtimeSettings, RenderPath, SceneSetup,
    ToneMap, check_cache, render_accurate, write_png,
};
use lacelab_session::Fabric;
use serde::Serialize;

/// The bundled curtain scene: the default room and fabric size.
const CURTAIN_SCENE_TOML: &str = include_str!("../../experiments/lace-curtain/scenes/curtain.toml");

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Animation cache (lacelab cloth cache v1, from `lacelab simulate -o`).
    pub anim: PathBuf,
    /// Fabric: a fabric TOML (experiment `fabrics/*.toml`: optics, lace openness and pattern) or
    /// a fit JSON with `btdf`/`model` and `brdf` entries.
    #[arg(long)]
    pub fabric: PathBuf,
    /// realtime (wgpu; falls back to accurate without an adapter) or accurate (CPU).
    #[arg(long, default_value = "realtime")]
    pub path: String,
    /// Frame size WxH.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// Light: window-noon, overcast, evening, or an equirectangular .hdr/.png sky.
    #[arg(long, default_value = "window-noon")]
    pub light: String,
    /// Camera: fit (framed to the animation's bounding box, or the scene's `[camera]` table if it
    /// has one), frontal or oblique (the paper's framings).
    #[arg(long, default_value = "fit")]
    pub camera: String,
    /// Frames A..B (half-open, 0-based; default all).
    #[arg(long)]
    pub frames: Option<String>,
    /// The cloth scene the cache came from (room, window, fabric size); default the bundled
    /// curtain scene.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Lace pattern image (grey levels, white = yarn) instead of the procedural motif.
    #[arg(long)]
    pub pattern: Option<PathBuf>,
    /// Side of one pattern tile on the fabric, m.
    #[arg(long, default_value_t = 0.06)]
    pub pattern_tile_m: f64,
    /// Open-area fraction for a fit JSON (fabric TOMLs carry their own `[lace] openness`).
    #[arg(long, default_value_t = 0.0)]
    pub openness: f64,
    /// Exposure multiplier before the tone map.
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f64,
    /// Tone map: aces, reinhard or clamp.
    #[arg(long, default_value = "aces")]
    pub tone_map: String,
    /// Accurate path: supersamples per pixel along each axis.
    #[arg(long, default_value_t = 3)]
    pub spp_axis: u32,
    /// Accurate path: secondary samples per supersample.
    #[arg(long, default_value_t = 4)]
    pub lobe_samples: u32,
    /// Realtime path: LUT size N (N×N).
    #[arg(long, default_value_t = 128)]
    pub lut_size: usize,
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

/// A fabric's optics and pattern from a TOML fabric file or a fit JSON.
pub fn load_look(
    path: &Path,
    pattern_image: Option<&Path>,
    tile_m: f64,
    openness: f64,
) -> anyhow::Result<FabricLook> {
    let is_toml = path.extension().is_some_and(|e| e == "toml");
    let (btdf, brdf, openness, motif_name) = if is_toml {
        let fabric = Fabric::load(path)?;
        (
            lacelab_btdf::WovenModel::baseline(fabric.optics.btdf),
            fabric.optics.brdf,
            fabric.lace.openness,
            fabric.lace.pattern,
        )
    } else {
        let optics = lacelab_btdf::read_fabric_json(path)?;
        let brdf: Option<BrdfParams> = optics.brdf;
        let Some(brdf) = brdf else {
            bail!(
                "{}: no `brdf` entry: the renderer needs the reflection side too (fit it with \
                 `lacelab fit --side both`, or give a fabric TOML)",
                path.display()
            );
        };
        let model = optics.btdf;
        (model, brdf, openness, String::from("floral"))
    };
    let pattern = match pattern_image {
        Some(p) => LacePattern::from_image(p, tile_m)?,
        None if openness > 0.0 => LacePattern::procedural(
            lacelab_render::Motif::for_pattern_name(&motif_name),
            openness,
            tile_m,
        )?,
        None => LacePattern::solid(),
    };
    FabricLook::new(btdf, brdf, pattern).with_context(|| format!("{}: optics", path.display()))
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {s}: expected WxH, e.g. 640x480"))?;
    let (w, h): (u32, u32) = (w.trim().parse()?, h.trim().parse()?);
    anyhow::ensure!(
        w > 0 && h > 0 && w <= 8192 && h <= 8192,
        "--size {s}: each side 1..8192"
    );
    Ok((w, h))
}

fn parse_range(s: &str, n: usize) -> anyhow::Result<std::ops::Range<usize>> {
    let (a, b) = s
        .split_once("..")
        .with_context(|| format!("--frames {s}: expected A..B"))?;
    let a: usize = if a.is_empty() { 0 } else { a.parse()? };
    let b: usize = if b.is_empty() { n } else { b.parse()? };
    anyhow::ensure!(a < b && b <= n, "--frames {s}: the cache has frames 0..{n}");
    Ok(a..b)
}

#[derive(Serialize)]
struct Manifest<'a> {
    anim: String,
    fabric: String,
    path: &'a str,
    adapter: String,
    fallback: Option<String>,
    width: u32,
    height: u32,
    light: &'a str,
    camera: &'a str,
    camera_view: Camera,
    frames: Vec<usize>,
    display: Display,
    openness: f64,
    realtime: Option<RealtimeSettings>,
    accurate: Option<AccurateSettings>,
    setup_s: f64,
    frame_s: Vec<f64>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (width, height) = parse_size(&args.size)?;
    let (scene, scene_camera) = match &args.scene {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            (
                Scene::from_toml_str(&text, &p.display().to_string())?,
                lacelab_render::camera_from_scene(&text, p)?,
            )
        }
        None => (
            Scene::from_toml_str(CURTAIN_SCENE_TOML, "bundled:scenes/curtain.toml")?,
            None,
        ),
    };
    let file = std::fs::File::open(&args.anim)
        .with_context(|| format!("opening {}", args.anim.display()))?;
    let cache = read_cache(std::io::BufReader::new(file))
        .with_context(|| format!("{}: animation cache", args.anim.display()))?;
    check_cache(&cache, &args.anim)?;
    let range = match &args.frames {
        Some(s) => parse_range(s, cache.frames.len())?,
        None => 0..cache.frames.len(),
    };
    let choice = CameraChoice::from_name(&args.camera).with_context(|| {
        format!(
            "--camera {}: use {}",
            args.camera,
            CameraChoice::NAMES.join(", ")
        )
    })?;
    let camera = choice.camera(
        scene_camera,
        &Bounds::of_animation(&cache),
        scene.top_m,
        scene.length_m,
        width,
        height,
    );
    let camera_name = match (choice, scene_camera) {
        (CameraChoice::Fit, Some(_)) => "scene",
        _ => choice.name(),
    };
    let tone_map = match args.tone_map.as_str() {
        "aces" => ToneMap::Aces,
        "reinhard" => ToneMap::Reinhard,
        "clamp" => ToneMap::Clamp,
        other => bail!("--tone-map {other}: use aces, reinhard or clamp"),
    };
    let room = lacelab_stimuli::room_of(&scene);
    let setup = SceneSetup {
        lighting: Lighting::from_arg(&args.light, room)?,
        camera,
        look: load_look(
            &args.fabric,
            args.pattern.as_deref(),
            args.pattern_tile_m,
            args.openness,
        )?,
        width,
        height,
        display: Display {
            exposure: args.exposure,
            tone_map,
        },
    };
    let size = FabricSize {
        width_m: scene.width_m,
        length_m: scene.length_m,
    };
    let wanted = match args.path.as_str() {
        "realtime" => RenderPath::Realtime,
        "accurate" => RenderPath::Accurate,
        other => bail!("--path {other}: use realtime or accurate"),
    };
    let gpu = if wanted == RenderPath::Realtime {
        GpuContext::new()?
    } else {
        None
    };
    let (path, fallback) = match (wanted, &gpu) {
        (RenderPath::Realtime, None) => {
            let why =
                "no GPU adapter found: rendering on the CPU (accurate path) instead".to_string();
            eprintln!("note: {why}");
            (RenderPath::Accurate, Some(why))
        }
        (p, _) => (p, None),
    };
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let realtime_settings = RealtimeSettings {
        lut_size: args.lut_size,
        ..RealtimeSettings::default()
    };
    let accurate_settings = AccurateSettings {
        samples_per_axis: args.spp_axis,
        lobe_samples: args.lobe_samples,
        ..AccurateSettings::default()
    };
    let started = Instant::now();
    let mut renderer = match (&gpu, path) {
        (Some(ctx), RenderPath::Realtime) => {
            Some(RealtimeRenderer::new(ctx, &setup, &realtime_settings)?)
        }
        _ => None,
    };
    let setup_s = started.elapsed().as_secs_f64();
    let bar = indicatif::ProgressBar::new(range.len() as u64);
    let mut frame_s = Vec::new();
    for k in range.clone() {
        let t = Instant::now();
        let mesh = CurtainMesh::from_cache_frame(&cache.header, &cache.frames[k], size);
        let image = match (&mut renderer, &gpu) {
            (Some(r), Some(ctx)) => r.render(ctx, &mesh)?,
            _ => render_accurate(&setup, &mesh, &accurate_settings, k as u64),
        };
        let png = args.output.join(format!("frame-{k:04}.png"));
        write_png(&png, width, height, &image.to_rgba8(&setup.display))?;
        frame_s.push(t.elapsed().as_secs_f64());
        bar.inc(1);
    }
    bar.finish_and_clear();
    let adapter = gpu
        .as_ref()
        .map_or_else(|| "cpu".to_string(), |g| g.adapter.clone());
    let manifest = Manifest {
        anim: args.anim.display().to_string(),
        fabric: args.fabric.display().to_string(),
        path: path.name(),
        adapter: if path == RenderPath::Realtime {
            adapter
        } else {
            "cpu".into()
        },
        fallback,
        width,
        height,
        light: &setup.lighting.name,
        camera: camera_name,
        camera_view: camera,
        frames: range.clone().collect(),
        display: setup.display,
        openness: setup.look.openness(),
        realtime: (path == RenderPath::Realtime).then_some(realtime_settings),
        accurate: (path == RenderPath::Accurate).then_some(accurate_settings),
        setup_s,
        frame_s: frame_s.clone(),
    };
    let manifest_path = args.output.join("manifest.json");
    lacelab_pipeline::write_atomic(
        &manifest_path,
        (serde_json::to_string_pretty(&manifest)? + "\n").as_bytes(),
    )?;
    let mean = frame_s.iter().sum::<f64>() / frame_s.len().max(1) as f64;
    println!(
        "{} frames {}×{} on the {} path ({}) in {:.2} s (setup {setup_s:.2} s, {:.0} ms per frame) → {}",
        range.len(),
        width,
        height,
        path.name(),
        manifest.adapter,
        started.elapsed().as_secs_f64(),
        mean * 1e3,
        args.output.display()
    );
    Ok(())
}

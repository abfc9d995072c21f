//! `lacelab bake EXPERIMENT_DIR [--quick] [-o DIR] [--shard K/N] [--cache DIR]`: simulates and
//! renders every stimulus of an experiment into a baked stimulus set (see crates/stimuli);
//! unchanged stimuli are reused. With `--shard K/N` it bakes only the K-th of N parts (by content
//! key) and writes no manifest; a run without `--shard` afterwards reuses every part and writes
//! it. `--cache DIR` shares finished stimuli between runs, experiments and machines.

use std::path::PathBuf;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lacelab_pipeline::bake::{apply_plan, bake, base_settings};
use lacelab_render::RenderPath;
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeOutcome, BakeScope, Progress, Shard};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Experiment folder (experiment.toml, fabrics/, scenes/).
    pub experiment: PathBuf,
    /// Draft cloth, a 1 s loop, 160×120 frames: seconds, for tests and the demo.
    #[arg(long)]
    pub quick: bool,
    /// Output folder (default: baked/ inside the experiment folder).
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// realtime (wgpu; falls back to accurate without an adapter) or accurate (CPU).
    #[arg(long)]
    pub path: Option<String>,
    /// Frame size WxH (default 640x480, 160x120 with --quick).
    #[arg(long)]
    pub size: Option<String>,
    /// Light: window-noon, overcast, evening, or an equirectangular .hdr/.png sky.
    #[arg(long)]
    pub light: Option<String>,
    /// Camera: fit (the default: framed to the scene's own animation, one camera for all its
    /// stimuli, or the scene's `[camera]`
    /// table if it has one), frontal or oblique (the paper's framings, which replace the table).
    #[arg(long)]
    pub camera: Option<String>,
    /// Loop length, s (default the experiment's presentation.loop_s).
    #[arg(long)]
    pub loop_s: Option<f64>,
    /// Texels per side of the realtime path's sun shadow map of the curtain (default 512,
    /// 128 with --quick; 0 draws no shadow).
    #[arg(long)]
    pub shadow_map: Option<u32>,
    /// Bake only part K of N (1 ≤ K ≤ N; stimuli assigned by content key), e.g. a job array's
    /// task. The shards may share the output folder; run once more without --shard to write
    /// the manifest.
    #[arg(long, value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Shared cache of finished stimuli by content key (a folder every machine can reach).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Choose the cloth preset and render settings by the planner (`lacelab plan`), e.g.
    /// `cantilever_deg=3,image=0.1`; the explicit flags above still win.
    #[arg(long)]
    pub tolerance: Option<String>,
    /// The trade-off report the planner reads (default: this machine's cached one).
    #[arg(long)]
    pub tradeoff: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    no_display_probe();
    let experiment = Experiment::load_dir(&args.experiment)?;
    super::session::warn_about_font(&experiment, &args.experiment);
    let mut settings = base_settings(&experiment, args.quick);
    if let Some(tolerance) = &args.tolerance {
        let plan = super::plan::plan(&super::plan::Args {
            tolerance: tolerance.clone(),
            tradeoff: args.tradeoff.clone(),
            refresh: false,
            json: None,
        })?;
        apply_plan(&mut settings, &plan.choices)?;
    }
    if let Some(p) = &args.path {
        settings.path = match p.as_str() {
            "realtime" => RenderPath::Realtime,
            "accurate" => RenderPath::Accurate,
            other => anyhow::bail!("--path {other}: use realtime or accurate"),
        };
    }
    if let Some(s) = &args.size {
        let (w, h) = s
            .split_once(['x', 'X'])
            .with_context(|| format!("--size {s}: expected WxH"))?;
        settings.width = w.trim().parse().with_context(|| format!("--size {s}"))?;
        settings.height = h.trim().parse().with_context(|| format!("--size {s}"))?;
        anyhow::ensure!(
            settings.width > 0 && settings.height > 0,
            "--size {s}: empty"
        );
    }
    if let Some(l) = args.light {
        settings.light = l;
    }
    if let Some(c) = &args.camera {
        settings.camera = lacelab_render::CameraChoice::from_name(c).with_context(|| {
            format!(
                "--camera {c}: use {}",
                lacelab_render::CameraChoice::NAMES.join(", ")
            )
        })?;
    }
    if let Some(l) = args.loop_s {
        anyhow::ensure!(l > 0.0 && l.is_finite(), "--loop-s {l}: must be > 0");
        settings.loop_s = l;
    }
    if let Some(n) = args.shadow_map {
        settings.realtime.shadow_map = n;
    }
    let out = args.output.unwrap_or_else(|| args.experiment.join("baked"));
    let bar = BakeBar::new()?;
    let outcome = bake(
        &experiment,
        &args.experiment,
        &out,
        &settings,
        BakeScope {
            shard: args.shard.unwrap_or(Shard::ALL),
            cache: args.cache.as_deref(),
        },
        &mut |p| bar.show(p),
    );
    bar.finish();
    print_outcome(
        &outcome?,
        &out,
        args.shard.unwrap_or(Shard::ALL),
        "lacelab bake",
    );
    Ok(())
}

/// Keeps a headless run from probing for a display it does not need: on a machine with no
/// display (neither `WAYLAND_DISPLAY` nor `DISPLAY` set) Mesa's implicit Vulkan layer
/// `VK_LAYER_MESA_device_select` still connects to Wayland to find the display's GPU, each time
/// the adapters are listed, and libwayland prints `error: XDG_RUNTIME_DIR is invalid or not set
/// in the environment.` when that variable is unset, though nothing failed. Without a display
/// the layer has nothing to choose by, so it is switched off by its own variable
/// (`NODEVICE_SELECT=1`) unless the user set that; wgpu's adapter choice (`WGPU_BACKEND`,
/// `WGPU_ADAPTER_NAME`) is unchanged. Called first thing in a subcommand, before any thread.
pub fn no_display_probe() {
    let unset = |name: &str| std::env::var_os(name).is_none_or(|v| v.is_empty());
    if unset("WAYLAND_DISPLAY") && unset("DISPLAY") && std::env::var_os("NODEVICE_SELECT").is_none()
    {
        // SAFETY: called at the start of a subcommand, while the process has one thread (clap
        // has parsed the arguments, nothing has spawned a thread or created a GPU instance).
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    }
}

/// A bake's progress on the terminal: one bar of frames per stimulus, a line per reused one.
pub struct BakeBar(ProgressBar);

impl BakeBar {
    pub fn new() -> anyhow::Result<Self> {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template(
                "{msg:12} {bar:40} {pos}/{len} frames [{elapsed} < {eta}]",
            )
            .context("progress template")?,
        );
        Ok(BakeBar(bar))
    }

    pub fn show(&self, p: Progress) {
        let bar = &self.0;
        match p {
            Progress::Stimulus {
                id,
                index,
                total,
                frames,
            } => {
                bar.reset();
                bar.set_length(frames as u64);
                bar.set_message(format!("{id} ({}/{total})", index + 1));
            }
            Progress::Frame => bar.inc(1),
            Progress::Reused { id } => bar.println(format!("  {id}: unchanged, reused")),
            Progress::FromCache { id } => bar.println(format!("  {id}: copied from the cache")),
        }
    }

    pub fn finish(&self) {
        self.0.finish_and_clear();
    }
}

/// Prints what a bake did: the fallback, per stimulus its frames, path and timings, and totals.
/// A bake of one shard of several (`shard`) writes no manifest, even when it owned every
/// stimulus; `finish` names the command whose unsharded run writes it.
pub fn print_outcome(outcome: &BakeOutcome, out: &std::path::Path, shard: Shard, finish: &str) {
    if let Some(why) = &outcome.fallback {
        println!("note: {why}");
    }
    for e in &outcome.manifest.stimuli {
        let how = match outcome.timings.iter().find(|t| t.id == e.id) {
            Some(t) => format!(
                ", simulated {:.1} s, rendered {:.1} s",
                t.simulate_s, t.render_s
            ),
            None if outcome.from_cache.contains(&e.id) => ", from the cache".into(),
            None => ", reused".into(),
        };
        println!(
            "  {}: {} frames {}×{} ({}, {}){how}",
            e.id,
            e.frames,
            e.width,
            e.height,
            e.path.name(),
            e.adapter,
        );
    }
    for p in &outcome.speed {
        println!(
            "  {} on {}: {} frames of {} stimuli at {:.2} frames/s drawn ({:.2} frames/s with the cloth simulation)",
            p.path.name(),
            p.adapter,
            p.frames,
            p.stimuli,
            p.render_frames_per_s,
            p.frames_per_s,
        );
    }
    let total = outcome.manifest.stimuli.len() + outcome.other_shards.len();
    if shard.count > 1 && outcome.other_shards.is_empty() {
        println!(
            "this shard ({shard}): baked {}, reused {}, took {} from the cache; it owns all {total} stimuli. No manifest written (a shard writes none): run `{finish}` once more without --shard (it reuses them all) → {}",
            outcome.baked.len(),
            outcome.reused.len(),
            outcome.from_cache.len(),
            out.display()
        );
    } else if outcome.other_shards.is_empty() {
        println!(
            "baked {}, reused {} and took {} from the cache, of {total} stimuli → {}",
            outcome.baked.len(),
            outcome.reused.len(),
            outcome.from_cache.len(),
            out.join("manifest.json").display()
        );
    } else {
        println!(
            "this shard: baked {}, reused {}, took {} from the cache; {} of {total} stimuli belong to other shards. No manifest written: when every shard is done, run `{finish}` once more without --shard (it reuses them all) → {}",
            outcome.baked.len(),
            outcome.reused.len(),
            outcome.from_cache.len(),
            outcome.other_shards.len(),
            out.display()
        );
    }
}

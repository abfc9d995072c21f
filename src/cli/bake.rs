//! `lacelab bake EXPERIMENT_DIR [--quick] [-o DIR]`: simulates and renders every stimulus of an
//! experiment into a baked stimulus set (see crates/stimuli); unchanged stimuli are reused.

use std::path::PathBuf;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use lacelab_render::{GpuContext, RenderPath};
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeSettings, Progress, bake};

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
    /// Loop length, s (default the experiment's presentation.loop_s).
    #[arg(long)]
    pub loop_s: Option<f64>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let experiment = Experiment::load_dir(&args.experiment)?;
    let mut settings = if args.quick {
        BakeSettings::quick(&experiment)
    } else {
        BakeSettings::standard(&experiment)
    };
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
    if let Some(l) = args.loop_s {
        anyhow::ensure!(l > 0.0 && l.is_finite(), "--loop-s {l}: must be > 0");
        settings.loop_s = l;
    }
    let out = args.output.unwrap_or_else(|| args.experiment.join("baked"));
    let gpu = if settings.path == RenderPath::Realtime {
        GpuContext::new()?
    } else {
        None
    };
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{msg:12} {bar:40} {pos}/{len} frames [{elapsed} < {eta}]")
            .context("progress template")?,
    );
    let mut on_progress = |p: Progress| match p {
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
    };
    let outcome = bake(
        &experiment,
        &args.experiment,
        &out,
        &settings,
        gpu.as_ref(),
        &mut on_progress,
    )?;
    bar.finish_and_clear();
    if let Some(why) = &outcome.fallback {
        println!("note: {why}");
    }
    for e in &outcome.manifest.stimuli {
        let fresh = outcome.baked.contains(&e.id);
        println!(
            "  {}: {} frames {}×{} ({}, {}){}",
            e.id,
            e.frames,
            e.width,
            e.height,
            e.path.name(),
            e.adapter,
            if fresh {
                format!(
                    ", simulated {:.1} s, rendered {:.1} s",
                    e.simulate_s, e.render_s
                )
            } else {
                ", reused".into()
            }
        );
    }
    println!(
        "baked {} and reused {} of {} stimuli → {}",
        outcome.baked.len(),
        outcome.reused.len(),
        outcome.manifest.stimuli.len(),
        out.join("manifest.json").display()
    );
    Ok(())
}

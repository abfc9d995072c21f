//! `lacelab simulate SCENE.toml [--preset P] [-o ANIM] [--obj-last FILE]`: runs a cloth scene,
//! writes the animation cache (positions + normals per frame) and/or the last frame as OBJ,
//! and prints the stretch residual and timings. With `[sim] mode = "static"` it solves for the
//! static equilibrium instead and writes it as the last frame (after the starting placement),
//! printing how settled it is.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use lacelab_cloth::{
    CacheHeader, CacheWriter, Preset, Scene, SimMode, StaticSettings, solve_static, step,
    stretch_residual, vertex_normals, write_obj,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (TOML), e.g. experiments/lace-curtain/scenes/curtain.toml.
    pub scene: PathBuf,
    /// Quality preset: draft, standard or reference (default: the scene's [sim] preset).
    #[arg(long)]
    pub preset: Option<Preset>,
    /// Write the animation cache here (lacelab cloth cache v1).
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Write the last frame as Wavefront OBJ (vertices row-major along the length).
    #[arg(long)]
    pub obj_last: Option<PathBuf>,
    /// Override the scene's duration, s.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Refuse to start a run whose estimated time (one core) exceeds this many seconds.
    #[arg(long, default_value_t = 3600.0)]
    pub budget_s: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let scene = Scene::load(&args.scene)?;
    let preset = args.preset.unwrap_or(scene.preset);
    let mut built = scene
        .build(preset)
        .with_context(|| format!("building {}", args.scene.display()))?;
    let duration_s = args.duration_s.unwrap_or(scene.duration_s);
    anyhow::ensure!(
        duration_s.is_finite() && duration_s >= 0.0,
        "--duration-s must be ≥ 0"
    );
    let frame_dt_s = 1.0 / scene.frame_rate_hz;
    let n_frames = match scene.mode {
        SimMode::Dynamic => (duration_s * scene.frame_rate_hz).round() as u64,
        SimMode::Static => 1,
    };
    let estimate = built
        .work_estimate(scene.mode, duration_s, frame_dt_s)
        .check(args.budget_s)
        .with_context(|| format!("{}", args.scene.display()))?;
    let r = built.resolution;
    let model = &built.params.model;
    println!(
        "{}: {} mode, preset {preset}, {}×{} vertices ({} constraints), edge {:.1} mm, bending length c = {:.1} mm{}, {} substeps/s × {} iteration(s), {n_frames} frames at {} Hz, estimated {:.1} s on one core",
        args.scene.display(),
        scene.mode.name(),
        r.n_across,
        r.n_along,
        model.n_constraints(),
        r.edge_m * 1e3,
        r.bending_length_m * 1e3,
        if r.explicit {
            " (resolution from the scene)"
        } else if r.limited_by_cost {
            " (coarsened to the preset's vertex budget)"
        } else {
            ""
        },
        built.params.solver.substeps_per_s,
        built.params.solver.iterations,
        scene.frame_rate_hz,
        estimate.estimated_s,
    );

    if let (SimMode::Dynamic, Some(h_omega)) = (scene.mode, built.unresolved_bending(frame_dt_s)) {
        eprintln!(
            "warning: {}: {} substeps/s do not resolve the stiffest bending (h·ω = {h_omega:.2}, \
             the preset aims at {}): the dynamic solver lets this grid sag, less accurately \
             than a coarser grid. For the equilibrium use [sim] mode = \"static\"; for motion a \
             coarser grid.",
            args.scene.display(),
            built.params.solver.substeps_per_s,
            preset.settings().bend_h_omega
        );
    }

    // The cache is written under a temporary name beside its place and renamed there only when
    // complete, so a killed run never leaves a cache that looks whole.
    let partial = args.output.as_ref().map(|path| partial_path(path));
    let mut cache = match (&args.output, &partial) {
        (Some(path), Some(partial)) => {
            let file =
                File::create(partial).with_context(|| format!("creating {}", partial.display()))?;
            let header = CacheHeader {
                n_across: r.n_across as u32,
                n_along: r.n_along as u32,
                frame_dt_s,
                triangles: model.triangles.clone(),
            };
            let mut w = CacheWriter::new(BufWriter::new(file), &header)
                .with_context(|| format!("writing {}", path.display()))?;
            let normals = vertex_normals(&built.state.positions, &model.triangles);
            w.write_frame(0.0, &built.state.positions, &normals)?;
            Some(w)
        }
        _ => None,
    };

    let bar = indicatif::ProgressBar::new(n_frames);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} frames [{elapsed_precise} < {eta_precise}]",
        )
        .expect("static template"),
    );
    let start = Instant::now();
    let mut step_s = 0.0;
    let mut settled = None;
    for _ in 0..n_frames {
        let t = Instant::now();
        match scene.mode {
            SimMode::Dynamic => step(&mut built.state, &built.params, frame_dt_s),
            SimMode::Static => {
                settled = Some(solve_static(
                    &mut built.state,
                    &built.params,
                    &StaticSettings::default(),
                ));
                built.state.time_s += frame_dt_s;
            }
        }
        step_s += t.elapsed().as_secs_f64();
        if let Some(w) = cache.as_mut() {
            let normals = vertex_normals(&built.state.positions, &built.params.model.triangles);
            w.write_frame(built.state.time_s, &built.state.positions, &normals)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let (Some(w), Some(path), Some(partial)) = (cache, &args.output, &partial) {
        let out = w.finish()?;
        out.into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .with_context(|| format!("writing {}", partial.display()))?;
        std::fs::rename(partial, path)
            .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
        println!("wrote {}", path.display());
    }
    anyhow::ensure!(
        built.state.positions.iter().all(|p| p.is_finite()),
        "the simulation produced non-finite positions"
    );
    if let Some(path) = &args.obj_last {
        let mut obj = Vec::new();
        write_obj(
            &mut obj,
            &built.state.positions,
            &built.params.model.triangles,
        )
        .with_context(|| format!("writing {}", path.display()))?;
        lacelab_pipeline::write_atomic(path, &obj)?;
        println!("wrote {}", path.display());
    }
    let residual = stretch_residual(&built.state, &built.params.model);
    let wall_s = start.elapsed().as_secs_f64();
    println!(
        "stretch residual: max {:.3} %, rms {:.3} %, mean along the length {:+.3} %",
        residual.max_strain * 100.0,
        residual.rms_strain * 100.0,
        residual.mean_along_strain * 100.0
    );
    if let Some(report) = settled {
        println!(
            "static equilibrium: {} after {} Newton iterations; largest residual force {:.3e} N = {:.2e} of the heaviest vertex's weight (stop at {:.3e} N); wind, air and damping do not act on it",
            if report.converged {
                "settled"
            } else {
                "NOT settled"
            },
            report.iterations,
            report.max_residual_n,
            report.relative_residual,
            report.tolerance_n,
        );
        println!("timing: static solve {step_s:.2} s, {wall_s:.2} s wall in all");
        anyhow::ensure!(
            report.converged,
            "the static solve did not settle (residual {:.3e} N > {:.3e} N)",
            report.max_residual_n,
            report.tolerance_n
        );
        return Ok(());
    }
    let substeps = lacelab_cloth::n_substeps(&built.params, frame_dt_s) as f64 * n_frames as f64;
    println!(
        "timing: {duration_s:.2} s simulated in {wall_s:.2} s wall ({:.2}× real time; stepping {step_s:.2} s, {:.0} substeps/s)",
        if wall_s > 0.0 {
            duration_s / wall_s
        } else {
            f64::INFINITY
        },
        if step_s > 0.0 { substeps / step_s } else { 0.0 },
    );
    Ok(())
}

/// `DIR/.NAME.partial-PID` for `DIR/NAME`.
fn partial_path(path: &std::path::Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "cache".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

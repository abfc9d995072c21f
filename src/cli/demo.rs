//! `lacelab demo`: the bundled lace-curtain experiment end to end, headless.
//!
//! Each stage runs the same code as its own subcommand, on the bundled data, and writes into one
//! folder:
//!
//! 1. `optics/`: a synthetic goniometer measurement of the middle fabric (its bundled optics as
//!    the truth), the paper's 40-point fit of it, and the fitted BTDF baked into a LUT.
//! 2. `motion/`: the eight stimuli's curtain animations (the bundled curtain scene with each
//!    stimulus's bend, shear and fabric weight), as animation caches + last frames as OBJ.
//! 3. `ratings/`: simulated observers rating the stimuli on the experiment's schedules.
//! 4. `analysis/`: the Scheffé analysis of those ratings (report, JSON, plots).
//! 5. `model/`: the optic→motion model fitted on the fabric catalogue, applied to the fitted
//!    fabric of step 1.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};
use lacelab_cloth::{
    CacheHeader, CacheWriter, Preset, Scene, step, stretch_residual, vertex_normals, write_obj,
};
use lacelab_session::{Experiment, Fabric, bundled};

use super::{analyze, fit, lut, measure, model, observers};

/// The bundled curtain scene (the stimuli's `scene`), embedded like the experiment itself.
const CURTAIN_SCENE_TOML: &str = include_str!("../../experiments/lace-curtain/scenes/curtain.toml");
/// The bundled fabric catalogue the optic→motion model is fitted on.
const FABRIC_CATALOG_CSV: &str = include_str!("../../experiments/lace-curtain/fabric-catalog.csv");

/// The fabric whose optics the demo "measures" and fits.
const MEASURED_FABRIC: &str = "middle";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder for everything the demo writes.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Smaller, faster settings (draft cloth preset, short animations, fewer observers).
    #[arg(long)]
    pub quick: bool,
}

/// Sizes of the demo's stages.
struct Settings {
    cloth_preset: Preset,
    /// Animation length per stimulus, s (the experiment's loop length unless quick).
    animation_s: f64,
    n_observers: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let experiment = bundled::lace_curtain();
    let settings = if args.quick {
        Settings {
            cloth_preset: Preset::Draft,
            animation_s: 1.0,
            n_observers: 10,
        }
    } else {
        Settings {
            cloth_preset: Preset::Standard,
            animation_s: experiment.presentation().loop_s,
            n_observers: 20,
        }
    };
    let out = &args.out;
    let dir = |name: &str| -> anyhow::Result<PathBuf> {
        let d = out.join(name);
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
        Ok(d)
    };
    println!(
        "lacelab demo: experiment `{}` ({} stimuli, {} word pairs, method {}) → {}",
        experiment.id(),
        experiment.stimuli().len(),
        experiment.word_pairs().len(),
        experiment.method().name(),
        out.display()
    );

    // Every later stage reads the experiment from disk, exactly as a researcher's copy would be.
    let experiment_dir = dir("experiment")?;
    write_bundled_experiment(&experiment_dir)?;

    let measured_fabric = experiment
        .fabric(MEASURED_FABRIC)
        .with_context(|| format!("the bundled experiment has no fabric `{MEASURED_FABRIC}`"))?;

    println!("\n[1/5] optics: synthetic measurement, 40-point fit, LUT");
    let fabric_optics = optics_stage(measured_fabric, &dir("optics")?)?;

    println!(
        "\n[2/5] motion: {} curtain animations",
        experiment.stimuli().len()
    );
    motion_stage(&experiment, &experiment_dir, &settings, &dir("motion")?)?;

    println!(
        "\n[3/5] ratings: {} simulated observers",
        settings.n_observers
    );
    let responses = dir("ratings")?.join("responses.csv");
    observers::run(observers::Args {
        command: observers::Command::Simulate(observers::SimulateArgs {
            experiment: Some(experiment_dir.clone()),
            n: settings.n_observers,
            seed: 1,
            output: responses.clone(),
            truth: None,
            specular_reading: lacelab_session::SpecularReading::Text,
        }),
    })?;

    println!("\n[4/5] analysis");
    let analysis_dir = dir("analysis")?;
    analyze::run(analyze::Args {
        responses,
        method: None,
        experiment: Some(experiment_dir.clone()),
        model: None,
        scale: None,
        duplicates: lacelab_analysis::DuplicatePolicy::Error,
        stimulus_attributes: None,
        predictors: Vec::new(),
        max_predictors: None,
        bootstrap: if args.quick { 0 } else { 200 },
        seed: 1,
        json: None,
        out: Some(analysis_dir.clone()),
    })?;

    println!("\n[5/5] optic→motion model");
    let model_dir = dir("model")?;
    let model_json = model_dir.join("model.json");
    model::run(model::Args {
        command: model::Command::Export(model::ExportArgs {
            fabrics: experiment_dir.join("fabric-catalog.csv"),
            inputs: Vec::new(),
            impressions: Some(analysis_dir.join("analysis.json")),
            experiment: Some(experiment_dir.clone()),
            stimulus_attributes: None,
            predictors: Vec::new(),
            max_predictors: None,
            out: model_json.clone(),
            plots: Some(model_dir.clone()),
        }),
    })?;
    let kes = &measured_fabric.kes;
    println!(
        "predicting the `{MEASURED_FABRIC}` fabric (fitted BTDF + its BRDF) — its bundled KES values are B = {:.4} gf·cm²/cm (warp/weft mean), G = {:.3} gf/(cm·deg):",
        0.5 * (kes.bend_warp + kes.bend_weft),
        kes.shear
    );
    model::run(model::Args {
        command: model::Command::Predict(model::PredictArgs {
            model: model_json,
            optics: fabric_optics,
        }),
    })?;

    println!(
        "\ndemo finished in {:.1} s; results in {}",
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

/// Writes the bundled experiment (experiment, fabrics, curtain scene, fabric catalogue) into
/// `dir`, so the run can be repeated on, and edited from, files.
fn write_bundled_experiment(dir: &Path) -> anyhow::Result<()> {
    let files = [
        (lacelab_session::EXPERIMENT_FILE, bundled::EXPERIMENT_TOML),
        ("scenes/curtain.toml", CURTAIN_SCENE_TOML),
        ("fabric-catalog.csv", FABRIC_CATALOG_CSV),
    ];
    for (name, text) in files.into_iter().chain(bundled::FABRICS) {
        let path = dir.join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    println!("wrote the bundled experiment to {}", dir.display());
    Ok(())
}

/// Measures the middle fabric synthetically, fits it as the paper does, bakes the LUT; returns
/// a fabric JSON with the fitted BTDF and the fabric's BRDF (reflection is not measured here).
fn optics_stage(fabric: &Fabric, dir: &Path) -> anyhow::Result<PathBuf> {
    let truth = dir.join(format!("{MEASURED_FABRIC}.truth.json"));
    let text = serde_json::to_string_pretty(&serde_json::json!({ "btdf": fabric.optics.btdf }))?;
    std::fs::write(&truth, text).with_context(|| format!("writing {}", truth.display()))?;

    let measurement = dir.join(format!("{MEASURED_FABRIC}.gonio.csv"));
    measure::run(measure::Args {
        command: measure::Command::Synth(measure::SynthArgs {
            model: Some(truth),
            truth: measure::Truth::Lace,
            seed: 1,
            noise: 0.02,
            output: measurement.clone(),
        }),
    })?;
    let fitted = dir.join(format!("{MEASURED_FABRIC}.fit.json"));
    fit::run(fit::Args {
        data: measurement,
        points: "40".to_owned(),
        output: Some(fitted.clone()),
        model: fit::ModelArg::Baseline,
        tau: 0.0,
        rho: 1.0,
        wavelength: None,
        no_plot: false,
        side: fit::SideArg::Transmission,
        klems_observation: fit::KlemsObservation::Patch,
        aperture_deg: 0.0,
        direct: fit::DirectArg::Auto,
    })?;
    lut::run(lut::Args {
        fabric: fitted.clone(),
        size: 128,
        output: dir.join(format!("{MEASURED_FABRIC}.lut.png")),
        directions: 20_000,
        seed: 1,
        sweep: false,
    })?;
    let fitted_json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&fitted)
            .with_context(|| format!("reading {}", fitted.display()))?,
    )
    .with_context(|| format!("parsing {}", fitted.display()))?;
    let optics = dir.join(format!("{MEASURED_FABRIC}.optics.json"));
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "btdf": fitted_json["btdf"],
        "brdf": fabric.optics.brdf,
    }))?;
    std::fs::write(&optics, text).with_context(|| format!("writing {}", optics.display()))?;
    Ok(optics)
}

/// Simulates every stimulus: the bundled curtain scene with the stimulus's bend and shear (the
/// fabric's warp/weft ratio kept) and its fabric's weight.
fn motion_stage(
    experiment: &Experiment,
    experiment_dir: &Path,
    settings: &Settings,
    dir: &Path,
) -> anyhow::Result<()> {
    // Each scene file is loaded once; `scene_names[i]` is stimulus i's.
    let mut scenes = std::collections::BTreeMap::new();
    let mut scene_names = Vec::with_capacity(experiment.stimuli().len());
    for stimulus in experiment.stimuli() {
        let name = stimulus
            .scene
            .as_deref()
            .with_context(|| format!("stimulus {} names no cloth scene", stimulus.id))?;
        if !scenes.contains_key(name) {
            scenes.insert(name, Scene::load(&experiment_dir.join(name))?);
        }
        scene_names.push(name);
    }
    let n_frames_of = |scene: &Scene| {
        (settings.animation_s * scene.frame_rate_hz)
            .round()
            .max(1.0) as u64
    };
    let total_frames: u64 = scene_names.iter().map(|n| n_frames_of(&scenes[n])).sum();
    let bar = ProgressBar::new(total_frames);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames {msg} [{elapsed} < {eta}]")
            .context("progress template")?,
    );
    let started = Instant::now();
    let mut lines = Vec::new();
    for (i, (stimulus, scene_name)) in experiment.stimuli().iter().zip(&scene_names).enumerate() {
        bar.set_message(stimulus.id.clone());
        let base = &scenes[scene_name];
        let frame_dt_s = 1.0 / base.frame_rate_hz;
        let n_frames = n_frames_of(base);
        let scene = lacelab_stimuli::stimulus_scene(experiment, i, base)?;
        let (Some(bend_kes), Some(shear_kes)) = experiment.stimulus_kes(i) else {
            anyhow::bail!(
                "stimulus {}: bend or shear from the optic→motion model is not supported by the demo",
                stimulus.id
            );
        };
        let mut built = scene.build(settings.cloth_preset)?;
        let model = &built.params.model;
        let r = built.resolution;

        let path = dir.join(format!("{}.anim", stimulus.id));
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let header = CacheHeader {
            n_across: r.n_across as u32,
            n_along: r.n_along as u32,
            frame_dt_s,
            triangles: model.triangles.clone(),
        };
        let mut cache = CacheWriter::new(BufWriter::new(file), &header)?;
        // Stretch is solver error (a real curtain stretches ~0.1 mm): report the worst edge of
        // any frame (a few edges near the rings under gusts) and the mean over edges and frames.
        let mut worst_strain: f64 = 0.0;
        let mut sum_rms_strain = 0.0;
        for _ in 0..n_frames {
            step(&mut built.state, &built.params, frame_dt_s);
            let normals = vertex_normals(&built.state.positions, &model.triangles);
            cache.write_frame(built.state.time_s, &built.state.positions, &normals)?;
            let residual = stretch_residual(&built.state, model);
            worst_strain = worst_strain.max(residual.max_strain);
            sum_rms_strain += residual.rms_strain;
            bar.inc(1);
        }
        cache
            .finish()
            .with_context(|| format!("writing {}", path.display()))?;
        let obj = dir.join(format!("{}.last.obj", stimulus.id));
        let mut obj_file = BufWriter::new(
            File::create(&obj).with_context(|| format!("creating {}", obj.display()))?,
        );
        write_obj(&mut obj_file, &built.state.positions, &model.triangles)?;
        lines.push(format!(
            "  {}: {} B = {bend_kes} gf·cm²/cm, G = {shear_kes} gf/(cm·deg), {}×{} vertices, edge strain rms {:.2} % (worst edge {:.1} %)",
            stimulus.id,
            stimulus.fabric,
            r.n_across,
            r.n_along,
            100.0 * sum_rms_strain / n_frames as f64,
            100.0 * worst_strain
        ));
    }
    bar.finish_and_clear();
    for line in lines {
        println!("{line}");
    }
    let simulated_s = settings.animation_s * experiment.stimuli().len() as f64;
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "  {simulated_s:.1} s of animation at preset {} in {wall_s:.1} s ({:.2}× real time) → {}",
        settings.cloth_preset,
        simulated_s / wall_s,
        dir.display()
    );
    Ok(())
}

//! `lacelab demo`: the bundled lace-curtain experiment end to end, headless.
//!
//! Each stage runs the same code as its own subcommand, on the bundled data, and writes into one
//! folder:
//!
//! 1. `optics/`: a synthetic goniometer measurement of the middle fabric (its bundled optics as
//!    the truth), a fit on all 2400 samples (the paper fitted 40: `--points 40`, whose
//!    uncertainty on the diffuse lobe is ~20 %, too wide to place the fabric in the catalogue),
//!    and the fitted BTDF baked into a LUT.
//! 2. `stimuli/`: the eight stimuli simulated and rendered exactly as `lacelab bake` does
//!    (frames, an animated preview, the cloth cache per stimulus).
//! 3. `ratings/`: simulated observers rating the stimuli on the experiment's schedules.
//! 4. `analysis/`: the Scheffé analysis of those ratings (report, JSON, plots).
//! 5. `model/`: the optic→motion model fitted on the fabric catalogue, which does not contain
//!    the middle fabric, and its prediction of the middle fabric's bend and shear from the
//!    fitted optics of step 1 (`prediction.json`).
//! 6. `held-out/`: the middle fabric's curtain baked twice, with its KES values and with the
//!    mechanics predicted from its optics, side by side.
//!
//! `index.html` then shows all of it (lacelab-pipeline's demo page). The demo's own steps (its
//! settings, the files it writes between stages, the page's facts) and the bakes are
//! lacelab-pipeline's, and so are the measurement, fit, LUT, observers, analysis and model
//! stages: each is called as its subcommand calls it and its result printed by that
//! subcommand's printer, so the demo shows what a researcher running them by hand sees.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use lacelab_pipeline::bake::bake;
use lacelab_pipeline::demo::{
    self, DemoSettings, MEASURED_FABRIC, known_mechanics, measured_fabric, optics_file,
};
use lacelab_pipeline::demo_page::write_demo_index;
use lacelab_pipeline::{analyze, fit, lut, measure, model, observers};
use lacelab_session::{Experiment, Fabric, bundled};
use lacelab_stimuli::{BakeOutcome, BakeScope, BakeSettings};

use super::analyze as cli_analyze;
use super::bake::{BakeBar, print_outcome};
use super::fit as cli_fit;
use super::lut as cli_lut;
use super::measure as cli_measure;
use super::model as cli_model;
use super::observers as cli_observers;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder for everything the demo writes.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Smaller, faster settings (draft cloth preset, short animations, fewer observers).
    #[arg(long)]
    pub quick: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    super::bake::no_display_probe();
    let started = Instant::now();
    let experiment = bundled::lace_curtain();
    let settings = DemoSettings::new(&experiment, args.quick);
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
    let mut stages: Vec<String> = Vec::new();
    let mut stage_started = Instant::now();
    let mut lap = |name: &str| {
        stages.push(format!(
            "{name}: {:.2} s",
            stage_started.elapsed().as_secs_f64()
        ));
        stage_started = Instant::now();
    };

    // Every later stage reads the experiment from disk, exactly as a researcher's copy would be.
    let experiment_dir = dir("experiment")?;
    demo::write_bundled_experiment(&experiment_dir)?;
    println!(
        "wrote the bundled experiment to {}",
        experiment_dir.display()
    );
    let experiment = Experiment::load_dir(&experiment_dir)?;
    let measured_fabric = measured_fabric(&experiment)?;

    println!("\n[1/6] optics: synthetic measurement, fit on all samples, LUT");
    let fabric_optics = optics_stage(&measured_fabric, &dir("optics")?)?;
    lap("optics (measure, fit, LUT)");

    println!(
        "\n[2/6] stimuli: {} curtain animations simulated and rendered",
        experiment.stimuli().len()
    );
    let stimuli_dir = dir("stimuli")?;
    bake_and_print(&experiment, &experiment_dir, &stimuli_dir, &settings.bake)?;
    lap("stimuli (simulate, render)");

    println!(
        "\n[3/6] ratings: {} simulated observers",
        settings.n_observers
    );
    let responses = dir("ratings")?.join("responses.csv");
    let observer_options = observers::SimulateOptions {
        n_observers: settings.n_observers,
        seed: 1,
        output: responses.clone(),
        truth: None,
        specular_reading: lacelab_session::SpecularReading::Text,
        scale_use: lacelab_session::ScaleUse::Even,
    };
    let simulated = observers::simulate(&experiment, &observer_options)?;
    cli_observers::print_simulated(&experiment, &observer_options, &simulated);
    lap("ratings");

    println!("\n[4/6] analysis");
    let analysis_dir = dir("analysis")?;
    let analyze_options = analyze::AnalyzeOptions {
        responses,
        method: None,
        experiment: Some(experiment_dir.clone()),
        model: None,
        scale: None,
        duplicates: lacelab_analysis::DuplicatePolicy::Error,
        stimulus_attributes: None,
        predictors: Vec::new(),
        max_predictors: None,
        bootstrap: settings.bootstrap,
        seed: 1,
        json: None,
        out: Some(analysis_dir.clone()),
        // The ordinal values beside Scheffé's on the page (common thresholds: fast, and the
        // simulated observers use the scale evenly unless told otherwise).
        scaling: analyze::ScalingRequest {
            scalings: vec![
                lacelab_analysis::Scaling::Scheffe,
                lacelab_analysis::Scaling::Ordinal,
            ],
            ..analyze::ScalingRequest::default()
        },
    };
    let analyzed = analyze::analyze(&analyze_options)?;
    cli_analyze::print_outcome(&analyze_options, &analyzed);
    lap("analysis");

    println!("\n[5/6] optic→motion model");
    let model_dir = dir("model")?;
    let model_json = model_dir.join("model.json");
    let export_options = model::ExportOptions {
        fabrics: experiment_dir.join("fabric-catalog.csv"),
        inputs: Vec::new(),
        impressions: Some(model::ImpressionOptions {
            source: analysis_dir.join("analysis.json"),
            attributes: model::ImpressionAttributes::Experiment(experiment_dir.clone()),
            predictors: Vec::new(),
            max_predictors: None,
        }),
        out: model_json.clone(),
        plots: Some(model_dir.clone()),
    };
    let exported = model::export(&export_options)?;
    cli_model::print_export(&export_options, &exported);
    let (known_bend, known_shear) = known_mechanics(&measured_fabric);
    println!(
        "predicting the `{MEASURED_FABRIC}` fabric, which the catalogue does not contain, from its fitted BTDF + its BRDF; its bundled KES values are B = {known_bend:.4} gf·cm²/cm (warp/weft mean), G = {known_shear:.3} gf/(cm·deg):"
    );
    let prediction_json = model_dir.join("prediction.json");
    let predict_options = model::PredictOptions {
        model: model_json,
        optics: fabric_optics,
        json: Some(prediction_json.clone()),
    };
    let predicted = model::predict(&predict_options)?;
    cli_model::print_prediction(&predict_options, &predicted);
    lap("model (export, predict)");

    println!("\n[6/6] the held-out fabric's curtain: KES values vs predicted from its optics");
    let (bend, shear) = demo::predicted_mechanics(&prediction_json)?;
    let held_out_dir = dir("held-out")?;
    let held_out_experiment = held_out_dir.join("experiment");
    demo::write_held_out_experiment(&held_out_experiment, bend, shear)?;
    let held_out = Experiment::load_dir(&held_out_experiment)?;
    let outcome = bake_and_print(
        &held_out,
        &held_out_experiment,
        &held_out_dir.join("stimuli"),
        &settings.bake,
    )?;
    lap("held-out fabric (bake)");

    let facts = demo::facts(
        &experiment,
        &settings,
        outcome.fallback.as_deref(),
        &stages,
        &measured_fabric,
    );
    let index = write_demo_index(out, &demo::layout(), &facts)?;

    println!(
        "\ndemo finished in {:.1} s ({})",
        started.elapsed().as_secs_f64(),
        stages.join(", ")
    );
    println!("open {} to see the stimuli and results", index.display());
    Ok(())
}

/// Bakes a whole experiment with a progress bar and prints what the bake did.
fn bake_and_print(
    experiment: &Experiment,
    experiment_dir: &Path,
    out: &Path,
    settings: &BakeSettings,
) -> anyhow::Result<BakeOutcome> {
    let bar = BakeBar::new()?;
    let outcome = bake(
        experiment,
        experiment_dir,
        out,
        settings,
        BakeScope::WHOLE,
        &mut |p| bar.show(p),
    );
    bar.finish();
    let outcome = outcome?;
    print_outcome(&outcome, out, lacelab_stimuli::Shard::ALL, "lacelab bake");
    Ok(outcome)
}

/// Measures the middle fabric synthetically, fits it on all samples, bakes the LUT; returns
/// a fabric JSON with the fitted BTDF and the fabric's BRDF (reflection is not measured here).
fn optics_stage(fabric: &Fabric, dir: &Path) -> anyhow::Result<PathBuf> {
    let truth = demo::write_truth(fabric, dir)?;
    let measure_options = measure::MeasureOptions {
        model: Some(truth),
        truth: measure::BuiltinTruth::Lace,
        seed: 1,
        noise: 0.02,
        output: optics_file(dir, "gonio.csv"),
    };
    let measured = measure::synth(&measure_options)?;
    cli_measure::print_outcome(&measure_options, &measured);
    let measurement = measure_options.output;
    let fitted = optics_file(dir, "fit.json");
    let fit_options = fit::FitFileOptions {
        data: measurement,
        points: "all".to_owned(),
        output: Some(fitted.clone()),
        models: vec![lacelab_btdf::FitModel::Baseline],
        tau: 0.0,
        rho: 1.0,
        wavelength: None,
        plot: true,
        side: fit::FitSide::Transmission,
        klems_observation: fit::KlemsObservation::Patch,
        aperture_deg: 0.0,
        direct: lacelab_btdf::DirectFit::Auto,
        below_floor: lacelab_btdf::BelowFloor::Floored,
    };
    let fit_outcome = fit::fit_file(&fit_options)?;
    cli_fit::print_outcome(&fit_options, &fit_outcome);
    fit_outcome.convergence_error()?;
    let lut_options = lut::LutOptions {
        fabric: fitted.clone(),
        size: 128,
        output: optics_file(dir, "lut.png"),
        n_directions: 20_000,
        seed: 1,
        sweep: false,
    };
    let report = lut::bake_lut(&lut_options)?;
    cli_lut::print_report(&lut_options, &report);
    demo::write_fitted_optics(fabric, &fitted, dir)
}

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
//! `index.html` then shows all of it (lacelab-pipeline's demo page).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use lacelab_pipeline::demo_page::{DemoFacts, DemoLayout, write_demo_index};
use lacelab_session::{Experiment, Fabric, bundled};
use lacelab_stimuli::BakeSettings;

use super::{analyze, bake, catalog, fit, lut, measure, model, observers};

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
    /// How the stimuli are simulated and rendered (cloth preset, loop, frame size, path).
    bake: BakeSettings,
    n_observers: usize,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let experiment = bundled::lace_curtain();
    let settings = if args.quick {
        Settings {
            bake: BakeSettings::quick(&experiment),
            n_observers: 10,
        }
    } else {
        Settings {
            bake: BakeSettings::standard(&experiment),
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
    write_bundled_experiment(&experiment_dir)?;
    let experiment = Experiment::load_dir(&experiment_dir)?;

    let measured_fabric = experiment
        .fabric(MEASURED_FABRIC)
        .with_context(|| format!("the bundled experiment has no fabric `{MEASURED_FABRIC}`"))?
        .clone();

    println!("\n[1/6] optics: synthetic measurement, fit on all samples, LUT");
    let fabric_optics = optics_stage(&measured_fabric, &dir("optics")?)?;
    lap("optics (measure, fit, LUT)");

    println!(
        "\n[2/6] stimuli: {} curtain animations simulated and rendered",
        experiment.stimuli().len()
    );
    let stimuli_dir = dir("stimuli")?;
    let outcome = bake::bake_with_progress(
        &experiment,
        &experiment_dir,
        &stimuli_dir,
        &settings.bake,
        lacelab_stimuli::BakeScope::WHOLE,
    )?;
    bake::print_outcome(&outcome, &stimuli_dir);
    lap("stimuli (simulate, render)");

    println!(
        "\n[3/6] ratings: {} simulated observers",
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
    lap("ratings");

    println!("\n[4/6] analysis");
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
    lap("analysis");

    println!("\n[5/6] optic→motion model");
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
    let known_bend = 0.5 * (kes.bend_warp + kes.bend_weft);
    println!(
        "predicting the `{MEASURED_FABRIC}` fabric, which the catalogue does not contain, from its fitted BTDF + its BRDF; its bundled KES values are B = {known_bend:.4} gf·cm²/cm (warp/weft mean), G = {:.3} gf/(cm·deg):",
        kes.shear
    );
    let prediction_json = model_dir.join("prediction.json");
    model::run(model::Args {
        command: model::Command::Predict(model::PredictArgs {
            model: model_json,
            optics: fabric_optics,
            json: Some(prediction_json.clone()),
        }),
    })?;
    lap("model (export, predict)");

    println!("\n[6/6] the held-out fabric's curtain: KES values vs predicted from its optics");
    let (bend, shear) = predicted_mechanics(&prediction_json)?;
    let held_out_dir = dir("held-out")?;
    let held_out_experiment = held_out_dir.join("experiment");
    write_held_out_experiment(&held_out_experiment, bend, shear)?;
    let held_out = Experiment::load_dir(&held_out_experiment)?;
    let held_out_stimuli = held_out_dir.join("stimuli");
    let outcome = bake::bake_with_progress(
        &held_out,
        &held_out_experiment,
        &held_out_stimuli,
        &settings.bake,
        lacelab_stimuli::BakeScope::WHOLE,
    )?;
    bake::print_outcome(&outcome, &held_out_stimuli);
    lap("held-out fabric (bake)");

    let layout = DemoLayout {
        stimuli: "stimuli".into(),
        fit_json: format!("optics/{MEASURED_FABRIC}.fit.json"),
        fit_plot: format!("optics/{MEASURED_FABRIC}.fit.png"),
        analysis: "analysis".into(),
        model: "model".into(),
        prediction: "model/prediction.json".into(),
        held_out_stimuli: "held-out/stimuli".into(),
    };
    let b = &settings.bake;
    let mut run_lines = vec![
        format!(
            "{}: cloth preset {}, {:.1} s loops, {}×{} frames, {} observers{}",
            if args.quick { "quick run" } else { "full run" },
            b.cloth_preset,
            b.loop_s,
            b.width,
            b.height,
            settings.n_observers,
            outcome
                .fallback
                .as_ref()
                .map_or(String::new(), |f| format!("; {f}"))
        ),
        "The fabrics, the catalogue and the observers are synthetic stand-ins, not measurements (see experiment/README and the catalogue's notes).".into(),
    ];
    run_lines.extend(stages.iter().cloned());
    let facts = DemoFacts {
        experiment: format!("{} — {}", experiment.id(), experiment.title()),
        run: run_lines,
        held_out: format!(
            "The `{MEASURED_FABRIC}` fabric is not in the catalogue the model was fitted on. Its optics come from the fit above; its KES values are known, so the prediction can be checked."
        ),
        held_out_known: vec![("bend".into(), known_bend), ("shear".into(), kes.shear)],
    };
    let index = write_demo_index(out, &layout, &facts)?;

    println!(
        "\ndemo finished in {:.1} s ({})",
        started.elapsed().as_secs_f64(),
        stages.join(", ")
    );
    println!("open {} to see the stimuli and results", index.display());
    Ok(())
}

/// The bend and shear that `model predict --json` wrote.
fn predicted_mechanics(path: &Path) -> anyhow::Result<(f64, f64)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let value = |name: &str| {
        json["outputs"]
            .as_array()
            .and_then(|o| o.iter().find(|o| o["name"] == name))
            .and_then(|o| o["value"].as_f64())
            .with_context(|| format!("{}: no predicted `{name}`", path.display()))
    };
    let (bend, shear) = (value("bend")?, value("shear")?);
    anyhow::ensure!(
        bend > 0.0 && shear > 0.0,
        "{}: the model predicts a non-positive bend ({bend}) or shear ({shear}) for the held-out fabric, which cannot be simulated",
        path.display()
    );
    Ok((bend, shear))
}

/// Writes a two-stimulus experiment: the held-out fabric with its own KES values (`measured`)
/// and with the predicted bend and shear (`predicted`), same wind seed, same scene.
fn write_held_out_experiment(dir: &Path, bend: f64, shear: f64) -> anyhow::Result<()> {
    let fabric = bundled::FABRICS
        .iter()
        .find(|(path, _)| *path == format!("fabrics/{MEASURED_FABRIC}.toml"))
        .with_context(|| format!("the bundled experiment has no fabric `{MEASURED_FABRIC}`"))?;
    catalog::write_stimulus_experiment(
        dir,
        &format!("{MEASURED_FABRIC}-held-out"),
        &format!("The {MEASURED_FABRIC} fabric: KES values vs predicted from optics"),
        &[
            catalog::StimulusSpec {
                id: "measured",
                fabric: MEASURED_FABRIC,
                bend: None,
                shear: None,
            },
            catalog::StimulusSpec {
                id: "predicted",
                fabric: MEASURED_FABRIC,
                bend: Some(bend),
                shear: Some(shear),
            },
        ],
        &[(MEASURED_FABRIC.to_owned(), fabric.1.to_owned())],
        CURTAIN_SCENE_TOML,
    )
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
        points: "all".to_owned(),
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

//! The pieces of `lacelab demo` (the bundled lace-curtain experiment end to end, headless) that
//! are the demo's own: its settings, the bundled experiment written to disk, the measured
//! fabric's truth and fitted optics, the held-out fabric's two-stimulus experiment from the
//! model's prediction, and the facts and layout of its `index.html` ([`crate::demo_page`]).
//! The stages in between (measurement, fit, LUT, observers, analysis, model) are the other
//! subcommands' code, run on these files.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_session::{Experiment, Fabric, bundled};
use lacelab_stimuli::BakeSettings;

use crate::catalog::{StimulusSpec, write_stimulus_experiment};
use crate::demo_page::{DemoFacts, DemoLayout};

/// The bundled curtain scene (the stimuli's `scene`), embedded like the experiment itself.
const CURTAIN_SCENE_TOML: &str =
    include_str!("../../../experiments/lace-curtain/scenes/curtain.toml");
/// The bundled fabric catalogue the optic→motion model is fitted on.
const FABRIC_CATALOG_CSV: &str =
    include_str!("../../../experiments/lace-curtain/fabric-catalog.csv");

/// The fabric whose optics the demo "measures" and fits.
pub const MEASURED_FABRIC: &str = "middle";

/// Sizes of the demo's stages.
#[derive(Debug, Clone)]
pub struct DemoSettings {
    pub quick: bool,
    /// How the stimuli are simulated and rendered (cloth preset, loop, frame size, path).
    pub bake: BakeSettings,
    pub n_observers: usize,
    /// Bootstrap resamples of the analysis (0: none).
    pub bootstrap: usize,
}

impl DemoSettings {
    /// Quick: draft cloth, short animations, 10 observers, no bootstrap; else the standard bake,
    /// 20 observers, 200 resamples.
    pub fn new(experiment: &Experiment, quick: bool) -> Self {
        if quick {
            DemoSettings {
                quick,
                bake: BakeSettings::quick(experiment),
                n_observers: 10,
                bootstrap: 0,
            }
        } else {
            DemoSettings {
                quick,
                bake: BakeSettings::standard(experiment),
                n_observers: 20,
                bootstrap: 200,
            }
        }
    }
}

/// Writes the bundled experiment (experiment, fabrics, curtain scene, fabric catalogue) into
/// `dir`, so the run can be repeated on, and edited from, files.
pub fn write_bundled_experiment(dir: &Path) -> anyhow::Result<()> {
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
        crate::write_atomic(&path, text.as_bytes())?;
    }
    Ok(())
}

/// The measured fabric of an experiment.
pub fn measured_fabric(experiment: &Experiment) -> anyhow::Result<Fabric> {
    Ok(experiment
        .fabric(MEASURED_FABRIC)
        .with_context(|| format!("the bundled experiment has no fabric `{MEASURED_FABRIC}`"))?
        .clone())
}

/// Writes the measured fabric's BTDF as the truth of the synthetic measurement
/// (`<dir>/middle.truth.json`) and returns its path.
pub fn write_truth(fabric: &Fabric, dir: &Path) -> anyhow::Result<PathBuf> {
    let truth = dir.join(format!("{MEASURED_FABRIC}.truth.json"));
    let text = serde_json::to_string_pretty(&serde_json::json!({ "btdf": fabric.optics.btdf }))?;
    crate::write_atomic(&truth, text.as_bytes())?;
    Ok(truth)
}

/// The files of the optics stage, by name in its folder.
pub fn optics_file(dir: &Path, suffix: &str) -> PathBuf {
    dir.join(format!("{MEASURED_FABRIC}.{suffix}"))
}

/// Writes a fabric JSON with the fitted BTDF of `fitted` (a fit JSON) and the fabric's BRDF
/// (reflection is not measured here) as `<dir>/middle.optics.json`; returns its path.
pub fn write_fitted_optics(fabric: &Fabric, fitted: &Path, dir: &Path) -> anyhow::Result<PathBuf> {
    let fitted_json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fitted)
            .with_context(|| format!("reading {}", fitted.display()))?,
    )
    .with_context(|| format!("parsing {}", fitted.display()))?;
    let optics = dir.join(format!("{MEASURED_FABRIC}.optics.json"));
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "btdf": fitted_json["btdf"],
        "brdf": fabric.optics.brdf,
    }))?;
    crate::write_atomic(&optics, text.as_bytes())?;
    Ok(optics)
}

/// The bend and shear that `model predict --json` wrote.
pub fn predicted_mechanics(path: &Path) -> anyhow::Result<(f64, f64)> {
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
pub fn write_held_out_experiment(dir: &Path, bend: f64, shear: f64) -> anyhow::Result<()> {
    let fabric = bundled::FABRICS
        .iter()
        .find(|(path, _)| *path == format!("fabrics/{MEASURED_FABRIC}.toml"))
        .with_context(|| format!("the bundled experiment has no fabric `{MEASURED_FABRIC}`"))?;
    write_stimulus_experiment(
        dir,
        &format!("{MEASURED_FABRIC}-held-out"),
        &format!("The {MEASURED_FABRIC} fabric: KES values vs predicted from optics"),
        &[
            StimulusSpec {
                id: "measured",
                fabric: MEASURED_FABRIC,
                bend: None,
                shear: None,
            },
            StimulusSpec {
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

/// The known bend (warp/weft mean, gf·cm²/cm) and shear (gf/(cm·deg)) of a fabric.
pub fn known_mechanics(fabric: &Fabric) -> (f64, f64) {
    let kes = &fabric.kes;
    (0.5 * (kes.bend_warp + kes.bend_weft), kes.shear)
}

/// Where the demo's page finds each stage's files, relative to the output folder.
pub fn layout() -> DemoLayout {
    DemoLayout {
        stimuli: "stimuli".into(),
        fit_json: format!("optics/{MEASURED_FABRIC}.fit.json"),
        fit_plot: format!("optics/{MEASURED_FABRIC}.fit.png"),
        analysis: "analysis".into(),
        model: "model".into(),
        prediction: "model/prediction.json".into(),
        held_out_stimuli: "held-out/stimuli".into(),
    }
}

/// The facts the demo's page states: the run's settings (and a renderer fallback, if any), the
/// time per stage (`stages`, one line each) and the held-out fabric's known values.
pub fn facts(
    experiment: &Experiment,
    settings: &DemoSettings,
    fallback: Option<&str>,
    stages: &[String],
    measured: &Fabric,
) -> DemoFacts {
    let b = &settings.bake;
    let (known_bend, known_shear) = known_mechanics(measured);
    let mut run_lines = vec![
        format!(
            "{}: cloth preset {}, {:.1} s loops, {}×{} frames, {} observers{}",
            if settings.quick {
                "quick run"
            } else {
                "full run"
            },
            b.cloth_preset,
            b.loop_s,
            b.width,
            b.height,
            settings.n_observers,
            fallback.map_or(String::new(), |f| format!("; {f}"))
        ),
        "The fabrics, the catalogue and the observers are synthetic stand-ins, not measurements (see experiment/README and the catalogue's notes).".into(),
    ];
    run_lines.extend(stages.iter().cloned());
    DemoFacts {
        experiment: format!("{} — {}", experiment.id(), experiment.title()),
        run: run_lines,
        held_out: format!(
            "The `{MEASURED_FABRIC}` fabric is not in the catalogue the model was fitted on. Its optics come from the fit above; its KES values are known, so the prediction can be checked."
        ),
        held_out_known: vec![("bend".into(), known_bend), ("shear".into(), known_shear)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_written_bundled_experiment_loads() {
        let dir = tempfile::tempdir().expect("test");
        write_bundled_experiment(dir.path()).expect("test");
        let experiment = Experiment::load_dir(dir.path()).expect("test");
        assert!(measured_fabric(&experiment).is_ok());
        assert!(dir.path().join("fabric-catalog.csv").is_file());
    }

    #[test]
    fn a_prediction_without_bend_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().expect("test");
        let path = dir.path().join("prediction.json");
        std::fs::write(&path, r#"{"outputs": [{"name": "shear", "value": 1.0}]}"#).expect("test");
        let e = predicted_mechanics(&path).expect_err("test");
        assert!(e.to_string().contains("prediction.json") && e.to_string().contains("bend"));
    }

    #[test]
    fn a_non_positive_prediction_cannot_be_simulated() {
        let dir = tempfile::tempdir().expect("test");
        let path = dir.path().join("prediction.json");
        std::fs::write(
            &path,
            r#"{"outputs": [{"name": "bend", "value": -0.1}, {"name": "shear", "value": 1.0}]}"#,
        )
        .expect("test");
        assert!(predicted_mechanics(&path).is_err());
    }
}

//! Baking an experiment's stimuli (`lacelab bake`, and the bakes inside `catalog` and `demo`):
//! [`bake`] chooses the GPU where the settings ask for the realtime path and hands the work to
//! lacelab-stimuli, reporting each stimulus and frame through a callback; [`apply_plan`] puts the
//! planner's cloth and render choices into the settings.

use std::path::Path;

use lacelab_render::{GpuContext, RenderPath};
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeOutcome, BakeScope, BakeSettings, Progress, bake_shard};

use crate::plan::{Choice, Stage};

/// The settings a bake starts from: `BakeSettings::quick` (draft cloth, 1 s loop, 160×120) or
/// `BakeSettings::standard`.
pub fn base_settings(experiment: &Experiment, quick: bool) -> BakeSettings {
    if quick {
        BakeSettings::quick(experiment)
    } else {
        BakeSettings::standard(experiment)
    }
}

/// Bakes `experiment` (loaded from `experiment_dir`) into `out`, on the GPU where the settings
/// ask for the realtime path and an adapter exists. `on_progress` hears of every stimulus
/// started, frame rendered, stimulus reused or taken from the cache.
pub fn bake(
    experiment: &Experiment,
    experiment_dir: &Path,
    out: &Path,
    settings: &BakeSettings,
    scope: BakeScope<'_>,
    on_progress: &mut dyn FnMut(Progress),
) -> anyhow::Result<BakeOutcome> {
    let gpu = gpu_for(settings)?;
    Ok(bake_shard(
        experiment,
        experiment_dir,
        out,
        settings,
        gpu.as_ref(),
        scope,
        on_progress,
    )?)
}

/// The GPU context a bake with these settings draws on: one where the settings ask for the
/// realtime path and an adapter exists (`None` otherwise; the bake then says it fell back).
/// Several bakes (the catalogue's, one per light) share one.
pub fn gpu_for(settings: &BakeSettings) -> anyhow::Result<Option<GpuContext>> {
    Ok(if settings.path == RenderPath::Realtime {
        GpuContext::new()?
    } else {
        None
    })
}

/// Puts the planner's cloth and render choices into the bake settings.
pub fn apply_plan(settings: &mut BakeSettings, choices: &[Choice]) -> anyhow::Result<()> {
    for c in choices {
        let k = &c.chosen.knobs;
        match c.stage {
            Stage::Cloth => {
                let name = k["preset"].as_str().unwrap_or_default();
                settings.cloth_preset = name
                    .parse::<lacelab_cloth::Preset>()
                    .map_err(|e| anyhow::anyhow!("the plan names cloth preset {name:?}: {e}"))?;
            }
            Stage::Render => {
                let n = |key: &str| k[key].as_u64().and_then(|v| u32::try_from(v).ok());
                if k["path"] == "accurate" {
                    settings.path = RenderPath::Accurate;
                    if let Some(v) = n("samples_per_axis") {
                        settings.accurate.samples_per_axis = v;
                    }
                    if let Some(v) = n("lobe_samples") {
                        settings.accurate.lobe_samples = v;
                    }
                } else {
                    settings.path = RenderPath::Realtime;
                    if let Some(v) = n("lut_size") {
                        settings.realtime.lut_size = v as usize;
                    }
                    if let Some(v) = n("msaa") {
                        settings.realtime.msaa = v;
                    }
                }
            }
            // The bake neither fits nor bakes a BTDF LUT of its own.
            Stage::Lut | Stage::Fit => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Candidate;

    fn choice(stage: Stage, knobs: serde_json::Value) -> Choice {
        Choice {
            stage,
            chosen: Candidate {
                stage,
                setting: String::new(),
                knobs,
                cost: 1.0,
                cost_unit: "s",
                errors: Default::default(),
            },
            bound_by: Vec::new(),
        }
    }

    #[test]
    fn a_plan_sets_the_cloth_preset_and_the_render_knobs() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let mut settings = base_settings(&experiment, true);
        let choices = [
            choice(Stage::Cloth, serde_json::json!({"preset": "reference"})),
            choice(
                Stage::Render,
                serde_json::json!({"path": "accurate", "samples_per_axis": 3, "lobe_samples": 5}),
            ),
        ];
        apply_plan(&mut settings, &choices).expect("test");
        assert_eq!(settings.cloth_preset, lacelab_cloth::Preset::Reference);
        assert_eq!(settings.path, RenderPath::Accurate);
        assert_eq!(settings.accurate.samples_per_axis, 3);
        assert_eq!(settings.accurate.lobe_samples, 5);
    }

    #[test]
    fn a_plan_naming_an_unknown_preset_is_an_error() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let mut settings = base_settings(&experiment, true);
        let choices = [choice(
            Stage::Cloth,
            serde_json::json!({"preset": "fastest"}),
        )];
        let e = apply_plan(&mut settings, &choices).expect_err("test");
        assert!(e.to_string().contains("fastest"), "{e}");
    }
}

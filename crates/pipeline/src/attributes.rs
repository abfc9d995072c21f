//! The attributes of an experiment's stimuli that the impression models regress on: each
//! stimulus's bend and shear (KES, or the optic→motion model's prediction where the experiment
//! says `"model"`) and its fabric's optical summary; and the choice of candidate predictors.

use std::collections::BTreeMap;

use anyhow::{Context as _, bail};
use lacelab_analysis::{FeatureTable, MOTION_FEATURES, OPTICAL_FEATURES, OpticMotionModel};
use lacelab_session::Experiment;

/// Per-stimulus attributes computed from an experiment: a value is absent where it cannot be
/// computed, and a note says which and why.
#[derive(Debug, Clone, PartialEq)]
pub struct StimulusAttributes {
    pub source: String,
    /// (stimulus id, attribute → value), in the experiment's stimulus order.
    pub rows: Vec<(String, BTreeMap<String, f64>)>,
    pub notes: Vec<String>,
}

/// Every attribute name an experiment supplies: motion, then optics.
pub fn experiment_attribute_names() -> Vec<String> {
    MOTION_FEATURES
        .iter()
        .chain(OPTICAL_FEATURES.iter())
        .map(|s| (*s).to_owned())
        .collect()
}

/// Bend and shear (KES, or from `model` where the experiment says `"model"`) and the optical
/// summary (`lacelab_btdf::optical_summary` of the fabric's BTDF and BRDF) of every stimulus.
pub fn stimulus_attributes(
    experiment: &Experiment,
    source: &str,
    model: Option<&OpticMotionModel>,
) -> StimulusAttributes {
    let mut rows = Vec::new();
    let mut notes = Vec::new();
    for (i, stimulus) in experiment.stimuli().iter().enumerate() {
        let mut values = BTreeMap::new();
        match experiment.fabric(&stimulus.fabric) {
            Some(fabric) => {
                let s =
                    lacelab_btdf::optical_summary(&fabric.optics.btdf, Some(&fabric.optics.brdf));
                let optics = [
                    s.specular_reflectance,
                    s.diffuse_reflectance,
                    s.directional_transmittance,
                    s.diffuse_transmittance,
                ];
                for (name, v) in OPTICAL_FEATURES.iter().zip(optics) {
                    if v.is_finite() {
                        values.insert((*name).to_owned(), v);
                    } else {
                        notes.push(format!(
                            "stimulus {}: fabric `{}` gives {name} = {v}: left out",
                            stimulus.id, stimulus.fabric
                        ));
                    }
                }
            }
            None => notes.push(format!(
                "stimulus {}: fabric `{}` has no optics here: its optical attributes are missing",
                stimulus.id, stimulus.fabric
            )),
        }
        let (bend, shear) = experiment.stimulus_kes(i);
        for (column, value) in MOTION_FEATURES.iter().zip([bend, shear]) {
            match value {
                Some(v) => {
                    values.insert((*column).to_owned(), v);
                }
                None => match model.map(|m| predict_motion(m, column, &values)) {
                    Some(Ok((v, warnings))) => {
                        for w in warnings {
                            notes.push(format!(
                                "stimulus {}: {column} from the optic→motion model: {w}",
                                stimulus.id
                            ));
                        }
                        values.insert((*column).to_owned(), v);
                    }
                    Some(Err(e)) => notes.push(format!(
                        "stimulus {}: {column} is \"model\" and the model cannot predict it ({e}): missing",
                        stimulus.id
                    )),
                    None => notes.push(format!(
                        "stimulus {}: {column} is \"model\" in the experiment and no --model was given: missing",
                        stimulus.id
                    )),
                },
            }
        }
        rows.push((stimulus.id.clone(), values));
    }
    StimulusAttributes {
        source: source.to_owned(),
        rows,
        notes,
    }
}

/// The model's prediction of the output fitted to table column `column`.
fn predict_motion(
    model: &OpticMotionModel,
    column: &str,
    features: &BTreeMap<String, f64>,
) -> anyhow::Result<(f64, Vec<String>)> {
    let output = model
        .outputs
        .iter()
        .find(|o| o.column == column)
        .with_context(|| format!("the model has no output for `{column}`"))?;
    Ok(output.predict(features)?)
}

impl StimulusAttributes {
    /// The table of the stimuli that have every one of `names`; a stimulus missing one is left
    /// out and named in the returned notes (never filled with a made-up value).
    pub fn table(&self, names: &[String]) -> (FeatureTable, Vec<String>) {
        let mut table = FeatureTable {
            source: self.source.clone(),
            ids: Vec::new(),
            names: names.to_vec(),
            columns: vec![Vec::new(); names.len()],
        };
        let mut notes = Vec::new();
        for (id, values) in &self.rows {
            let missing: Vec<&str> = names
                .iter()
                .filter(|n| !values.contains_key(*n))
                .map(String::as_str)
                .collect();
            if !missing.is_empty() {
                notes.push(format!(
                    "stimulus {id} is left out of the impression models: no {}",
                    missing.join(", ")
                ));
                continue;
            }
            table.ids.push(id.clone());
            for (k, n) in names.iter().enumerate() {
                table.columns[k].push(values[n]);
            }
        }
        (table, notes)
    }
}

/// The candidate predictors: `requested` (`all` = every available name), checked against
/// `available`; `default` when none are requested.
pub fn candidate_predictors(
    requested: &[String],
    available: &[String],
    default: &[String],
) -> anyhow::Result<Vec<String>> {
    let list = match requested {
        [] => default.to_vec(),
        [all] if all == "all" => available.to_vec(),
        list => list.to_vec(),
    };
    for name in &list {
        if !available.contains(name) {
            bail!(
                "unknown predictor `{name}` (available: {})",
                available.join(", ")
            );
        }
    }
    Ok(list)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn candidate_predictors_default_all_and_unknown() {
        let available = names(&["a", "b", "c"]);
        let default = names(&["a"]);
        assert_eq!(
            candidate_predictors(&[], &available, &default).expect("test"),
            default
        );
        assert_eq!(
            candidate_predictors(&names(&["all"]), &available, &default).expect("test"),
            available
        );
        let e = candidate_predictors(&names(&["d"]), &available, &default).expect_err("test");
        assert!(e.to_string().contains("unknown predictor `d`"), "{e}");
    }

    #[test]
    fn the_bundled_stimuli_have_every_experiment_attribute() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let attributes = stimulus_attributes(&experiment, "bundled", None);
        assert!(attributes.notes.is_empty(), "{:?}", attributes.notes);
        let (table, notes) = attributes.table(&experiment_attribute_names());
        assert!(notes.is_empty(), "{notes:?}");
        assert_eq!(table.ids.len(), experiment.stimuli().len());
    }
}

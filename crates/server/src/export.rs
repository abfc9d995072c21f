//! The store written out as the window's files: per participant `<id>.csv` and `<id>.json`
//! in the format `lacelab analyze` reads (docs/formats.md), byte for byte as the response log
//! writes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use lacelab_session::stored::{new_metadata, write_log_files};
use lacelab_session::{Experiment, ParticipantId, SessionRun};

use crate::store::{Store, StoreError, schedule_of};

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exported {
    pub participant: String,
    pub csv: PathBuf,
    pub trials: usize,
    pub complete: bool,
}

/// Writes every participant of `store` into `dir`.
pub async fn export(
    store: &Store,
    experiment: &Experiment,
    dir: &Path,
) -> Result<Vec<Exported>, StoreError> {
    let invalid = |m: String| StoreError::Invalid(m);
    let mut out = Vec::new();
    for p in store.participants().await? {
        let id = ParticipantId::new(&p.id).map_err(|e| invalid(e.to_string()))?;
        let schedule = schedule_of(experiment, &p)?;
        if p.experiment_hash != experiment.hash() || p.schedule_seed != schedule.seed() {
            return Err(invalid(format!(
                "participant {id} was recorded for another version of the experiment (hash {})",
                p.experiment_hash
            )));
        }
        // After a restart the files show the run from its first sitting on, numbered from 1:
        // the same files as for a participant who started there (the earlier run's trials
        // stay in the store's set-aside tables).
        let offset = p.first_sitting.saturating_sub(1);
        let mut trials = store.trials_of(&p.id).await?;
        for t in &mut trials {
            t.session -= offset;
        }
        let mut sittings = store.sittings_of(&p.id).await?;
        sittings.retain(|s| s.sitting >= p.first_sitting);
        for s in &mut sittings {
            s.sitting -= offset;
        }
        let mut metadata =
            new_metadata(experiment, &schedule, p.age_band.clone(), p.gender.clone());
        metadata.sessions = sittings
            .iter()
            .map(|s| {
                // A sitting ends with its last stored trial (the browser sends no goodbye).
                let ended_at = trials
                    .iter()
                    .filter(|t| t.session == s.sitting)
                    .map(|t| t.timestamp.clone())
                    .next_back();
                let stimuli: BTreeMap<String, String> =
                    serde_json::from_str(&s.stimuli).unwrap_or_default();
                SessionRun {
                    session: s.sitting,
                    started_at: s.started_at.clone(),
                    ended_at,
                    first_trial: s.first_trial,
                    repair: None,
                    stimuli,
                    // The window's per-trial meter; the page's own presentation records are
                    // kept per trial in the store (`trials.presentation`), in their own shape.
                    presentation: Vec::new(),
                }
            })
            .collect();
        metadata.completed_at = p.completed_at.clone();
        let paths = write_log_files(dir, experiment, &schedule, &trials, &metadata)
            .map_err(|e| invalid(format!("writing {id}'s files into {}: {e}", dir.display())))?;
        out.push(Exported {
            participant: p.id,
            csv: paths.csv,
            trials: trials.len(),
            complete: trials.len() == schedule.len(),
        });
    }
    Ok(out)
}

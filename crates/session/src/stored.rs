//! The response log's files written from judgements kept elsewhere (the online server's
//! database): the same rows, CSV and metadata JSON bytes that [`ResponseLog`](crate::ResponseLog)
//! writes, so `lacelab analyze` and a later `ResponseLog::open` read them unchanged.
//!
//! The rules a judgement must satisfy are the log's: one rating per word pair, each on the
//! scale, for a trial of the participant's schedule.

use std::path::Path;
use std::time::SystemTime;

use crate::design::Schedule;
use crate::experiment::Experiment;
use crate::log::{LogPaths, METADATA_FORMAT, ResponseRow, SessionMetadata, write_responses_csv};

/// Why a trial's ratings are refused, in words for the client that sent them.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RatingError {
    #[error("trial index {index} is outside the schedule (0..{n_trials})")]
    NoSuchTrial { index: usize, n_trials: usize },
    #[error("unknown word pair `{0}`")]
    UnknownWordPair(String),
    #[error("no rating for word pair `{0}`")]
    MissingWordPair(String),
    #[error("rating {rating} for `{word_pair}` is off the scale {scale}")]
    OffScale {
        word_pair: String,
        rating: i64,
        /// The scale's ratings in words ("−2..2", "−1 or 1").
        scale: String,
    },
}

/// The ratings of one trial given as (word pair id, rating) in any order, checked and put in
/// the experiment's word-pair order.
pub fn ordered_ratings<'a>(
    experiment: &Experiment,
    given: impl IntoIterator<Item = (&'a str, i64)>,
) -> Result<Vec<i32>, RatingError> {
    let pairs = experiment.word_pairs();
    let mut out: Vec<Option<i32>> = vec![None; pairs.len()];
    for (id, rating) in given {
        let index = pairs
            .iter()
            .position(|w| w.id == id)
            .ok_or_else(|| RatingError::UnknownWordPair(id.to_owned()))?;
        let on_scale = i32::try_from(rating).is_ok_and(|r| experiment.scale().contains(r));
        if !on_scale {
            return Err(RatingError::OffScale {
                word_pair: id.to_owned(),
                rating,
                scale: experiment.scale().describe(),
            });
        }
        out[index] = Some(rating as i32);
    }
    out.iter()
        .zip(pairs)
        .map(|(r, w)| r.ok_or_else(|| RatingError::MissingWordPair(w.id.clone())))
        .collect()
}

/// One stored judgement set: trial `index` (0-based) of the schedule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredTrial {
    pub index: usize,
    /// In the experiment's word-pair order.
    pub ratings: Vec<i32>,
    /// 1-based sitting.
    pub session: u32,
    pub response_ms: Option<u32>,
    /// RFC 3339, UTC.
    pub timestamp: String,
}

/// The CSV rows of `trial` exactly as [`ResponseLog::append`](crate::ResponseLog::append) writes
/// them.
pub fn trial_rows(
    experiment: &Experiment,
    schedule: &Schedule,
    trial: &StoredTrial,
) -> Result<Vec<ResponseRow>, RatingError> {
    let n_trials = schedule.len();
    let pair = *schedule
        .trials()
        .get(trial.index)
        .ok_or(RatingError::NoSuchTrial {
            index: trial.index,
            n_trials,
        })?;
    let stimuli = experiment.stimuli();
    Ok(experiment
        .word_pairs()
        .iter()
        .zip(&trial.ratings)
        .map(|(w, &rating)| ResponseRow {
            participant: schedule.participant().to_string(),
            trial: trial.index + 1,
            first: stimuli[pair.first].id.clone(),
            second: stimuli[pair.second].id.clone(),
            word_pair: w.id.clone(),
            rating,
            session: trial.session,
            response_ms: trial.response_ms,
            timestamp: Some(trial.timestamp.clone()),
        })
        .collect())
}

/// The metadata a new log of `schedule` starts with (no sittings yet).
pub fn new_metadata(
    experiment: &Experiment,
    schedule: &Schedule,
    age_band: Option<String>,
    gender: Option<String>,
) -> SessionMetadata {
    SessionMetadata {
        format: METADATA_FORMAT.to_owned(),
        participant: schedule.participant().to_string(),
        age_band,
        gender,
        experiment_id: experiment.id().to_owned(),
        experiment_hash: experiment.hash().to_owned(),
        method: experiment.method().name().to_owned(),
        schedule_seed: schedule.seed(),
        judge: schedule.judge_assigned().then_some(schedule.judge()),
        n_trials: schedule.len(),
        lacelab_version: env!("CARGO_PKG_VERSION").to_owned(),
        sessions: Vec::new(),
        completed_at: None,
    }
}

/// The metadata file's text, as the log writes it.
pub fn metadata_text(metadata: &SessionMetadata) -> String {
    let mut text = serde_json::to_string_pretty(metadata).unwrap_or_default();
    text.push('\n');
    text
}

/// A time as the log writes it (RFC 3339, UTC, milliseconds).
pub fn rfc3339(time: SystemTime) -> String {
    crate::log::now_rfc3339(time)
}

/// Writes `<id>.csv` and `<id>.json` for `metadata`'s participant into `dir` (each through a
/// temporary file renamed into place). `trials` must be the schedule's first trials in order.
pub fn write_log_files(
    dir: &Path,
    experiment: &Experiment,
    schedule: &Schedule,
    trials: &[StoredTrial],
    metadata: &SessionMetadata,
) -> std::io::Result<LogPaths> {
    let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidData, m);
    let mut rows = Vec::with_capacity(trials.len() * experiment.word_pairs().len());
    for (k, trial) in trials.iter().enumerate() {
        if trial.index != k {
            return Err(invalid(format!(
                "participant {}: trial {} stored where trial {} was expected",
                schedule.participant(),
                trial.index + 1,
                k + 1
            )));
        }
        rows.extend(trial_rows(experiment, schedule, trial).map_err(|e| invalid(e.to_string()))?);
    }
    std::fs::create_dir_all(dir)?;
    let paths = LogPaths::new(dir, schedule.participant());
    let mut csv = Vec::new();
    write_responses_csv(&rows, &mut csv)?;
    replace(&paths.csv, &csv)?;
    replace(&paths.metadata, metadata_text(metadata).as_bytes())?;
    Ok(paths)
}

fn replace(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let tmp = path.with_extension("export.tmp");
    let mut file = std::fs::File::create(&tmp)?;
    file.write_all(bytes)?;
    file.sync_all()?;
    std::fs::rename(&tmp, path)
}

//! Error types. Every error that comes from a file names the file, the line and the field.

use std::path::PathBuf;

/// An experiment or fabric file could not be read or is not a valid experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The file exists but says something that is not a valid experiment (or fabric).
    #[error("{}:{line}: {field}: {message}", file.display())]
    Invalid {
        /// The file, as given (a path under the experiment folder, or `bundled:…`).
        file: PathBuf,
        /// 1-based line of the offending value (or of the table it belongs in).
        line: usize,
        /// Dotted key path of the offending field, e.g. `stimuli[3].fabric`.
        field: String,
        /// What is wrong, in words.
        message: String,
    },
    /// The file could not be read at all.
    #[error("cannot read {}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// A schedule cannot be built for this participant.
#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    /// The participant id is not usable as a file name and CSV value.
    #[error("participant id `{id}`: {reason} (use 1–64 letters, digits, `-` or `_`, e.g. `P07`)")]
    BadParticipantId { id: String, reason: &'static str },
    /// Methods that deal pairs out over judges or counterbalance sides need a judge number.
    #[error(
        "participant id `{id}` has no judge number: method `{method}` deals pairs out by judge \
         number, so the id must end in digits (e.g. `P07`)"
    )]
    NeedsJudgeNumber { id: String, method: &'static str },
}

/// The response log refused to open, or a write failed.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Another live process holds the participant's lock.
    #[error(
        "{}: participant `{participant}` is already being recorded by another process{} — \
         close that session first",
        path.display(),
        pid.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    Locked {
        path: PathBuf,
        participant: String,
        pid: Option<u32>,
    },
    /// The existing log was written for a different experiment (or schedule seed).
    #[error(
        "{}: this log belongs to another experiment ({found}); this session is {expected}. \
         Nothing was changed: use another --data folder or participant id",
        path.display()
    )]
    ExperimentMismatch {
        path: PathBuf,
        expected: Box<LogIdentity>,
        found: Box<LogIdentity>,
    },
    /// The metadata names another participant than its file name.
    #[error("{}: metadata is for participant `{found}`, not `{expected}`", path.display())]
    ParticipantMismatch {
        path: PathBuf,
        expected: String,
        found: String,
    },
    /// A responses file exists without its metadata, so it cannot be checked.
    #[error(
        "{}: responses exist but their metadata {} is missing, so they cannot be checked \
         against this experiment; nothing was changed",
        csv.display(),
        metadata.display()
    )]
    MissingMetadata { csv: PathBuf, metadata: PathBuf },
    /// The metadata file does not parse.
    #[error("{}: metadata does not parse: {message}", path.display())]
    BadMetadata { path: PathBuf, message: String },
    /// A complete line of the responses file does not fit the schedule: refuse, change nothing.
    #[error("{}:{line}: {field}: {message}; nothing was changed", path.display())]
    Diverged {
        path: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    /// `append` was called with the wrong number of ratings or a rating off the scale.
    #[error("trial {trial}: {message}")]
    BadRatings { trial: usize, message: String },
    /// `append` was called after the last trial.
    #[error("all {n_trials} trials are already answered")]
    Complete { n_trials: usize },
    /// Writing a trial failed (disk full, I/O error, fsync failed, read-only folder): the trial
    /// is not acknowledged.
    #[error(
        "{}: trial {trial} was not recorded: {source}{}",
        path.display(),
        if *rolled_back {
            "; nothing of it was kept — fix the cause (e.g. free disk space) and answer it again"
        } else {
            "; part of it may be on disk and could not be taken back — fix the cause and \
             reopen the log, which keeps the trial only if all its rows reached the disk"
        }
    )]
    NotRecorded {
        path: PathBuf,
        /// 1-based trial number.
        trial: usize,
        /// The file is back to its length before the write (so `append` can be retried).
        rolled_back: bool,
        #[source]
        source: std::io::Error,
    },
    /// An earlier write failed and could not be taken back: nothing more is written.
    #[error(
        "{}: an earlier write failed and could not be taken back, so trial {trial} is not \
         written; reopen the log to repair it",
        path.display()
    )]
    NeedsReopen { path: PathBuf, trial: usize },
    /// The lock file was deleted or replaced while this writer held it, so another writer may
    /// be recording the same participant: nothing more is written.
    #[error(
        "{}: the lock file of participant `{participant}` was deleted or replaced while this \
         session was recording, so another session may be writing the same log; nothing more \
         is written — close the other session, then reopen"
    , path.display())]
    LockLost { path: PathBuf, participant: String },
}

/// What a log belongs to: experiment id and hash, schedule seed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogIdentity {
    pub experiment_id: String,
    pub experiment_hash: String,
    pub schedule_seed: u64,
}

impl std::fmt::Display for LogIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}, {}, seed {}",
            self.experiment_id, self.experiment_hash, self.schedule_seed
        )
    }
}

/// Simulated observers cannot be run on this experiment.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error(
        "stimulus `{stimulus}`: {field} comes from the optic→motion model, which the simulated \
         observers cannot evaluate; give it in KES units in the experiment file"
    )]
    UnresolvedMechanics {
        stimulus: String,
        field: &'static str,
    },
    #[error("stimulus `{stimulus}`: {field} = {value} must be a positive number")]
    BadFeature {
        stimulus: String,
        field: &'static str,
        value: f64,
    },
    #[error("need at least one observer")]
    NoObservers,
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
}

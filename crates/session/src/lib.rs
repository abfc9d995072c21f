//! Rating-session logic for lacelab, with no GUI types.
//!
//! An [`Experiment`] (parsed from `experiment.toml` + `fabrics/*.toml`, valid by construction;
//! [`bundled::lace_curtain`] is the default) yields, per participant, a [`Schedule`]: the trials
//! of its Scheffé design in a randomised order that is a pure function of (experiment, seed,
//! participant id). A [`ResponseLog`] records the answers crash-safely (append-only CSV,
//! fsync per trial, lock file, exact resume). [`simulate_observers`] produces the same CSV from
//! simulated observers with known latent impressions.
//!
//! Rating sign (docs/formats.md): a rating r > 0 for the trial (first, second) on word pair w means
//! the *first-presented* stimulus shows more of w's positive pole.

pub mod bundled;
mod design;
mod error;
mod experiment;
mod fabric;
pub mod font;
mod log;
mod log_fs;
mod observers;
pub mod online;
mod presentation;
mod source;
pub mod stored;

pub use design::{
    ParticipantId, Schedule, Trial, adjacent_repeats, design_pairs, judges_per_replicate,
};
pub use error::{ExperimentError, LogError, LogIdentity, ScheduleError, SimulateError};
pub use experiment::{
    EXPERIMENT_FILE, Experiment, Mechanics, Method, Presentation, Scale, Stimulus, WordPair,
};
pub use fabric::{Fabric, Lace, Optics, Yarn};
pub use log::{
    LogPaths, OpenReport, ParticipantInfo, RESPONSES_HEADER, Repair, ResponseLog, ResponseRow,
    SessionMetadata, SessionRun, write_responses_csv,
};
pub use log_fs::{FaultyFs, FileIdentity, LogFile, LogFs, ReadOnly, StdFs, WriteFault};
pub use observers::{
    FEATURES, ObserverConfig, ObserverTruth, ScaleUse, Simulation, SpecularReading, StimulusTruth,
    THRESHOLD_SHIFT, Truth, WordPairTruth, coefficients_for, coefficients_for_reading,
    design_balance, simulate_observers,
};
pub use online::{Completion, JudgeNumbers, OnlineSettings, Returning};
pub use presentation::{
    DEFAULT_ISI_S, DEFAULT_MAX_DROPPED, PassTimes, TrialPresentation, ViewPresentation,
    flagged_trials,
};

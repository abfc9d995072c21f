//! The response log: nothing answered is ever lost.
//!
//! Per participant, in the data folder:
//!
//! - `<id>.csv` — the responses, append-only, docs/formats.md format with all optional columns
//!   (`participant,trial,first,second,word_pair,rating,session,response_ms,timestamp`), one row
//!   per word pair, the rows of one trial written by one `write` and fsynced before
//!   [`ResponseLog::append`] returns — so a trial is acknowledged only once it is on disk.
//! - `<id>.json` — session metadata ([`SessionMetadata`]), replaced atomically (write, fsync,
//!   rename, fsync folder).
//! - `<id>.lock` — held with an exclusive `flock` while a writer is open. The kernel drops the
//!   lock when its process dies, so a lock left by a killed process is taken over without any
//!   race; the file keeps the holder's pid, which says who holds it (for the message) and, if
//!   it is still there when the lock is free, that the last writer was killed. The file is never
//!   deleted (deleting a lock file lets two writers lock two different files).
//! - `<id>.torn` — bytes cut from the end of the CSV by a repair, kept with a note.
//!
//! Every file operation goes through a [`LogFs`] ([`StdFs`] by default; tests put a
//! fault-injecting [`FaultyFs`](crate::FaultyFs) there). A failed write of a trial is rolled back
//! (the CSV is cut back to its length before the write and synced), so the trial can simply be
//! answered again; when even the rollback fails the log refuses further writes and the next
//! open repairs it. The CSV itself is `flock`ed too, so a second writer is refused even when the
//! lock file was deleted by hand; a writer whose lock file was deleted or replaced stops writing.
//!
//! Opening an existing log checks the metadata (experiment hash, schedule seed, participant)
//! and every complete CSV line against the schedule; a mismatch is refused and nothing is
//! changed. A torn last line, or the rows of a last trial that was never completed, were never
//! acknowledged: they are moved to `<id>.torn` and the trial is asked again.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::design::{ParticipantId, Schedule};
use crate::error::{LogError, LogIdentity};
use crate::experiment::{Experiment, Scale};
use crate::log_fs::{FileIdentity, LogFile, LogFs, StdFs};
use crate::presentation::TrialPresentation;

/// Header of every responses CSV lacelab writes.
pub const RESPONSES_HEADER: &str =
    "participant,trial,first,second,word_pair,rating,session,response_ms,timestamp";

pub(crate) const METADATA_FORMAT: &str = "lacelab-session-v1";

/// One judgement: one word pair of one trial.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ResponseRow {
    pub participant: String,
    /// 1-based trial number in the participant's schedule.
    pub trial: usize,
    /// Stimulus id presented first (left).
    pub first: String,
    /// Stimulus id presented second (right).
    pub second: String,
    pub word_pair: String,
    /// Rating on the symmetric scale; > 0 means `first` shows more of the positive pole.
    pub rating: i32,
    /// 1-based number of the sitting in which the judgement was given.
    pub session: u32,
    /// Time from the start of the trial to the answer, if measured.
    pub response_ms: Option<u32>,
    /// Wall-clock time of the answer (RFC 3339, UTC), if recorded.
    pub timestamp: Option<String>,
}

impl ResponseRow {
    /// Append this row as one CSV line (no quoting is needed: ids are `[A-Za-z0-9_-]`).
    pub fn write_line(&self, out: &mut String) {
        use std::fmt::Write as _;
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},",
            self.participant,
            self.trial,
            self.first,
            self.second,
            self.word_pair,
            self.rating,
            self.session
        );
        if let Some(ms) = self.response_ms {
            let _ = write!(out, "{ms}");
        }
        out.push(',');
        if let Some(ts) = &self.timestamp {
            out.push_str(ts);
        }
        out.push('\n');
    }
}

/// Write a whole responses CSV (header + rows) to `out`.
pub fn write_responses_csv(rows: &[ResponseRow], mut out: impl Write) -> std::io::Result<()> {
    let mut text = String::with_capacity(64 * (rows.len() + 1));
    text.push_str(RESPONSES_HEADER);
    text.push('\n');
    for row in rows {
        row.write_line(&mut text);
    }
    out.write_all(text.as_bytes())
}

/// Optional, self-reported participant information stored in the metadata.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ParticipantInfo {
    pub age_band: Option<String>,
    pub gender: Option<String>,
}

/// `<id>.json`: who, which experiment, which sittings.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionMetadata {
    pub format: String,
    /// Anonymous participant id.
    pub participant: String,
    pub age_band: Option<String>,
    pub gender: Option<String>,
    pub experiment_id: String,
    pub experiment_hash: String,
    pub method: String,
    pub schedule_seed: u64,
    /// The judge number the schedule was dealt by, present only when it was assigned (the
    /// online server numbers ids without trailing digits) rather than read from the id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub judge: Option<u64>,
    pub n_trials: usize,
    pub lacelab_version: String,
    pub sessions: Vec<SessionRun>,
    /// Set when the last trial was answered.
    pub completed_at: Option<String>,
}

/// One sitting (an open of the log).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionRun {
    pub session: u32,
    pub started_at: String,
    /// `None` while open, or when the sitting ended by a crash.
    pub ended_at: Option<String>,
    /// 1-based trial the sitting started at.
    pub first_trial: usize,
    /// What a repair at the start of this sitting did, in words.
    pub repair: Option<String>,
    /// The stimuli this sitting showed: stimulus id → the content key of its baked frames
    /// (the bake manifest's), so every judgement traces to the exact pixels.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub stimuli: BTreeMap<String, String>,
    /// What each trial of this sitting was shown, as the window measured it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub presentation: Vec<TrialPresentation>,
}

/// The files of one participant's log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogPaths {
    pub csv: PathBuf,
    pub metadata: PathBuf,
    pub lock: PathBuf,
    pub torn: PathBuf,
}

impl LogPaths {
    pub fn new(dir: &Path, participant: &ParticipantId) -> LogPaths {
        let id = participant.as_str();
        LogPaths {
            csv: dir.join(format!("{id}.csv")),
            metadata: dir.join(format!("{id}.json")),
            lock: dir.join(format!("{id}.lock")),
            torn: dir.join(format!("{id}.torn")),
        }
    }
}

/// A repair made when the log was opened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Repair {
    /// Bytes cut from the end of the CSV (and appended to `saved_to`).
    pub bytes_removed: usize,
    /// Complete rows among them (the rows of an incomplete last trial).
    pub rows_removed: usize,
    /// Whether a torn (newline-less) last line was among them.
    pub torn_line: bool,
    /// 1-based trial whose partial rows were removed, if any (it is asked again).
    pub trial: Option<usize>,
    pub saved_to: PathBuf,
}

impl std::fmt::Display for Repair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "removed {} unacknowledged bytes", self.bytes_removed)?;
        if self.rows_removed > 0 {
            write!(f, " ({} complete rows", self.rows_removed)?;
            if self.torn_line {
                write!(f, " and a torn line")?;
            }
            write!(f, ")")?;
        } else if self.torn_line {
            write!(f, " (a torn last line)")?;
        }
        if let Some(trial) = self.trial {
            write!(f, " of trial {trial}, which is asked again")?;
        }
        write!(f, "; kept in {}", self.saved_to.display())
    }
}

/// What opening the log found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OpenReport {
    /// 1-based number of this sitting.
    pub session: u32,
    /// 0-based index of the first unanswered trial.
    pub resumed_at: usize,
    pub n_trials: usize,
    pub repair: Option<Repair>,
    /// Pid recorded by a previous writer that died holding the lock (its lock was taken over).
    pub took_over_lock_from: Option<u32>,
    /// The log existed before this open.
    pub existed: bool,
}

/// An open, locked response log of one participant.
#[derive(Debug)]
pub struct ResponseLog {
    fs: Arc<dyn LogFs>,
    paths: LogPaths,
    csv: Box<dyn LogFile>,
    lock: Box<dyn LogFile>,
    /// Identity of the locked lock file: if the path names another file (or none), the lock
    /// was deleted or replaced by hand and this writer no longer excludes others.
    lock_identity: Option<FileIdentity>,
    schedule: Schedule,
    stimulus_ids: Vec<String>,
    word_pair_ids: Vec<String>,
    scale: Scale,
    next: usize,
    metadata: SessionMetadata,
    /// A failed write could not be rolled back and may have left part of a trial on disk:
    /// refuse to write more (the next open repairs it).
    poisoned: bool,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LogError + '_ {
    move |source| LogError::Io {
        path: path.to_owned(),
        source,
    }
}

impl ResponseLog {
    /// Open (create or resume) the log of `schedule`'s participant in `dir`.
    pub fn open(
        dir: &Path,
        experiment: &Experiment,
        schedule: &Schedule,
        info: &ParticipantInfo,
    ) -> Result<(ResponseLog, OpenReport), LogError> {
        ResponseLog::open_with(Arc::new(StdFs), dir, experiment, schedule, info)
    }

    /// [`ResponseLog::open`] over the file layer `fs`.
    pub fn open_with(
        fs: Arc<dyn LogFs>,
        dir: &Path,
        experiment: &Experiment,
        schedule: &Schedule,
        info: &ParticipantInfo,
    ) -> Result<(ResponseLog, OpenReport), LogError> {
        fs.create_dir_all(dir).map_err(io_err(dir))?;
        let participant = schedule.participant();
        let paths = LogPaths::new(dir, participant);
        let (lock, took_over_lock_from) = acquire_lock(&*fs, &paths.lock, participant)?;
        // Until the log is open, a refusal clears the pid again (it was never a writer).
        let mut lock = PidGuard(Some(lock));
        let lock_identity = lock.file().identity().map_err(io_err(&paths.lock))?;
        // The CSV is locked as well: if the lock file was deleted by hand while another writer
        // holds the CSV, this open is still refused.
        let existing_csv = match fs.len(&paths.csv).map_err(io_err(&paths.csv))? {
            Some(_) => Some(lock_csv(&*fs, &paths, participant)?),
            None => None,
        };

        let expected = crate::stored::new_metadata(
            experiment,
            schedule,
            info.age_band.clone(),
            info.gender.clone(),
        );
        let csv_exists = existing_csv.is_some();
        let mut metadata = match read_metadata(&*fs, &paths.metadata)? {
            Some(found) => {
                check_metadata(&paths.metadata, &found, &expected)?;
                let mut found = found;
                // Newly given information fills in or replaces what was stored.
                if info.age_band.is_some() {
                    found.age_band = info.age_band.clone();
                }
                if info.gender.is_some() {
                    found.gender = info.gender.clone();
                }
                found
            }
            None if csv_exists
                && fs.len(&paths.csv).map_err(io_err(&paths.csv))?.unwrap_or(0) > 0 =>
            {
                return Err(LogError::MissingMetadata {
                    csv: paths.csv.clone(),
                    metadata: paths.metadata.clone(),
                });
            }
            None => expected,
        };
        let existed = !metadata.sessions.is_empty() || csv_exists;

        let stimulus_ids: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
        let word_pair_ids: Vec<String> = experiment
            .word_pairs()
            .iter()
            .map(|w| w.id.clone())
            .collect();
        let shape = LogShape {
            participant: participant.as_str(),
            schedule,
            stimulus_ids: &stimulus_ids,
            word_pair_ids: &word_pair_ids,
            scale: experiment.scale().clone(),
            max_session: metadata.sessions.len() as u32 + 1,
        };

        // Scan (and if needed repair) the CSV before the metadata is touched, so a refusal
        // changes nothing.
        let (next, repair, header_ok) = if csv_exists {
            scan_and_repair(&*fs, &paths, &shape)?
        } else {
            (0, None, false)
        };

        let session = metadata.sessions.len() as u32 + 1;
        metadata.sessions.push(SessionRun {
            session,
            started_at: now_rfc3339(fs.now()),
            ended_at: None,
            first_trial: next + 1,
            repair: repair.as_ref().map(ToString::to_string),
            stimuli: BTreeMap::new(),
            presentation: Vec::new(),
        });
        write_metadata(&*fs, &paths.metadata, &metadata)?;

        let mut csv = match existing_csv {
            Some(csv) => csv,
            None => lock_csv(&*fs, &paths, participant)?,
        };
        if !header_ok {
            csv.write_all(format!("{RESPONSES_HEADER}\n").as_bytes())
                .and_then(|()| csv.sync_all())
                .map_err(io_err(&paths.csv))?;
            sync_dir(&*fs, dir)?;
        }

        let report = OpenReport {
            session,
            resumed_at: next,
            n_trials: schedule.len(),
            repair,
            took_over_lock_from,
            existed,
        };
        let log = ResponseLog {
            fs,
            paths,
            csv,
            lock: lock.disarm(),
            lock_identity,
            schedule: schedule.clone(),
            stimulus_ids,
            word_pair_ids,
            scale: experiment.scale().clone(),
            next,
            metadata,
            poisoned: false,
        };
        Ok((log, report))
    }

    /// 0-based index of the next trial to ask, `None` when all are answered.
    pub fn next_trial(&self) -> Option<usize> {
        (self.next < self.schedule.len()).then_some(self.next)
    }

    pub fn is_complete(&self) -> bool {
        self.next >= self.schedule.len()
    }

    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    pub fn paths(&self) -> &LogPaths {
        &self.paths
    }

    /// 1-based number of this sitting.
    pub fn session(&self) -> u32 {
        self.metadata.sessions.len() as u32
    }

    /// Record the next trial's ratings (one per word pair, in the experiment's order). Returns
    /// the 0-based trial index once the rows are flushed and fsynced.
    pub fn append(&mut self, ratings: &[i32], response_ms: Option<u32>) -> Result<usize, LogError> {
        let index = self.next;
        let n_trials = self.schedule.len();
        if index >= n_trials {
            return Err(LogError::Complete { n_trials });
        }
        let trial_number = index + 1;
        if self.poisoned {
            return Err(LogError::NeedsReopen {
                path: self.paths.csv.clone(),
                trial: trial_number,
            });
        }
        if ratings.len() != self.word_pair_ids.len() {
            return Err(LogError::BadRatings {
                trial: trial_number,
                message: format!(
                    "{} ratings given, the experiment has {} word pairs",
                    ratings.len(),
                    self.word_pair_ids.len()
                ),
            });
        }
        if let Some((w, r)) = ratings
            .iter()
            .enumerate()
            .find(|(_, r)| !self.scale.contains(**r))
        {
            return Err(LogError::BadRatings {
                trial: trial_number,
                message: format!(
                    "rating {r} for `{}` is off the scale {}",
                    self.word_pair_ids[w],
                    self.scale.describe()
                ),
            });
        }
        self.check_lock()?;
        let trial = self.schedule.trials()[index];
        let timestamp = now_rfc3339(self.fs.now());
        let mut buffer = String::new();
        for (word_pair, &rating) in self.word_pair_ids.iter().zip(ratings) {
            ResponseRow {
                participant: self.schedule.participant().to_string(),
                trial: trial_number,
                first: self.stimulus_ids[trial.first].clone(),
                second: self.stimulus_ids[trial.second].clone(),
                word_pair: word_pair.clone(),
                rating,
                session: self.session(),
                response_ms,
                timestamp: Some(timestamp.clone()),
            }
            .write_line(&mut buffer);
        }
        // One write for the whole trial, then fsync: only then is the trial acknowledged.
        let before = self.csv.size().map_err(io_err(&self.paths.csv))?;
        if let Err(source) = self
            .csv
            .write_all(buffer.as_bytes())
            .and_then(|()| self.csv.sync_data())
        {
            // Not acknowledged: take back whatever part of the trial reached the file, so the
            // log stays a whole number of trials and the trial can be answered again.
            let rolled_back = self
                .csv
                .set_len(before)
                .and_then(|()| self.csv.sync_data())
                .is_ok();
            self.poisoned = !rolled_back;
            return Err(LogError::NotRecorded {
                path: self.paths.csv.clone(),
                trial: trial_number,
                rolled_back,
                source,
            });
        }
        self.next += 1;
        Ok(index)
    }

    /// Record which stimuli this sitting shows (stimulus id → content key of the baked frames),
    /// written to the metadata at once.
    pub fn record_stimuli(&mut self, keys: BTreeMap<String, String>) -> Result<(), LogError> {
        if let Some(run) = self.metadata.sessions.last_mut() {
            run.stimuli = keys;
        }
        write_metadata(&*self.fs, &self.paths.metadata, &self.metadata)
    }

    /// Record what a logged trial was shown (its `trial` is the 1-based number in the CSV),
    /// written to the metadata at once.
    pub fn record_presentation(&mut self, record: TrialPresentation) -> Result<(), LogError> {
        if let Some(run) = self.metadata.sessions.last_mut() {
            run.presentation.push(record);
        }
        write_metadata(&*self.fs, &self.paths.metadata, &self.metadata)
    }

    /// The metadata as last written.
    pub fn metadata(&self) -> &SessionMetadata {
        &self.metadata
    }

    /// Refuse to write when the lock file this writer holds was deleted or replaced.
    fn check_lock(&self) -> Result<(), LogError> {
        let Some(held) = self.lock_identity else {
            return Ok(());
        };
        let now = self
            .fs
            .identity(&self.paths.lock)
            .map_err(io_err(&self.paths.lock))?;
        if now == Some(held) {
            return Ok(());
        }
        Err(LogError::LockLost {
            path: self.paths.lock.clone(),
            participant: self.schedule.participant().to_string(),
        })
    }

    /// End the sitting: record its end time (and completion) in the metadata, free the lock.
    pub fn finish(mut self) -> Result<(), LogError> {
        let now = now_rfc3339(self.fs.now());
        if let Some(run) = self.metadata.sessions.last_mut() {
            run.ended_at = Some(now.clone());
        }
        if self.is_complete() && self.metadata.completed_at.is_none() {
            self.metadata.completed_at = Some(now);
        }
        write_metadata(&*self.fs, &self.paths.metadata, &self.metadata)
        // Dropping `self` clears the pid and releases the lock.
    }
}

impl Drop for ResponseLog {
    fn drop(&mut self) {
        // A clean close leaves an empty lock file: a pid found there later means the writer was
        // killed. Failing to clear it only makes a later open report a takeover.
        if self.check_lock().is_ok() {
            let _ = self.lock.set_len(0).and_then(|()| self.lock.sync_data());
        }
    }
}

/// Clears the pid from the lock file when dropped armed.
struct PidGuard(Option<Box<dyn LogFile>>);

impl PidGuard {
    fn file(&mut self) -> &mut dyn LogFile {
        self.0.as_deref_mut().expect("armed until disarmed")
    }
    fn disarm(mut self) -> Box<dyn LogFile> {
        self.0.take().expect("armed until disarmed")
    }
}

impl Drop for PidGuard {
    fn drop(&mut self) {
        if let Some(file) = &mut self.0 {
            let _ = file.set_len(0).and_then(|()| file.sync_data());
        }
    }
}

fn acquire_lock(
    fs: &dyn LogFs,
    path: &Path,
    participant: &ParticipantId,
) -> Result<(Box<dyn LogFile>, Option<u32>), LogError> {
    let mut file = fs.open_rw(path).map_err(io_err(path))?;
    let mut bytes = Vec::new();
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let _ = file.read_to_end(&mut bytes);
            return Err(LogError::Locked {
                path: path.to_owned(),
                participant: participant.to_string(),
                pid: String::from_utf8_lossy(&bytes).trim().parse().ok(),
            });
        }
        Err(std::fs::TryLockError::Error(source)) => {
            return Err(LogError::Io {
                path: path.to_owned(),
                source,
            });
        }
    }
    file.read_to_end(&mut bytes).map_err(io_err(path))?;
    // We hold the lock, so whoever wrote a pid here is gone (or is us after a reused pid).
    let took_over = String::from_utf8_lossy(&bytes).trim().parse::<u32>().ok();
    let pid = std::process::id();
    file.set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| file.write_all(format!("{pid}\n").as_bytes()))
        .and_then(|()| file.sync_data())
        .map_err(io_err(path))?;
    Ok((file, took_over))
}

/// Open the CSV for appending (creating it) and lock it; a writer already holding it is named
/// from the lock file.
fn lock_csv(
    fs: &dyn LogFs,
    paths: &LogPaths,
    participant: &ParticipantId,
) -> Result<Box<dyn LogFile>, LogError> {
    let csv = fs.open_append(&paths.csv).map_err(io_err(&paths.csv))?;
    match csv.try_lock() {
        Ok(()) => Ok(csv),
        Err(std::fs::TryLockError::WouldBlock) => Err(LogError::Locked {
            path: paths.csv.clone(),
            participant: participant.to_string(),
            pid: None,
        }),
        Err(std::fs::TryLockError::Error(source)) => Err(LogError::Io {
            path: paths.csv.clone(),
            source,
        }),
    }
}

fn read_metadata(fs: &dyn LogFs, path: &Path) -> Result<Option<SessionMetadata>, LogError> {
    let text = match fs.read(path) {
        Ok(bytes) => String::from_utf8(bytes).map_err(|_| LogError::BadMetadata {
            path: path.to_owned(),
            message: "not UTF-8".to_owned(),
        })?,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(LogError::Io {
                path: path.to_owned(),
                source,
            });
        }
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| LogError::BadMetadata {
            path: path.to_owned(),
            message: e.to_string(),
        })
}

fn check_metadata(
    path: &Path,
    found: &SessionMetadata,
    expected: &SessionMetadata,
) -> Result<(), LogError> {
    if found.participant != expected.participant {
        return Err(LogError::ParticipantMismatch {
            path: path.to_owned(),
            expected: expected.participant.clone(),
            found: found.participant.clone(),
        });
    }
    if found.experiment_hash != expected.experiment_hash
        || found.schedule_seed != expected.schedule_seed
    {
        let identity = |m: &SessionMetadata| {
            Box::new(LogIdentity {
                experiment_id: m.experiment_id.clone(),
                experiment_hash: m.experiment_hash.clone(),
                schedule_seed: m.schedule_seed,
            })
        };
        return Err(LogError::ExperimentMismatch {
            path: path.to_owned(),
            expected: identity(expected),
            found: identity(found),
        });
    }
    Ok(())
}

/// Replace `path` atomically: write a temporary file, fsync it, rename, fsync the folder.
fn write_metadata(fs: &dyn LogFs, path: &Path, metadata: &SessionMetadata) -> Result<(), LogError> {
    let tmp = path.with_extension("json.tmp");
    let mut text = serde_json::to_string_pretty(metadata).map_err(|e| LogError::BadMetadata {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    text.push('\n');
    let mut file = fs.create(&tmp).map_err(io_err(&tmp))?;
    if let Err(source) = file
        .write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
    {
        // The old metadata is untouched; the half-written temporary is of no use.
        drop(file);
        let _ = fs.remove_file(&tmp);
        return Err(LogError::Io { path: tmp, source });
    }
    fs.rename(&tmp, path).map_err(io_err(path))?;
    sync_dir(fs, path.parent().unwrap_or(Path::new(".")))
}

fn sync_dir(fs: &dyn LogFs, dir: &Path) -> Result<(), LogError> {
    fs.sync_dir(dir).map_err(io_err(dir))
}

/// What a log's lines must look like.
struct LogShape<'a> {
    participant: &'a str,
    schedule: &'a Schedule,
    stimulus_ids: &'a [String],
    word_pair_ids: &'a [String],
    scale: Scale,
    max_session: u32,
}

/// Check every complete line against the schedule; cut unacknowledged bytes (a torn last line,
/// the rows of an unfinished last trial) to `<id>.torn`. Returns (answered trials, repair,
/// whether a complete header is present).
fn scan_and_repair(
    fs: &dyn LogFs,
    paths: &LogPaths,
    shape: &LogShape,
) -> Result<(usize, Option<Repair>, bool), LogError> {
    let bytes = fs.read(&paths.csv).map_err(io_err(&paths.csv))?;
    let header_line = format!("{RESPONSES_HEADER}\n");
    let diverged = |line: usize, field: &str, message: String| LogError::Diverged {
        path: paths.csv.clone(),
        line,
        field: field.to_owned(),
        message,
    };

    // A header cut short by a crash while the file was created: rewrite it.
    if bytes.len() < header_line.len() && header_line.as_bytes().starts_with(&bytes) {
        if !bytes.is_empty() {
            let repair = cut(fs, paths, &bytes, 0, 0, None)?;
            return Ok((0, Some(repair), false));
        }
        return Ok((0, None, false));
    }
    if !bytes.starts_with(header_line.as_bytes()) {
        return Err(diverged(
            1,
            "header",
            format!("expected the header `{RESPONSES_HEADER}`"),
        ));
    }

    let n_words = shape.word_pair_ids.len();
    let mut offset = header_line.len();
    let mut line_no = 1;
    let mut rows_in_trial = 0;
    let mut trial_start = offset;
    let mut trials_done = 0;
    while let Some(len) = bytes[offset..].iter().position(|&b| b == b'\n') {
        line_no += 1;
        let line = std::str::from_utf8(&bytes[offset..offset + len])
            .map_err(|_| diverged(line_no, "line", "not UTF-8".to_owned()))?;
        if rows_in_trial == 0 {
            trial_start = offset;
        }
        check_row(line, line_no, trials_done, rows_in_trial, shape)
            .map_err(|(field, message)| diverged(line_no, field, message))?;
        offset += len + 1;
        rows_in_trial += 1;
        if rows_in_trial == n_words {
            rows_in_trial = 0;
            trials_done += 1;
        }
    }
    let torn_tail = offset < bytes.len();
    if rows_in_trial == 0 && !torn_tail {
        return Ok((trials_done, None, true));
    }
    let cut_at = if rows_in_trial > 0 {
        trial_start
    } else {
        offset
    };
    let repair = cut(
        fs,
        paths,
        &bytes,
        cut_at,
        rows_in_trial,
        Some(trials_done + 1),
    )?;
    Ok((trials_done, Some(repair), true))
}

/// Check one CSV line: it must be row `word` of trial `index` (0-based) of the schedule.
fn check_row(
    line: &str,
    _line_no: usize,
    index: usize,
    word: usize,
    shape: &LogShape,
) -> Result<(), (&'static str, String)> {
    let fields: Vec<&str> = line.split(',').collect();
    if fields.len() != 9 {
        return Err(("line", format!("{} fields, expected 9", fields.len())));
    }
    if index >= shape.schedule.len() {
        return Err((
            "trial",
            format!(
                "more rows than the {} trials of the schedule",
                shape.schedule.len()
            ),
        ));
    }
    let trial = shape.schedule.trials()[index];
    let expect = |field: &'static str, found: &str, want: &str| {
        if found == want {
            Ok(())
        } else {
            Err((field, format!("`{found}` where the schedule has `{want}`")))
        }
    };
    expect("participant", fields[0], shape.participant)?;
    expect("trial", fields[1], &(index + 1).to_string())?;
    expect("first", fields[2], &shape.stimulus_ids[trial.first])?;
    expect("second", fields[3], &shape.stimulus_ids[trial.second])?;
    expect("word_pair", fields[4], &shape.word_pair_ids[word])?;
    match fields[5].parse::<i32>() {
        Ok(r) if shape.scale.contains(r) => {}
        _ => {
            return Err((
                "rating",
                format!("`{}` is not a rating on the scale", fields[5]),
            ));
        }
    }
    match fields[6].parse::<u32>() {
        Ok(s) if s >= 1 && s <= shape.max_session => {}
        _ => {
            return Err((
                "session",
                format!("`{}` is not a session number", fields[6]),
            ));
        }
    }
    if !fields[7].is_empty() && fields[7].parse::<u32>().is_err() {
        return Err((
            "response_ms",
            format!("`{}` is not a number of milliseconds", fields[7]),
        ));
    }
    Ok(())
}

/// Move `bytes[at..]` to the torn file (appended, with a note), then truncate the CSV to `at`.
fn cut(
    fs: &dyn LogFs,
    paths: &LogPaths,
    bytes: &[u8],
    at: usize,
    rows: usize,
    trial: Option<usize>,
) -> Result<Repair, LogError> {
    let removed = &bytes[at..];
    let torn_line = removed.last().is_some_and(|&b| b != b'\n');
    let mut torn = fs.open_append(&paths.torn).map_err(io_err(&paths.torn))?;
    let note = format!(
        "# {}: {} bytes cut from byte {at} of {} (never acknowledged)\n",
        now_rfc3339(fs.now()),
        removed.len(),
        paths.csv.display()
    );
    torn.write_all(note.as_bytes())
        .and_then(|()| torn.write_all(removed))
        .and_then(|()| {
            if torn_line {
                torn.write_all(b"\n")
            } else {
                Ok(())
            }
        })
        .and_then(|()| torn.sync_all())
        .map_err(io_err(&paths.torn))?;
    let mut csv = fs.open_write(&paths.csv).map_err(io_err(&paths.csv))?;
    csv.set_len(at as u64)
        .and_then(|()| csv.sync_all())
        .map_err(io_err(&paths.csv))?;
    Ok(Repair {
        bytes_removed: removed.len(),
        rows_removed: rows,
        torn_line,
        trial: if rows > 0 || torn_line { trial } else { None },
        saved_to: paths.torn.clone(),
    })
}

/// The current time as RFC 3339 UTC with milliseconds, e.g. `2026-06-13T09:41:07.250Z`.
pub(crate) fn now_rfc3339(now: SystemTime) -> String {
    let since = now.duration_since(UNIX_EPOCH).unwrap_or_default();
    format_rfc3339(since.as_secs(), since.subsec_millis())
}

fn format_rfc3339(secs: u64, millis: u32) -> String {
    let (y, m, d) = civil_from_days((secs / 86_400) as i64);
    let rem = secs % 86_400;
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Days since 1970-01-01 → (year, month, day) in the proleptic Gregorian calendar
/// (H. Hinnant's `civil_from_days`).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A forced choice logs −1 and 1, refuses 0 and ±2 before writing, and a log whose CSV
    /// holds a 0 is refused on reopening, naming the line and the field.
    #[test]
    fn a_forced_choice_logs_minus_one_and_one_and_refuses_zero() {
        let e = crate::experiment::load_edited(crate::experiment::forced_choice).expect("2 points");
        let tmp = tempfile::tempdir().expect("tmp");
        let id = ParticipantId::numbered(3);
        let schedule = Schedule::new(&e, &id).expect("schedule");
        let info = crate::ParticipantInfo::default();
        let (mut log, _) = ResponseLog::open(tmp.path(), &e, &schedule, &info).expect("open");
        let n = e.word_pairs().len();
        for bad in [0, 2, -2] {
            let mut r = vec![1; n];
            r[n - 1] = bad;
            match log.append(&r, None) {
                Err(LogError::BadRatings { trial: 1, message }) => {
                    assert!(message.contains("−1 or 1"), "{message}");
                }
                other => panic!("rating {bad}: expected BadRatings, got {other:?}"),
            }
        }
        let alternating: Vec<i32> = (0..n).map(|w| if w % 2 == 0 { 1 } else { -1 }).collect();
        log.append(&alternating, Some(900))
            .expect("±1 is on the scale");
        let csv = log.paths().csv.clone();
        drop(log);
        let text = std::fs::read_to_string(&csv).expect("csv");
        let logged: Vec<i32> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(5).expect("rating").parse().expect("int"))
            .collect();
        assert_eq!(logged, alternating);
        // Reopening accepts ±1 and refuses a hand-edited 0.
        ResponseLog::open(tmp.path(), &e, &schedule, &info).expect("reopen");
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        let mut fields: Vec<String> = lines[1].split(',').map(str::to_owned).collect();
        fields[5] = "0".into();
        lines[1] = fields.join(",");
        std::fs::write(&csv, lines.join("\n") + "\n").expect("edit");
        let refused = ResponseLog::open(tmp.path(), &e, &schedule, &info);
        let Err(e) = refused else {
            panic!("a 0 is refused")
        };
        let message = e.to_string();
        assert!(message.contains("rating"), "{message}");
    }

    #[test]
    fn dates_match_known_days() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(19_723), (2024, 1, 1));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
        assert_eq!(format_rfc3339(86_399, 5), "1970-01-01T23:59:59.005Z");
    }

    #[test]
    fn row_format_is_the_design_csv() {
        let row = ResponseRow {
            participant: "P01".into(),
            trial: 3,
            first: "S2".into(),
            second: "S5".into(),
            word_pair: "heavy_light".into(),
            rating: -2,
            session: 1,
            response_ms: None,
            timestamp: None,
        };
        let mut line = String::new();
        row.write_line(&mut line);
        assert_eq!(line, "P01,3,S2,S5,heavy_light,-2,1,,\n");
        assert_eq!(RESPONSES_HEADER.split(',').count(), 9);
    }
}

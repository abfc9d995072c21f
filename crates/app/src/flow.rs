//! What the window walks through, without a window: setup → instructions → practice → trials
//! (with breaks) → done. Every rule of the experiment stays in the session crate (participant
//! ids, schedules, the log, resume and repair, the lock); this module only sequences the
//! screens and keeps the unconfirmed ratings of the trial on screen. A trial counts as answered
//! only once `ResponseLog::append` has returned (rows written and fsynced).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use lacelab_session::{
    Experiment, LogFs, ParticipantId, ParticipantInfo, ResponseLog, Schedule, StdFs, Trial,
    TrialPresentation, flagged_trials,
};

/// The screen the participant sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screen {
    Setup,
    Instructions,
    Trial,
    Break,
    Done,
}

/// What the setup screen collects.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SetupForm {
    pub participant: String,
    /// Empty = not given.
    pub age_band: String,
    /// Empty = not given.
    pub gender: String,
    pub consent: bool,
}

/// The trial on screen: practice (not logged) or the log's next trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Current {
    Practice(usize),
    Logged(usize),
}

pub struct Flow {
    experiment: Experiment,
    data_dir: PathBuf,
    stimulus_keys: BTreeMap<String, String>,
    screen: Screen,
    log: Option<ResponseLog>,
    current: Option<Current>,
    ratings: Vec<Option<i32>>,
    shown_at: Option<Instant>,
    /// Said on the instructions screen (resume, repair, a taken-over lock).
    notices: Vec<String>,
    /// The last write failed: the ratings stay on screen and `retry` reopens the log.
    write_failed: bool,
    csv_path: Option<PathBuf>,
    /// The file layer under the log (the real one; a fault-injecting one in tests).
    fs: Arc<dyn LogFs>,
    /// What the trial on screen was shown, recorded with it when it is logged.
    presentation: Option<TrialPresentation>,
    /// Logged trials (1-based) whose presentation is flagged, over all sittings.
    flagged: BTreeSet<usize>,
}

impl Flow {
    /// `stimulus_keys`: stimulus id → content key of the frames that will be shown (recorded in
    /// the participant's metadata for each sitting).
    pub fn new(
        experiment: Experiment,
        data_dir: &Path,
        stimulus_keys: BTreeMap<String, String>,
    ) -> Self {
        let n = experiment.word_pairs().len();
        Self {
            experiment,
            data_dir: data_dir.to_path_buf(),
            stimulus_keys,
            screen: Screen::Setup,
            log: None,
            current: None,
            ratings: vec![None; n],
            shown_at: None,
            notices: Vec::new(),
            write_failed: false,
            csv_path: None,
            fs: Arc::new(StdFs),
            presentation: None,
            flagged: BTreeSet::new(),
        }
    }

    /// The log is written through `fs` instead of the real file system.
    pub fn with_fs(mut self, fs: Arc<dyn LogFs>) -> Self {
        self.fs = fs;
        self
    }

    pub fn experiment(&self) -> &Experiment {
        &self.experiment
    }
    pub fn screen(&self) -> Screen {
        self.screen
    }
    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }
    pub fn notices(&self) -> &[String] {
        &self.notices
    }
    pub fn log(&self) -> Option<&ResponseLog> {
        self.log.as_ref()
    }
    /// Where this participant's responses go (known once setup succeeded).
    pub fn csv_path(&self) -> Option<&Path> {
        self.csv_path.as_deref()
    }
    pub fn current(&self) -> Option<Current> {
        self.current
    }
    pub fn write_failed(&self) -> bool {
        self.write_failed
    }

    /// Checks the form and opens (creates or resumes) the participant's log. On error nothing
    /// changes and the message says what to do.
    pub fn begin(&mut self, form: &SetupForm) -> Result<(), String> {
        if !form.consent {
            return Err("Please read the consent text and tick “I agree” to take part.".into());
        }
        let participant = ParticipantId::new(form.participant.trim())
            .map_err(|e| format!("Participant id: {e}"))?;
        let schedule = Schedule::new(&self.experiment, &participant)
            .map_err(|e| format!("Participant id: {e}"))?;
        let given = |s: &str| (!s.trim().is_empty()).then(|| s.trim().to_owned());
        let info = ParticipantInfo {
            age_band: given(&form.age_band),
            gender: given(&form.gender),
        };
        let (mut log, report) = ResponseLog::open_with(
            self.fs.clone(),
            &self.data_dir,
            &self.experiment,
            &schedule,
            &info,
        )
        .map_err(|e| e.to_string())?;
        log.record_stimuli(self.stimulus_keys.clone())
            .map_err(|e| e.to_string())?;
        self.notices.clear();
        if let Some(pid) = report.took_over_lock_from {
            self.notices.push(format!(
                "The previous sitting (process {pid}) ended without closing; its answers are kept."
            ));
        }
        if let Some(repair) = &report.repair {
            self.notices.push(format!("Repaired the log: {repair}."));
        }
        if report.existed && report.resumed_at > 0 {
            self.notices.push(format!(
                "Welcome back: you continue at pair {} of {}.",
                report.resumed_at + 1,
                report.n_trials
            ));
        }
        self.csv_path = Some(log.paths().csv.clone());
        self.flagged = flagged_trials(log.metadata());
        let complete = log.is_complete();
        self.log = Some(log);
        self.screen = if complete {
            Screen::Done
        } else {
            Screen::Instructions
        };
        Ok(())
    }

    /// From the instructions to the first trial: the practice trials on a first sitting, the
    /// first unanswered trial on a resumed one.
    pub fn start(&mut self) {
        let resumed = self.log.as_ref().is_some_and(|l| l.next_trial() != Some(0));
        self.current = if !resumed && !self.experiment.practice().is_empty() {
            Some(Current::Practice(0))
        } else {
            self.log
                .as_ref()
                .and_then(ResponseLog::next_trial)
                .map(Current::Logged)
        };
        self.show_current();
    }

    fn show_current(&mut self) {
        self.presentation = None;
        self.ratings = vec![None; self.experiment.word_pairs().len()];
        self.shown_at = Some(Instant::now());
        self.screen = if self.current.is_some() {
            Screen::Trial
        } else {
            Screen::Done
        };
    }

    /// (first, second) stimulus indices of the trial on screen.
    pub fn pair(&self) -> Option<Trial> {
        match self.current? {
            Current::Practice(k) => self
                .experiment
                .practice()
                .get(k)
                .map(|&(first, second)| Trial { first, second }),
            Current::Logged(i) => self.log.as_ref()?.schedule().trials().get(i).copied(),
        }
    }

    /// The logged trials' count.
    pub fn n_trials(&self) -> usize {
        self.log.as_ref().map_or(0, |l| l.schedule().len())
    }

    /// "Practice 1 of 2" / "Pair 3 of 56" and the fraction done for a progress bar.
    pub fn progress(&self) -> (String, f32) {
        match self.current {
            Some(Current::Practice(k)) => {
                let n = self.experiment.practice().len();
                (format!("Practice {} of {n}", k + 1), 0.0)
            }
            Some(Current::Logged(i)) => {
                let n = self.n_trials();
                (format!("Pair {} of {n}", i + 1), i as f32 / n.max(1) as f32)
            }
            None => {
                let n = self.n_trials();
                (format!("{n} of {n}"), 1.0)
            }
        }
    }

    pub fn ratings(&self) -> &[Option<i32>] {
        &self.ratings
    }

    /// Sets row `row` (word pair in the experiment's order) to `rating` on the scale.
    pub fn set_rating(&mut self, row: usize, rating: i32) {
        if self.experiment.scale().contains(rating)
            && let Some(r) = self.ratings.get_mut(row)
        {
            *r = Some(rating);
        }
    }

    /// What the trial on screen was shown so far; written into the metadata with the trial
    /// when it is logged (practice trials are not recorded).
    pub fn set_presentation(&mut self, record: TrialPresentation) {
        self.presentation = Some(record);
    }

    /// Logged trials (1-based) whose presentation dropped more than `[presentation]
    /// max_dropped` of their frames, over all of this participant's sittings.
    pub fn flagged(&self) -> &BTreeSet<usize> {
        &self.flagged
    }

    /// Writes the trial's presentation record (after its ratings were logged). A failure to
    /// write the metadata loses no answer; it is said on the next screen.
    fn record_presentation(&mut self, index: usize) {
        let Some(mut record) = self.presentation.take() else {
            return;
        };
        record.trial = index + 1;
        let flagged = record.flagged;
        if let Some(log) = self.log.as_mut()
            && let Err(e) = log.record_presentation(record)
        {
            self.notices.push(format!(
                "The presentation record of pair {} was not saved: {e}",
                index + 1
            ));
        }
        if flagged {
            self.flagged.insert(index + 1);
        }
    }

    pub fn all_answered(&self) -> bool {
        self.ratings.iter().all(Option::is_some)
    }

    /// Records the trial on screen (practice: just moves on). The next trial, a break or the
    /// end appears only after the log confirmed the write. On a failed write the ratings stay
    /// on screen and the error says what happened; `retry` tries again.
    pub fn submit(&mut self) -> Result<(), String> {
        if self.screen != Screen::Trial || !self.all_answered() {
            return Err("Every row needs an answer first.".into());
        }
        let ratings: Vec<i32> = self.ratings.iter().map(|r| r.unwrap_or(0)).collect();
        match self.current {
            Some(Current::Practice(k)) => {
                self.current = if k + 1 < self.experiment.practice().len() {
                    Some(Current::Practice(k + 1))
                } else {
                    self.log
                        .as_ref()
                        .and_then(ResponseLog::next_trial)
                        .map(Current::Logged)
                };
                self.show_current();
                Ok(())
            }
            Some(Current::Logged(index)) => {
                let ms = self
                    .shown_at
                    .map(|t| t.elapsed().as_millis().min(u128::from(u32::MAX)) as u32);
                let log = self.log.as_mut().ok_or("the response log is not open")?;
                if log.next_trial() != Some(index) {
                    return Err(format!("pair {} is already recorded", index + 1));
                }
                match log.append(&ratings, ms) {
                    Ok(_) => {
                        self.write_failed = false;
                        self.record_presentation(index);
                        self.advance_after(index);
                        Ok(())
                    }
                    Err(e) => {
                        self.write_failed = true;
                        Err(format!(
                            "Your answers to pair {} could NOT be saved: {e}. They are still on \
                             screen. Fix the problem (disk space, the data folder) and press \
                             “Try again”, or call the experimenter.",
                            index + 1
                        ))
                    }
                }
            }
            None => Err("no trial on screen".into()),
        }
    }

    /// After a failed write: reopens the log (which repairs a partly written trial) and
    /// records the ratings on screen, unless the reopened log shows the trial was in fact
    /// written completely.
    pub fn retry(&mut self) -> Result<(), String> {
        let Some(Current::Logged(index)) = self.current else {
            return self.submit();
        };
        let participant = self
            .log
            .as_ref()
            .map(|l| l.schedule().participant().clone())
            .ok_or("the response log is not open")?;
        // Close the failed log first: it holds the lock.
        drop(self.log.take());
        let schedule = Schedule::new(&self.experiment, &participant).map_err(|e| e.to_string())?;
        let (log, _report) = ResponseLog::open_with(
            self.fs.clone(),
            &self.data_dir,
            &self.experiment,
            &schedule,
            &ParticipantInfo::default(),
        )
        .map_err(|e| format!("Reopening the log failed: {e}"))?;
        let next = log.next_trial();
        self.log = Some(log);
        if let Some(l) = self.log.as_mut() {
            l.record_stimuli(self.stimulus_keys.clone())
                .map_err(|e| e.to_string())?;
        }
        if next.is_none_or(|n| n > index) {
            // The rows reached the disk before the failure was reported.
            self.write_failed = false;
            self.record_presentation(index);
            self.advance_after(index);
            return Ok(());
        }
        self.submit()
    }

    fn advance_after(&mut self, index: usize) {
        let Some(log) = self.log.as_ref() else {
            return;
        };
        match log.next_trial() {
            None => {
                self.current = None;
                self.finish_log();
                self.screen = Screen::Done;
            }
            Some(next) => {
                self.current = Some(Current::Logged(next));
                let break_now = next > index && log.schedule().break_before(next);
                self.show_current();
                if break_now {
                    self.screen = Screen::Break;
                }
            }
        }
    }

    /// From the break to the next trial (its response time counts from now).
    pub fn resume_after_break(&mut self) {
        if self.screen == Screen::Break {
            self.shown_at = Some(Instant::now());
            self.screen = Screen::Trial;
        }
    }

    fn finish_log(&mut self) {
        if let Some(log) = self.log.take() {
            // The answers are already on disk; finishing records the end time.
            let _ = log.finish();
        }
    }

    /// Ends the sitting (quit): confirmed answers are on disk already; the end time is noted.
    pub fn close(&mut self) {
        self.finish_log();
    }
}

impl Drop for Flow {
    fn drop(&mut self) {
        self.finish_log();
    }
}

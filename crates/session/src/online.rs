//! The `[online]` table of `experiment.toml`: how the experiment runs in participants'
//! browsers (`lacelab serve`). Left out of the experiment's hash, so that choosing a
//! recruitment service (completion code, redirect) or a resume window does not change the
//! experiment's identity or its schedules; a session log or store made before such a change
//! stays valid.
//!
//! ```toml
//! [online.participants]
//! # URL query parameters that carry the participant id, tried in order.
//! id_parameters = ["participant", "PROLIFIC_PID"]
//! # Judge numbers (original, Nakaya, Haga): an id's trailing digits, or the order of
//! # enrolment for every id (recruitment services' ids end in digits that mean nothing).
//! judge_numbers = "trailing-digits"   # trailing-digits | enrolment
//!
//! [online.resume]
//! returning = "resume"      # resume | restart | refuse: a returning participant with answers
//! within_hours = 24         # a partial session idle longer than this is not resumed
//!
//! [online.completion]
//! code = "C1A2B3"           # shown after the last trial is stored
//! redirect = "https://app.prolific.com/submissions/complete?cc=C1A2B3"
//! ```
//!
//! Every key is optional, and so is the table.

use serde::{Deserialize, Serialize};

/// What a participant who already answered trials gets when starting from a new browser (or
/// tab) that does not hold the current sitting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Returning {
    /// Continue at the next unanswered trial in a new sitting.
    #[default]
    Resume,
    /// Start over at the first trial in a new sitting. The earlier trials stay in the store
    /// (set aside) but are not exported or analysed.
    Restart,
    /// Refuse a participant who already answered trials (a reload of the same tab still
    /// continues its own sitting).
    Refuse,
}

impl Returning {
    pub fn name(self) -> &'static str {
        match self {
            Returning::Resume => "resume",
            Returning::Restart => "restart",
            Returning::Refuse => "refuse",
        }
    }
}

/// `[online.resume]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResumePolicy {
    pub returning: Returning,
    /// Hours a partial session may sit idle and still be resumed.
    pub within_hours: f64,
}

impl Default for ResumePolicy {
    fn default() -> Self {
        ResumePolicy {
            returning: Returning::Resume,
            within_hours: 24.0,
        }
    }
}

/// `[online.completion]`: sent only once the last trial is stored.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Completion {
    pub code: Option<String>,
    pub redirect: Option<String>,
}

/// Where the judge number comes from under the methods that deal pairs out by it (original,
/// Nakaya, Haga); Ura deals none. An assigned number is one more than the largest number in
/// use (assigned, or read from an id), so numbers follow the order of enrolment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JudgeNumbers {
    /// The id's trailing digits (`P07` is judge 7, as in the lab); an id without them is
    /// assigned the next number.
    #[default]
    TrailingDigits,
    /// Every participant is assigned the next number when they enrol, whatever the id.
    Enrolment,
}

impl JudgeNumbers {
    pub fn name(self) -> &'static str {
        match self {
            JudgeNumbers::TrailingDigits => "trailing-digits",
            JudgeNumbers::Enrolment => "enrolment",
        }
    }
}

/// `[online.participants]`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParticipantsSection {
    pub id_parameters: Vec<String>,
    pub judge_numbers: JudgeNumbers,
}

impl Default for ParticipantsSection {
    fn default() -> Self {
        ParticipantsSection {
            id_parameters: vec![
                "participant".into(),
                "PROLIFIC_PID".into(),
                "workerId".into(),
                "participant_id".into(),
            ],
            judge_numbers: JudgeNumbers::default(),
        }
    }
}

/// The whole `[online]` table.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineSettings {
    pub participants: ParticipantsSection,
    pub resume: ResumePolicy,
    pub completion: Completion,
}

impl OnlineSettings {
    /// The first problem of values that parse but make no sense, as (key under `online.`,
    /// message).
    pub(crate) fn problem(&self) -> Option<(&'static str, String)> {
        let r = &self.resume;
        if !r.within_hours.is_finite() || r.within_hours <= 0.0 {
            return Some((
                "resume.within_hours",
                format!("{}: must be a positive number of hours", r.within_hours),
            ));
        }
        if let Some(url) = &self.completion.redirect
            && !(url.starts_with("https://") || url.starts_with("http://"))
        {
            return Some((
                "completion.redirect",
                format!("\"{url}\": must be an http(s) URL"),
            ));
        }
        if self.participants.id_parameters.is_empty() {
            return Some((
                "participants.id_parameters",
                "name at least one URL parameter".into(),
            ));
        }
        if let Some(p) = self.participants.id_parameters.iter().find(|p| {
            p.is_empty()
                || !p
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        }) {
            return Some((
                "participants.id_parameters",
                format!("`{p}`: a parameter name is letters, digits, `_` or `-`"),
            ));
        }
        None
    }
}

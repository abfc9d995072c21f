//! `online.toml` in the experiment folder: how the experiment runs online. Kept beside
//! `experiment.toml` rather than in it, so that choosing a recruitment service (completion
//! code, redirect) or a resume window does not change the experiment's hash and identity.
//!
//! ```toml
//! [participants]
//! # URL query parameters that carry the participant id, tried in order.
//! id_parameters = ["participant", "PROLIFIC_PID"]
//!
//! [resume]
//! returning = "resume"      # resume | refuse: a returning participant with answers
//! within_hours = 24         # a partial session idle longer than this is not resumed
//!
//! [completion]
//! code = "C1A2B3"           # shown after the last trial is stored
//! redirect = "https://app.prolific.com/submissions/complete?cc=C1A2B3"
//! ```
//!
//! Every key is optional; the file itself is optional.

use std::path::Path;

use serde::{Deserialize, Serialize};

pub const ONLINE_FILE: &str = "online.toml";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Returning {
    /// Continue at the next unanswered trial in a new sitting.
    #[default]
    Resume,
    /// Refuse a participant who already answered trials (a reload of the same tab still
    /// continues its own sitting).
    Refuse,
}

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

#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Completion {
    pub code: Option<String>,
    pub redirect: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParticipantsSection {
    pub id_parameters: Vec<String>,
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
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnlineSettings {
    pub participants: ParticipantsSection,
    pub resume: ResumePolicy,
    pub completion: Completion,
}

impl OnlineSettings {
    /// Reads `DIR/online.toml`; the defaults when there is none.
    pub fn load_dir(dir: &Path) -> Result<OnlineSettings, String> {
        let path = dir.join(ONLINE_FILE);
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                OnlineSettings::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(OnlineSettings::default()),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }

    /// Parses the file's text; the error names the line and the key.
    pub fn parse(text: &str) -> Result<OnlineSettings, String> {
        let settings: OnlineSettings = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| {
                text.as_bytes()[..s.start.min(text.len())]
                    .iter()
                    .filter(|&&b| b == b'\n')
                    .count()
                    + 1
            });
            match line {
                Some(line) => format!("line {line}: {}", e.message()),
                None => e.message().to_owned(),
            }
        })?;
        let r = &settings.resume;
        if !r.within_hours.is_finite() || r.within_hours <= 0.0 {
            return Err(format!(
                "[resume] within_hours = {}: must be a positive number of hours",
                r.within_hours
            ));
        }
        if let Some(url) = &settings.completion.redirect
            && !(url.starts_with("https://") || url.starts_with("http://"))
        {
            return Err(format!(
                "[completion] redirect = \"{url}\": must be an http(s) URL"
            ));
        }
        if settings.participants.id_parameters.is_empty() {
            return Err("[participants] id_parameters: name at least one parameter".into());
        }
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_parse_and_bad_ones_name_line_and_key() {
        let s = OnlineSettings::parse(
            "[resume]\nreturning = \"refuse\"\nwithin_hours = 2\n[completion]\ncode = \"X1\"\n",
        )
        .expect("parses");
        assert_eq!(s.resume.returning, Returning::Refuse);
        assert_eq!(s.resume.within_hours, 2.0);
        assert_eq!(s.completion.code.as_deref(), Some("X1"));
        let e = OnlineSettings::parse("[resume]\n\nreturnin = \"resume\"\n").expect_err("refused");
        assert!(e.contains("line 3") && e.contains("returnin"), "{e}");
        let e = OnlineSettings::parse("[resume]\nwithin_hours = -1\n").expect_err("refused");
        assert!(e.contains("within_hours"), "{e}");
        let e = OnlineSettings::parse("[completion]\nredirect = \"javascript:x\"\n")
            .expect_err("refused");
        assert!(e.contains("redirect"), "{e}");
        assert_eq!(
            OnlineSettings::parse("").expect("empty"),
            OnlineSettings::default()
        );
    }
}

//! The request bodies the participant page sends, parsed from bytes with every refusal in
//! words for the client (this is the fuzz target's entry point).

use serde::Deserialize;

/// Largest body the server reads, bytes (a trial's ratings and its presentation record need
/// well under 4 KiB).
pub const MAX_BODY: usize = 16 * 1024;

/// `POST /api/start`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartBody {
    pub participant: String,
    /// The tab's sitting token from an earlier start, to continue that sitting.
    #[serde(default)]
    pub token: Option<String>,
    #[serde(default)]
    pub age_band: Option<String>,
    #[serde(default)]
    pub gender: Option<String>,
}

/// `POST /api/trial`: one trial's ratings by word-pair id.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialBody {
    pub participant: String,
    pub token: String,
    /// 0-based index of the trial in the participant's schedule.
    pub trial: u64,
    /// Word-pair id → rating.
    pub ratings: std::collections::BTreeMap<String, i64>,
    #[serde(default)]
    pub response_ms: Option<u32>,
    /// The page's presentation record of the trial (kept as sent, size-limited by the body).
    #[serde(default)]
    pub presentation: Option<Presentation>,
}

/// What the page measured while showing a trial (the window's presentation record).
#[derive(Debug, Clone, PartialEq, serde::Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Presentation {
    pub frames_due: u64,
    pub frames_shown: u64,
    pub frames_dropped: u64,
    /// Largest difference between the two views' frame indices over the trial.
    pub max_skew_frames: u64,
    pub refresh_hz: f64,
    pub user_agent: String,
    pub window_width: u32,
    pub window_height: u32,
    #[serde(default)]
    pub replays: u32,
}

/// A body that cannot be used, with the reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadBody(pub String);

fn parse<'a, T: Deserialize<'a>>(bytes: &'a [u8], what: &str) -> Result<T, BadBody> {
    if bytes.len() > MAX_BODY {
        return Err(BadBody(format!(
            "{what}: body of {} bytes is over the limit of {MAX_BODY}",
            bytes.len()
        )));
    }
    serde_json::from_slice(bytes).map_err(|e| BadBody(format!("{what}: malformed JSON: {e}")))
}

pub fn parse_start(bytes: &[u8]) -> Result<StartBody, BadBody> {
    parse(bytes, "start request")
}

pub fn parse_trial(bytes: &[u8]) -> Result<TrialBody, BadBody> {
    let body: TrialBody = parse(bytes, "trial submission")?;
    if let Some(p) = &body.presentation {
        if !p.refresh_hz.is_finite() || p.refresh_hz < 0.0 {
            return Err(BadBody(format!(
                "trial submission: presentation.refresh_hz {} is not a rate",
                p.refresh_hz
            )));
        }
        if p.user_agent.len() > 512 {
            return Err(BadBody(
                "trial submission: presentation.user_agent is longer than 512 bytes".into(),
            ));
        }
    }
    Ok(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trial_parses_and_strangers_are_refused() {
        let ok = br#"{"participant":"P01","token":"t","trial":3,"ratings":{"a":1,"b":-2}}"#;
        let body = parse_trial(ok).expect("parses");
        assert_eq!(body.trial, 3);
        assert_eq!(body.ratings["b"], -2);
        let extra = br#"{"participant":"P01","token":"t","trial":3,"ratings":{},"x":1}"#;
        assert!(
            parse_trial(extra)
                .expect_err("refused")
                .0
                .contains("unknown field")
        );
        assert!(
            parse_trial(b"{")
                .expect_err("refused")
                .0
                .contains("malformed JSON")
        );
        let neg = br#"{"participant":"P01","token":"t","trial":-1,"ratings":{}}"#;
        assert!(parse_trial(neg).is_err());
        let big = vec![b' '; MAX_BODY + 1];
        assert!(
            parse_trial(&big)
                .expect_err("refused")
                .0
                .contains("over the limit")
        );
        let nan = br#"{"participant":"P","token":"t","trial":0,"ratings":{},"presentation":{"frames_due":1,"frames_shown":1,"frames_dropped":0,"max_skew_frames":0,"refresh_hz":-1,"user_agent":"x","window_width":1,"window_height":1}}"#;
        assert!(
            parse_trial(nan)
                .expect_err("refused")
                .0
                .contains("refresh_hz")
        );
    }
}

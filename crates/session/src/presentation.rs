//! How a trial is presented and what the window measured while presenting it.
//!
//! [`Presentation`]'s optional keys (`isi_s`, `rate_during`, `max_dropped`) take their defaults
//! here, and every key is checked once at load: a key without an effect for the chosen mode is
//! refused with its file, line and key rather than silently ignored.
//!
//! [`TrialPresentation`] is the record the window writes into the participant's metadata for
//! every logged trial (docs/formats.md): frames due and shown per view, the largest gap between
//! shown frames, the onset skew of the two views, pass times, the measured refresh, the adapter
//! and present mode, window size and full screen, and whether the trial dropped more than
//! `max_dropped` of its due frames. Durations are whole microseconds.

use std::collections::BTreeSet;
use std::ops::Range;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::ExperimentError;
use crate::experiment::Presentation;
use crate::log::SessionMetadata;
use crate::source::invalid_field;

/// Default blank between the two animations of a sequential trial, seconds.
pub const DEFAULT_ISI_S: f64 = 0.5;
/// Default fraction of due frames a trial may drop before it is flagged.
pub const DEFAULT_MAX_DROPPED: f64 = 0.05;

impl Presentation {
    /// Blank between the first and the second animation of a sequential trial, seconds.
    pub fn isi_s(&self) -> f64 {
        self.isi_s.unwrap_or(DEFAULT_ISI_S)
    }

    /// Sequential trials: the rating rows are shown from the start instead of after the first
    /// full showing of both animations.
    pub fn rate_during(&self) -> bool {
        self.rate_during.unwrap_or(false)
    }

    /// Largest fraction of due stimulus frames a trial may drop without being flagged.
    pub fn max_dropped(&self) -> f64 {
        self.max_dropped.unwrap_or(DEFAULT_MAX_DROPPED)
    }
}

/// Checks the `[presentation]` table (`span` is its place in `text`): values in range, and no
/// key that has no effect with the others.
pub(crate) fn check_presentation(
    p: &Presentation,
    file: &Path,
    text: &str,
    span: Range<usize>,
) -> Result<(), ExperimentError> {
    // The key's line: from the table's start to the next table header (the span toml gives
    // a table may cover only its header).
    let at = |key: &str| {
        let mut offset = span.start;
        for (k, line) in text
            .get(span.start..)
            .unwrap_or("")
            .split_inclusive('\n')
            .enumerate()
        {
            let trimmed = line.trim_start();
            if k > 0 && trimmed.starts_with('[') {
                break;
            }
            if let Some(rest) = trimmed.strip_prefix(key)
                && rest.trim_start().starts_with('=')
            {
                return offset + (line.len() - trimmed.len());
            }
            offset += line.len();
        }
        span.start
    };
    let bad = |key: &str, message: String| {
        Err(invalid_field(
            file,
            text,
            at(key),
            format!("presentation.{key}"),
            message,
        ))
    };
    if let Some(isi) = p.isi_s {
        if !(isi.is_finite() && (0.0..=60.0).contains(&isi)) {
            return bad("isi_s", format!("{isi} must be 0 to 60 seconds"));
        }
        if p.side_by_side {
            return bad(
                "isi_s",
                "the blank between the animations applies only to sequential presentation \
                 (side_by_side = false)"
                    .into(),
            );
        }
    }
    if p.rate_during.is_some() && p.side_by_side {
        return bad(
            "rate_during",
            "side-by-side trials always show the rating rows with the animations; rate_during \
             applies only to sequential presentation (side_by_side = false)"
                .into(),
        );
    }
    if let Some(m) = p.max_dropped
        && !(m.is_finite() && (0.0..=1.0).contains(&m))
    {
        return bad("max_dropped", format!("{m} must be a fraction from 0 to 1"));
    }
    Ok(())
}

/// Pass (redraw) intervals over a trial, µs.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PassTimes {
    pub passes: u64,
    pub p50_us: u64,
    pub p95_us: u64,
    pub max_us: u64,
}

impl PassTimes {
    /// From the intervals between passes, seconds (non-finite or negative ones are left out).
    pub fn from_intervals(intervals: &[f64]) -> Self {
        let mut us: Vec<u64> = intervals
            .iter()
            .filter(|s| s.is_finite() && **s >= 0.0)
            .map(|s| (s * 1e6).round() as u64)
            .collect();
        us.sort_unstable();
        let q = |p: f64| {
            if us.is_empty() {
                0
            } else {
                us[((us.len() - 1) as f64 * p).round() as usize]
            }
        };
        Self {
            passes: us.len() as u64,
            p50_us: q(0.5),
            p95_us: q(0.95),
            max_us: q(1.0),
        }
    }
}

/// One view (animation) of a trial.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ViewPresentation {
    /// Stimulus id.
    pub stimulus: String,
    /// Stimulus frames whose display time began while the trial was on screen (every showing).
    pub frames_due: u64,
    /// Of those, the frames that were drawn at least once.
    pub frames_shown: u64,
    /// Largest time between two successive shown frames, µs (one frame period when none is
    /// skipped).
    pub largest_gap_us: u64,
    /// When its first frame was first drawn, µs after the trial appeared (`None`: never).
    pub onset_us: Option<u64>,
}

/// What one logged trial was shown, as the window measured it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrialPresentation {
    /// 1-based trial number, as in the responses CSV.
    pub trial: usize,
    /// `side_by_side` or `sequential`.
    pub mode: String,
    pub synchronised: bool,
    /// Left and right (side by side) or first and second (sequential).
    pub views: Vec<ViewPresentation>,
    pub frames_due: u64,
    pub frames_shown: u64,
    pub frames_dropped: u64,
    /// Largest gap between shown frames over both views, µs.
    pub largest_gap_us: u64,
    /// How far the second view's onset was from where its clock put it relative to the
    /// first's, µs (0 when both first frames were drawn in the same pass as scheduled).
    pub onset_skew_us: u64,
    pub pass_times: PassTimes,
    /// Median pass interval while the window redrew continuously at start, µs: the display's
    /// refresh interval when presenting with vsync.
    pub refresh_us: Option<u64>,
    /// Graphics adapter (name and backend), when the renderer reports it.
    pub adapter: Option<String>,
    /// The surface's present mode as requested.
    pub present_mode: Option<String>,
    /// Window size in physical pixels.
    pub window_px: [u32; 2],
    pub fullscreen: bool,
    /// More than `[presentation] max_dropped` of the due frames were dropped.
    pub flagged: bool,
}

impl TrialPresentation {
    /// Sums the views, and flags the trial when it dropped more than `max_dropped` of its due
    /// frames.
    pub fn finish(&mut self, max_dropped: f64) {
        self.frames_due = self.views.iter().map(|v| v.frames_due).sum();
        self.frames_shown = self.views.iter().map(|v| v.frames_shown).sum();
        self.frames_dropped = self.frames_due.saturating_sub(self.frames_shown);
        self.largest_gap_us = self
            .views
            .iter()
            .map(|v| v.largest_gap_us)
            .max()
            .unwrap_or(0);
        self.flagged = self.frames_dropped as f64 > max_dropped * self.frames_due as f64;
    }
}

/// The 1-based trial numbers a participant's metadata flags, over all sittings.
pub fn flagged_trials(meta: &SessionMetadata) -> BTreeSet<usize> {
    meta.sessions
        .iter()
        .flat_map(|s| &s.presentation)
        .filter(|p| p.flagged)
        .map(|p| p.trial)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pass_time_quantiles_are_nearest_rank() {
        let t = PassTimes::from_intervals(&[0.010, 0.030, 0.020, f64::NAN, 0.040, 0.100]);
        assert_eq!(t.passes, 5);
        assert_eq!(t.p50_us, 30_000);
        assert_eq!(t.p95_us, 100_000);
        assert_eq!(t.max_us, 100_000);
        assert_eq!(PassTimes::from_intervals(&[]), PassTimes::default());
    }

    #[test]
    fn a_trial_is_flagged_above_the_dropped_fraction_only() {
        let view = |due, shown| ViewPresentation {
            stimulus: "S1".into(),
            frames_due: due,
            frames_shown: shown,
            largest_gap_us: 33_333,
            onset_us: Some(0),
        };
        let mut t = TrialPresentation {
            views: vec![view(100, 95), view(100, 95)],
            ..TrialPresentation::default()
        };
        t.finish(0.05);
        assert_eq!((t.frames_due, t.frames_dropped), (200, 10));
        assert!(!t.flagged, "exactly 5 % is not more than 5 %");
        t.views[1].frames_shown = 94;
        t.finish(0.05);
        assert!(t.flagged);
        // Nothing due (answered before a frame was shown): nothing dropped, not flagged.
        let mut empty = TrialPresentation::default();
        empty.finish(0.0);
        assert!(!empty.flagged);
    }
}

#[cfg(test)]
mod load_tests {
    use crate::error::ExperimentError;
    use crate::experiment::load_edited;

    const SIDE: &str = "side_by_side = true      # first stimulus on the left";

    fn refused(edit: impl Fn(&str) -> String, key: &str) -> (usize, String) {
        let text = edit(crate::bundled::EXPERIMENT_TOML);
        match load_edited(edit) {
            Err(ExperimentError::Invalid {
                line,
                field,
                message,
                file,
            }) => {
                assert_eq!(field, format!("presentation.{key}"), "{message}");
                assert!(file.display().to_string().contains("experiment.toml"));
                let want = text
                    .lines()
                    .position(|l| l.trim_start().starts_with(&format!("{key} =")))
                    .map(|i| i + 1)
                    .expect("key in text");
                assert_eq!(line, want, "{message}");
                (line, message)
            }
            other => panic!("expected presentation.{key} refused, got {other:?}"),
        }
    }

    #[test]
    fn defaults_apply_and_leave_the_hash_alone() {
        let bundled = crate::bundled::lace_curtain();
        let p = bundled.presentation();
        assert_eq!(p.isi_s(), super::DEFAULT_ISI_S);
        assert!(!p.rate_during());
        assert_eq!(p.max_dropped(), super::DEFAULT_MAX_DROPPED);
        // Giving a default explicitly is a different file, but the same presentation.
        let e = load_edited(|t| t.replace("replays = 2", "replays = 2\nmax_dropped = 0.05"))
            .expect("loads");
        assert_eq!(e.presentation().max_dropped(), 0.05);
        let sequential = load_edited(|t| {
            t.replace(
                SIDE,
                "side_by_side = false\nisi_s = 0.25\nrate_during = true",
            )
        })
        .expect("loads");
        assert_eq!(sequential.presentation().isi_s(), 0.25);
        assert!(sequential.presentation().rate_during());
        assert_ne!(sequential.hash(), bundled.hash());
    }

    #[test]
    fn keys_without_an_effect_or_out_of_range_are_refused_with_their_line() {
        refused(
            |t| t.replace(SIDE, &format!("{SIDE}\nisi_s = 0.5")),
            "isi_s",
        );
        refused(
            |t| t.replace(SIDE, &format!("{SIDE}\nrate_during = false")),
            "rate_during",
        );
        refused(
            |t| t.replace(SIDE, "side_by_side = false\nisi_s = -1.0"),
            "isi_s",
        );
        let (_, m) = refused(
            |t| t.replace("replays = 2", "replays = 2\nmax_dropped = 1.5"),
            "max_dropped",
        );
        assert!(m.contains("fraction"), "{m}");
        // An unknown key is refused by name, on its line.
        match load_edited(|t| t.replace("replays = 2", "replays = 2\nframe_rate = 60")) {
            Err(ExperimentError::Invalid { line, message, .. }) => {
                assert!(message.contains("frame_rate"), "{message}");
                let text = crate::bundled::EXPERIMENT_TOML;
                let replays = text
                    .lines()
                    .position(|l| l.starts_with("replays = 2"))
                    .expect("replays");
                assert!(line >= replays, "line {line}: {message}");
            }
            other => panic!("unknown key accepted: {other:?}"),
        }
    }
}

//! The presentation record of the trial on screen: every pass reports which frame each view
//! drew; at the end the meter says, per view, how many frames were due and how many were drawn,
//! the largest gap between drawn frames, the onsets, and the pass times
//! ([`lacelab_session::TrialPresentation`]). Pure bookkeeping over the times it is given.

use lacelab_session::{PassTimes, TrialPresentation, ViewPresentation};

use crate::playback::{Layout, Playback, ViewShows};

/// Where and how the trial was drawn (the same for every trial of a sitting, but recorded with
/// each so that a trial's record stands alone).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DisplayInfo {
    pub refresh_s: Option<f64>,
    pub adapter: Option<String>,
    pub present_mode: Option<String>,
    pub window_px: [u32; 2],
    pub fullscreen: bool,
}

#[derive(Debug, Clone, Default)]
struct ViewMeter {
    stimulus: String,
    /// Frames due in showings that are over (replays start a new showing).
    due_before: u64,
    shown_before: u64,
    /// Frames of the current showing drawn at least once.
    drawn: Vec<bool>,
    last_new_frame_at: Option<f64>,
    largest_gap_s: f64,
    onset_s: Option<f64>,
    /// The view's clock origin when its first frame was first drawn.
    scheduled_onset_s: Option<f64>,
}

/// Measures one trial's presentation.
#[derive(Debug, Clone)]
pub struct PresentationMeter {
    appeared_at: f64,
    views: [ViewMeter; 2],
    showing: u32,
    last_pass: Option<f64>,
    pass_intervals: Vec<f64>,
}

impl PresentationMeter {
    /// A trial that appeared at `now` showing `stimuli` (left/first, right/second).
    pub fn new(now: f64, stimuli: [&str; 2]) -> Self {
        Self {
            appeared_at: now,
            views: stimuli.map(|s| ViewMeter {
                stimulus: s.to_owned(),
                ..ViewMeter::default()
            }),
            showing: 0,
            last_pass: None,
            pass_intervals: Vec::new(),
        }
    }

    /// One pass at `now` that drew `drawn[v]` (the frame index view `v` showed, `None`: not
    /// drawn: hidden, or its frames not in memory yet).
    pub fn pass(&mut self, playback: &Playback, now: f64, drawn: [Option<usize>; 2]) {
        if let Some(last) = self.last_pass.replace(now) {
            self.pass_intervals.push(now - last);
        }
        if playback.replays_used() != self.showing {
            self.close_showing(playback, None);
            self.showing = playback.replays_used();
        }
        for (v, drawn) in drawn.into_iter().enumerate() {
            let Some(k) = drawn else { continue };
            // Only frames due in the showing count (a held first frame before the clock starts,
            // or the last after the end, is not a new frame).
            let ViewShows::Frame { index, held: false } = playback.view(v, now) else {
                continue;
            };
            if index != k {
                continue;
            }
            let m = &mut self.views[v];
            let n = playback.view_frames(v);
            if m.drawn.len() != n {
                m.drawn = vec![false; n];
            }
            if m.drawn[k] {
                continue;
            }
            m.drawn[k] = true;
            if let Some(prev) = m.last_new_frame_at {
                m.largest_gap_s = m.largest_gap_s.max(now - prev);
            }
            m.last_new_frame_at = Some(now);
            if m.onset_s.is_none() && k == 0 {
                m.onset_s = Some(now);
                m.scheduled_onset_s = playback.view_start(v);
            }
        }
    }

    /// Adds the current showing's counts (due up to `now`, or all of it when `now` is `None`
    /// because a replay replaced it) to the totals.
    fn close_showing(&mut self, playback: &Playback, now: Option<f64>) {
        for (v, m) in self.views.iter_mut().enumerate() {
            let due = match now {
                Some(now) => playback.frames_due(v, now),
                // A replay is offered only once a showing has ended: all of it was due.
                None => playback.view_frames(v) as u64,
            };
            m.due_before += due;
            m.shown_before += m.drawn.iter().filter(|d| **d).count() as u64;
            m.drawn.clear();
            // A gap across a replay is not a dropped frame.
            m.last_new_frame_at = None;
        }
    }

    /// The record of the trial ended at `now` (`trial`: its 1-based number), flagged against
    /// `max_dropped`.
    pub fn record(
        &self,
        playback: &Playback,
        now: f64,
        trial: usize,
        display: &DisplayInfo,
        max_dropped: f64,
    ) -> TrialPresentation {
        let mut closed = self.clone();
        closed.close_showing(playback, Some(now));
        // The pass that ends the trial is one too (it is measured before it draws).
        let mut intervals = self.pass_intervals.clone();
        if let Some(last) = self.last_pass
            && now > last
        {
            intervals.push(now - last);
        }
        let us = |s: f64| (s.max(0.0) * 1e6).round() as u64;
        let views: Vec<ViewPresentation> = closed
            .views
            .iter()
            .map(|m| ViewPresentation {
                stimulus: m.stimulus.clone(),
                frames_due: m.due_before,
                frames_shown: m.shown_before.min(m.due_before),
                largest_gap_us: us(m.largest_gap_s),
                onset_us: m.onset_s.map(|t| us(t - self.appeared_at)),
            })
            .collect();
        // Lateness of each first frame behind its own clock; the skew is their difference.
        let late = |m: &ViewMeter| Some(m.onset_s? - m.scheduled_onset_s?);
        let skew = match (late(&closed.views[0]), late(&closed.views[1])) {
            (Some(a), Some(b)) => us((a - b).abs()),
            _ => 0,
        };
        let (mode, synchronised) = match playback.layout() {
            Layout::SideBySide { synchronised } => ("side_by_side", synchronised),
            Layout::Sequential { .. } => ("sequential", true),
        };
        let mut record = TrialPresentation {
            trial,
            mode: mode.into(),
            synchronised,
            views,
            onset_skew_us: skew,
            pass_times: PassTimes::from_intervals(&intervals),
            refresh_us: display.refresh_s.map(us),
            adapter: display.adapter.clone(),
            present_mode: display.present_mode.clone(),
            window_px: display.window_px,
            fullscreen: display.fullscreen,
            ..TrialPresentation::default()
        };
        record.finish(max_dropped);
        record
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pass_on_every_frame_drops_nothing_and_a_slow_one_drops_what_it_skips() {
        let display = DisplayInfo::default();
        // 10 frames at 10 fps, both views; passes every 0.1 s (on every frame).
        let mut p = Playback::synchronised(10, 10.0, 1);
        let mut m = PresentationMeter::new(0.0, ["S1", "S2"]);
        p.start(0.0);
        for k in 0..12 {
            let t = k as f64 * 0.1 + 0.01;
            let i = p.frame_index(t);
            m.pass(&p, t, [Some(i), Some(i)]);
        }
        let r = m.record(&p, 1.3, 1, &display, 0.05);
        assert_eq!(
            (r.frames_due, r.frames_shown, r.frames_dropped),
            (20, 20, 0)
        );
        assert!(!r.flagged);
        assert_eq!(r.views[0].largest_gap_us, 100_000);
        assert_eq!(r.onset_skew_us, 0);
        // Passes every 0.25 s: frames 0, 2, 5, 7 of 10 drawn (t = 0.01, 0.26, 0.51, 0.76, then
        // the end); 6 of 10 dropped per view.
        let mut m = PresentationMeter::new(0.0, ["S1", "S2"]);
        let mut p = Playback::synchronised(10, 10.0, 1);
        p.start(0.0);
        for k in 0..5 {
            let t = k as f64 * 0.25 + 0.01;
            let i = p.frame_index(t);
            m.pass(&p, t, [Some(i), Some(i)]);
        }
        let r = m.record(&p, 1.3, 2, &display, 0.05);
        assert_eq!(r.views[0].frames_shown, 4);
        assert_eq!((r.frames_due, r.frames_dropped), (20, 12));
        assert!(r.flagged);
        assert_eq!(r.views[1].largest_gap_us, 250_000);
        assert_eq!(r.pass_times.p50_us, 250_000);
        // A replay is a second showing: its frames are due again.
        assert!(p.replay(2.0));
        let i = p.frame_index(2.05);
        m.pass(&p, 2.05, [Some(i), Some(i)]);
        let r = m.record(&p, 2.05, 2, &display, 0.05);
        assert_eq!(r.views[0].frames_due, 11);
        assert_eq!(r.views[0].frames_shown, 5);
    }

    #[test]
    fn a_late_second_view_shows_as_onset_skew() {
        let mut p = Playback::new(
            Layout::SideBySide {
                synchronised: false,
            },
            [10, 10],
            10.0,
            0,
        );
        let mut m = PresentationMeter::new(0.0, ["S1", "S2"]);
        p.start_view(0, 0.0);
        p.start_view(1, 0.0);
        // The right view's first frame is drawn only at 0.05 s (its texture was late).
        m.pass(&p, 0.0, [Some(0), None]);
        m.pass(&p, 0.05, [Some(0), Some(0)]);
        let r = m.record(&p, 0.06, 1, &DisplayInfo::default(), 0.05);
        assert_eq!(r.onset_skew_us, 50_000);
        assert_eq!(r.views[1].onset_us, Some(50_000));
    }
}

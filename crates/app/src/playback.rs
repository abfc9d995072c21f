//! The clock of a trial's two animations, for each `[presentation]` mode:
//!
//! - side by side, synchronised (the default): one clock drives both views; every pass asks it
//!   once and both views show the same index, so they stay in step however slowly the machine
//!   draws (a slow machine skips frames, both alike);
//! - side by side, `synchronised = false`: each view runs on its own clock from its own first
//!   frame, started when its own frames are in memory, for its own length;
//! - sequential (`side_by_side = false`): the first animation, a blank of `isi_s`, the second,
//!   in the same place.
//!
//! A showing plays each animation once and holds; a replay starts the whole showing again.
//! Everything here is a pure function of the times it is given.

/// What the views show at a given moment, as a whole.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Showing {
    /// Not started yet (the stimuli are still loading): the first frame, held.
    Waiting,
    /// Playing frame `index` of the current showing (the first view's; in sequential mode the
    /// view on screen).
    Playing { index: usize },
    /// The showing ended: the last frame, held until a replay.
    Ended,
}

/// How the two animations share the screen and the clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Layout {
    SideBySide { synchronised: bool },
    Sequential { isi_s: f64 },
}

impl Layout {
    pub fn from_presentation(p: &lacelab_session::Presentation) -> Self {
        if p.side_by_side {
            Layout::SideBySide {
                synchronised: p.synchronised,
            }
        } else {
            Layout::Sequential { isi_s: p.isi_s() }
        }
    }
}

/// What one view shows at a moment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewShows {
    /// Frame `index`, due now in the showing (`held`: the last frame after the end, or the first
    /// before the start).
    Frame { index: usize, held: bool },
    /// Not on screen (sequential: the other animation or the blank is).
    Hidden,
}

/// One showing of both animations at `fps`, plus up to `max_replays` more on request.
#[derive(Debug, Clone)]
pub struct Playback {
    layout: Layout,
    n_frames: [usize; 2],
    fps: f64,
    /// Each view's clock origin in the current showing (sequential: the second's is after the
    /// first animation and the blank).
    starts: [Option<f64>; 2],
    replays_used: u32,
    max_replays: u32,
    /// A whole showing has ended at least once (so the rows may appear).
    shown_once: bool,
}

impl Playback {
    /// `n_frames ≥ 1`, `fps > 0` (a baked set guarantees both; other values are clamped).
    pub fn new(layout: Layout, n_frames: [usize; 2], fps: f64, max_replays: u32) -> Self {
        let layout = match layout {
            Layout::Sequential { isi_s } if !(isi_s.is_finite() && isi_s >= 0.0) => {
                Layout::Sequential { isi_s: 0.0 }
            }
            l => l,
        };
        Self {
            layout,
            n_frames: n_frames.map(|n| n.max(1)),
            fps: if fps.is_finite() && fps > 0.0 {
                fps
            } else {
                30.0
            },
            starts: [None, None],
            replays_used: 0,
            max_replays,
            shown_once: false,
        }
    }

    /// Both views in step, `n_frames` each (the default mode).
    pub fn synchronised(n_frames: usize, fps: f64, max_replays: u32) -> Self {
        Self::new(
            Layout::SideBySide { synchronised: true },
            [n_frames; 2],
            fps,
            max_replays,
        )
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Frames of the first view.
    pub fn n_frames(&self) -> usize {
        self.n_frames[0]
    }

    pub fn view_frames(&self, view: usize) -> usize {
        self.n_frames[view]
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Each view's clock origin in the current showing.
    pub fn view_start(&self, view: usize) -> Option<f64> {
        self.starts[view]
    }

    fn view_len_s(&self, view: usize) -> f64 {
        self.n_frames[view] as f64 / self.fps
    }

    /// Starts the showing of both views at `now` (seconds, any monotonic clock). Views already
    /// started keep their clock.
    pub fn start(&mut self, now: f64) {
        for view in 0..2 {
            self.start_view(view, now);
        }
    }

    /// Starts one view's clock: unsynchronised views start each when its own frames are in
    /// memory; in the other modes this starts the whole showing.
    pub fn start_view(&mut self, view: usize, now: f64) {
        match self.layout {
            Layout::SideBySide {
                synchronised: false,
            } => {
                if self.starts[view].is_none() {
                    self.starts[view] = Some(now);
                }
            }
            _ => {
                if self.starts[0].is_none() {
                    self.set_origin(now);
                }
            }
        }
    }

    fn set_origin(&mut self, now: f64) {
        self.starts = match self.layout {
            Layout::SideBySide { .. } => [Some(now); 2],
            Layout::Sequential { isi_s } => [Some(now), Some(now + self.view_len_s(0) + isi_s)],
        };
    }

    /// Both views have their clocks.
    pub fn started(&self) -> bool {
        self.starts.iter().all(Option::is_some)
    }

    /// Length of one showing, s (unsynchronised: the longer view).
    pub fn duration_s(&self) -> f64 {
        match self.layout {
            Layout::SideBySide { .. } => self.view_len_s(0).max(self.view_len_s(1)),
            Layout::Sequential { isi_s } => self.view_len_s(0) + isi_s + self.view_len_s(1),
        }
    }

    /// The time the current showing ends (`None` before both views started).
    fn end_time(&self) -> Option<f64> {
        let a = self.starts[0]? + self.view_len_s(0);
        let b = self.starts[1]? + self.view_len_s(1);
        Some(a.max(b))
    }

    /// What view `view` shows at `now`.
    pub fn view(&self, view: usize, now: f64) -> ViewShows {
        let n = self.n_frames[view];
        let sequential = matches!(self.layout, Layout::Sequential { .. });
        let Some(t0) = self.starts[view] else {
            // Waiting: the first view's first frame (sequential: only the first view).
            return if sequential && view == 1 {
                ViewShows::Hidden
            } else {
                ViewShows::Frame {
                    index: 0,
                    held: true,
                }
            };
        };
        let elapsed = now - t0;
        if elapsed < 0.0 {
            return if sequential {
                ViewShows::Hidden
            } else {
                ViewShows::Frame {
                    index: 0,
                    held: true,
                }
            };
        }
        let index = (elapsed * self.fps).floor();
        if index < n as f64 {
            return ViewShows::Frame {
                index: index as usize,
                held: false,
            };
        }
        // Ended: side by side and the second of a sequence hold their last frame; the first
        // of a sequence makes way for the blank and the second.
        if sequential && view == 0 {
            ViewShows::Hidden
        } else {
            ViewShows::Frame {
                index: n - 1,
                held: true,
            }
        }
    }

    /// Stimulus frames of view `view` whose display time began by `now` in the current showing.
    pub fn frames_due(&self, view: usize, now: f64) -> u64 {
        let Some(t0) = self.starts[view] else {
            return 0;
        };
        let elapsed = now - t0;
        if elapsed < 0.0 {
            return 0;
        }
        ((elapsed * self.fps).floor() as u64 + 1).min(self.n_frames[view] as u64)
    }

    pub fn showing(&self, now: f64) -> Showing {
        let Some(end) = self.end_time() else {
            return Showing::Waiting;
        };
        if now >= end {
            return Showing::Ended;
        }
        let on_screen = match (self.layout, self.view(1, now)) {
            (Layout::Sequential { .. }, ViewShows::Frame { index, .. }) => Some(index),
            _ => match self.view(0, now) {
                ViewShows::Frame { index, .. } => Some(index),
                ViewShows::Hidden => None,
            },
        };
        Showing::Playing {
            index: on_screen.unwrap_or(0),
        }
    }

    /// The frame index the first view shows at `now` (side by side and synchronised: both).
    pub fn frame_index(&self, now: f64) -> usize {
        match self.view(0, now) {
            ViewShows::Frame { index, .. } => index,
            ViewShows::Hidden => self.n_frames[0] - 1,
        }
    }

    /// Notes that a pass happened at `now` (for [`Self::shown_once`]).
    pub fn observe(&mut self, now: f64) {
        if self.showing(now) == Showing::Ended {
            self.shown_once = true;
        }
    }

    /// Whether a whole showing has ended at least once, as observed.
    pub fn shown_once(&self) -> bool {
        self.shown_once
    }

    pub fn replays_left(&self) -> u32 {
        self.max_replays.saturating_sub(self.replays_used)
    }

    /// A replay is offered once the current showing has ended and replays are left.
    pub fn can_replay(&self, now: f64) -> bool {
        self.replays_left() > 0 && self.showing(now) == Showing::Ended
    }

    /// Shows the animations again from the first frame; `false` (and nothing changes) when no
    /// replay is allowed now.
    pub fn replay(&mut self, now: f64) -> bool {
        if !self.can_replay(now) {
            return false;
        }
        self.shown_once = true;
        self.replays_used += 1;
        self.set_origin(now);
        true
    }

    /// Replays used so far (each replay is a new showing).
    pub fn replays_used(&self) -> u32 {
        self.replays_used
    }

    /// Seconds until the next frame change of any view (for scheduling a repaint), `None` when
    /// nothing moves until the participant acts.
    pub fn next_change_in(&self, now: f64) -> Option<f64> {
        let end = self.end_time()?;
        if now >= end {
            return None;
        }
        let mut next = end - now;
        for view in 0..2 {
            let Some(t0) = self.starts[view] else {
                continue;
            };
            let elapsed = now - t0;
            let until = if elapsed < 0.0 {
                -elapsed
            } else if elapsed < self.view_len_s(view) {
                ((elapsed * self.fps).floor() + 1.0) / self.fps - elapsed
            } else {
                continue;
            };
            next = next.min(until);
        }
        Some(next.max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(index: usize) -> ViewShows {
        ViewShows::Frame { index, held: false }
    }
    fn held(index: usize) -> ViewShows {
        ViewShows::Frame { index, held: true }
    }

    #[test]
    fn frame_index_follows_the_clock_and_holds_the_last_frame() {
        let mut p = Playback::synchronised(10, 5.0, 1);
        assert_eq!(p.showing(0.0), Showing::Waiting);
        p.start(100.0);
        assert_eq!(p.frame_index(100.0), 0);
        assert_eq!(p.frame_index(100.199), 0);
        assert_eq!(p.frame_index(100.2), 1);
        assert_eq!(p.frame_index(101.99), 9);
        assert_eq!(p.showing(102.0), Showing::Ended);
        assert_eq!(p.frame_index(150.0), 9);
        // A clock that steps back never yields a negative index.
        assert_eq!(p.frame_index(50.0), 0);
        assert_eq!(p.view(1, 100.5), p.view(0, 100.5));
    }

    #[test]
    fn replays_are_limited_and_only_after_a_showing_ends() {
        let mut p = Playback::synchronised(4, 2.0, 2);
        p.start(0.0);
        assert!(!p.replay(1.0), "no replay while playing");
        assert!(p.replay(2.0));
        assert_eq!(p.frame_index(2.0), 0);
        assert!(p.replay(4.0));
        assert!(!p.replay(6.0), "only two replays");
        assert_eq!(p.replays_left(), 0);
        let mut none = Playback::synchronised(4, 2.0, 0);
        none.start(0.0);
        assert!(!none.can_replay(10.0));
    }

    #[test]
    fn a_slow_machine_skips_frames_but_never_runs_past_the_end() {
        // Frames drawn 0.7 s apart at 30 fps: indices jump, stay in range, and end held.
        let mut p = Playback::synchronised(60, 30.0, 0);
        p.start(0.0);
        let shown: Vec<usize> = (0..5).map(|k| p.frame_index(0.7 * k as f64)).collect();
        assert_eq!(shown, vec![0, 21, 42, 59, 59]);
        assert!(
            p.next_change_in(0.7)
                .is_some_and(|d| d > 0.0 && d <= 1.0 / 30.0 + 1e-12)
        );
        assert_eq!(p.next_change_in(3.0), None);
    }

    #[test]
    fn degenerate_inputs_are_clamped() {
        let mut p = Playback::synchronised(0, f64::NAN, 0);
        p.start(0.0);
        assert_eq!(p.n_frames(), 1);
        assert_eq!(p.frame_index(1e9), 0);
        assert!(p.duration_s().is_finite());
    }

    #[test]
    fn sequential_shows_the_first_a_blank_then_the_second_in_turn() {
        // 10 frames each at 10 fps (1 s), a 0.5 s blank: first 0–1 s, blank 1–1.5 s, second
        // 1.5–2.5 s, then the second's last frame held.
        let mut p = Playback::new(Layout::Sequential { isi_s: 0.5 }, [10, 10], 10.0, 1);
        assert_eq!(p.view(0, 0.0), held(0));
        assert_eq!(p.view(1, 0.0), ViewShows::Hidden);
        p.start(10.0);
        assert_eq!(p.duration_s(), 2.5);
        assert_eq!(
            (p.view(0, 10.0), p.view(1, 10.0)),
            (frame(0), ViewShows::Hidden)
        );
        assert_eq!(
            (p.view(0, 10.55), p.view(1, 10.55)),
            (frame(5), ViewShows::Hidden)
        );
        assert_eq!(p.view(0, 10.99), frame(9));
        // The blank: neither view.
        for t in [11.0, 11.2, 11.49] {
            assert_eq!(
                (p.view(0, t), p.view(1, t)),
                (ViewShows::Hidden, ViewShows::Hidden),
                "{t}"
            );
        }
        assert_eq!(
            (p.view(0, 11.5), p.view(1, 11.5)),
            (ViewShows::Hidden, frame(0))
        );
        assert_eq!(p.view(1, 12.25), frame(7));
        assert_eq!(p.showing(12.25), Showing::Playing { index: 7 });
        assert_eq!(p.showing(12.5), Showing::Ended);
        assert_eq!(p.view(1, 13.0), held(9));
        assert_eq!(p.frames_due(0, 12.0), 10);
        assert_eq!(p.frames_due(1, 11.4), 0);
        assert_eq!(p.frames_due(1, 11.71), 3);
        // The rows wait for the first full showing.
        p.observe(12.0);
        assert!(!p.shown_once());
        p.observe(12.5);
        assert!(p.shown_once());
        // A replay repeats both, with the blank.
        assert!(p.replay(20.0));
        assert_eq!(p.view(0, 20.3), frame(3));
        assert_eq!(p.view(1, 21.2), ViewShows::Hidden);
        assert_eq!(p.view(1, 21.6), frame(1));
        assert!(
            p.next_change_in(21.2)
                .is_some_and(|d| (d - 0.3).abs() < 1e-9)
        );
    }

    #[test]
    fn unsynchronised_views_run_each_on_its_own_clock() {
        // Left starts at 0 with 10 frames, right at 0.25 s with 6 frames, 10 fps.
        let mut p = Playback::new(
            Layout::SideBySide {
                synchronised: false,
            },
            [10, 6],
            10.0,
            1,
        );
        p.start_view(0, 0.0);
        assert!(!p.started());
        assert_eq!(p.showing(0.1), Showing::Waiting);
        assert_eq!(p.view(1, 0.1), held(0));
        p.start_view(1, 0.25);
        assert!(p.started());
        assert_eq!((p.view(0, 0.3), p.view(1, 0.3)), (frame(3), frame(0)));
        assert_eq!((p.view(0, 0.56), p.view(1, 0.56)), (frame(5), frame(3)));
        // The right ends first (0.85 s) and holds; the showing ends with the left (1.0 s).
        assert_eq!((p.view(0, 0.9), p.view(1, 0.9)), (frame(9), held(5)));
        assert_eq!(p.showing(0.9), Showing::Playing { index: 9 });
        assert_eq!(p.showing(1.0), Showing::Ended);
        assert_eq!(p.frames_due(1, 0.9), 6);
        // A replay restarts both together.
        assert!(p.replay(5.0));
        assert_eq!((p.view(0, 5.2), p.view(1, 5.2)), (frame(2), frame(2)));
    }
}

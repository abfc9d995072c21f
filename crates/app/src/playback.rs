//! The clock of a trial's two animations. One `Playback` drives both views: every displayed
//! frame asks it once for the frame index, and both views show that index, so they stay in
//! step however slowly the machine draws (a slow machine skips frames, both alike).

/// What the views show at a given moment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Showing {
    /// Not started yet (the stimuli are still loading): the first frame, held.
    Waiting,
    /// Playing frame `index` of the current showing.
    Playing { index: usize },
    /// The showing ended: the last frame, held until a replay.
    Ended,
}

/// One showing of `n_frames` at `fps`, plus up to `max_replays` more on request.
#[derive(Debug, Clone)]
pub struct Playback {
    n_frames: usize,
    fps: f64,
    started_at: Option<f64>,
    replays_used: u32,
    max_replays: u32,
}

impl Playback {
    /// `n_frames ≥ 1`, `fps > 0` (a baked set guarantees both; other values are clamped).
    pub fn new(n_frames: usize, fps: f64, max_replays: u32) -> Self {
        Self {
            n_frames: n_frames.max(1),
            fps: if fps.is_finite() && fps > 0.0 {
                fps
            } else {
                30.0
            },
            started_at: None,
            replays_used: 0,
            max_replays,
        }
    }

    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Starts the first showing at time `now` (seconds, any monotonic clock). Starting twice
    /// does nothing.
    pub fn start(&mut self, now: f64) {
        if self.started_at.is_none() {
            self.started_at = Some(now);
        }
    }

    pub fn started(&self) -> bool {
        self.started_at.is_some()
    }

    /// Length of one showing, s.
    pub fn duration_s(&self) -> f64 {
        self.n_frames as f64 / self.fps
    }

    pub fn showing(&self, now: f64) -> Showing {
        let Some(t0) = self.started_at else {
            return Showing::Waiting;
        };
        let elapsed = (now - t0).max(0.0);
        let index = (elapsed * self.fps).floor();
        if index >= self.n_frames as f64 {
            Showing::Ended
        } else {
            Showing::Playing {
                index: index as usize,
            }
        }
    }

    /// The frame index both views show at `now`.
    pub fn frame_index(&self, now: f64) -> usize {
        match self.showing(now) {
            Showing::Waiting => 0,
            Showing::Playing { index } => index,
            Showing::Ended => self.n_frames - 1,
        }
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
        self.replays_used += 1;
        self.started_at = Some(now);
        true
    }

    /// Seconds until the next frame change (for scheduling a repaint), `None` when nothing
    /// moves until the participant acts.
    pub fn next_change_in(&self, now: f64) -> Option<f64> {
        match self.showing(now) {
            Showing::Playing { index } => {
                let t0 = self.started_at.unwrap_or(now);
                Some(((index + 1) as f64 / self.fps - (now - t0)).max(0.0))
            }
            Showing::Waiting | Showing::Ended => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_index_follows_the_clock_and_holds_the_last_frame() {
        let mut p = Playback::new(10, 5.0, 1);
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
    }

    #[test]
    fn replays_are_limited_and_only_after_a_showing_ends() {
        let mut p = Playback::new(4, 2.0, 2);
        p.start(0.0);
        assert!(!p.replay(1.0), "no replay while playing");
        assert!(p.replay(2.0));
        assert_eq!(p.frame_index(2.0), 0);
        assert!(p.replay(4.0));
        assert!(!p.replay(6.0), "only two replays");
        assert_eq!(p.replays_left(), 0);
        let mut none = Playback::new(4, 2.0, 0);
        none.start(0.0);
        assert!(!none.can_replay(10.0));
    }

    #[test]
    fn a_slow_machine_skips_frames_but_never_runs_past_the_end() {
        // Frames drawn 0.7 s apart at 30 fps: indices jump, stay in range, and end held.
        let mut p = Playback::new(60, 30.0, 0);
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
        let mut p = Playback::new(0, f64::NAN, 0);
        p.start(0.0);
        assert_eq!(p.n_frames(), 1);
        assert_eq!(p.frame_index(1e9), 0);
        assert!(p.duration_s().is_finite());
    }
}

//! The keyboard, as a sequence: every key press of a pass is applied in the order it arrived,
//! to the screen and row that are current at that point of the sequence. A burst typed faster
//! than the window draws (several presses in one pass) therefore lands exactly as typed:
//! `4 ↓ 2 ↓ 5 … Enter` rates row 1, moves down, rates row 2, …, then records the trial.
//!
//! Keys: on a trial ↑/↓ move between rows, a digit picks that choice on the focused row, ←/→
//! step along it, Enter is Next; Enter is Start on the setup screen (once the form is
//! complete), Begin on the instructions, Continue on a break and Close on the done screen.
//! Presses typed ahead carry on to the next trial; a break or the done screen drops the rest
//! of the pass, so that a pause is never skipped by a key meant for a trial.

use egui::{Event, Key};

use super::RatingApp;
use crate::flow::Screen;

/// The key presses of this pass that the screens act on, in arrival order (with Ctrl, Alt or
/// Command held they are shortcuts, not answers; Escape and F11 are the window's own).
pub(crate) fn pass_keys(input: &egui::InputState) -> Vec<Key> {
    input
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Key {
                key,
                pressed: true,
                modifiers,
                ..
            } if !(modifiers.ctrl
                || modifiers.alt
                || modifiers.command
                || modifiers.mac_cmd
                || matches!(key, Key::Escape | Key::F11)) =>
            {
                Some(*key)
            }
            _ => None,
        })
        .collect()
}

/// The choice a digit key picks (1 = the first label), if the key is a digit.
fn digit(key: Key) -> Option<usize> {
    let d = match key {
        Key::Num1 => 1,
        Key::Num2 => 2,
        Key::Num3 => 3,
        Key::Num4 => 4,
        Key::Num5 => 5,
        Key::Num6 => 6,
        Key::Num7 => 7,
        Key::Num8 => 8,
        Key::Num9 => 9,
        _ => return None,
    };
    Some(d)
}

impl RatingApp {
    /// Applies `keys` in order. Called before the screens are drawn, so a screen that a key
    /// leaves is not drawn (and cannot take a click) in the same pass.
    pub(crate) fn apply_keys(&mut self, ctx: &egui::Context, keys: &[Key]) {
        if self.confirm_quit || self.config.preview {
            return;
        }
        for &key in keys {
            let Some(screen) = self.flow().map(crate::flow::Flow::screen) else {
                return;
            };
            match screen {
                Screen::Setup => {
                    if key == Key::Enter {
                        self.begin_session();
                    }
                }
                Screen::Instructions => {
                    if key == Key::Enter {
                        self.start_trials();
                    }
                }
                Screen::Trial => self.trial_key(key),
                Screen::Break => {
                    if key == Key::Enter {
                        self.continue_after_break();
                    }
                }
                Screen::Done => {
                    if key == Key::Enter {
                        self.close_when_done(ctx);
                    }
                    return;
                }
            }
            let after = self.flow().map(crate::flow::Flow::screen);
            if screen == Screen::Trial && matches!(after, Some(Screen::Break | Screen::Done)) {
                return;
            }
        }
    }

    fn trial_key(&mut self, key: Key) {
        if !self.rows_visible() {
            return;
        }
        let Some(flow) = self.flow() else { return };
        let n_rows = flow.experiment().word_pairs().len();
        let choices = super::rows::scale_choices(flow.experiment().scale());
        let row = self.focus_row.min(n_rows.saturating_sub(1));
        let current = flow.ratings().get(row).copied().flatten();
        match key {
            Key::ArrowUp => self.focus_row = row.saturating_sub(1),
            Key::ArrowDown => self.focus_row = (row + 1).min(n_rows.saturating_sub(1)),
            Key::ArrowLeft | Key::ArrowRight => {
                if let Some(v) = super::rows::step_choice(&choices, current, key == Key::ArrowLeft)
                {
                    self.rate(row, v);
                }
            }
            Key::Enter => self.next_trial(),
            k => {
                if let Some(&v) = digit(k).and_then(|d| choices.get(d - 1)) {
                    self.rate(row, v);
                }
            }
        }
    }
}

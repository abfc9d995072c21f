//! The rating rows: one per word pair, one choice per scale point, mouse and keyboard. The
//! rows work for any number of points the session accepts (odd scales with a midpoint, a
//! two-point forced choice): the choices are the ratings the scale contains, in order.

use egui::RichText;
use lacelab_session::Scale;

use super::RatingApp;

/// A rating row's choice label for AccessKit and tests: "<positive>–<negative>: <label>".
pub fn choice_label(positive: &str, negative: &str, label: &str) -> String {
    format!("{positive}–{negative}: {label}")
}

/// The ratings a row offers, most negative first, one per label.
pub fn scale_choices(scale: &Scale) -> Vec<i32> {
    scale.ratings()
}

/// One keyboard step on a row: ← / → from `current` (nothing chosen yet: the choice just
/// below or above the middle; the middle itself on an odd scale).
pub fn step_choice(choices: &[i32], current: Option<i32>, left: bool) -> Option<i32> {
    let n = choices.len();
    if n == 0 {
        return None;
    }
    let k = match current.and_then(|v| choices.iter().position(|&c| c == v)) {
        None if n % 2 == 1 => n / 2,
        None if left => n / 2 - 1,
        None => n / 2,
        Some(k) if left => k.saturating_sub(1),
        Some(k) => (k + 1).min(n - 1),
    };
    Some(choices[k])
}

impl RatingApp {
    /// Sets `row` to `value` and gives it the keyboard focus.
    pub(crate) fn rate(&mut self, row: usize, value: i32) {
        if let Some(r) = self.ready() {
            r.flow.set_rating(row, value);
        }
        self.focus_row = row;
    }

    /// Next (button or Enter): records the trial once every row has its answer; after a failed
    /// write, tries again. Does nothing otherwise.
    pub(crate) fn next_trial(&mut self) {
        let now = self.now;
        let display = self.display.clone();
        let Some(r) = self.ready() else { return };
        if r.flow.screen() != crate::flow::Screen::Trial || !r.flow.all_answered() {
            return;
        }
        let max_dropped = r.flow.experiment().presentation().max_dropped();
        if let Some(p) = &r.playing
            && p.current == r.flow.current()
            && let Some(crate::flow::Current::Logged(i)) = p.current
        {
            let record = p
                .meter
                .record(&p.playback, now, i + 1, &display, max_dropped);
            r.flow.set_presentation(record);
        }
        let result = if r.flow.write_failed() {
            r.flow.retry()
        } else {
            r.flow.submit()
        };
        match result {
            Ok(()) => {
                self.trial_error = None;
                self.focus_row = 0;
            }
            Err(e) => self.trial_error = Some(e),
        }
    }

    pub(crate) fn rating_rows(&mut self, ui: &mut egui::Ui) {
        let focus_row = self.focus_row;
        let Some(r) = self.ready() else { return };
        let experiment = r.flow.experiment().clone();
        let labels = experiment.scale().labels().to_vec();
        let choices = scale_choices(experiment.scale());
        let ratings = r.flow.ratings().to_vec();
        let mut clicked: Option<(usize, i32)> = None;
        egui::Grid::new("ratings")
            .num_columns(labels.len() + 1)
            .striped(true)
            .show(ui, |ui| {
                ui.label("");
                for l in &labels {
                    ui.label(RichText::new(l).small());
                }
                ui.end_row();
                for (row, wp) in experiment.word_pairs().iter().enumerate() {
                    let text = format!("more {} (rather than {})", wp.positive, wp.negative);
                    let text = if row == focus_row {
                        RichText::new(format!("» {text}")).strong()
                    } else {
                        RichText::new(text)
                    };
                    ui.label(text);
                    for (l, &value) in labels.iter().zip(&choices) {
                        let selected = ratings[row] == Some(value);
                        let name = choice_label(&wp.positive, &wp.negative, l);
                        let resp = ui.radio(selected, "");
                        resp.widget_info(|| {
                            egui::WidgetInfo::selected(
                                egui::accesskit::Role::RadioButton,
                                true,
                                selected,
                                &name,
                            )
                        });
                        if resp.clicked() {
                            clicked = Some((row, value));
                        }
                    }
                    ui.end_row();
                }
            });
        if let Some((row, value)) = clicked {
            self.rate(row, value);
        }
        let Some(r) = self.ready() else { return };
        let all = r.flow.all_answered();
        let failed = r.flow.write_failed();
        ui.add_space(6.0);
        if let Some(e) = &self.trial_error {
            ui.colored_label(egui::Color32::RED, e);
        }
        let button = if failed { "Try again" } else { "Next" };
        if ui.add_enabled(all, egui::Button::new(button)).clicked() {
            self.next_trial();
        }
        if !all {
            ui.label("Answer every row to go on.");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::step_choice;

    #[test]
    fn arrows_step_through_odd_and_even_scales() {
        let five = [-2, -1, 0, 1, 2];
        assert_eq!(step_choice(&five, None, true), Some(0));
        assert_eq!(step_choice(&five, None, false), Some(0));
        assert_eq!(step_choice(&five, Some(-2), true), Some(-2));
        assert_eq!(step_choice(&five, Some(1), false), Some(2));
        assert_eq!(step_choice(&five, Some(2), false), Some(2));
        let two = [-1, 1];
        assert_eq!(step_choice(&two, None, true), Some(-1));
        assert_eq!(step_choice(&two, None, false), Some(1));
        assert_eq!(step_choice(&two, Some(-1), false), Some(1));
        assert_eq!(step_choice(&two, Some(1), true), Some(-1));
        assert_eq!(step_choice(&[], None, true), None);
    }
}

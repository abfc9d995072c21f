//! The break screen between blocks of trials.

use super::RatingApp;

impl RatingApp {
    pub(crate) fn break_screen(&mut self, ui: &mut egui::Ui) {
        let label = self.flow().map(|f| f.progress().0).unwrap_or_default();
        ui.heading("Time for a break");
        ui.label(format!(
            "Your answers so far are saved. Rest as long as you like; the next one is {label}."
        ));
        if ui.button("Continue").clicked() {
            self.continue_after_break();
        }
    }

    /// Continue (button or Enter): the next trial, its response time counted from now.
    pub(crate) fn continue_after_break(&mut self) {
        if let Some(r) = self.ready() {
            r.flow.resume_after_break();
        }
        self.focus_row = 0;
    }
}

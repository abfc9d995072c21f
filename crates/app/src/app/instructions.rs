//! The instructions screen (with the notices of a resumed or repaired log).

use egui::RichText;

use super::RatingApp;

impl RatingApp {
    pub(crate) fn instructions_screen(&mut self, ui: &mut egui::Ui) {
        let Some(flow) = self.flow() else { return };
        let text = flow.experiment().instructions().trim().to_owned();
        let notices = flow.notices().to_vec();
        let practice = !flow.experiment().practice().is_empty()
            && flow.log().is_some_and(|l| l.next_trial() == Some(0));
        ui.heading("Instructions");
        for n in &notices {
            ui.label(RichText::new(n).strong());
        }
        ui.label(text);
        let label = if practice {
            "Begin the practice"
        } else {
            "Begin"
        };
        if ui.button(label).clicked() {
            self.start_trials();
        }
    }

    /// Begin (button or Enter): the practice or the first unanswered trial.
    pub(crate) fn start_trials(&mut self) {
        if let Some(r) = self.ready()
            && r.flow.screen() == crate::flow::Screen::Instructions
        {
            r.flow.start();
        }
        self.focus_row = 0;
    }
}

//! The done screen after the last trial.

use super::RatingApp;

impl RatingApp {
    pub(crate) fn done_screen(&mut self, ui: &mut egui::Ui) {
        let csv = self
            .flow()
            .and_then(|f| f.csv_path().map(|p| p.display().to_string()))
            .unwrap_or_default();
        ui.heading("Thank you!");
        ui.label("All pairs are answered. Thank you for taking part.");
        ui.label(format!("The responses were saved in {csv}."));
        if let Some(flow) = self.flow() {
            let flagged = flow.flagged().len();
            let note = if flagged == 0 {
                "Presentation: no pair dropped more frames than allowed.".to_owned()
            } else {
                format!(
                    "Presentation: {flagged} pair(s) dropped more than {:.0} % of their frames \
                     (flagged in the metadata).",
                    flow.experiment().presentation().max_dropped() * 100.0
                )
            };
            ui.label(note);
            for n in flow
                .notices()
                .iter()
                .filter(|n| n.contains("presentation record"))
            {
                ui.colored_label(egui::Color32::RED, n);
            }
        }
        if ui.button("Close").clicked() {
            self.close_when_done(ui.ctx());
        }
    }

    /// Close (button or Enter): ends the sitting and closes the window, once.
    pub(crate) fn close_when_done(&mut self, ctx: &egui::Context) {
        if self.quitting {
            return;
        }
        self.quitting = true;
        self.on_close();
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }
}

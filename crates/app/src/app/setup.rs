//! The setup screen: participant id, optional age band and gender, consent, Start.

use egui::RichText;

use super::RatingApp;

impl RatingApp {
    pub(crate) fn setup_screen(&mut self, ui: &mut egui::Ui) {
        let consent_text = self
            .flow()
            .map(|f| f.experiment().consent().to_owned())
            .unwrap_or_default();
        ui.heading("Welcome");
        egui::Grid::new("setup").num_columns(2).show(ui, |ui| {
            for (label, field) in [
                ("Participant id", &mut self.form.participant),
                ("Age band (optional)", &mut self.form.age_band),
                ("Gender (optional)", &mut self.form.gender),
            ] {
                let l = ui.label(label);
                ui.text_edit_singleline(field).labelled_by(l.id);
                ui.end_row();
            }
        });
        ui.separator();
        ui.label(RichText::new("Consent").strong());
        ui.label(consent_text.trim());
        ui.checkbox(&mut self.form.consent, "I agree");
        if let Some(e) = &self.setup_error {
            ui.colored_label(egui::Color32::RED, e);
        }
        if ui
            .add_enabled(self.form_ready(), egui::Button::new("Start"))
            .clicked()
        {
            self.begin_session();
        }
    }

    /// Consent given and an id typed: Start is enabled.
    pub(crate) fn form_ready(&self) -> bool {
        self.form.consent && !self.form.participant.trim().is_empty()
    }

    /// Start (button, Space on it, or Enter once the form is complete): opens the log.
    pub(crate) fn begin_session(&mut self) {
        if !self.form_ready() {
            return;
        }
        let form = self.form.clone();
        if let Some(r) = self.ready()
            && r.flow.screen() == crate::flow::Screen::Setup
        {
            match r.flow.begin(&form) {
                Ok(()) => self.setup_error = None,
                Err(e) => self.setup_error = Some(e),
            }
        }
    }
}

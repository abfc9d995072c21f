//! The trial screen: progress, the two views, the rating rows; and the experimenter's preview
//! (the practice pair looping).

use lacelab_session::Trial;

use super::RatingApp;

impl RatingApp {
    pub(crate) fn preview_screen(&mut self, ui: &mut egui::Ui) {
        let Some(r) = self.ready() else { return };
        let experiment = r.flow.experiment();
        let (first, second) = experiment
            .practice()
            .first()
            .copied()
            .unwrap_or((0, experiment.stimuli().len().saturating_sub(1)));
        let pair = Trial { first, second };
        let now = ui.input(|i| i.time);
        self.views(ui, None, pair, now, true);
    }

    pub(crate) fn trial_screen(&mut self, ui: &mut egui::Ui) {
        let Some(r) = self.ready() else { return };
        let Some(pair) = r.flow.pair() else { return };
        let current = r.flow.current();
        let (label, fraction) = r.flow.progress();
        let now = ui.input(|i| i.time);
        ui.horizontal(|ui| {
            ui.label(&label);
            ui.add(egui::ProgressBar::new(fraction).desired_width(240.0));
        });
        self.views(ui, current, pair, now, false);
        ui.add_space(8.0);
        if self.rows_visible() {
            self.rating_rows(ui);
        } else {
            ui.label("The rating rows appear once both animations have played.");
        }
    }

    /// Whether the rating rows are on screen (and take keys).
    pub(crate) fn rows_visible(&self) -> bool {
        let Some(flow) = self.flow() else {
            return false;
        };
        let p = flow.experiment().presentation();
        if p.side_by_side || p.rate_during() {
            return true;
        }
        // Sequential: after the first full showing of both animations.
        match &self.stage {
            super::Stage::Ready(r) => r
                .playing
                .as_ref()
                .is_some_and(|pl| pl.current == flow.current() && pl.playback.shown_once()),
            _ => false,
        }
    }
}

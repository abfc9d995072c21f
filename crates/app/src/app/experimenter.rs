//! The experimenter's window (Ctrl+Shift+E): progress, files, memory, scale values so far.

use std::path::Path;

use lacelab_analysis::{Analysis, AnalysisOptions, ReadOptions, analyse, read_responses_csv};
use lacelab_session::Experiment;

use super::{RatingApp, Stage};

impl RatingApp {
    pub(crate) fn experimenter_window(&mut self, ctx: &egui::Context) {
        let mut open = true;
        let Stage::Ready(r) = &self.stage else {
            self.experimenter = false;
            return;
        };
        let flow = &r.flow;
        let answered = flow
            .log()
            .and_then(|l| l.next_trial())
            .unwrap_or(flow.n_trials());
        let csv = flow.csv_path().map(Path::to_path_buf);
        // Recompute the scale values when the number of answered trials changes.
        let stale = self
            .scale_values
            .as_ref()
            .is_none_or(|(n, _)| *n != answered);
        if stale && let Some(csv) = &csv {
            let experiment = flow.experiment();
            let result = scale_values_from_disk(csv, experiment);
            self.scale_values = Some((answered, result));
        }
        if stale || self.participants.is_none() {
            self.participants = Some(participants_in(
                flow.data_dir(),
                flow.experiment().word_pairs().len(),
            ));
        }
        let participants = self.participants.clone().unwrap_or_default();
        let word_pairs: Vec<String> = flow
            .experiment()
            .word_pairs()
            .iter()
            .map(|w| w.id.clone())
            .collect();
        egui::Window::new("Experimenter")
            .open(&mut open)
            .default_width(420.0)
            .show(ctx, |ui| {
                ui.label(format!(
                    "Participant: {}",
                    flow.log()
                        .map_or_else(|| "—".into(), |l| l.schedule().participant().to_string())
                ));
                ui.label(format!("Answered: {answered} of {}", flow.n_trials()));
                ui.label(format!(
                    "Flagged for dropped frames: {}",
                    flow.flagged().len()
                ));
                if let Some(l) = flow.log() {
                    ui.label(format!("Sitting: {}", l.session()));
                }
                ui.label(format!("Data folder: {}", flow.data_dir().display()));
                ui.label(format!("Stimuli: {}", self.config.stimuli_dir.display()));
                ui.label(format!(
                    "Frames in memory: {:.0} MB; {} stimuli baked {}×{}",
                    r.cache.bytes() as f64 / 1e6,
                    r.manifest.stimuli.len(),
                    r.manifest.stimuli.first().map_or(0, |e| e.width),
                    r.manifest.stimuli.first().map_or(0, |e| e.height)
                ));
                ui.separator();
                ui.label(format!(
                    "Participants in the data folder: {}",
                    participants.len()
                ));
                egui::Grid::new("participants")
                    .striped(true)
                    .show(ui, |ui| {
                        ui.label("id");
                        ui.label("answered");
                        ui.label("flagged");
                        ui.end_row();
                        for p in &participants {
                            ui.label(&p.id);
                            ui.label(format!(
                                "{} of {}{}",
                                p.answered,
                                p.n_trials,
                                if p.complete { " ✔" } else { "" }
                            ));
                            ui.label(p.flagged.to_string());
                            ui.end_row();
                        }
                    });
                ui.separator();
                match &self.scale_values {
                    None => {
                        ui.label("Scale values appear once the participant has started.");
                    }
                    Some((_, Err(e))) => {
                        ui.label(format!("Scale values: {e}"));
                    }
                    Some((_, Ok(analysis))) => {
                        egui::ComboBox::from_label("word pair")
                            .selected_text(
                                word_pairs
                                    .get(self.plot_word_pair)
                                    .cloned()
                                    .unwrap_or_default(),
                            )
                            .show_ui(ui, |ui| {
                                for (k, w) in word_pairs.iter().enumerate() {
                                    ui.selectable_value(&mut self.plot_word_pair, k, w);
                                }
                            });
                        if let Some(wp) = word_pairs
                            .get(self.plot_word_pair)
                            .and_then(|w| analysis.word_pair(w))
                        {
                            scale_plot(ui, wp);
                        }
                    }
                }
            });
        if !open {
            self.experimenter = false;
        }
    }
}

/// One participant of the data folder, from its metadata and CSV.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct ParticipantRow {
    pub(crate) id: String,
    pub(crate) answered: usize,
    pub(crate) n_trials: usize,
    pub(crate) complete: bool,
    pub(crate) flagged: usize,
}

/// Every participant whose metadata (`<id>.json`) is in `dir`: trials answered (whole trials
/// in `<id>.csv`), trials in the schedule, flagged trials.
pub(crate) fn participants_in(dir: &Path, n_word_pairs: usize) -> Vec<ParticipantRow> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut rows: Vec<ParticipantRow> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .filter_map(|p| {
            let meta: lacelab_session::SessionMetadata =
                serde_json::from_str(&std::fs::read_to_string(&p).ok()?).ok()?;
            let lines = std::fs::read_to_string(p.with_extension("csv"))
                .map(|t| t.lines().skip(1).filter(|l| !l.trim().is_empty()).count())
                .unwrap_or(0);
            Some(ParticipantRow {
                id: meta.participant.clone(),
                answered: lines / n_word_pairs.max(1),
                n_trials: meta.n_trials,
                complete: meta.completed_at.is_some(),
                flagged: lacelab_session::flagged_trials(&meta).len(),
            })
        })
        .collect();
    rows.sort_by(|a, b| a.id.cmp(&b.id));
    rows
}

/// The current responses on disk, analysed with the experiment's method and stimuli.
fn scale_values_from_disk(csv: &Path, experiment: &Experiment) -> Result<Analysis, String> {
    let responses = read_responses_csv(csv, &ReadOptions::default()).map_err(|e| e.to_string())?;
    if responses.judgements.is_empty() {
        return Err("no judgements recorded yet".into());
    }
    let method = experiment
        .method()
        .name()
        .parse()
        .map_err(|e: lacelab_analysis::AnalysisError| e.to_string())?;
    analyse(
        &responses,
        &AnalysisOptions {
            method: Some(method),
            stimuli: Some(experiment.stimuli().iter().map(|s| s.id.clone()).collect()),
            force_least_squares: false,
        },
    )
    .map_err(|e| e.to_string())
}

/// Scale values of one word pair on a line, with the 5 % yardstick as a bar.
fn scale_plot(ui: &mut egui::Ui, wp: &lacelab_analysis::WordPairAnalysis) {
    use egui_plot::{Line, Plot, PlotPoint, Points, Text};
    let values: Vec<(String, f64)> = wp
        .scale_values
        .iter()
        .filter_map(|(id, v)| v.map(|v| (id.clone(), v)))
        .collect();
    let yard = wp.yardstick.at_05;
    Plot::new("scale-values")
        .height(160.0)
        .show_y(false)
        .allow_drag(false)
        .allow_zoom(false)
        .show(ui, |plot| {
            plot.points(
                Points::new(
                    "scale values",
                    values.iter().map(|(_, v)| [*v, 0.0]).collect::<Vec<_>>(),
                )
                .radius(4.0),
            );
            for (k, (id, v)) in values.iter().enumerate() {
                let y = if k % 2 == 0 { 0.3 } else { -0.3 };
                plot.text(Text::new(id.as_str(), PlotPoint::new(*v, y), id.as_str()));
            }
            if let Some(y) = yard {
                let x0 = values.iter().map(|(_, v)| *v).fold(f64::INFINITY, f64::min);
                if x0.is_finite() {
                    plot.line(Line::new("yardstick 5 %", vec![[x0, -0.7], [x0 + y, -0.7]]));
                }
            }
        });
    if let Some(y) = yard {
        ui.label(format!("yardstick Y(0.05) = {y:.3} (bar)"));
    }
}

//! The experimenter's window (Ctrl+Shift+E): progress, files, memory, and the scale values so
//! far of every participant in the data folder (Scheffé's with the yardstick, and the ordinal
//! cumulative link model's beside them).

use std::path::{Path, PathBuf};

use lacelab_analysis::{
    Analysis, AnalysisOptions, ReadOptions, Responses, Scale, Scaling, ScalingFit, ScalingOptions,
    analyse, fit_scaling, read_responses_csv,
};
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
        // Recompute the scale values and the participants' rows when any participant's CSV
        // in the data folder changes (a trial appended here or by another window).
        let csvs = participant_csvs(flow.data_dir());
        let stale = self
            .scale_values
            .as_ref()
            .is_none_or(|(seen, _)| *seen != csvs);
        if stale {
            let paths: Vec<PathBuf> = csvs.iter().map(|(p, _)| p.clone()).collect();
            let values = scale_values_of_folder(&paths, flow.experiment());
            self.scale_values = Some((csvs, values));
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
                let Some((_, values)) = &self.scale_values else {
                    return;
                };
                for problem in &values.problems {
                    ui.colored_label(egui::Color32::RED, problem);
                }
                match &values.scheffe {
                    Err(e) => {
                        ui.label(format!("Scale values: {e}"));
                    }
                    Ok(analysis) => {
                        ui.label(format!(
                            "Scale values so far: {} participants, {} judgements",
                            values.participants, values.judgements
                        ));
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
                        let Some(word_pair) = word_pairs.get(self.plot_word_pair) else {
                            return;
                        };
                        if let Some(wp) = analysis.word_pair(word_pair) {
                            scale_plot(ui, wp);
                            let ordinal = match &values.ordinal {
                                Ok(fits) => fits.iter().find(|f| f.word_pair == *word_pair),
                                Err(_) => None,
                            };
                            scale_table(ui, wp, ordinal);
                        }
                        match &values.ordinal {
                            Err(e) => {
                                ui.label(format!("Ordinal scale values: {e}"));
                            }
                            Ok(fits) if !fits.iter().any(|f| f.word_pair == *word_pair) => {
                                let why = values
                                    .ordinal_left_out
                                    .iter()
                                    .find(|n| n.contains(word_pair.as_str()))
                                    .map_or("not fitted", String::as_str);
                                ui.label(format!("Ordinal scale values: {why}"));
                            }
                            Ok(_) => {}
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

/// Every participant's CSV in `dir` (`<id>.csv` beside its metadata `<id>.json`) with its
/// length in bytes, sorted by path.
pub(crate) fn participant_csvs(dir: &Path) -> Vec<(PathBuf, u64)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut csvs: Vec<(PathBuf, u64)> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv") && p.with_extension("json").is_file())
        .filter_map(|p| {
            let len = std::fs::metadata(&p).ok()?.len();
            Some((p, len))
        })
        .collect();
    csvs.sort();
    csvs
}

/// The scale values of every participant's judgements so far, pooled.
pub(crate) struct FolderScaleValues {
    /// Participants with at least one judgement.
    pub(crate) participants: usize,
    pub(crate) judgements: usize,
    /// Scheffé's analysis with the experiment's method (the yardsticks from all of them).
    pub(crate) scheffe: Result<Analysis, String>,
    /// The cumulative link model (probit) per word pair.
    pub(crate) ordinal: Result<Vec<ScalingFit>, String>,
    /// Word pairs the ordinal model could not be fitted to, and why.
    pub(crate) ordinal_left_out: Vec<String>,
    /// Files that could not be read (they are left out of the values), with the reason.
    pub(crate) problems: Vec<String>,
}

/// Reads each CSV (on the experiment's scale), pools their judgements and analyses them with
/// the experiment's method and stimuli: Scheffé's analysis of variance and the ordinal model.
pub(crate) fn scale_values_of_folder(
    csvs: &[PathBuf],
    experiment: &Experiment,
) -> FolderScaleValues {
    let read = ReadOptions {
        scale: Some(Scale {
            half_width: (experiment.scale().points() / 2) as i32,
        }),
        ..ReadOptions::default()
    };
    let mut records: Vec<(String, String, String, String, i32)> = Vec::new();
    let mut problems = Vec::new();
    for csv in csvs {
        match read_responses_csv(csv, &read) {
            Ok(r) => records.extend(r.judgements.iter().map(|j| {
                (
                    r.participants[j.participant as usize].clone(),
                    r.stimuli[j.first as usize].clone(),
                    r.stimuli[j.second as usize].clone(),
                    r.word_pairs[j.word_pair as usize].clone(),
                    j.rating,
                )
            })),
            Err(e) => problems.push(format!("left out: {e}")),
        }
    }
    let pooled = Responses::from_records(
        "the data folder's CSVs",
        records
            .iter()
            .map(|(p, a, b, w, r)| (p.as_str(), a.as_str(), b.as_str(), w.as_str(), *r)),
        &read,
    )
    .map_err(|e| e.to_string());
    let stimuli: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
    let empty = |e: String| FolderScaleValues {
        participants: 0,
        judgements: 0,
        scheffe: Err(e.clone()),
        ordinal: Err(e),
        ordinal_left_out: Vec::new(),
        problems: problems.clone(),
    };
    let pooled = match pooled {
        Ok(p) if p.judgements.is_empty() => {
            return empty("no judgements recorded yet".into());
        }
        Ok(p) => p,
        Err(e) => return empty(e),
    };
    let scheffe = experiment
        .method()
        .name()
        .parse()
        .map_err(|e: lacelab_analysis::AnalysisError| e.to_string())
        .and_then(|method| {
            analyse(
                &pooled,
                &AnalysisOptions {
                    method: Some(method),
                    stimuli: Some(stimuli.clone()),
                    force_least_squares: false,
                },
            )
            .map_err(|e| e.to_string())
        });
    let options = ScalingOptions {
        // The window shows the values; the intervals are `lacelab analyze`'s.
        profile: false,
        ..ScalingOptions::default()
    };
    let (ordinal, ordinal_left_out) =
        match fit_scaling(&pooled, &stimuli, Scaling::Ordinal, &options) {
            Ok((fits, left_out)) => (Ok(fits), left_out),
            Err(e) => (Err(e.to_string()), Vec::new()),
        };
    FolderScaleValues {
        participants: pooled.participants.len(),
        judgements: pooled.judgements.len(),
        scheffe,
        ordinal,
        ordinal_left_out,
        problems,
    }
}

/// Scheffé's and the ordinal model's value of each stimulus of one word pair, side by side.
fn scale_table(
    ui: &mut egui::Ui,
    wp: &lacelab_analysis::WordPairAnalysis,
    ordinal: Option<&ScalingFit>,
) {
    let fmt = |v: Option<f64>| v.map_or_else(|| "—".to_owned(), |v| format!("{v:+.3}"));
    egui::Grid::new("scale-values-table")
        .striped(true)
        .show(ui, |ui| {
            ui.label("stimulus");
            ui.label("Scheffé");
            ui.label("ordinal (probit)");
            ui.end_row();
            for (id, v) in &wp.scale_values {
                ui.label(id);
                ui.label(fmt(*v));
                ui.label(fmt(
                    ordinal.and_then(|f| f.scale_values.get(id).copied().flatten())
                ));
                ui.end_row();
            }
        });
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

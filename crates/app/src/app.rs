//! The window: screens drawn with egui over [`Flow`], frames from the baked stimulus set.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};
use std::time::Instant;

use egui::{Key, Modifiers, RichText};
use lacelab_analysis::{Analysis, AnalysisOptions, ReadOptions, analyse, read_responses_csv};
use lacelab_session::{Experiment, Trial};
use lacelab_stimuli::{BakeSettings, Manifest, Progress};

use crate::flow::{Current, Flow, Screen, SetupForm};
use crate::frames::{FrameCache, Frames};
use crate::playback::{Playback, Showing};

/// How the window is started (the CLI's `lacelab session` fills it in).
#[derive(Debug, Clone)]
pub struct AppConfig {
    /// The experiment, or why it could not be loaded (shown in the window).
    pub experiment: Result<Experiment, String>,
    /// Its folder (scenes are read from there when baking).
    pub experiment_dir: PathBuf,
    /// The baked stimulus set (default `<experiment_dir>/baked`).
    pub stimuli_dir: PathBuf,
    /// Settings for baking when the set is missing or stale.
    pub bake: BakeQuality,
    pub data_dir: PathBuf,
    /// Pre-filled participant id.
    pub participant: Option<String>,
    /// Show the practice pair looping, record nothing (for the experimenter to check stimuli).
    pub preview: bool,
    /// Save a screenshot here once both animations have played a while, then close.
    pub screenshot: Option<PathBuf>,
    /// Write frame-time statistics (JSON) here when the window closes.
    pub frame_stats: Option<PathBuf>,
    /// Close the window by itself after this many seconds (measurements, display checks).
    pub close_after_s: Option<f64>,
    pub fullscreen: bool,
}

/// Bake quality used when the stimuli must be baked first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BakeQuality {
    Standard,
    Quick,
}

enum Stage {
    /// Checking or baking the stimulus set.
    Preparing(BakeJob),
    Ready(Box<Ready>),
    /// Nothing can be run; the message says what is wrong and where.
    Fatal(String),
}

struct BakeJob {
    rx: Receiver<BakeMsg>,
    status: String,
    frames_done: usize,
    frames_total: usize,
    stimulus: String,
}

enum BakeMsg {
    Status(String),
    Progress(Progress),
    Done(Result<Manifest, String>),
}

struct Ready {
    flow: Flow,
    cache: FrameCache,
    manifest: Manifest,
    /// Trial on screen (its pair and identity) and its clock.
    playing: Option<(Option<Current>, Trial, Playback)>,
    textures: [Option<egui::TextureHandle>; 2],
    /// (stimulus, frame) each view shows now.
    shown: [Option<(String, usize)>; 2],
}

/// The rating app's state (an `eframe::App`; tests drive [`RatingApp::show`] through
/// egui_kittest).
pub struct RatingApp {
    config: AppConfig,
    stage: Stage,
    form: SetupForm,
    setup_error: Option<String>,
    trial_error: Option<String>,
    focus_row: usize,
    confirm_quit: bool,
    quitting: bool,
    experimenter: bool,
    fonts_done: bool,
    font_error: Option<String>,
    scale_values: Option<(usize, Result<Analysis, String>)>,
    plot_word_pair: usize,
    frame_times: Vec<f64>,
    last_frame: Option<Instant>,
    screenshot_requested: bool,
    screenshot_done: Arc<std::sync::Mutex<Option<Result<PathBuf, String>>>>,
    /// Frame indices (left, right) drawn in the last pass, for tests and the frame log.
    pub last_indices: Option<(usize, usize)>,
    /// Stimulus frames shown, and frames skipped because a pass came late.
    frames_shown: u64,
    frames_skipped: u64,
    repaint: Repaint,
    log_fs: Option<Arc<dyn lacelab_session::LogFs>>,
}

type Repaint = Arc<dyn Fn() + Send + Sync>;

impl RatingApp {
    /// Starts checking (and if needed baking) the stimuli on a background thread;
    /// `repaint` wakes the window when something arrives.
    pub fn new(config: AppConfig, repaint: impl Fn() + Send + Sync + 'static) -> Self {
        let repaint: Repaint = Arc::new(repaint);
        let stage = match &config.experiment {
            Err(e) => Stage::Fatal(e.clone()),
            Ok(experiment) => Stage::Preparing(start_bake(
                experiment.clone(),
                config.experiment_dir.clone(),
                config.stimuli_dir.clone(),
                config.bake,
                repaint.clone(),
            )),
        };
        let form = SetupForm {
            participant: config.participant.clone().unwrap_or_default(),
            ..SetupForm::default()
        };
        Self {
            config,
            stage,
            form,
            setup_error: None,
            trial_error: None,
            focus_row: 0,
            confirm_quit: false,
            quitting: false,
            experimenter: false,
            fonts_done: false,
            font_error: None,
            scale_values: None,
            plot_word_pair: 0,
            frame_times: Vec::new(),
            last_frame: None,
            screenshot_requested: false,
            screenshot_done: Arc::default(),
            last_indices: None,
            frames_shown: 0,
            frames_skipped: 0,
            repaint,
            log_fs: None,
        }
    }

    /// Writes the participant's log through `fs` (a fault-injecting file layer in tests).
    pub fn with_log_fs(mut self, fs: Arc<dyn lacelab_session::LogFs>) -> Self {
        self.log_fs = Some(fs);
        self
    }
}

fn start_bake(
    experiment: Experiment,
    experiment_dir: PathBuf,
    out: PathBuf,
    quality: BakeQuality,
    repaint: Repaint,
) -> BakeJob {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let send = |m: BakeMsg| {
            let _ = tx.send(m);
            repaint();
        };
        match lacelab_stimuli::check_baked(&experiment, &experiment_dir, &out) {
            Ok(manifest) => {
                send(BakeMsg::Done(Ok(manifest)));
                return;
            }
            Err(why) => send(BakeMsg::Status(format!("Baking the stimuli first: {why}"))),
        }
        // A set that exists keeps the settings it was baked with (only what is missing or
        // stale is redone); a new one gets the requested quality.
        let existing = std::fs::read_to_string(out.join("manifest.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Manifest>(&t).ok())
            .and_then(|m| m.stimuli.first().map(|e| e.settings.clone()));
        let settings = existing.unwrap_or_else(|| match quality {
            BakeQuality::Standard => BakeSettings::standard(&experiment),
            BakeQuality::Quick => BakeSettings::quick(&experiment),
        });
        let gpu = match lacelab_render::GpuContext::new() {
            Ok(g) => g,
            Err(e) => {
                send(BakeMsg::Status(format!(
                    "no GPU ({e}); rendering on the CPU"
                )));
                None
            }
        };
        let result = lacelab_stimuli::bake(
            &experiment,
            &experiment_dir,
            &out,
            &settings,
            gpu.as_ref(),
            &mut |p| send(BakeMsg::Progress(p)),
        )
        .map(|o| o.manifest)
        .map_err(|e| format!("Baking the stimuli into {} failed: {e}", out.display()));
        send(BakeMsg::Done(result));
    });
    BakeJob {
        rx,
        status: "Checking the baked stimuli…".into(),
        frames_done: 0,
        frames_total: 0,
        stimulus: String::new(),
    }
}

/// The experiment's `[text] font`, read and checked as egui will install it (egui panics on a
/// font it cannot parse), with the characters of the participant's texts that neither egui's
/// own fonts nor it has. `None` when the experiment names no font.
pub fn check_experiment_font(
    experiment: &Experiment,
    dir: &Path,
) -> Result<Option<lacelab_session::font::ExperimentFont>, String> {
    let defs = egui::FontDefinitions::default();
    // egui tries its own fonts of the family first; the experiment's comes after them.
    let own: Vec<&[u8]> = defs
        .families
        .get(&egui::FontFamily::Proportional)
        .into_iter()
        .flatten()
        .filter_map(|name| defs.font_data.get(name))
        .map(|data| AsRef::<[u8]>::as_ref(data.font.as_ref()))
        .collect();
    lacelab_session::font::experiment_font(experiment, dir, &own)
}

/// Installs the experiment's font (if any) as a fallback after egui's own, for both families,
/// once it has passed [`check_experiment_font`]. `Ok(Some(warning))` names characters no font
/// has (egui draws a box for each).
fn install_font(
    ctx: &egui::Context,
    experiment: &Experiment,
    dir: &Path,
) -> Result<Option<String>, String> {
    let Some(font) = check_experiment_font(experiment, dir)? else {
        return Ok(None);
    };
    let warning = font.missing_warning();
    let mut defs = egui::FontDefinitions::default();
    // Unhinted: the check bounds each glyph's outline as stored, and TrueType hinting runs the
    // font's own programs, which may move points anywhere at each size.
    let unhinted = egui::FontTweak {
        hinting: Some(false),
        ..egui::FontTweak::default()
    };
    defs.font_data.insert(
        "experiment".into(),
        Arc::new(egui::FontData::from_owned(font.bytes).tweak(unhinted)),
    );
    for family in [egui::FontFamily::Proportional, egui::FontFamily::Monospace] {
        defs.families
            .entry(family)
            .or_default()
            .push("experiment".into());
    }
    ctx.set_fonts(defs);
    Ok(warning)
}

/// A rating row's choice label for AccessKit and tests: "<positive>–<negative>: <label>".
pub fn choice_label(positive: &str, negative: &str, label: &str) -> String {
    format!("{positive}–{negative}: {label}")
}

impl RatingApp {
    /// The flow, once the stimuli are ready.
    pub fn flow(&self) -> Option<&Flow> {
        match &self.stage {
            Stage::Ready(r) => Some(&r.flow),
            _ => None,
        }
    }

    /// The message of a stage that cannot go on.
    pub fn fatal(&self) -> Option<&str> {
        match &self.stage {
            Stage::Fatal(m) => Some(m),
            _ => None,
        }
    }

    pub fn is_preparing(&self) -> bool {
        matches!(self.stage, Stage::Preparing(_))
    }

    /// Whether both views of the trial on screen have their frames.
    pub fn stimuli_loaded(&self) -> bool {
        match &self.stage {
            Stage::Ready(r) => r.playing.as_ref().is_some_and(|(_, _, p)| p.started()),
            _ => false,
        }
    }

    /// Bytes of decoded frames held.
    pub fn frame_bytes(&self) -> usize {
        match &self.stage {
            Stage::Ready(r) => r.cache.bytes(),
            _ => 0,
        }
    }

    /// Seconds between displayed frames so far.
    pub fn frame_times(&self) -> &[f64] {
        &self.frame_times
    }

    fn poll_bake(&mut self) {
        let Stage::Preparing(job) = &mut self.stage else {
            return;
        };
        let mut done = None;
        while let Ok(msg) = job.rx.try_recv() {
            match msg {
                BakeMsg::Status(s) => job.status = s,
                BakeMsg::Progress(Progress::Stimulus {
                    id,
                    index,
                    total,
                    frames,
                }) => {
                    job.stimulus = format!("{id} ({} of {total})", index + 1);
                    job.frames_done = 0;
                    job.frames_total = frames;
                }
                BakeMsg::Progress(Progress::Frame) => job.frames_done += 1,
                BakeMsg::Progress(Progress::Reused { id } | Progress::FromCache { id }) => {
                    job.stimulus = format!("{id}: up to date");
                }
                BakeMsg::Done(r) => done = Some(r),
            }
        }
        let Some(result) = done else {
            return;
        };
        self.stage = match (result, &self.config.experiment) {
            (Ok(manifest), Ok(experiment)) => {
                let keys: BTreeMap<String, String> = manifest
                    .stimuli
                    .iter()
                    .map(|e| (e.id.clone(), e.content_key.clone()))
                    .collect();
                let repaint = self.repaint.clone();
                let cache =
                    FrameCache::new(&self.config.stimuli_dir, &manifest, 4, move || repaint());
                let mut flow = Flow::new(experiment.clone(), &self.config.data_dir, keys);
                if let Some(fs) = &self.log_fs {
                    flow = flow.with_fs(fs.clone());
                }
                Stage::Ready(Box::new(Ready {
                    flow,
                    cache,
                    manifest,
                    playing: None,
                    textures: [None, None],
                    shown: [None, None],
                }))
            }
            (Err(e), _) => Stage::Fatal(e),
            (_, Err(e)) => Stage::Fatal(e.clone()),
        };
    }

    /// Draws one frame of the window into `ui` (the whole viewport).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let now_instant = Instant::now();
        if let Some(last) = self.last_frame.replace(now_instant) {
            self.frame_times.push((now_instant - last).as_secs_f64());
        }
        if !self.fonts_done {
            self.fonts_done = true;
            if let Ok(experiment) = &self.config.experiment {
                // A font that does not read is reported here and egui keeps its own fonts;
                // missing characters are reported with the font installed.
                self.font_error = install_font(&ctx, experiment, &self.config.experiment_dir)
                    .unwrap_or_else(Some);
            }
        }
        self.poll_bake();
        self.handle_global_keys(&ctx);
        if let Some(limit) = self.config.close_after_s {
            if ctx.input(|i| i.time) >= limit && !self.quitting {
                self.quitting = true;
                self.on_close();
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }

        let title = match &self.config.experiment {
            Ok(e) => e.title().to_owned(),
            Err(_) => "lacelab".to_owned(),
        };
        egui::Panel::top("title").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.heading(title);
                if self.config.preview {
                    ui.label(RichText::new("PREVIEW — nothing is recorded").strong());
                }
            });
        });
        egui::CentralPanel::default().show(ui, |ui| {
            if let Some(e) = &self.font_error {
                ui.colored_label(egui::Color32::RED, e);
            }
            self.central(ui);
        });
        self.quit_dialog(&ctx);
        if self.experimenter {
            self.experimenter_window(&ctx);
        }
        self.screenshot(&ctx);
    }

    fn handle_global_keys(&mut self, ctx: &egui::Context) {
        let (escape, chord, f11, close) = ctx.input_mut(|i| {
            (
                i.consume_key(Modifiers::NONE, Key::Escape),
                i.consume_key(Modifiers::CTRL | Modifiers::SHIFT, Key::E),
                i.consume_key(Modifiers::NONE, Key::F11),
                i.viewport().close_requested(),
            )
        });
        if chord {
            self.experimenter = !self.experimenter;
        }
        if f11 {
            self.config.fullscreen = !self.config.fullscreen;
            ctx.send_viewport_cmd(egui::ViewportCommand::Fullscreen(self.config.fullscreen));
        }
        if escape {
            self.confirm_quit = !self.confirm_quit;
        }
        let in_session = matches!(&self.stage, Stage::Ready(r) if r.flow.screen() != Screen::Done && r.flow.screen() != Screen::Setup)
            && !self.config.preview;
        if close && !self.quitting && in_session && self.config.screenshot.is_none() {
            // Closing the window mid-session asks first (answers are safe either way).
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.confirm_quit = true;
        }
        if close && (self.quitting || !in_session) {
            self.on_close();
        }
    }

    fn on_close(&mut self) {
        if let Stage::Ready(r) = &mut self.stage {
            r.flow.close();
        }
        if let Some(path) = &self.config.frame_stats {
            let json = frame_stats_json(
                &self.frame_times,
                self.frame_bytes(),
                self.frames_shown,
                self.frames_skipped,
            );
            let _ = std::fs::write(path, json);
        }
    }

    fn quit_dialog(&mut self, ctx: &egui::Context) {
        if !self.confirm_quit {
            return;
        }
        let saved = match &self.stage {
            Stage::Ready(r) => r.flow.csv_path().map(|p| p.display().to_string()),
            _ => None,
        };
        let mut keep = false;
        let mut quit = false;
        egui::Modal::new(egui::Id::unique("quit")).show(ctx, |ui| {
            ui.heading("Quit the session?");
            match &saved {
                Some(p) => ui.label(format!(
                    "Every pair you confirmed is saved in {p}. Starting again with the same \
                     participant id continues at the first unanswered pair."
                )),
                None => ui.label("Nothing has been recorded yet."),
            };
            ui.horizontal(|ui| {
                keep = ui.button("Keep going").clicked();
                quit = ui.button("Quit").clicked();
            });
        });
        if keep {
            self.confirm_quit = false;
        }
        if quit {
            self.quitting = true;
            self.confirm_quit = false;
            self.on_close();
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn central(&mut self, ui: &mut egui::Ui) {
        match &mut self.stage {
            Stage::Fatal(message) => {
                ui.heading("The session cannot start");
                ui.label(RichText::new(message.as_str()).color(egui::Color32::RED));
                ui.label("Fix the problem and start the session again.");
            }
            Stage::Preparing(job) => {
                ui.heading("Preparing the stimuli");
                ui.label(&job.status);
                if job.frames_total > 0 {
                    ui.label(&job.stimulus);
                    ui.add(
                        egui::ProgressBar::new(job.frames_done as f32 / job.frames_total as f32)
                            .text(format!(
                                "{} of {} frames",
                                job.frames_done, job.frames_total
                            )),
                    );
                } else {
                    ui.spinner();
                }
            }
            Stage::Ready(_) => {
                if self.config.preview {
                    self.preview_screen(ui);
                    return;
                }
                let screen = match &self.stage {
                    Stage::Ready(r) => r.flow.screen(),
                    _ => return,
                };
                match screen {
                    Screen::Setup => self.setup_screen(ui),
                    Screen::Instructions => self.instructions_screen(ui),
                    Screen::Trial => self.trial_screen(ui),
                    Screen::Break => self.break_screen(ui),
                    Screen::Done => self.done_screen(ui),
                }
            }
        }
    }

    fn ready(&mut self) -> Option<&mut Ready> {
        match &mut self.stage {
            Stage::Ready(r) => Some(r),
            _ => None,
        }
    }

    fn setup_screen(&mut self, ui: &mut egui::Ui) {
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
        let ready = self.form.consent && !self.form.participant.trim().is_empty();
        if ui.add_enabled(ready, egui::Button::new("Start")).clicked() {
            let form = self.form.clone();
            if let Some(r) = self.ready() {
                match r.flow.begin(&form) {
                    Ok(()) => self.setup_error = None,
                    Err(e) => self.setup_error = Some(e),
                }
            }
        }
    }

    fn instructions_screen(&mut self, ui: &mut egui::Ui) {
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
        if ui.button(label).clicked()
            || ui.input_mut(|i| i.consume_key(Modifiers::NONE, Key::Enter))
        {
            if let Some(r) = self.ready() {
                r.flow.start();
            }
            self.focus_row = 0;
        }
    }

    fn break_screen(&mut self, ui: &mut egui::Ui) {
        let label = self.flow().map(|f| f.progress().0).unwrap_or_default();
        ui.heading("Time for a break");
        ui.label(format!(
            "Your answers so far are saved. Rest as long as you like; the next one is {label}."
        ));
        if ui.button("Continue").clicked() {
            if let Some(r) = self.ready() {
                r.flow.resume_after_break();
            }
            self.focus_row = 0;
        }
    }

    fn done_screen(&mut self, ui: &mut egui::Ui) {
        let csv = self
            .flow()
            .and_then(|f| f.csv_path().map(|p| p.display().to_string()))
            .unwrap_or_default();
        ui.heading("Thank you!");
        ui.label("All pairs are answered. Thank you for taking part.");
        ui.label(format!("The responses were saved in {csv}."));
        if ui.button("Close").clicked() {
            self.quitting = true;
            self.on_close();
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn preview_screen(&mut self, ui: &mut egui::Ui) {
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

    fn trial_screen(&mut self, ui: &mut egui::Ui) {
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
        self.rating_rows(ui);
    }

    /// The two animations side by side, in step, with the replay button.
    fn views(
        &mut self,
        ui: &mut egui::Ui,
        current: Option<Current>,
        pair: Trial,
        now: f64,
        loop_forever: bool,
    ) {
        let Some(r) = self.ready() else { return };
        let ids = {
            let s = r.flow.experiment().stimuli();
            [s[pair.first].id.clone(), s[pair.second].id.clone()]
        };
        r.cache.poll();
        for id in &ids {
            r.cache.request(id);
        }
        // Prefetch the next trial's stimuli.
        if let Some(Current::Logged(i)) = current
            && let Some(log) = r.flow.log()
            && let Some(next) = log.schedule().trials().get(i + 1)
        {
            let s = r.flow.experiment().stimuli();
            let next_ids = [s[next.first].id.clone(), s[next.second].id.clone()];
            for id in &next_ids {
                r.cache.request(id);
            }
        }
        let frames: Vec<Option<Arc<Frames>>> = ids.iter().map(|id| r.cache.get(id)).collect();
        let errors: Vec<String> = ids
            .iter()
            .filter_map(|id| r.cache.error(id).map(str::to_owned))
            .collect();
        if !errors.is_empty() {
            for e in errors {
                ui.colored_label(egui::Color32::RED, format!("Cannot show a stimulus: {e}"));
            }
            return;
        }
        // A new trial gets a new clock; it starts when both stimuli are in memory. Frame counts
        // can differ only for a broken set: the common length is shown.
        let replays = r.flow.experiment().presentation().replays;
        let n = frames.iter().flatten().map(|f| f.len()).min().unwrap_or(1);
        let fps = frames
            .iter()
            .flatten()
            .map(|f| f.fps)
            .next()
            .unwrap_or(30.0);
        let same = r
            .playing
            .as_ref()
            .is_some_and(|(c, p, _)| *c == current && *p == pair);
        if !same {
            r.playing = Some((current, pair, Playback::new(n, fps, replays)));
        }
        let Some((_, _, playback)) = r.playing.as_mut() else {
            return;
        };
        let both = frames.iter().all(Option::is_some);
        if both && !playback.started() {
            *playback = Playback::new(n, fps, replays);
            playback.start(now);
        }
        if loop_forever && playback.showing(now) == Showing::Ended {
            *playback = Playback::new(n, fps, 0);
            playback.start(now);
        }
        // One index for both views on this displayed frame.
        let index = playback.frame_index(now);
        let showing = playback.showing(now);
        let can_replay = playback.can_replay(now);
        let replays_left = playback.replays_left();
        if let Some(dt) = playback.next_change_in(now) {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_secs_f64(dt));
        }
        if !both {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(50));
        }

        let avail = ui.available_width();
        let (w, h) = frames
            .iter()
            .flatten()
            .map(|f| (f.width as f32, f.height as f32))
            .next()
            .unwrap_or((640.0, 480.0));
        let view_w = ((avail - 24.0) / 2.0).min(w * 2.0).max(64.0);
        let size = egui::vec2(view_w, view_w * h / w);
        let mut drawn = [0usize; 2];
        ui.horizontal(|ui| {
            for (side, f) in frames.iter().enumerate() {
                ui.vertical(|ui| {
                    ui.label(if side == 0 { "Left" } else { "Right" });
                    match f {
                        Some(f) => {
                            let k = index.min(f.len() - 1);
                            drawn[side] = k;
                            let key = (f.id.clone(), k);
                            if r.shown[side].as_ref() != Some(&key) {
                                let image = egui::ColorImage::from_rgba_unmultiplied(
                                    [f.width as usize, f.height as usize],
                                    &f.rgba[k],
                                );
                                match &mut r.textures[side] {
                                    Some(t) => t.set(image, egui::TextureOptions::LINEAR),
                                    None => {
                                        r.textures[side] = Some(ui.ctx().load_texture(
                                            format!("view-{side}"),
                                            image,
                                            egui::TextureOptions::LINEAR,
                                        ));
                                    }
                                }
                                r.shown[side] = Some(key);
                            }
                            if let Some(t) = &r.textures[side] {
                                ui.add(egui::Image::from_texture((t.id(), size)));
                            }
                        }
                        None => {
                            let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                            ui.painter()
                                .rect_filled(rect, 0.0, egui::Color32::from_gray(40));
                            ui.put(rect, egui::Spinner::new());
                        }
                    }
                });
            }
        });
        if both {
            let now_drawn = (drawn[0], drawn[1]);
            match self.last_indices {
                Some((prev, _)) if now_drawn.0 > prev => {
                    self.frames_shown += 1;
                    self.frames_skipped += (now_drawn.0 - prev - 1) as u64;
                }
                Some((prev, _)) if now_drawn.0 < prev => self.frames_shown += 1,
                Some(_) => {}
                None => self.frames_shown += 1,
            }
            self.last_indices = Some(now_drawn);
        }
        if !loop_forever {
            let Some(r) = self.ready() else { return };
            ui.horizontal(|ui| {
                let text = format!("Replay ({replays_left} left)");
                if ui
                    .add_enabled(can_replay, egui::Button::new(text))
                    .clicked()
                    && let Some((_, _, p)) = r.playing.as_mut()
                {
                    p.replay(ui.input(|i| i.time));
                }
                if showing != Showing::Ended && both {
                    ui.label("playing…");
                }
            });
        }
    }

    fn rating_rows(&mut self, ui: &mut egui::Ui) {
        let Some(r) = self.ready() else { return };
        let experiment = r.flow.experiment().clone();
        let labels = experiment.scale().labels().to_vec();
        let max = experiment.scale().max();
        let n_rows = experiment.word_pairs().len();
        // Keyboard: up/down between rows, 1–5 or left/right to choose, Enter for Next.
        let (up, down, left, right, enter, digit) = ui.input_mut(|i| {
            let digit = (1..=labels.len()).find(|&d| {
                let key = Key::from_name(&d.to_string());
                key.is_some_and(|k| i.consume_key(Modifiers::NONE, k))
            });
            (
                i.consume_key(Modifiers::NONE, Key::ArrowUp),
                i.consume_key(Modifiers::NONE, Key::ArrowDown),
                i.consume_key(Modifiers::NONE, Key::ArrowLeft),
                i.consume_key(Modifiers::NONE, Key::ArrowRight),
                i.consume_key(Modifiers::NONE, Key::Enter),
                digit,
            )
        });
        let modal_open = self.confirm_quit;
        if !modal_open {
            if up {
                self.focus_row = self.focus_row.saturating_sub(1);
            }
            if down {
                self.focus_row = (self.focus_row + 1).min(n_rows.saturating_sub(1));
            }
            let row = self.focus_row;
            let Some(r) = self.ready() else { return };
            if let Some(d) = digit {
                r.flow.set_rating(row, d as i32 - 1 - max);
            }
            if left || right {
                let current = r.flow.ratings()[row];
                let next = match (current, left) {
                    (None, _) => 0,
                    (Some(v), true) => (v - 1).max(-max),
                    (Some(v), false) => (v + 1).min(max),
                };
                r.flow.set_rating(row, next);
            }
        }
        let focus_row = self.focus_row;
        let Some(r) = self.ready() else { return };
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
                    for (k, l) in labels.iter().enumerate() {
                        let value = k as i32 - max;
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
            r.flow.set_rating(row, value);
            self.focus_row = row;
        }
        let Some(r) = self.ready() else { return };
        let all = r.flow.all_answered();
        let failed = r.flow.write_failed();
        ui.add_space(6.0);
        if let Some(e) = &self.trial_error {
            ui.colored_label(egui::Color32::RED, e);
        }
        let button = if failed { "Try again" } else { "Next" };
        let next = ui.add_enabled(all, egui::Button::new(button)).clicked()
            || (enter && all && !modal_open);
        if !all {
            ui.label("Answer every row to go on.");
        }
        if next {
            let Some(r) = self.ready() else { return };
            let result = if failed {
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
    }

    fn experimenter_window(&mut self, ctx: &egui::Context) {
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

    fn screenshot(&mut self, ctx: &egui::Context) {
        let Some(path) = self.config.screenshot.clone() else {
            return;
        };
        if let Some(done) = self.screenshot_done.lock().ok().and_then(|mut d| d.take()) {
            if let Err(e) = done {
                self.font_error = Some(e);
            }
            self.quitting = true;
            self.on_close();
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        // After the views have played for a while (about 1.5 s or the whole showing).
        let playing_long_enough = match &self.stage {
            Stage::Ready(r) => r.playing.as_ref().is_some_and(|(_, _, p)| {
                p.started() && p.frame_index(ctx.input(|i| i.time)) + 1 >= p.n_frames().min(45)
            }),
            Stage::Fatal(_) => true,
            Stage::Preparing(_) => false,
        };
        if playing_long_enough && !self.screenshot_requested {
            self.screenshot_requested = true;
            let slot = self.screenshot_done.clone();
            let repaint = self.repaint.clone();
            ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(
                egui::ScreenshotCallback::new(move |image| {
                    let result = save_color_image(&image, &path).map(|()| path.clone());
                    if let Ok(mut s) = slot.lock() {
                        *s = Some(result);
                    }
                    repaint();
                }),
            ));
        }
        ctx.request_repaint();
    }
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

fn save_color_image(image: &egui::ColorImage, path: &Path) -> Result<(), String> {
    let [w, h] = image.size;
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
    let buffer = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| "screenshot has the wrong size".to_string())?;
    buffer
        .save(path)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Frame-time statistics as JSON: count, mean, median, 95th percentile and max (ms) of the
/// intervals between passes, the stimulus frames shown and skipped, and the bytes of decoded
/// frames held at the end.
pub fn frame_stats_json(times: &[f64], frame_bytes: usize, shown: u64, skipped: u64) -> String {
    // The first frames include start-up; skip the first 10.
    let mut t: Vec<f64> = times.iter().skip(10).map(|s| s * 1e3).collect();
    t.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if t.is_empty() {
            f64::NAN
        } else {
            t[((t.len() - 1) as f64 * p).round() as usize]
        }
    };
    let mean = t.iter().sum::<f64>() / t.len().max(1) as f64;
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v:.2}")
        } else {
            "null".into()
        }
    };
    format!(
        "{{\"frames\": {}, \"mean_ms\": {}, \"median_ms\": {}, \"p95_ms\": {}, \"max_ms\": {}, \"stimulus_frames_shown\": {shown}, \"stimulus_frames_skipped\": {skipped}, \"frame_bytes\": {frame_bytes}, \"max_rss_kb\": {}}}\n",
        t.len(),
        num(mean),
        num(q(0.5)),
        num(q(0.95)),
        num(q(1.0)),
        max_rss_kb().map_or("null".into(), |k| k.to_string())
    )
}

/// Peak resident memory of this process (Linux `/proc/self/status` VmHWM), kB.
fn max_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

impl eframe::App for RatingApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

//! The window: screens drawn with egui over [`Flow`], frames from the baked stimulus set. Each
//! screen has its module (setup, instructions, trial, pause, done), as do the two views
//! (`views`: which frame each shows), the rating rows, the experimenter's window, the
//! screenshot and the frame statistics.

mod bake;
mod done;
mod experimenter;
mod fonts;
mod frame_stats;
mod instructions;
mod keys;
mod pause;
mod rows;
mod screenshot;
mod setup;
mod trial;
mod upload;
mod views;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use egui::{Key, Modifiers, RichText};
use lacelab_stimuli::Manifest;

use crate::flow::{Flow, Screen, SetupForm};
use crate::frames::{FrameCache, FrameRing};
use crate::presentation::DisplayInfo;
use lacelab_session::Experiment;

use bake::{BakeJob, start_bake};
pub use fonts::check_experiment_font;
use fonts::install_font;
pub use frame_stats::frame_stats_json;
pub use rows::choice_label;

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

struct Ready {
    flow: Flow,
    cache: FrameCache,
    manifest: Manifest,
    /// Trial on screen (its pair and identity) and its clock.
    playing: Option<views::Playing>,
    textures: [Option<egui::TextureHandle>; 2],
    /// The views' native textures (with eframe's wgpu renderer).
    native: [Option<upload::NativeTexture>; 2],
    /// (stimulus, frame) each view shows now.
    shown: [Option<(String, usize)>; 2],
    /// Each view's frames decoded ahead.
    rings: [FrameRing; 2],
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
    /// The data folder's scale values, and the CSVs (with their lengths) they come from.
    scale_values: Option<(Vec<(PathBuf, u64)>, experimenter::FolderScaleValues)>,
    /// The data folder's participants, for the experimenter's window.
    participants: Option<Vec<experimenter::ParticipantRow>>,
    plot_word_pair: usize,
    frame_times: Vec<f64>,
    last_frame: Option<Instant>,
    screenshot_requested: bool,
    screenshot_done: Arc<std::sync::Mutex<Option<Result<PathBuf, String>>>>,
    /// Frame indices (left, right) drawn in the last pass, for tests and the frame log.
    pub last_indices: Option<(usize, usize)>,
    /// eframe's wgpu renderer (absent in the headless test harness).
    render_state: Option<eframe::egui_wgpu::RenderState>,
    /// This pass's time (egui's clock, s).
    now: f64,
    /// Where the trials are drawn, for their presentation records.
    display: DisplayInfo,
    /// The frame each view drew in the last pass (`None`: hidden or not loaded).
    pub last_drawn: [Option<usize>; 2],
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
            participants: None,
            plot_word_pair: 0,
            frame_times: Vec::new(),
            last_frame: None,
            screenshot_requested: false,
            screenshot_done: Arc::default(),
            last_indices: None,
            last_drawn: [None, None],
            now: 0.0,
            render_state: None,
            display: DisplayInfo::default(),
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
            Stage::Ready(r) => r.playing.as_ref().is_some_and(|p| p.playback.started()),
            _ => false,
        }
    }

    /// Each view's clock origin in the trial on screen (egui time, s).
    pub fn view_clocks(&self) -> Option<[Option<f64>; 2]> {
        match &self.stage {
            Stage::Ready(r) => r
                .playing
                .as_ref()
                .map(|p| [p.playback.view_start(0), p.playback.view_start(1)]),
            _ => None,
        }
    }

    /// Bytes of frames held: the compressed stimuli and both views' decoded rings.
    pub fn frame_bytes(&self) -> usize {
        match &self.stage {
            Stage::Ready(r) => {
                r.cache.bytes() + r.rings.iter().map(FrameRing::bytes).sum::<usize>()
            }
            _ => 0,
        }
    }

    /// Frames the views asked their rings for, and of them those not decoded ahead.
    pub fn ring_misses(&self) -> (u64, u64) {
        match &self.stage {
            Stage::Ready(r) => r
                .rings
                .iter()
                .map(FrameRing::misses)
                .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1)),
            _ => (0, 0),
        }
    }

    /// Seconds between displayed frames so far.
    pub fn frame_times(&self) -> &[f64] {
        &self.frame_times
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
        self.now = ctx.input(|i| i.time);
        self.measure_display(&ctx);
        self.poll_bake();
        self.handle_global_keys(&ctx);
        let keys = ctx.input(keys::pass_keys);
        self.apply_keys(&ctx, &keys);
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
        // With eframe the surface is cleared to the panels' colour, so the panels need not
        // paint it again: on a software rasteriser that fill is most of a pass's pixels.
        let cleared = self.render_state.is_some();
        let unfilled = |frame: egui::Frame| {
            if cleared {
                frame.fill(egui::Color32::TRANSPARENT)
            } else {
                frame
            }
        };
        let style = ui.style().clone();
        egui::Panel::top("title")
            .frame(unfilled(egui::Frame::side_top_panel(&style)))
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.heading(title);
                    if self.config.preview {
                        ui.label(RichText::new("PREVIEW — nothing is recorded").strong());
                    }
                });
            });
        egui::CentralPanel::default()
            .frame(unfilled(egui::Frame::central_panel(&style)))
            .show(ui, |ui| {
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

    /// The window's size and state, and the refresh interval: the median interval of 30
    /// passes drawn back to back at start (with vsync, the display's refresh).
    fn measure_display(&mut self, ctx: &egui::Context) {
        let (rect, ppp) = ctx.input(|i| (i.viewport_rect(), i.pixels_per_point()));
        self.display.window_px = [
            (rect.width() * ppp).round() as u32,
            (rect.height() * ppp).round() as u32,
        ];
        self.display.fullscreen = self.config.fullscreen;
        if self.display.refresh_s.is_none() {
            const SKIP: usize = 10;
            const N: usize = 30;
            if self.frame_times.len() >= SKIP + N {
                let mut t = self.frame_times[SKIP..SKIP + N].to_vec();
                t.sort_by(f64::total_cmp);
                self.display.refresh_s = Some(t[N / 2]);
            } else {
                ctx.request_repaint();
            }
        }
    }

    /// The renderer's adapter and present mode (reported by eframe's wgpu state).
    pub fn set_renderer(&mut self, adapter: Option<String>, present_mode: Option<String>) {
        self.display.adapter = adapter;
        self.display.present_mode = present_mode;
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
                self.ring_misses(),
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
}

/// The surface's present mode: presentation waits for the display's vertical blank.
pub const PRESENT_MODE: eframe::wgpu::PresentMode = eframe::wgpu::PresentMode::AutoVsync;

impl eframe::App for RatingApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        if self.render_state.is_none()
            && let Some(state) = frame.wgpu_render_state()
        {
            self.render_state = Some(state.clone());
            let info = state.adapter.get_info();
            self.set_renderer(
                Some(format!("{} ({:?})", info.name, info.backend)),
                Some(format!("{:?}", PRESENT_MODE)),
            );
        }
        self.show(ui);
    }

    /// The panels' colour: the window's background is the surface's clear (see `show`).
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }
}

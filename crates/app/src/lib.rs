//! The rating window (eframe/egui): a thin shell over the session crate. Every rule of the
//! experiment — participant ids, schedules, practice, breaks, the fsynced log, resume and
//! repair, the lock — is the session crate's; [`flow`] only sequences the screens, [`frames`]
//! holds baked stimulus frames, [`playback`] keeps the two views in step, and [`app`] draws.

pub mod app;
pub mod flow;
pub mod frames;
pub mod playback;
pub mod presentation;

pub use app::{AppConfig, BakeQuality, RatingApp, check_experiment_font, choice_label};

/// Opens the window and runs until it is closed.
pub fn run(config: AppConfig) -> anyhow::Result<()> {
    let fullscreen = config.fullscreen;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("lacelab — rating session")
            .with_inner_size([1400.0, 940.0])
            .with_fullscreen(fullscreen),
        wgpu_options: eframe::WgpuConfiguration {
            surface: eframe::SurfaceConfig {
                present_mode: app::PRESENT_MODE,
                ..eframe::SurfaceConfig::LOW_LATENCY
            },
            ..Default::default()
        },
        // The stimuli's pixels reach the screen as baked: no dithering noise is added to them
        // (it would also cost every pixel of every pass on a software rasteriser).
        dithering: false,
        ..Default::default()
    };
    eframe::run_native(
        "lacelab",
        options,
        Box::new(move |cc| {
            let ctx = cc.egui_ctx.clone();
            Ok(Box::new(RatingApp::new(config, move || {
                ctx.request_repaint()
            })))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the window could not open: {e}"))
}

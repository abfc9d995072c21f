//! Saving a screenshot of the window once both animations have played a while.

use std::path::Path;

use super::{RatingApp, Stage};

impl RatingApp {
    pub(crate) fn screenshot(&mut self, ctx: &egui::Context) {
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
            Stage::Ready(r) => r.playing.as_ref().is_some_and(|p| {
                let p = &p.playback;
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

fn save_color_image(image: &egui::ColorImage, path: &Path) -> Result<(), String> {
    let [w, h] = image.size;
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
    let buffer = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| "screenshot has the wrong size".to_string())?;
    buffer
        .save(path)
        .map_err(|e| format!("{}: {e}", path.display()))
}

//! The two animations of a trial: the clock of the `[presentation]` mode (see
//! [`crate::playback`]) says which frame each view shows on a pass; this draws them (side by
//! side, or one place for a sequence), feeds the trial's presentation meter, and offers the
//! replay button.

use std::sync::Arc;

use lacelab_session::Trial;

use super::RatingApp;
use crate::flow::Current;
use crate::frames::Frames;
use crate::playback::{Layout, Playback, Showing, ViewShows};
use crate::presentation::PresentationMeter;

use super::upload::NativeTexture;

/// The trial on screen: its identity, clock and meter.
pub(crate) struct Playing {
    pub(crate) current: Option<Current>,
    pub(crate) pair: Trial,
    pub(crate) playback: Playback,
    pub(crate) meter: PresentationMeter,
}

impl RatingApp {
    /// The two animations with the replay button (`loop_forever`: the preview, no button).
    pub(crate) fn views(
        &mut self,
        ui: &mut egui::Ui,
        current: Option<Current>,
        pair: Trial,
        now: f64,
        loop_forever: bool,
    ) {
        let render_state = self.render_state.clone();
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
        let frames: [Option<Arc<Frames>>; 2] = [r.cache.get(&ids[0]), r.cache.get(&ids[1])];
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
        // A new trial gets a new clock and meter. Frame counts come from the manifest; in step,
        // the common length is shown (they differ only for a broken set).
        let presentation = *r.flow.experiment().presentation();
        let layout = Layout::from_presentation(&presentation);
        let replays = if loop_forever {
            0
        } else {
            presentation.replays
        };
        let count = |k: usize| {
            r.manifest
                .stimuli
                .iter()
                .find(|e| e.id == ids[k])
                .map_or(1, |e| e.frames)
        };
        let mut n = [count(0), count(1)];
        if layout == (Layout::SideBySide { synchronised: true }) {
            n = [n[0].min(n[1]); 2];
        }
        let fps = r
            .manifest
            .stimuli
            .iter()
            .find(|e| e.id == ids[0])
            .map_or(30.0, |e| e.frame_rate_hz);
        let same = r
            .playing
            .as_ref()
            .is_some_and(|p| p.current == current && p.pair == pair);
        if !same {
            r.playing = Some(Playing {
                current,
                pair,
                playback: Playback::new(layout, n, fps, replays),
                meter: PresentationMeter::new(now, [&ids[0], &ids[1]]),
            });
        }
        let Some(playing) = r.playing.as_mut() else {
            return;
        };
        let playback = &mut playing.playback;
        let both = frames.iter().all(Option::is_some);
        // The clocks start when the frames are in memory: both together, or (unsynchronised)
        // each view when its own arrive.
        let own_clocks = layout
            == (Layout::SideBySide {
                synchronised: false,
            });
        for (v, f) in frames.iter().enumerate() {
            if f.is_some() && (own_clocks || both) {
                playback.start_view(v, now);
            }
        }
        if loop_forever && playback.showing(now) == Showing::Ended {
            *playback = Playback::new(layout, n, fps, 0);
            playback.start(now);
        }
        playback.observe(now);
        let shows = [playback.view(0, now), playback.view(1, now)];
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
        let sequential = matches!(layout, Layout::Sequential { .. });
        let (size, nearest) = view_size(ui.ctx().pixels_per_point(), avail, w, h);
        let mut drawn: [Option<usize>; 2] = [None, None];
        let textures = &mut r.textures;
        let native = &mut r.native;
        let render_state = render_state.as_ref();
        let uploaded = &mut r.shown;
        let rings = &r.rings;
        let mut draw = |ui: &mut egui::Ui,
                        side: usize,
                        f: &Option<Arc<Frames>>,
                        show: ViewShows| match (f, show) {
            (Some(f), ViewShows::Frame { index, .. }) => {
                let k = index.min(f.len() - 1);
                drawn[side] = Some(k);
                let key = (f.id.clone(), k);
                if let Some(state) = render_state.filter(|_| f.opaque) {
                    if native[side]
                        .as_ref()
                        .is_none_or(|t| !t.fits(f.width, f.height, nearest))
                    {
                        if let Some(old) = native[side].take() {
                            old.free(state);
                        }
                        native[side] = Some(NativeTexture::new(state, f.width, f.height, nearest));
                        uploaded[side] = None;
                    }
                    if let Some(t) = &native[side] {
                        if uploaded[side].as_ref() != Some(&key) {
                            rings[side].set(f);
                            if let Some(rgba) = rings[side].get(k) {
                                t.write(state, &rgba);
                            }
                            uploaded[side] = Some(key);
                        }
                        let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                        match t.direct(rect) {
                            Some(callback) => {
                                ui.painter().add(callback);
                            }
                            None => {
                                egui::Image::from_texture((t.id, size)).paint_at(ui, rect);
                            }
                        }
                    }
                    return;
                }
                if uploaded[side].as_ref() != Some(&key) {
                    rings[side].set(f);
                    let rgba = rings[side].get(k).unwrap_or_else(|| Arc::new(f.decode(k)));
                    let image = egui::ColorImage::from_rgba_unmultiplied(
                        [f.width as usize, f.height as usize],
                        &rgba,
                    );
                    let options = if nearest {
                        egui::TextureOptions::NEAREST
                    } else {
                        egui::TextureOptions::LINEAR
                    };
                    match &mut textures[side] {
                        Some(t) => t.set(image, options),
                        None => {
                            textures[side] = Some(ui.ctx().load_texture(
                                format!("view-{side}"),
                                image,
                                options,
                            ));
                        }
                    }
                    uploaded[side] = Some(key);
                }
                if let Some(t) = &textures[side] {
                    ui.add(egui::Image::from_texture((t.id(), size)));
                }
            }
            (None, ViewShows::Frame { .. }) => {
                let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                ui.painter()
                    .rect_filled(rect, 0.0, egui::Color32::from_gray(40));
                ui.put(rect, egui::Spinner::new());
            }
            (_, ViewShows::Hidden) => {}
        };
        if sequential {
            // One place: the second animation once due, else the first, else the blank.
            let label = match shows {
                [_, ViewShows::Frame { .. }] => "Second",
                [ViewShows::Frame { .. }, _] => "First",
                _ => " ",
            };
            ui.vertical(|ui| {
                ui.label(label);
                match shows {
                    [_, s @ ViewShows::Frame { .. }] => draw(ui, 1, &frames[1], s),
                    [s @ ViewShows::Frame { .. }, _] => draw(ui, 0, &frames[0], s),
                    _ => {
                        let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
                        ui.painter()
                            .rect_filled(rect, 0.0, egui::Color32::from_gray(0));
                    }
                }
            });
        } else {
            ui.horizontal(|ui| {
                for side in 0..2 {
                    ui.vertical(|ui| {
                        ui.label(if side == 0 { "Left" } else { "Right" });
                        draw(ui, side, &frames[side], shows[side]);
                    });
                }
            });
        }
        let playing = r.playing.as_mut().expect("set above");
        playing.meter.pass(&playing.playback, now, drawn);
        self.last_drawn = drawn;
        if let [Some(left), Some(right)] = drawn {
            match self.last_indices {
                Some((prev, _)) if left > prev => {
                    self.frames_shown += 1;
                    self.frames_skipped += (left - prev - 1) as u64;
                }
                Some((prev, _)) if left < prev => self.frames_shown += 1,
                Some(_) => {}
                None => self.frames_shown += 1,
            }
            self.last_indices = Some((left, right));
        }
        if !loop_forever {
            let Some(r) = self.ready() else { return };
            ui.horizontal(|ui| {
                let text = format!("Replay ({replays_left} left)");
                if ui
                    .add_enabled(can_replay, egui::Button::new(text))
                    .clicked()
                    && let Some(p) = r.playing.as_mut()
                {
                    p.playback.replay(ui.input(|i| i.time));
                }
                if showing != Showing::Ended && both {
                    ui.label("playing…");
                }
            });
        }
    }
}

/// The size (points) of a view of a `w`×`h` stimulus when each view may be `(avail − 24) / 2`
/// points wide, and whether it is shown with nearest sampling. A stimulus that fits is shown at a
/// whole number of screen pixels per stimulus pixel (1 or 2), so that its pixels reach the
/// screen unresampled; one that does not fit is scaled down (bilinear) to the width there is.
pub(crate) fn view_size(pixels_per_point: f32, avail: f32, w: f32, h: f32) -> (egui::Vec2, bool) {
    let ppp = pixels_per_point.max(0.01);
    let room_px = ((avail - 24.0) / 2.0).max(64.0) * ppp;
    let fit = room_px / w.max(1.0);
    let (scale, nearest) = if fit >= 1.0 {
        (fit.floor().min(2.0), true)
    } else {
        (fit, false)
    };
    (egui::vec2(w * scale / ppp, h * scale / ppp), nearest)
}

#[cfg(test)]
mod tests {
    use super::view_size;

    #[test]
    fn a_stimulus_that_fits_is_shown_at_whole_screen_pixels_per_pixel() {
        // 640×480 in the participant's 1400-point window: 1:1, unresampled.
        assert_eq!(
            view_size(1.0, 1384.0, 640.0, 480.0),
            (egui::vec2(640.0, 480.0), true)
        );
        // On a display of two pixels per point the same room holds two screen pixels per
        // stimulus pixel; a narrower one holds one (320 points are 640 screen pixels).
        assert_eq!(
            view_size(2.0, 1384.0, 640.0, 480.0),
            (egui::vec2(640.0, 480.0), true)
        );
        assert_eq!(
            view_size(2.0, 1000.0, 640.0, 480.0),
            (egui::vec2(320.0, 240.0), true)
        );
        // A small stimulus is doubled, never more.
        assert_eq!(
            view_size(1.0, 1384.0, 160.0, 120.0),
            (egui::vec2(320.0, 240.0), true)
        );
        // Too wide: scaled down to the room there is, with bilinear sampling.
        let (size, nearest) = view_size(1.0, 1024.0, 640.0, 480.0);
        assert!(!nearest);
        assert!((size.x - 500.0).abs() < 1e-3 && (size.y - 375.0).abs() < 1e-3);
    }
}

//! The experiment's `[text] font` file: `lacelab_session::font::check_font`, and for a font it
//! passes what the rating window then does with it: epaint installs it (unhinted, as the window
//! does) as the only font of a family and lays out and rasterises a text of Latin, kana, kanji and a missing character
//! (the window's fonts come first in its chain; here the fuzzed font draws everything), then
//! `missing_glyphs` on the same text.
#![no_main]

use std::sync::Arc;

use epaint::text::{FontData, FontDefinitions, FontFamily, FontId, FontTweak, Fonts, TextOptions};
use libfuzzer_sys::fuzz_target;

const TEXT: &str = "Soft — 柔らかい\u{200B}\tA\u{10FFFF}";

/// `check_font` catches panics of the font parser (a damaged glyph); libFuzzer's panic hook
/// would abort on those before they are caught. This hook prints each panic location once and
/// lets the panic unwind: one that escapes the target still aborts (libfuzzer-sys catches it
/// and aborts), so it is still a crash.
fn quiet_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let seen = std::sync::Mutex::new(std::collections::BTreeSet::new());
        std::panic::set_hook(Box::new(move |info| {
            let place = info.location().map(|l| l.to_string()).unwrap_or_default();
            if seen.lock().is_ok_and(|mut s| s.insert(place)) {
                eprintln!("panic (printed once per place): {info}");
            }
        }));
    });
}

fuzz_target!(|data: &[u8]| {
    quiet_panics();
    let Ok(info) = lacelab_session::font::check_font(data) else {
        return;
    };
    assert!(info.units_per_em > 0);
    let mut defs = FontDefinitions::empty();
    // Unhinted, as the window installs it.
    let unhinted = FontTweak {
        hinting: Some(false),
        ..FontTweak::default()
    };
    defs.font_data.insert(
        "experiment".into(),
        Arc::new(FontData::from_owned(data.to_vec()).tweak(unhinted)),
    );
    defs.families
        .insert(FontFamily::Proportional, vec!["experiment".into()]);
    let mut fonts = Fonts::new(TextOptions::default(), defs);
    let galley = fonts.with_pixels_per_point(1.0).layout_no_wrap(
        TEXT.to_owned(),
        FontId::proportional(14.0),
        epaint::Color32::WHITE,
    );
    let size = galley.size();
    assert!(size.x.is_finite() && size.y.is_finite(), "{size:?}");
    let missing = lacelab_session::font::missing_glyphs([("text".to_owned(), TEXT)], &[data]);
    assert!(missing.len() <= TEXT.chars().count());
});

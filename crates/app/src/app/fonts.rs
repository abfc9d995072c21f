//! The experiment's own font: checked before egui sees it, installed as a fallback.

use std::path::Path;
use std::sync::Arc;

use lacelab_session::Experiment;

/// The check lives in the session crate, so that bakes and headless runs make it without a
/// window; the tests below hold its list of egui's fonts to egui's own.
pub use lacelab_session::font::check_experiment_font;

/// Installs the experiment's font (if any) as a fallback after egui's own, for both families,
/// once it has passed [`check_experiment_font`]. `Ok(Some(warning))` names characters no font
/// has (egui draws a box for each).
pub(crate) fn install_font(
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

#[cfg(test)]
mod tests {
    /// The session crate's copy of egui's proportional fonts is egui's own list, in its order.
    #[test]
    fn the_checked_fallbacks_are_egui_s_proportional_fonts() {
        let defs = egui::FontDefinitions::default();
        let own: Vec<&[u8]> = defs
            .families
            .get(&egui::FontFamily::Proportional)
            .into_iter()
            .flatten()
            .filter_map(|name| defs.font_data.get(name))
            .map(|data| AsRef::<[u8]>::as_ref(data.font.as_ref()))
            .collect();
        assert_eq!(own, lacelab_session::font::EGUI_PROPORTIONAL_FONTS.to_vec());
    }
}

//! The experiment's `[text] font` file, checked the way the rating window's text engine (egui's
//! epaint, through `skrifa`, the same version) reads it: a file epaint cannot parse makes it
//! panic when the font is installed, so the window checks first and shows the error instead.
//!
//! [`check_font`] does what epaint's `FontFace::new` does with the file (face 0 of it, then its
//! character map, glyph outlines and metrics) and refuses a font that would parse but draw
//! nothing (no character map, no outlines, no units per em). [`missing_glyphs`] finds the
//! characters of the participant-facing texts that no font of a fallback chain draws: epaint's
//! default `MissingGlyphPolicy` draws a box ("tofu") for each, so these are warnings the
//! researcher acts on (by naming a font that has them), not errors.

use std::io::Read as _;
use std::path::{Path, PathBuf};

use skrifa::instance::{LocationRef, Size};
use skrifa::outline::{DrawSettings, OutlineGlyphCollection, OutlineGlyphFormat, OutlinePen};
use skrifa::{FontRef, GlyphId, MetadataProvider as _};

use crate::Experiment;

/// Largest font file read, bytes (a full CJK collection is some 20–30 MB).
pub const MAX_FONT_BYTES: u64 = 64 << 20;

/// What [`check_font`] found in a font that egui can install.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FontInfo {
    pub glyph_count: u16,
    pub units_per_em: u16,
    /// The outline table: `"TrueType"` (glyf), `"CFF"`, `"CFF2"` or `"VARC"`.
    pub outlines: &'static str,
}

/// Largest glyph outline accepted, in ems, across and up. epaint rasterises a glyph's whole
/// control box into a bitmap before its atlas refuses one over 1024 pixels, so a glyph of
/// 65 536 font units on a 16-unit em would take gigabytes at a text size; real glyphs span a
/// few ems at most. At 16 em, the window's largest text (tens of pixels, a few pixels per
/// point) stays near the atlas's 1024.
pub const MAX_GLYPH_EMS: f32 = 16.0;

/// Checks that `bytes` are a font egui installs and draws from without panicking, hanging or
/// running out of memory, as the window installs it (unhinted, see below): face 0 parses
/// (`skrifa::FontRef::from_index`, as epaint), it has a Unicode character map, glyph outlines
/// and a non-zero `unitsPerEm`, and every glyph draws without a panic in the parser and spans
/// at most [`MAX_GLYPH_EMS`]. The error says what is wrong, without a file name.
///
/// The size check holds for the outline as stored. TrueType hinting runs programs in the font
/// that may move points anywhere, differently at each size, so the window installs the font
/// with hinting off (`FontTweak::hinting`), and one outline per glyph is all there is to check.
///
/// The parser panics on some damaged glyph data (read-fonts 0.41, the version skrifa 0.44
/// uses, indexes past the point flags of a simple glyph with no contours but bytes after its
/// instructions; later read-fonts return early there), at the moment egui first draws that
/// glyph, possibly long into a session. Drawing all of them here, under
/// `catch_unwind`, finds such a font before it is installed; the panic's message still goes
/// to stderr through the panic hook.
pub fn check_font(bytes: &[u8]) -> Result<FontInfo, String> {
    let font = FontRef::from_index(bytes, 0)
        .map_err(|e| format!("not a TrueType/OpenType font egui can read ({e})"))?;
    let charmap = font.charmap();
    if !charmap.has_map() {
        return Err("the font has no Unicode character map (cmap table)".into());
    }
    let outlines = font.outline_glyphs();
    let outlines = match outlines.format() {
        Some(OutlineGlyphFormat::Glyf) => "TrueType",
        Some(OutlineGlyphFormat::Cff) => "CFF",
        Some(OutlineGlyphFormat::Cff2) => "CFF2",
        Some(OutlineGlyphFormat::Varc) => "VARC",
        None => return Err("the font has no glyph outlines (glyf or CFF table)".into()),
    };
    let metrics = font.metrics(Size::unscaled(), LocationRef::default());
    if metrics.units_per_em == 0 {
        return Err("the font's unitsPerEm is 0 (head table missing or damaged)".into());
    }
    let glyphs = font.outline_glyphs();
    let limit = MAX_GLYPH_EMS * f32::from(metrics.units_per_em);
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        oversized_glyph(&glyphs, glyph_ids(&font), limit)
    })) {
        Ok(None) => {}
        Ok(Some((id, width, height))) => {
            return Err(format!(
                "glyph {id} spans {width}×{height} font units, more than {MAX_GLYPH_EMS} ems of \
                 {} units (the font is damaged)",
                metrics.units_per_em
            ));
        }
        Err(_) => {
            return Err(
                "the font's glyph data is damaged: drawing its glyphs panics in the font parser"
                    .into(),
            );
        }
    }
    Ok(FontInfo {
        glyph_count: metrics.glyph_count,
        units_per_em: metrics.units_per_em,
        outlines,
    })
}

/// The glyph ids that can have an outline: those `loca` has an entry for in a TrueType font
/// (the outlines answer for no other), every 16-bit id otherwise. Not `maxp`'s count: the
/// character map may point past it, and the outline tables answer for ids past it.
fn glyph_ids(font: &FontRef<'_>) -> u32 {
    use skrifa::raw::TableProvider as _;
    let all = u32::from(u16::MAX) + 1;
    match font.outline_glyphs().format() {
        Some(OutlineGlyphFormat::Glyf) => font
            .loca(None)
            .map_or(0, |loca| u32::try_from(loca.len()).unwrap_or(all).min(all)),
        _ => all,
    }
}

/// Draws glyphs `0..ids` unhinted in font units, as epaint draws them (scaled) with hinting
/// off, and returns the first whose control box spans more than `limit` units (or is not
/// finite), with its width and height. Draw errors are fine (epaint skips such a glyph); a
/// panic is the caller's to catch.
fn oversized_glyph(
    glyphs: &OutlineGlyphCollection<'_>,
    ids: u32,
    limit: f32,
) -> Option<(u32, f32, f32)> {
    for id in 0..ids {
        let Some(outline) = glyphs.get(GlyphId::new(id)) else {
            continue;
        };
        let mut bounds = Bounds::default();
        let settings = DrawSettings::unhinted(Size::unscaled(), LocationRef::default());
        if outline.draw(settings, &mut bounds).is_err() {
            continue;
        }
        if let Some((width, height)) = bounds.size()
            && !(width <= limit && height <= limit)
        {
            return Some((id, width, height));
        }
    }
    None
}

/// Pen that records the control box of an outline (every point, on or off the curve, as
/// kurbo's `control_box` in epaint).
#[derive(Default)]
struct Bounds {
    /// x min, y min, x max, y max.
    extent: Option<[f32; 4]>,
    nan: bool,
}

impl Bounds {
    fn point(&mut self, x: f32, y: f32) {
        self.nan |= x.is_nan() || y.is_nan();
        let e = self.extent.get_or_insert([x, y, x, y]);
        *e = [e[0].min(x), e[1].min(y), e[2].max(x), e[3].max(y)];
    }

    /// Width and height (NaN after a NaN point); `None` for an empty outline.
    fn size(&self) -> Option<(f32, f32)> {
        let e = self.extent?;
        if self.nan {
            return Some((f32::NAN, f32::NAN));
        }
        Some((e[2] - e[0], e[3] - e[1]))
    }
}

impl OutlinePen for Bounds {
    fn move_to(&mut self, x: f32, y: f32) {
        self.point(x, y);
    }
    fn line_to(&mut self, x: f32, y: f32) {
        self.point(x, y);
    }
    fn quad_to(&mut self, cx: f32, cy: f32, x: f32, y: f32) {
        self.point(cx, cy);
        self.point(x, y);
    }
    fn curve_to(&mut self, c0x: f32, c0y: f32, c1x: f32, c1y: f32, x: f32, y: f32) {
        self.point(c0x, c0y);
        self.point(c1x, c1y);
        self.point(x, y);
    }
    fn close(&mut self) {}
}

/// Whether epaint draws nothing for `c` and wants no glyph for it: control characters, the
/// format characters it treats as invisible, and whitespace (laid out as space or line break).
fn needs_no_glyph(c: char) -> bool {
    c.is_control()
        || c.is_whitespace()
        || matches!(
            c,
            '\u{00AD}'
                | '\u{200B}'..='\u{200F}'
                | '\u{202A}'..='\u{202E}'
                | '\u{2060}'..='\u{2064}'
                | '\u{2066}'..='\u{206F}'
                | '\u{FEFF}'
        )
}

/// Pen that only checks that an outline draws.
struct Discard;

impl OutlinePen for Discard {
    fn move_to(&mut self, _: f32, _: f32) {}
    fn line_to(&mut self, _: f32, _: f32) {}
    fn quad_to(&mut self, _: f32, _: f32, _: f32, _: f32) {}
    fn curve_to(&mut self, _: f32, _: f32, _: f32, _: f32, _: f32, _: f32) {}
    fn close(&mut self) {}
}

/// Whether `font` maps `c` to a glyph other than `.notdef` (epaint's test for a face having a
/// character) whose outline draws (a parser panic counts as not drawing: see [`check_font`]).
fn draws(font: &FontRef<'_>, c: char) -> bool {
    let Some(glyph) = font.charmap().map(c).filter(|g| *g != GlyphId::NOTDEF) else {
        return false;
    };
    font.outline_glyphs().get(glyph).is_some_and(|outline| {
        let settings = DrawSettings::unhinted(Size::unscaled(), LocationRef::default());
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            outline.draw(settings, &mut Discard).is_ok()
        }))
        .unwrap_or(false)
    })
}

/// A character that no font of the chain draws, and the first text it appears in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MissingGlyph {
    pub c: char,
    /// Where the text comes from, e.g. `text.instructions` or `word_pairs[2].positive`.
    pub place: String,
}

impl std::fmt::Display for MissingGlyph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "'{}' (U+{:04X}) in {}",
            self.c,
            u32::from(self.c),
            self.place
        )
    }
}

/// The characters of `texts` ((place, text) pairs) that none of `fonts` draws, each once, in
/// order of first appearance. `fonts` is the fallback chain as egui walks it (its own fonts,
/// then the experiment's); a font that does not parse draws nothing.
pub fn missing_glyphs<'a>(
    texts: impl IntoIterator<Item = (String, &'a str)>,
    fonts: &[&[u8]],
) -> Vec<MissingGlyph> {
    let fonts: Vec<FontRef<'_>> = fonts
        .iter()
        .filter_map(|bytes| FontRef::from_index(bytes, 0).ok())
        .collect();
    let mut seen = std::collections::BTreeSet::new();
    let mut missing = Vec::new();
    for (place, text) in texts {
        for c in text.chars() {
            if needs_no_glyph(c) || !seen.insert(c) {
                continue;
            }
            if !fonts.iter().any(|font| draws(font, c)) {
                missing.push(MissingGlyph {
                    c,
                    place: place.clone(),
                });
            }
        }
    }
    missing
}

/// Reads a font file of at most [`MAX_FONT_BYTES`] and checks it ([`check_font`]). Errors name
/// the file and `[text] font`.
pub fn read_font(path: &Path) -> Result<(Vec<u8>, FontInfo), String> {
    let named = |what: String| {
        format!(
            "{}: {what} (named by [text] font in experiment.toml)",
            path.display()
        )
    };
    let file = std::fs::File::open(path).map_err(|e| named(e.to_string()))?;
    let mut bytes = Vec::new();
    file.take(MAX_FONT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| named(e.to_string()))?;
    if bytes.len() as u64 > MAX_FONT_BYTES {
        return Err(named(format!(
            "larger than {} MiB, too large for a font",
            MAX_FONT_BYTES >> 20
        )));
    }
    let info = check_font(&bytes).map_err(named)?;
    Ok((bytes, info))
}

/// The experiment's font, read and checked, with the characters of its texts that the chain
/// `fallbacks` (fonts egui tries first), then the font, leaves without a glyph.
#[derive(Debug, Clone)]
pub struct ExperimentFont {
    pub path: PathBuf,
    pub bytes: Vec<u8>,
    pub info: FontInfo,
    pub missing: Vec<MissingGlyph>,
}

impl ExperimentFont {
    /// The warning for [`Self::missing`] (`None` when every character has a glyph).
    pub fn missing_warning(&self) -> Option<String> {
        if self.missing.is_empty() {
            return None;
        }
        const SHOWN: usize = 8;
        let mut list: Vec<String> = self
            .missing
            .iter()
            .take(SHOWN)
            .map(|m| m.to_string())
            .collect();
        if self.missing.len() > SHOWN {
            list.push(format!("and {} more", self.missing.len() - SHOWN));
        }
        Some(format!(
            "{}: no glyph for {} (named by [text] font in experiment.toml; these show as boxes: \
             name a font that has them)",
            self.path.display(),
            list.join(", ")
        ))
    }
}

/// The fonts egui installs by default for its proportional family, in its order (epaint's
/// `FontDefinitions::default()` with its default fonts and without the emoji fonts, as the app
/// builds it): the experiment's font is tried after them. The app's tests hold this to egui's
/// own list.
pub const EGUI_PROPORTIONAL_FONTS: [&[u8]; 2] = [
    epaint_default_fonts::UBUNTU_LIGHT,
    epaint_default_fonts::EGUI_ICONS,
];

/// The experiment's `[text] font`, read and checked as egui will install it (egui panics on a
/// font it cannot parse), with the characters of the participant's texts that neither egui's
/// own fonts ([`EGUI_PROPORTIONAL_FONTS`]) nor it has. `None` when the experiment names no
/// font. Needs no window: the bake and headless runs report the same as the rating window.
pub fn check_experiment_font(
    experiment: &Experiment,
    dir: &Path,
) -> Result<Option<ExperimentFont>, String> {
    experiment_font(experiment, dir, &EGUI_PROPORTIONAL_FONTS)
}

/// Reads and checks `experiment`'s `[text] font` (relative to `dir` unless absolute); `None`
/// when it names none.
pub fn experiment_font(
    experiment: &Experiment,
    dir: &Path,
    fallbacks: &[&[u8]],
) -> Result<Option<ExperimentFont>, String> {
    let Some(font) = experiment.font() else {
        return Ok(None);
    };
    let path = dir.join(font);
    let (bytes, info) = read_font(&path)?;
    let mut chain = fallbacks.to_vec();
    chain.push(&bytes);
    let missing = missing_glyphs(experiment.participant_texts(), &chain);
    Ok(Some(ExperimentFont {
        path,
        bytes,
        info,
        missing,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    const UBUNTU: &[u8] = epaint_default_fonts::UBUNTU_LIGHT;
    const HACK: &[u8] = epaint_default_fonts::HACK_REGULAR;

    #[test]
    fn egui_s_own_fonts_pass() {
        for bytes in [UBUNTU, HACK, epaint_default_fonts::EGUI_ICONS] {
            let info = check_font(bytes).expect("a real font");
            assert!(info.glyph_count > 0 && info.units_per_em > 0, "{info:?}");
        }
    }

    #[test]
    fn garbage_empty_and_truncated_fonts_are_errors() {
        let mut cases: Vec<&[u8]> = vec![b"", b"hello", &[0u8; 64]];
        for n in [4, 12, 100, UBUNTU.len() / 3] {
            cases.push(&UBUNTU[..n]);
        }
        for bytes in cases {
            check_font(bytes).expect_err("not a usable font");
        }
    }

    #[test]
    fn a_font_whose_glyph_data_panics_the_parser_is_refused() {
        // Glyph 0 is a simple glyph with no contours and bytes after its instructions: drawing
        // it panics inside read-fonts 0.41 (egui draws glyph 0 as the box for a missing
        // character). The file has no maxp table, so only trying every glyph id reaches it.
        let bytes = include_bytes!("../tests/fonts/glyph-parser-panic.ttf");
        let err = check_font(bytes).expect_err("damaged");
        assert!(err.contains("glyph data is damaged"), "{err}");
        // The glyph check treats it as drawing nothing rather than panicking.
        let text = [("t".to_owned(), "Soft 柔")];
        assert!(missing_glyphs(text, &[bytes]).len() <= 5);
    }

    #[test]
    fn a_font_with_a_glyph_past_the_size_cap_is_refused() {
        // A glyph whose outline spans far more than its em: epaint would rasterise its whole
        // box (gigabytes at 14 px) before its atlas refuses it.
        let bytes = include_bytes!("../tests/fonts/glyph-too-large.ttf");
        let err = check_font(bytes).expect_err("too large");
        assert!(err.contains("font units, more than 16 ems"), "{err}");
    }

    #[test]
    fn missing_glyphs_are_the_characters_no_font_of_the_chain_draws() {
        let texts = vec![
            ("title".to_owned(), "Curtain — 柔らかい"),
            ("word_pairs[0].positive".to_owned(), "soft\u{200B}\t柔"),
        ];
        let missing = missing_glyphs(texts.clone(), &[UBUNTU]);
        let chars: Vec<char> = missing.iter().map(|m| m.c).collect();
        assert_eq!(chars, vec!['柔', 'ら', 'か', 'い']);
        assert_eq!(missing[0].to_string(), "'柔' (U+67D4) in title");
        // Hack has no kana either; a font that does not parse adds nothing.
        assert_eq!(
            missing_glyphs(texts.clone(), &[UBUNTU, HACK, b"junk"]).len(),
            4
        );
        assert_eq!(
            missing_glyphs(texts, &[]).len(),
            4 + "Curtain—soft".chars().count() - 1
        );
    }

    #[test]
    fn a_font_file_that_is_not_a_font_is_refused_naming_the_file_and_the_key() {
        let tmp = tempfile::tempdir().expect("tempdir");
        for (name, bytes) in [
            ("garbage.ttf", &b"not a font at all"[..]),
            ("truncated.ttf", &UBUNTU[..UBUNTU.len() / 2]),
            ("empty.ttf", &b""[..]),
        ] {
            let path = tmp.path().join(name);
            std::fs::write(&path, bytes).expect("write");
            let err = read_font(&path).expect_err("not a font");
            assert!(err.contains(name), "{err}");
            assert!(err.contains("[text] font"), "{err}");
        }
        let err = read_font(&tmp.path().join("absent.ttf")).expect_err("absent");
        assert!(
            err.contains("absent.ttf") && err.contains("[text] font"),
            "{err}"
        );
        let path = tmp.path().join("good.ttf");
        std::fs::write(&path, UBUNTU).expect("write");
        let (bytes, info) = read_font(&path).expect("a real font");
        assert_eq!((bytes.len(), info.outlines), (UBUNTU.len(), "TrueType"));
    }

    #[test]
    fn the_experiment_font_is_checked_against_the_participant_texts() {
        let tmp = tempfile::tempdir().expect("tempdir");
        crate::bundled::write_to(tmp.path()).expect("bundled");
        let toml = tmp.path().join(crate::EXPERIMENT_FILE);
        let text = std::fs::read_to_string(&toml).expect("read");
        let with_font = |font: &str, words: Option<(&str, &str)>| {
            let mut t = text.replace("[text]\n", &format!("[text]\nfont = \"{font}\"\n"));
            if let Some((from, to)) = words {
                assert!(t.contains(from), "{from}");
                t = t.replacen(from, to, 1);
            }
            std::fs::write(&toml, t).expect("write");
            Experiment::load_dir(tmp.path()).expect("valid")
        };
        std::fs::write(tmp.path().join("font.ttf"), UBUNTU).expect("write");
        let experiment = with_font("font.ttf", None);
        let font = experiment_font(&experiment, tmp.path(), &[])
            .expect("reads")
            .expect("named");
        assert_eq!(font.missing, vec![], "{:?}", font.missing_warning());
        assert_eq!(font.missing_warning(), None);

        let experiment = with_font(
            "font.ttf",
            Some((
                "adjectives = [\"pliable\", \"stiff\"]\npositive = \"pliable\"",
                "adjectives = [\"柔らかい\", \"stiff\"]\npositive = \"柔らかい\"",
            )),
        );
        let font = experiment_font(&experiment, tmp.path(), &[])
            .expect("reads")
            .expect("named");
        let warning = font.missing_warning().expect("kana missing");
        assert!(
            warning.contains("font.ttf") && warning.contains("[text] font"),
            "{warning}"
        );
        assert!(
            warning.contains("'柔' (U+67D4) in word_pairs[0].positive"),
            "{warning}"
        );

        std::fs::write(tmp.path().join("font.ttf"), b"garbage").expect("write");
        let err = experiment_font(&experiment, tmp.path(), &[]).expect_err("garbage");
        assert!(
            err.contains("font.ttf") && err.contains("[text] font"),
            "{err}"
        );
    }
}

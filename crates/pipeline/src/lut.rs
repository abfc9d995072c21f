//! Baking a fitted woven BTDF into the 2D table the real-time renderer reads, and measuring how
//! far the table (as read back from its file) is from the analytic model.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use lacelab_btdf::{BtdfLut, DirectionSet, LutAccuracy, WovenModel, measure_lut_error};

use crate::measure::read_model;
use crate::write_atomic;

/// The resolutions a sweep compares.
pub const SWEEP_SIZES: [usize; 5] = [32, 64, 128, 256, 512];

/// The direction sets every accuracy measurement uses, in the order reported.
pub const DIRECTION_SETS: [DirectionSet; 2] = [DirectionSet::CurtainScene, DirectionSet::Uniform];

/// What to bake and how to measure it.
#[derive(Debug, Clone)]
pub struct LutOptions {
    /// The fitted model: a fit / fabric JSON or a bare model object.
    pub fabric: PathBuf,
    /// Resolution N of the N×N table.
    pub size: usize,
    /// Output file: `.png` a 16-bit PNG, anything else raw f32.
    pub output: PathBuf,
    /// Random direction pairs per accuracy measurement.
    pub n_directions: usize,
    /// Seed of the random directions.
    pub seed: u64,
    /// Also measure the f32 tables of [`SWEEP_SIZES`] (not written).
    pub sweep: bool,
}

/// The file format a table was written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LutFormat {
    Png16,
    RawF32,
}

impl LutFormat {
    /// The format `BtdfLut::write` chooses for `path`.
    pub fn of(path: &Path) -> Self {
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            LutFormat::Png16
        } else {
            LutFormat::RawF32
        }
    }
}

/// One table's accuracy per direction set, in the order of [`DIRECTION_SETS`].
#[derive(Debug, Clone, PartialEq)]
pub struct Accuracy {
    pub n_directions: usize,
    pub by_set: Vec<(DirectionSet, LutAccuracy)>,
}

/// One resolution of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    pub size: usize,
    pub bake_ms: f64,
    pub accuracy: Accuracy,
}

/// What [`bake_lut`] wrote and measured.
#[derive(Debug, Clone, PartialEq)]
pub struct LutReport {
    pub width: usize,
    pub height: usize,
    pub lobe_width: f64,
    pub format: LutFormat,
    pub bake_ms: f64,
    /// The written table as read back from its file.
    pub accuracy: Accuracy,
    /// Empty unless a sweep was asked for.
    pub sweep: Vec<SweepRow>,
}

fn accuracy(model: &WovenModel, lut: &BtdfLut, n_directions: usize, seed: u64) -> Accuracy {
    Accuracy {
        n_directions,
        by_set: DIRECTION_SETS
            .into_iter()
            .map(|set| (set, measure_lut_error(model, lut, set, n_directions, seed)))
            .collect(),
    }
}

/// Bakes the table, writes it through a temporary file, reads it back and measures it.
pub fn bake_lut(options: &LutOptions) -> anyhow::Result<LutReport> {
    let model = read_model(&options.fabric)?;
    model
        .validate()
        .with_context(|| format!("{}: fitted parameters", options.fabric.display()))?;

    let start = Instant::now();
    let lut = BtdfLut::bake(&model, options.size)?;
    let bake_ms = start.elapsed().as_secs_f64() * 1e3;
    let format = LutFormat::of(&options.output);
    let bytes = match format {
        LutFormat::Png16 => lut.to_png_bytes(&options.output)?,
        LutFormat::RawF32 => lut.to_raw_bytes(),
    };
    write_atomic(&options.output, &bytes)?;
    // Measure what the renderer will get: the table as read back from the file.
    let written = BtdfLut::read(&options.output)?;
    let accuracy_written = accuracy(&model, &written, options.n_directions, options.seed);

    let mut sweep = Vec::new();
    if options.sweep {
        for size in SWEEP_SIZES {
            let start = Instant::now();
            let lut = BtdfLut::bake(&model, size)?;
            let bake_ms = start.elapsed().as_secs_f64() * 1e3;
            sweep.push(SweepRow {
                size,
                bake_ms,
                accuracy: accuracy(&model, &lut, options.n_directions, options.seed),
            });
        }
    }
    Ok(LutReport {
        width: lut.width,
        height: lut.height,
        lobe_width: lut.lobe_width,
        format,
        bake_ms,
        accuracy: accuracy_written,
        sweep,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lacelab_btdf::{GapModel, PathLength};

    const PARAMS: &str = r#"{"gap_transmittance": 0.02, "k_d": 0.3, "k_s": 0.5, "tau": 0.4,
        "rho": 0.8, "g_diff": 0.2, "g_spec": 0.9}"#;

    fn read(text: &str) -> anyhow::Result<WovenModel> {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("fabric.json");
        std::fs::write(&path, text).expect("write");
        read_model(&path)
    }

    #[test]
    fn fabric_json_variants_are_read() {
        let bare = read(PARAMS).expect("bare params");
        assert_eq!(bare.gap, GapModel::Uniform);
        assert_eq!(
            read(&format!(r#"{{"btdf": {PARAMS}}}"#)).expect("btdf key"),
            bare
        );
        let fit_output = format!(
            r#"{{"btdf": {PARAMS}, "model": {{"params": {PARAMS},
                "gap": {{"kind": "occluded", "aspect": 0.2}}, "path_length": "secant"}}}}"#
        );
        let m = read(&fit_output).expect("model key");
        assert_eq!(m.gap, GapModel::Occluded { aspect: 0.2 });
        assert_eq!(m.path_length, PathLength::Secant);
        let err = read(r#"{"btdf": {"k_d": 1}}"#).expect_err("incomplete");
        assert!(format!("{err:#}").contains("gap_transmittance"), "{err:#}");
    }

    #[test]
    fn a_baked_table_is_written_in_the_format_of_its_extension_and_measured() {
        let dir = tempfile::tempdir().expect("test");
        let fabric = dir.path().join("fabric.json");
        std::fs::write(&fabric, PARAMS).expect("test");
        for (name, format) in [("l.png", LutFormat::Png16), ("l.f32", LutFormat::RawF32)] {
            let output = dir.path().join(name);
            let report = bake_lut(&LutOptions {
                fabric: fabric.clone(),
                size: 32,
                output: output.clone(),
                n_directions: 500,
                seed: 1,
                sweep: false,
            })
            .expect("test");
            assert_eq!(report.format, format);
            assert_eq!((report.width, report.height), (32, 32));
            assert_eq!(report.accuracy.by_set.len(), DIRECTION_SETS.len());
            assert!(report.sweep.is_empty());
            assert!(BtdfLut::read(&output).is_ok());
        }
    }
}

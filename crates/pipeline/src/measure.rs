//! The synthetic goniophotometer measurement: an OGM-3-like grid (2400 samples, seeded
//! multiplicative noise) of a woven BTDF model, written as goniometric CSV so the fit can be
//! exercised without an instrument.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use lacelab_btdf::{
    SynthOptions, WovenModel, lace_like_truth, shade_like_truth, synth_measurement,
    write_gonio_csv_to,
};

use crate::write_atomic;

/// The built-in truths a measurement can be taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltinTruth {
    /// The paper's eq. (3) with lace-like yarn parameters.
    Lace,
    /// A fabric shade: gap light lost toward grazing incidence, slant-path attenuation.
    Shade,
}

/// What to measure and where to write it.
#[derive(Debug, Clone)]
pub struct MeasureOptions {
    /// A fabric JSON (its `model` or `btdf` entry) or a bare model object; overrides `truth`.
    pub model: Option<PathBuf>,
    /// The truth measured when no `model` is given.
    pub truth: BuiltinTruth,
    /// Seed of the noise.
    pub seed: u64,
    /// Relative noise σ: each value is multiplied by (1 + σ·N(0,1)); finite and ≥ 0.
    pub noise: f64,
    /// Goniometric CSV to write.
    pub output: PathBuf,
}

/// What a measurement wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOutcome {
    pub n_samples: usize,
}

/// The woven model in a fabric JSON: `{"model": WovenModel}`, `{"btdf": WovenModel or
/// WovenBtdfParams}`, or either object bare.
pub fn read_model(path: &Path) -> anyhow::Result<WovenModel> {
    Ok(lacelab_btdf::read_fabric_json(path)?.btdf)
}

/// Measures the model synthetically and writes the samples (through a temporary file).
pub fn synth(options: &MeasureOptions) -> anyhow::Result<MeasureOutcome> {
    if !(options.noise.is_finite() && options.noise >= 0.0) {
        bail!(
            "the relative noise must be a finite number ≥ 0 (got {})",
            options.noise
        );
    }
    let model = match &options.model {
        Some(path) => read_model(path)?,
        None => match options.truth {
            BuiltinTruth::Lace => lace_like_truth(),
            BuiltinTruth::Shade => shade_like_truth(),
        },
    };
    model
        .params
        .validate()
        .context("the model's parameters are out of range")?;
    let synth_options = SynthOptions {
        relative_noise: options.noise,
        seed: options.seed,
        ..SynthOptions::default()
    };
    let samples = synth_measurement(&model, &synth_options);
    let mut csv = Vec::new();
    write_gonio_csv_to(&mut csv, &samples).context("formatting the samples")?;
    write_atomic(&options.output, &csv)?;
    Ok(MeasureOutcome {
        n_samples: samples.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_measurement_of_the_lace_truth_reads_back_as_written() {
        let dir = tempfile::tempdir().expect("test");
        let output = dir.path().join("gonio.csv");
        let outcome = synth(&MeasureOptions {
            model: None,
            truth: BuiltinTruth::Lace,
            seed: 3,
            noise: 0.02,
            output: output.clone(),
        })
        .expect("test");
        assert_eq!(outcome.n_samples, 2400);
        let read = lacelab_btdf::read_gonio_csv(&output).expect("test");
        assert_eq!(read.len(), 2400);
    }

    #[test]
    fn negative_noise_is_an_error_and_writes_nothing() {
        let dir = tempfile::tempdir().expect("test");
        let output = dir.path().join("gonio.csv");
        let e = synth(&MeasureOptions {
            model: None,
            truth: BuiltinTruth::Shade,
            seed: 1,
            noise: -0.1,
            output: output.clone(),
        })
        .expect_err("test");
        assert!(e.to_string().contains("noise"), "{e}");
        assert!(!output.exists());
    }
}

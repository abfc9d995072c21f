//! `lacelab lut FABRIC.json --size N -o FILE`: bake a fitted woven BTDF into the 2D table the
//! real-time renderer reads, and report how far the table is from the analytic model.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use lacelab_btdf::{BtdfLut, DirectionSet, WovenModel, measure_lut_error};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Fitted parameters: the JSON `lacelab fit` writes (its `model` or `btdf` entry), or a bare
    /// WovenModel / WovenBtdfParams object.
    pub fabric: PathBuf,
    /// Resolution N of the N×N table.
    #[arg(long, default_value_t = 128)]
    pub size: usize,
    /// Output file: `.png` writes a 16-bit PNG, anything else (`.f32`, `.bin`) raw f32.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Random direction pairs per accuracy measurement.
    #[arg(long, default_value_t = 100_000)]
    pub directions: usize,
    /// Seed of the random directions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also print the error for N = 32, 64, 128, 256, 512 (tables not written).
    #[arg(long)]
    pub sweep: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let model = read_model(&args.fabric)?;
    model
        .validate()
        .with_context(|| format!("{}: fitted parameters", args.fabric.display()))?;

    let start = Instant::now();
    let lut = BtdfLut::bake(&model, args.size)?;
    let bake_ms = start.elapsed().as_secs_f64() * 1e3;
    lut.write(&args.output)?;
    // Measure what the renderer will get: the table as read back from the file.
    let written = BtdfLut::read(&args.output)?;
    let format = if args.output.extension().is_some_and(|e| e == "png") {
        "16-bit PNG"
    } else {
        "raw f32"
    };
    println!(
        "wrote {} ({}×{} {format}, lobe width w = {:.4}); bake {bake_ms:.2} ms",
        args.output.display(),
        lut.width,
        lut.height,
        lut.lobe_width
    );
    print_accuracy(&model, &written, args.directions, args.seed);

    if args.sweep {
        println!("resolution sweep (f32 tables, not written):");
        for size in [32, 64, 128, 256, 512] {
            let start = Instant::now();
            let lut = BtdfLut::bake(&model, size)?;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            print!("  N = {size:3}  bake {ms:8.2} ms  ");
            print_accuracy(&model, &lut, args.directions, args.seed);
        }
    }
    Ok(())
}

fn print_accuracy(model: &WovenModel, lut: &BtdfLut, n: usize, seed: u64) {
    let line = [DirectionSet::CurtainScene, DirectionSet::Uniform]
        .into_iter()
        .map(|set| {
            let acc = measure_lut_error(model, lut, set, n, seed);
            let below = if acc.n_below_range > 0 {
                format!(
                    " ({} pairs below the table's range skipped)",
                    acc.n_below_range
                )
            } else {
                String::new()
            };
            format!(
                "{}: max {:.4} %, mean {:.5} %{below}",
                match set {
                    DirectionSet::CurtainScene => "curtain-scene directions",
                    DirectionSet::Uniform => "uniform directions",
                },
                100.0 * acc.max_relative_error,
                100.0 * acc.mean_relative_error
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    println!("relative error vs analytic model over {n} pairs — {line}");
}

/// The woven model in a fabric JSON: `{"model": WovenModel}`, `{"btdf": WovenModel or
/// WovenBtdfParams}`, or either object bare. `lacelab measure synth --model` reads the same.
pub fn read_model(path: &Path) -> anyhow::Result<WovenModel> {
    Ok(lacelab_btdf::read_fabric_json(path)?.btdf)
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
}

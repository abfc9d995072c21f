//! `lacelab lut FABRIC.json --size N -o FILE`: bake a fitted woven BTDF into the 2D table the
//! real-time renderer reads, and report how far the table is from the analytic model.

use std::path::PathBuf;

use lacelab_btdf::DirectionSet;
use lacelab_pipeline::lut;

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
    let options = lut::LutOptions {
        fabric: args.fabric,
        size: args.size,
        output: args.output,
        n_directions: args.directions,
        seed: args.seed,
        sweep: args.sweep,
    };
    let report = lut::bake_lut(&options)?;
    print_report(&options, &report);
    Ok(())
}

/// What `lacelab lut` prints (the demo prints it too).
pub fn print_report(options: &lut::LutOptions, report: &lut::LutReport) {
    let format = match report.format {
        lut::LutFormat::Png16 => "16-bit PNG",
        lut::LutFormat::RawF32 => "raw f32",
    };
    println!(
        "wrote {} ({}×{} {format}, lobe width w = {:.4}); bake {:.2} ms",
        options.output.display(),
        report.width,
        report.height,
        report.lobe_width,
        report.bake_ms
    );
    print_accuracy(&report.accuracy);
    if options.sweep {
        println!("resolution sweep (f32 tables, not written):");
        for row in &report.sweep {
            print!("  N = {:3}  bake {:8.2} ms  ", row.size, row.bake_ms);
            print_accuracy(&row.accuracy);
        }
    }
}

fn print_accuracy(accuracy: &lut::Accuracy) {
    let line = accuracy
        .by_set
        .iter()
        .map(|(set, acc)| {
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
    println!(
        "relative error vs analytic model over {} pairs — {line}",
        accuracy.n_directions
    );
}

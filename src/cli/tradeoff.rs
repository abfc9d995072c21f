//! `lacelab tradeoff [--quick] [-o DIR]`: speed/accuracy measurements of each stage's quality
//! knob, all in one run so that the ratios compare (lacelab-pipeline's `tradeoff`, which says
//! what each section measures and against which reference). Writes `tradeoff.md`,
//! `tradeoff.json` and the renderer's error map into the folder and prints a summary.

use std::path::PathBuf;

use anyhow::Context as _;
use lacelab_pipeline::tradeoff::{
    Report, TradeoffOptions, TradeoffProgress, measure, opt, pct, write_report,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Fewer, smaller measurements (seconds rather than minutes).
    #[arg(long)]
    pub quick: bool,
    /// Folder for the report (tradeoff.md, tradeoff.json).
    #[arg(short = 'o', long = "out", default_value = "tradeoff-out")]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    super::bake::no_display_probe();
    // Before the minutes of measuring: an unwritable folder fails at once.
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let report = measure(&TradeoffOptions { quick: args.quick }, &mut print_progress)?;
    let files = write_report(&report, &args.out)?;
    print_summary(&report);
    println!(
        "wrote {} and {}",
        files.markdown.display(),
        files.json.display()
    );
    Ok(())
}

/// One line on stderr per section, and the missing adapter.
pub fn print_progress(p: TradeoffProgress) {
    match p {
        TradeoffProgress::Section(s) => eprintln!("tradeoff: {} …", s.description()),
        TradeoffProgress::NoGpuAdapter => {
            eprintln!("tradeoff: no GPU adapter: the realtime rows are left out")
        }
    }
}

/// The report's headline figures, one line per row.
pub fn print_summary(r: &Report) {
    println!(
        "tradeoff ({}, nproc {}, {} profile, {:.1} s; wall-clock, compare ratios only)",
        if r.quick { "quick" } else { "full" },
        r.nproc,
        r.profile,
        r.total_wall_s
    );
    for row in &r.lut.rows {
        println!(
            "  LUT {:10} N={:4}: bake {:8.2} ms, {:8} B, curtain max {}, uniform max {}",
            row.truth,
            row.size,
            row.bake_ms,
            row.bytes,
            pct(row.curtain_max_rel),
            pct(row.uniform_max_rel)
        );
    }
    for row in &r.fit.rows {
        let worst_z = row
            .params
            .iter()
            .filter_map(|p| p.z)
            .fold(0.0, |m: f64, z| m.max(z.abs()));
        println!(
            "  fit {:4} points: {:8.1} ms, RMSE vs data {}, vs truth {}, worst |z| {:.2}",
            row.points,
            row.fit_ms_median,
            pct(row.rmse_rel_vs_data),
            pct(row.rmse_rel_vs_truth),
            worst_z
        );
    }
    for row in &r.cloth.cantilever {
        println!(
            "  cantilever {:9}: {:+.3}° vs exact, {:.1} ms",
            row.preset,
            row.error_deg,
            row.wall_s * 1e3
        );
    }
    for row in &r.cloth.curtain {
        println!(
            "  curtain {:9} {}×{}: {:.2} wall s per sim s, max strain {}, tracked rms vs reference {:.2} mm",
            row.preset,
            row.n_across,
            row.n_along,
            row.wall_per_sim_s,
            pct(row.max_strain),
            row.tracked_rms_vs_reference_m * 1e3
        );
    }
    for row in &r.render.accurate {
        println!(
            "  render accurate {}×{} spp, {} lobe: {:.3} s/frame, mean {} p99 {} vs reference",
            row.samples_per_axis,
            row.samples_per_axis,
            row.lobe_samples,
            row.seconds_per_frame,
            pct(row.difference.mean_relative_linear),
            pct(row.difference.p99_relative_linear)
        );
    }
    for row in &r.render.realtime {
        println!(
            "  render realtime LUT {} MSAA {}: {:.3} s/frame, mean {} p99 {} vs accurate reference",
            row.lut_size,
            row.msaa,
            row.seconds_per_frame,
            pct(row.difference.mean_relative_linear),
            pct(row.difference.p99_relative_linear)
        );
    }
    for row in &r.analysis.rows {
        println!(
            "  analysis {} ({} judgements): closed form {:.2} ms, least squares {} ms, max |Δα| {}",
            row.design,
            row.judgements,
            row.closed_form_ms,
            opt(row.least_squares_ms, 2),
            row.max_scale_value_difference
                .map_or_else(|| "–".into(), |d| format!("{d:.1e}"))
        );
    }
}

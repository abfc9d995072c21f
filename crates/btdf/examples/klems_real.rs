//! Fits the woven BTDF to the Transmission Front matrix of each Klems file given (default:
//! every `*.xml.gz` in `../shared/data/klems/` from the repository root) and prints, per file
//! and model, the floored relative RMS, the termination, evaluations and the wall time:
//! `cargo run --release -p lacelab-btdf --example klems_real [-- FILE...]`.

#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::time::Instant;

use lacelab_btdf::{
    BelowFloor, DirectFit, FitOptions, KlemsDirection, Observation, fit_btdf_observations,
    read_klems_xml, select_subset,
};

/// CPU seconds this process has used (user + system, from /proc/self/stat, in the kernel's
/// 100 Hz clock ticks): unlike wall time, not inflated by other work on a loaded machine.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th.
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|v| v.parse().ok())
        .collect();
    f.iter().sum::<f64>() / 100.0
}

fn main() {
    let mut files: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    if files.is_empty() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/klems");
        let mut found: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.to_string_lossy().ends_with(".xml.gz"))
            .collect();
        found.sort();
        files = found;
    }
    for path in &files {
        let bsdf = read_klems_xml(path).expect("readable Klems file");
        let m = bsdf
            .find(KlemsDirection::TransmissionFront, Some("Visible"))
            .expect("Visible Transmission Front");
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let centre: Vec<Observation> = m
            .to_gonio_samples()
            .iter()
            .map(Observation::point)
            .collect();
        let patch = m.to_observations(2, 3);
        // The `lacelab fit` default: 40 points chosen from the patch centres, patch averages.
        let samples = m.to_gonio_samples();
        let forty: Vec<Observation> = select_subset(&samples, 40)
            .into_iter()
            .map(|i| patch[i].clone())
            .collect();
        let (t, c) = (Instant::now(), cpu_seconds());
        let reps = 20;
        let mut f = fit_btdf_observations(&forty, &FitOptions::default()).expect("fit");
        for _ in 1..reps {
            f = fit_btdf_observations(&forty, &FitOptions::default()).expect("fit");
        }
        println!(
            "{name:<50} {:<34} floored rel RMS {:.4}  converged {} ({:?})  {:.4} s wall, {:.4} s CPU per fit",
            "40 points, patch, direct auto",
            f.rms_rel_floored,
            f.converged(),
            f.report.optimality_status(),
            t.elapsed().as_secs_f64() / reps as f64,
            (cpu_seconds() - c) / reps as f64
        );
        for (label, obs, direct, below_floor) in [
            (
                "centre, no direct, floor excluded",
                &centre,
                DirectFit::Off,
                BelowFloor::Excluded,
            ),
            (
                "centre, no direct",
                &centre,
                DirectFit::Off,
                BelowFloor::Floored,
            ),
            (
                "patch, direct auto",
                &patch,
                DirectFit::Auto,
                BelowFloor::Floored,
            ),
        ] {
            let opts = FitOptions {
                direct,
                below_floor,
                ..FitOptions::default()
            };
            let (t, c) = (Instant::now(), cpu_seconds());
            let f = fit_btdf_observations(obs, &opts).expect("fit");
            let dt = t.elapsed().as_secs_f64();
            let cpu = cpu_seconds() - c;
            println!(
                "{name:<50} {label:<34} floored rel RMS {:.4}  rmse_rel {:.4}  {:?} ({} ev) converged {}  {:.2} s wall, {:.2} s CPU",
                f.rms_rel_floored,
                f.rmse_rel,
                f.report.termination,
                f.report.n_evaluations,
                f.converged(),
                dt,
                cpu
            );
            for s in &f.starts {
                println!(
                    "    start scan {:.4e} → rss {:.4e} {:?} {} ev  x0 {:?}",
                    s.scan_rss, s.rss, s.termination, s.n_evaluations, s.start
                );
            }
            println!(
                "    params {:?} weighting {:?} optimality {:?}",
                f.report.params, f.weighting, f.report.optimality
            );
        }
    }
}

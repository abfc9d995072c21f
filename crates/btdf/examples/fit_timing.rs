//! Times the paper's 40-point fit (the `btdf_fit/40_points` bench's problem) in a plain loop, so
//! that `perf stat -e task-clock,instructions` can measure CPU time and instructions per fit
//! independently of how loaded the machine is: `cargo run --release -p lacelab-btdf --example
//! fit_timing -- N`.

#![allow(clippy::print_stdout)]

use std::hint::black_box;

use lacelab_btdf::{
    FitOptions, GonioSample, SynthOptions, fit_btdf, lace_like_truth, select_subset,
    synth_measurement,
};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2000);
    let all = synth_measurement(&lace_like_truth(), &SynthOptions::default());
    let subset: Vec<GonioSample> = select_subset(&all, 40)
        .into_iter()
        .map(|i| all[i].clone())
        .collect();
    let f = fit_btdf(&subset, &FitOptions::default()).expect("fit");
    for s in &f.starts {
        println!(
            "start: {} evaluations, {:?}, RSS {:.6e}",
            s.n_evaluations, s.termination, s.rss
        );
    }
    println!(
        "after reweighting: {} evaluations, {} jacobians; scan {} basins",
        f.report.n_evaluations, f.report.n_jacobians, f.scan.n_basins
    );
    let start = std::time::Instant::now();
    let mut rss = 0.0;
    for _ in 0..n {
        let f = fit_btdf(black_box(&subset), &FitOptions::default()).expect("fit");
        rss += f.report.rss;
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{n} fits of 40 points: {:.1} µs wall per fit (mean RSS {:.9e})",
        wall / n as f64 * 1e6,
        rss / n as f64
    );
}

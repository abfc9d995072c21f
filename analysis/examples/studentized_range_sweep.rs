//! The full accuracy sweep of the studentized-range quantile against the independent adaptive
//! reference: t = 2…50, ν ∈ {2, 3, 4, 5, 7, 10, 15, 20, 30, 60, 120, 1000, ∞},
//! α ∈ {0.001, 0.01, 0.05, 0.1, 0.2}. Prints the worst |Δq| overall and per α.
//! `cargo run --release -p lacelab-analysis --example studentized_range_sweep [T_STEP]`
#![allow(clippy::print_stdout)]

use lacelab_analysis::studentized_range::{quantile, reference_quantile};

fn main() {
    let t_step: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let dfs = [
        2.0,
        3.0,
        4.0,
        5.0,
        7.0,
        10.0,
        15.0,
        20.0,
        30.0,
        60.0,
        120.0,
        1000.0,
        f64::INFINITY,
    ];
    let alphas = [0.001, 0.01, 0.05, 0.1, 0.2];
    let mut worst = (0.0f64, 0usize, 0.0f64, 0.0f64);
    let mut n = 0;
    for &alpha in &alphas {
        let mut worst_alpha = 0.0f64;
        for t in (2..=50).step_by(t_step) {
            for &df in &dfs {
                let fast = quantile(alpha, t, df).expect("valid");
                let reference = reference_quantile(alpha, t, df, fast).expect("valid");
                let error = (fast - reference).abs();
                n += 1;
                worst_alpha = worst_alpha.max(error);
                if error > worst.0 {
                    worst = (error, t, df, alpha);
                }
            }
        }
        println!("alpha {alpha}: max |dq| = {worst_alpha:.3e}");
    }
    println!(
        "{n} points: max |dq| = {:.3e} at t = {}, df = {}, alpha = {}",
        worst.0, worst.1, worst.2, worst.3
    );
}

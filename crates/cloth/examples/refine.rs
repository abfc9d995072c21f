//! Refinement study of the static cantilever (reference preset, `[sim] mode = "static"`): the
//! chord-angle error against the exact elastica at l/c = 1.5, 2, 3 for edges 0.4c … 0.02c, on
//! the 2 cm strip of the lace-like fabric (B = 0.02 gf·cm²/cm, W = 60 g/m²), with the solver's
//! iterations, residual and wall time.
//! `cargo run --release -p lacelab-cloth --example refine [-- WIDTH_M]`
#![allow(clippy::print_stdout)]

use lacelab_cloth::validation::{cantilever_exact_deg, cantilever_static};

fn main() {
    let width_m: f64 = std::env::args()
        .nth(1)
        .map_or(0.02, |w| w.parse().expect("width in metres"));
    println!(
        "| l/c | edge/c | grid | chord angle ° | error ° | Newton its | residual / vertex weight | wall s |"
    );
    println!("|---|---|---|---:|---:|---:|---:|---:|");
    for l_over_c in [1.5, 2.0, 3.0] {
        let exact = cantilever_exact_deg(l_over_c).expect("tabulated");
        for edge in [0.4, 0.2, 0.1, 1.0 / 15.0, 1.0 / 30.0, 0.02] {
            let t = std::time::Instant::now();
            let r = cantilever_static(l_over_c, edge, width_m);
            println!(
                "| {l_over_c} | {:.3} | {}×{} | {:.3} | {:+.3} | {} | {:.1e} | {:.2} |",
                r.edge_per_c,
                r.n_across,
                r.n_along,
                r.chord_angle_deg,
                r.chord_angle_deg - exact,
                r.report.iterations,
                r.report.relative_residual,
                t.elapsed().as_secs_f64()
            );
        }
    }
}

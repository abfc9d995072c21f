//! What each solver knob costs per vertex and substep, on one thread: the bundled curtain at
//! the standard preset (its own tethers and colliders) and the `step` bench's 64×64 sheet,
//! each stepped in variants (the sweep alone with no chain solves; one more sweep; one more
//! stretch-only sweep; one chain solve along, across, and of the bending), interleaved round
//! after round so a noisy machine slows all alike. Prints the fastest round of each variant,
//! as ns per vertex-substep, and the difference each knob makes: the constants of
//! `WorkEstimate`.
//! `cargo run --release -p lacelab-cloth --example costs -- [ROUNDS] [FRAMES]`
#![allow(clippy::print_stdout)]

use std::time::Instant;

use lacelab_cloth::{ClothParams, ClothState, SolverSettings, n_substeps, step};

#[path = "../benches/common/sheet_64.rs"]
mod sheet;
use sheet::sheet_64;

#[path = "common/curtain.rs"]
mod curtain;
use curtain::curtain;

/// A variant: its name and its change to the sweep-alone settings.
type Variant = (&'static str, fn(&mut SolverSettings));

const VARIANTS: [Variant; 6] = [
    ("sweep alone", |_| {}),
    ("+1 sweep", |s| s.iterations += 1),
    ("+1 stretch sweep", |s| s.stretch_sweeps += 1),
    ("+1 along solve", |s| s.along_solves += 1),
    ("+1 across solve", |s| s.across_solves += 1),
    ("+1 bend solve", |s| s.bend_solves += 1),
];

fn measure(
    name: &str,
    params: &ClothParams,
    state: &ClothState,
    dt: f64,
    rounds: usize,
    frames: usize,
) {
    let base = SolverSettings {
        iterations: 1,
        stretch_sweeps: 0,
        along_solves: 0,
        across_solves: 0,
        bend_solves: 0,
        threads: 1,
        ..params.solver
    };
    // Let the cloth start moving, so the frames measured are typical.
    let mut start = state.clone();
    for _ in 0..10 {
        step(&mut start, params, dt);
    }
    let units = (params.model.inv_mass.len() * n_substeps(params, dt) * frames) as f64;
    let mut best = [f64::INFINITY; VARIANTS.len()];
    for _ in 0..rounds {
        for (k, (_, change)) in VARIANTS.iter().enumerate() {
            let mut solver = base;
            change(&mut solver);
            let p = ClothParams {
                solver,
                ..params.clone()
            };
            let mut s = start.clone();
            let t = Instant::now();
            for _ in 0..frames {
                step(&mut s, &p, dt);
            }
            best[k] = best[k].min(t.elapsed().as_secs_f64() / units);
        }
    }
    println!(
        "{name}: {} vertices, {} substeps per frame, {frames} frames, fastest of {rounds} rounds",
        params.model.inv_mass.len(),
        n_substeps(params, dt)
    );
    for (k, (variant, _)) in VARIANTS.iter().enumerate() {
        let extra = if k == 0 {
            String::new()
        } else {
            format!("  (+{:.1} ns)", (best[k] - best[0]) * 1e9)
        };
        println!(
            "  {variant:<18} {:6.1} ns per vertex-substep{extra}",
            best[k] * 1e9
        );
    }
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let rounds = args.first().copied().unwrap_or(5);
    let frames = args.get(1).copied().unwrap_or(30);
    let (params, state, dt) = curtain();
    measure(
        "bundled curtain, standard",
        &params,
        &state,
        dt,
        rounds,
        frames,
    );
    let (params, state) = sheet_64(1);
    measure("64×64 sheet", &params, &state, 1.0 / 60.0, rounds, frames);
}

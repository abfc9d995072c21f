//! Thread speed-up measured in one run: the bundled curtain at the standard preset and a
//! 64×64 sheet (the `step` bench's), each stepped by two copies of the same state, one on
//! 1 thread and one on N (default: every core), frame by frame in alternating order, so a
//! shared, noisy machine slows both alike. Prints wall time per frame, substeps/s, the ratio,
//! and checks that both copies end bitwise equal.
//! `cargo run --release -p lacelab-cloth --example speedup -- [N] [FRAMES]`
#![allow(clippy::print_stdout)]

use std::time::Instant;

use lacelab_cloth::{ClothParams, ClothState, SolverSettings, n_substeps, step};

#[path = "../benches/common/sheet_64.rs"]
mod sheet;
use sheet::sheet_64;

#[path = "common/curtain.rs"]
mod curtain;
use curtain::curtain;

fn measure(name: &str, params: ClothParams, state: ClothState, dt: f64, n: u32, frames: usize) {
    let one = ClothParams {
        solver: SolverSettings {
            threads: 1,
            ..params.solver
        },
        ..params.clone()
    };
    let many = ClothParams {
        solver: SolverSettings {
            threads: n,
            ..params.solver
        },
        ..params
    };
    let (mut a, mut b) = (state.clone(), state);
    let (mut t_one, mut t_many) = (0.0, 0.0);
    for frame in 0..frames {
        let run = |s: &mut ClothState, p: &ClothParams| {
            let t = Instant::now();
            step(s, p, dt);
            t.elapsed().as_secs_f64()
        };
        if frame % 2 == 0 {
            t_one += run(&mut a, &one);
            t_many += run(&mut b, &many);
        } else {
            t_many += run(&mut b, &many);
            t_one += run(&mut a, &one);
        }
    }
    let substeps = (n_substeps(&one, dt) * frames) as f64;
    let same = a.positions == b.positions && a.velocities == b.velocities;
    println!(
        "{name}: {frames} frames of {} substeps, {} vertices: 1 thread {:.3} ms/frame ({:.0} substeps/s), {n} threads {:.3} ms/frame ({:.0} substeps/s), speed-up {:.2}×, states bitwise equal: {same}",
        n_substeps(&one, dt),
        a.positions.len(),
        t_one / frames as f64 * 1e3,
        substeps / t_one,
        t_many / frames as f64 * 1e3,
        substeps / t_many,
        t_one / t_many,
    );
    assert!(same, "the thread count changed the result");
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: u32 = args.first().map_or_else(
        || std::thread::available_parallelism().map_or(2, |n| n.get() as u32),
        |a| a.parse().expect("thread count"),
    );
    let frames: usize = args.get(1).map_or(300, |a| a.parse().expect("frames"));
    let (params, state) = sheet_64(1);
    measure("64×64 sheet", params, state, 1.0 / 60.0, n, frames);
    let (params, state, dt) = curtain();
    measure("bundled curtain (standard)", params, state, dt, n, frames);
}

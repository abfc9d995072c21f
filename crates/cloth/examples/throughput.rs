//! One copy of a workload stepped for a number of frames on a number of threads, printing its
//! wall time per frame: the unit that `scripts/two_cores.sh` runs alone, on both cores, and as
//! two copies at once, to tell the solver's 2-core speed-up from what the machine allows two
//! independent jobs.
//! `cargo run --release -p lacelab-cloth --example throughput -- sheet|curtain THREADS FRAMES`
#![allow(clippy::print_stdout)]

use std::time::Instant;

use lacelab_cloth::{ClothParams, SolverSettings, n_substeps, step};

#[path = "../benches/common/sheet_64.rs"]
mod sheet;
use sheet::sheet_64;

#[path = "common/curtain.rs"]
mod curtain;
use curtain::curtain;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: throughput sheet|curtain THREADS FRAMES";
    let workload = args.first().expect(usage).as_str();
    let threads: u32 = args.get(1).expect(usage).parse().expect("thread count");
    let frames: usize = args.get(2).expect(usage).parse().expect("frame count");
    let (params, mut state, dt) = match workload {
        "sheet" => {
            let (p, s) = sheet_64(threads);
            (p, s, 1.0 / 60.0)
        }
        "curtain" => curtain(),
        other => panic!("unknown workload {other:?}; {usage}"),
    };
    let params = ClothParams {
        solver: SolverSettings {
            threads,
            ..params.solver
        },
        ..params
    };
    let mut frame_s = Vec::with_capacity(frames);
    let t = Instant::now();
    for _ in 0..frames {
        let t = Instant::now();
        step(&mut state, &params, dt);
        frame_s.push(t.elapsed().as_secs_f64());
    }
    let wall = t.elapsed().as_secs_f64();
    // The median frame: what the solver takes when the host does not interrupt it.
    frame_s.sort_by(f64::total_cmp);
    let median_ms = frame_s.get(frames / 2).map_or(0.0, |s| s * 1e3);
    let substeps = (n_substeps(&params, dt) * frames) as f64;
    // FNV-1a over the bits of the final positions and velocities: equal for any thread count.
    let fingerprint = state
        .positions
        .iter()
        .chain(&state.velocities)
        .flat_map(|v| v.to_array())
        .fold(0xcbf2_9ce4_8422_2325u64, |h, x| {
            (h ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3)
        });
    println!(
        "{workload} threads={threads} frames={frames} ms_per_frame={:.4} median_ms={median_ms:.4} substeps_per_s={:.0} state={fingerprint:016x}",
        wall / frames as f64 * 1e3,
        substeps / wall
    );
}

//! Stretch under gusts: the bundled curtain (or SCENE) at PRESET for its whole duration, the
//! worst edge strain over all frames (and when and where it happened), the worst stretch and
//! the worst shortening apart, the mean of the per-frame rms strain, and the stepping time. Extra `key=value` arguments override `[sim]`
//! keys (e.g. `substeps_per_s=720`, `iterations=2`, `stretch_sweeps=1`, `along_solves=0`,
//! `tethers=true`).
//! `cargo run --release -p lacelab-cloth --example gusts -- [SCENE.toml] [PRESET] [key=value …]`
#![allow(clippy::print_stdout)]

use lacelab_cloth::{Preset, Scene, step, stretch_residual};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .iter()
        .find(|a| a.ends_with(".toml"))
        .cloned()
        .unwrap_or_else(|| {
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../experiments/lace-curtain/scenes/curtain.toml"
            )
            .to_owned()
        });
    let preset: Preset = args
        .iter()
        .find_map(|a| a.parse().ok())
        .unwrap_or(Preset::Standard);
    let mut text = std::fs::read_to_string(&path).expect("scene file");
    for kv in args.iter().filter(|a| a.contains('=')) {
        let (key, value) = kv.split_once('=').expect("key=value");
        text = text.replacen("[sim]\n", &format!("[sim]\n{key} = {value}\n"), 1);
    }
    let scene = Scene::from_toml_str(&text, &path).expect("scene");
    let mut built = scene.build(preset).expect("build");
    let dt = 1.0 / scene.frame_rate_hz;
    let frames = (scene.duration_s / dt).round() as usize;
    let (mut worst, mut worst_frame, mut rms_sum) = (0.0f64, 0, 0.0);
    let (mut tension, mut compression) = ((0.0f64, 0), (0.0f64, 0));
    let mut step_s = 0.0;
    let mut worst_at = String::new();
    for frame in 1..=frames {
        let t = std::time::Instant::now();
        step(&mut built.state, &built.params, dt);
        step_s += t.elapsed().as_secs_f64();
        let r = stretch_residual(&built.state, &built.params.model);
        rms_sum += r.rms_strain;
        if r.max_tension > tension.0 {
            tension = (r.max_tension, frame);
        }
        if r.max_compression > compression.0 {
            compression = (r.max_compression, frame);
        }
        if r.max_strain > worst {
            worst = r.max_strain;
            worst_frame = frame;
            let m = &built.params.model;
            let x = &built.state.positions;
            let e = m
                .stretch
                .iter()
                .max_by(|a, b| {
                    let s = |c: &lacelab_cloth::DistanceConstraint| {
                        ((x[c.i as usize] - x[c.j as usize]).length() / c.rest_m - 1.0).abs()
                    };
                    s(a).total_cmp(&s(b))
                })
                .expect("edges");
            let n = m.grid.n_across as u32;
            let signed = (x[e.i as usize] - x[e.j as usize]).length() / e.rest_m - 1.0;
            worst_at = format!(
                "{:+.2} % on edge ({}, {})–({}, {}) {}{}",
                signed * 100.0,
                e.i / n,
                e.i % n,
                e.j / n,
                e.j % n,
                if e.j == e.i + 1 { "across" } else { "along" },
                if m.is_pinned(e.i as usize) || m.is_pinned(e.j as usize) {
                    ", at a ring"
                } else {
                    ""
                }
            );
        }
    }
    let s = built.params.solver;
    println!(
        "{preset} {}×{} {} substeps/s × {} iteration(s) + {} stretch sweep(s) + {} along / {} across / {} bending solve(s), tethers {}: worst edge strain {:.2} % (frame {worst_frame} of {frames}, {worst_at}), worst stretch {:.2} % (frame {}), worst shortening {:.2} % (frame {}), mean rms {:.3} %, stepping {step_s:.2} s",
        built.resolution.n_across,
        built.resolution.n_along,
        s.substeps_per_s,
        s.iterations,
        s.stretch_sweeps,
        s.along_solves,
        s.across_solves,
        s.bend_solves,
        if built.params.model.tethers.is_empty() {
            "off"
        } else {
            "on"
        },
        worst * 100.0,
        tension.0 * 100.0,
        tension.1,
        compression.0 * 100.0,
        compression.1,
        rms_sum / frames as f64 * 100.0
    );
}

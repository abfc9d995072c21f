//! Calibration of the bending constant: cylinder energy and the exact cantilever elastica.
//! `cargo run --release -p lacelab-cloth --example calibrate`
#![allow(clippy::print_stdout)]

use glam::DVec3;
use lacelab_cloth::{
    BENDING_SCALE, ClothModel, ClothParams, ClothState, Environment, Grid, Material, Preset, Scene,
    SolverSettings, energy, step,
};

fn cylinder_ratio(n_across: usize, n_along: usize, along: bool) -> f64 {
    cylinder_ratio_wl(n_across, n_along, 0.2, 0.2, along)
}

fn cylinder_ratio_wl(n_across: usize, n_along: usize, width: f64, length: f64, along: bool) -> f64 {
    let grid = Grid {
        n_across,
        n_along,
        width_m: width,
        length_m: length,
    };
    let b = 1e-5;
    let material = Material {
        bend_along_nm: b,
        bend_across_nm: b,
        shear_n_m: 10.0,
        areal_density_kg_m2: 0.1,
        tensile_n_m: 1e4,
    };
    let model = ClothModel::new(grid.clone(), material, &vec![false; grid.n_vertices()]);
    let r = 0.3;
    let positions: Vec<DVec3> = (0..grid.n_vertices())
        .map(|i| {
            let (u, v) = grid.material_uv(i);
            if along {
                let th = v / r;
                DVec3::new(u, r * th.sin(), r * (1.0 - th.cos()))
            } else {
                let th = u / r;
                DVec3::new(r * th.sin(), v, r * (1.0 - th.cos()))
            }
        })
        .collect();
    let state = ClothState::at_rest(positions, &model);
    let params = ClothParams {
        model,
        environment: Environment::default(),
        solver: SolverSettings {
            substeps_per_s: 1000.0,
            iterations: 1,
            stretch_sweeps: 0,
            along_solves: 0,
            across_solves: 0,
            bend_solves: 0,
            threads: 0,
        },
    };
    let e = energy(&state, &params).bend_j;
    // Interior area only: hinges exist on interior edges.
    let exact = 0.5 * b / (r * r) * width * length;
    e / exact
}

fn cantilever(l_over_c: f64, edge_per_c: f64, preset: Preset) -> (f64, usize, f64) {
    cantilever_x(l_over_c, edge_per_c, preset, "")
}

fn cantilever_x(l_over_c: f64, edge_per_c: f64, preset: Preset, extra: &str) -> (f64, usize, f64) {
    let length = 0.06;
    let segments_f = l_over_c / edge_per_c;
    let mut n_across = ((0.025 / (length / (segments_f + 1.0))).round() as usize + 1).max(2);
    // l = overhang = length − dv with dv = length/(n_along − 1), and dv ≈ edge_per_c · c.
    let segments = (l_over_c / edge_per_c).round() as usize;
    let mut n_along = segments + 2;
    if let Some(rest) = extra.strip_prefix("#res ") {
        let v: Vec<usize> = rest.split(',').map(|t| t.parse().expect("n")).collect();
        n_across = v[0];
        n_along = v[1];
    }
    let dv = length / (n_along - 1) as f64;
    let overhang = length - dv;
    let c = overhang / l_over_c;
    let w = 0.1;
    let b_nm = w * 9.80665 * c * c * c;
    let b_kes = b_nm / 9.80665e-5;
    let toml = format!(
        "[cloth]\nwidth_m = 0.025\nlength_m = {length}\nresolution = [{n_across}, {n_along}]\norientation = \"horizontal\"\n\
         [material]\nbend_rigidity_kes = {b_kes}\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
         [pin]\nrows = [0, 1]\n[sim]\nduration_s = 4.0\npreset = \"reference\"\ndamping_per_s = 15.0\n{extra}\n[air]\ndrag_coefficient = 0.0\n"
    );
    let scene = Scene::from_toml_str(&toml, "cantilever").expect("scene");
    let mut built = scene.build(preset).expect("build");
    let rate = built.params.solver.substeps_per_s;
    let frames = (scene.duration_s * 30.0) as usize;
    for _ in 0..frames {
        step(&mut built.state, &built.params, 1.0 / 30.0);
    }
    let g = &built.params.model.grid;
    let mid = |row: usize| -> DVec3 {
        (0..g.n_across)
            .map(|col| built.state.positions[g.index(row, col)])
            .sum::<DVec3>()
            / g.n_across as f64
    };
    let d = mid(g.n_along - 1) - mid(1);
    if extra.contains("debug") {
        for row in 0..g.n_along {
            let p: Vec<String> = (0..g.n_across)
                .map(|c| {
                    let x = built.state.positions[g.index(row, c)];
                    format!("({:.4},{:.4},{:.4})", x.x, x.y, x.z)
                })
                .collect();
            println!("row {row}: {}", p.join(" "));
        }
        println!("{:?}", lacelab_cloth::energy(&built.state, &built.params));
    }
    ((-d.y).atan2(d.x).to_degrees(), n_along, rate)
}

fn main() {
    println!("BENDING_SCALE = {BENDING_SCALE}");
    for n in [11, 21, 41] {
        println!(
            "cylinder n={n}: along {:.4} across {:.4}",
            cylinder_ratio(n, n, true),
            cylinder_ratio(n, n, false)
        );
    }
    for (na, nl) in [(3, 41), (5, 41), (11, 41), (41, 11), (21, 41)] {
        println!(
            "cylinder {na}x{nl} square-cells={}: along {:.4} across {:.4}",
            0.2 / (na - 1) as f64 == 0.2 / (nl - 1) as f64,
            cylinder_ratio_wl(na, nl, 0.2, 0.2, true),
            cylinder_ratio_wl(na, nl, 0.2, 0.2, false)
        );
    }
    for extra in [
        "",
        "substeps_per_s = 40000.0",
        "iterations = 10",
        "substeps_per_s = 40000.0\niterations = 10",
        "substeps_per_s = 40000.0\niterations = 50",
    ] {
        let (a, _, _) = cantilever_x(2.0, 0.4, Preset::Reference, extra);
        println!("convergence {extra:?}: {a:.3}");
    }
    for (na, nl) in [(3, 7), (3, 12), (3, 22), (3, 42), (2, 12), (5, 12), (9, 12)] {
        let (a, _, rate) = cantilever_x(0.5, 0.1, Preset::Reference, &format!("#res {na},{nl}"));
        println!(
            "linear {na}x{nl}: {a:.4} vs 0.895 ratio {:.4} ({rate}/s)",
            a / 0.895
        );
    }
    for lc in [0.5, 1.0] {
        let (a, _, _) = cantilever_x(lc, 0.1, Preset::Reference, "#debug");
        println!("small l/c={lc}: {a:.4}");
    }
    let exact = [(1.5, 22.176), (2.0, 41.487), (3.0, 66.959)];
    for f in [0.4, 0.2, 0.1] {
        for (lc, ex) in exact {
            let t = std::time::Instant::now();
            let (a, nl, rate) = cantilever(lc, f, Preset::Reference);
            println!(
                "e/c={f} n_along={nl} n_across={} substeps/s={rate} l/c={lc}: {a:.3}° exact {ex}° err {:+.3}° ({:.2}s)",
                ((0.025 / (0.06 / ((lc / f) + 1.0))).round() as usize + 1).max(2),
                a - ex,
                t.elapsed().as_secs_f64()
            );
        }
    }
}

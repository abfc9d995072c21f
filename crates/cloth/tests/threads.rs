//! Stepping on several threads: the same frames, bit for bit, whatever the thread count.

use glam::DVec3;
use lacelab_cloth::{
    ClothModel, ClothParams, ClothState, Environment, Grid, Material, Plane, SolverSettings, Wind,
    step,
};

/// A 32×40 sheet pinned along its top, with air, gusts, a wall behind and tethers: every part
/// of a substep runs, and the grid is big enough to go to the threads.
fn gusty_sheet(threads: u32) -> (ClothParams, ClothState) {
    let grid = Grid {
        n_across: 32,
        n_along: 40,
        width_m: 0.6,
        length_m: 0.8,
    };
    let material = Material {
        bend_along_nm: 2e-6,
        bend_across_nm: 1e-6,
        shear_n_m: 10.0,
        areal_density_kg_m2: 0.06,
        tensile_n_m: Material::DEFAULT_TENSILE_N_M,
    };
    let mut pinned = vec![false; grid.n_vertices()];
    for c in (0..grid.n_across).step_by(3) {
        pinned[c] = true;
    }
    let model = ClothModel::new(grid.clone(), material, &pinned).with_tethers();
    let positions = (0..grid.n_vertices())
        .map(|i| {
            let (u, v) = grid.material_uv(i);
            DVec3::new(u - 0.3, 1.2 - v, 0.01 * (9.0 * u).sin())
        })
        .collect();
    let state = ClothState::at_rest(positions, &model);
    let environment = Environment {
        drag_coefficient: 1.0,
        damping_per_s: 0.1,
        wind: Some(Wind::new(DVec3::Z, 2.0, 0.6, 1.0, None, 7)),
        colliders: vec![Plane {
            point: DVec3::new(0.0, 0.0, -0.01),
            normal: DVec3::Z,
        }],
        ..Environment::default()
    };
    let solver = SolverSettings {
        substeps_per_s: 600.0,
        iterations: 2,
        stretch_sweeps: 1,
        along_solves: 2,
        across_solves: 1,
        bend_solves: 1,
        threads,
    };
    (
        ClothParams {
            model,
            environment,
            solver,
        },
        state,
    )
}

fn bits(state: &ClothState) -> Vec<u64> {
    state
        .positions
        .iter()
        .chain(&state.velocities)
        .flat_map(|p| p.to_array())
        .map(f64::to_bits)
        .collect()
}

#[test]
fn one_two_and_four_threads_step_to_bitwise_the_same_state() {
    let run = |threads| {
        let (params, mut state) = gusty_sheet(threads);
        for _ in 0..6 {
            step(&mut state, &params, 1.0 / 60.0);
        }
        state
    };
    let one = run(1);
    let (_, start) = gusty_sheet(1);
    // It moved, and nothing blew up.
    assert_ne!(bits(&one), bits(&start));
    assert!(one.positions.iter().all(|p| p.is_finite()));
    for threads in [2, 4, 0] {
        let other = run(threads);
        assert!(
            bits(&other) == bits(&one),
            "{threads} threads differ from one"
        );
    }
}

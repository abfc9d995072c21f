//! The 64×64 sheet that the `step` bench and the `speedup` example step: pinned along its
//! top, in a gusty breeze, at 600 substeps/s with the presets' chain solves (2 along, 1
//! across).

use lacelab_cloth::{
    ClothModel, ClothParams, ClothState, Environment, Grid, Material, SolverSettings, Wind,
};

/// The sheet and its state at rest, stepped on `threads` threads.
pub fn sheet_64(threads: u32) -> (ClothParams, ClothState) {
    let grid = Grid {
        n_across: 64,
        n_along: 64,
        width_m: 1.0,
        length_m: 1.0,
    };
    let material = Material {
        bend_along_nm: 2e-6,
        bend_across_nm: 2e-6,
        shear_n_m: 20.0,
        areal_density_kg_m2: 0.08,
        tensile_n_m: Material::DEFAULT_TENSILE_N_M,
    };
    let mut pinned = vec![false; grid.n_vertices()];
    pinned[..grid.n_across].fill(true);
    let model = ClothModel::new(grid.clone(), material, &pinned);
    let positions = (0..grid.n_vertices())
        .map(|i| {
            let (u, v) = grid.material_uv(i);
            glam::DVec3::new(u - 0.5, 1.5 - v, 0.02 * (7.0 * u).sin())
        })
        .collect();
    let state = ClothState::at_rest(positions, &model);
    let environment = Environment {
        drag_coefficient: 1.0,
        wind: Some(Wind::new(glam::DVec3::Z, 1.5, 0.5, 2.0, None, 1)),
        ..Environment::default()
    };
    let solver = SolverSettings {
        substeps_per_s: 600.0,
        iterations: 1,
        stretch_sweeps: 0,
        along_solves: 2,
        across_solves: 1,
        bend_solves: 0,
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

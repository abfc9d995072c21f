//! The static mode: the equilibrium solve against exact mechanics (the cantilever elastica at
//! the coarsest and finest grids of the refinement study, the hanging sheet's closed-form
//! stretch), its settledness report checked independently, and the scene key's errors.
//! The full refinement table comes from `examples/refine.rs`.

use lacelab_cloth::validation::{cantilever_exact_deg, cantilever_static};
use lacelab_cloth::{
    Preset, Scene, SceneError, SimMode, StaticSettings, max_residual_force_n, solve_static,
};

/// Within 1° of the exact elastica (in fact within 0.2°) from the coarsest edge of the study
/// (0.4c) to the finest (0.02c), l/c = 2, and the error does not grow as the grid is refined:
/// each grid's error is at most the coarser one's, or below 0.005° — the exact angle is
/// tabulated to 0.001°, so smaller differences are not resolved. A 2 mm strip keeps the finest
/// grid cheap (the elastica is per unit width).
#[test]
fn static_cantilever_error_shrinks_under_refinement_and_stays_within_one_degree() {
    let exact = cantilever_exact_deg(2.0).expect("tabulated");
    let mut previous = f64::INFINITY;
    for edge in [0.4, 0.2, 0.1, 0.05, 0.02] {
        let r = cantilever_static(2.0, edge, 0.002);
        assert!(r.report.converged, "edge {edge}c: {:?}", r.report);
        let error = (r.chord_angle_deg - exact).abs();
        assert!(
            error < 0.2,
            "edge {edge}c: {:.3}° vs {exact}°",
            r.chord_angle_deg
        );
        assert!(
            error <= previous.max(0.005),
            "edge {edge}c: error {error:.4}° grew from {previous:.4}°"
        );
        previous = error;
    }
    // The finest grid is at the table's precision.
    assert!(previous < 0.005, "{previous}");
}

/// The other tabulated overhangs at the coarsest edge of the study (0.4c) and the reference
/// preset's (0.2c), and their solves settle.
#[test]
fn static_cantilever_matches_the_elastica_at_other_overhangs() {
    for l_over_c in [1.5, 3.0] {
        let exact = cantilever_exact_deg(l_over_c).expect("tabulated");
        for edge in [0.4, 0.2] {
            let r = cantilever_static(l_over_c, edge, 0.01);
            assert!(r.report.converged, "{:?}", r.report);
            assert!(
                (r.chord_angle_deg - exact).abs() < 0.25,
                "l/c = {l_over_c}, edge {edge}c: {:.3}° vs {exact}°",
                r.chord_angle_deg
            );
        }
    }
}

fn hanging_sheet(tensile_n_m: f64, mode: &str) -> String {
    format!(
        "[cloth]\nwidth_m = 0.3\nlength_m = 0.5\nresolution = [7, 21]\norientation = \"hanging\"\n\
         [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 1e-4\nareal_density_gsm = 100.0\n\
         tensile_stiffness_n_m = {tensile_n_m}\n[pin]\nrows = [0]\n[sim]\nmode = \"{mode}\"\n"
    )
}

/// A hanging sheet of soft tensile stiffness (Y = 20 N/m) and almost no shear stiffness (the
/// shear diagonals would share the load) stretches by ΔL = w·g·L²/(2Y) at its static
/// equilibrium (middle column; with lumped masses the discrete sum is exact, so within
/// 0.5 %), and the residual force of the result, computed apart from the solver, is
/// below the stated stop.
#[test]
fn static_hanging_sheet_stretch_matches_the_closed_form_and_its_residual_is_below_the_stop() {
    let scene = Scene::from_toml_str(&hanging_sheet(20.0, "static"), "sheet.toml").expect("valid");
    assert_eq!(scene.mode, SimMode::Static);
    let mut built = scene.build(Preset::Reference).expect("builds");
    let report = solve_static(&mut built.state, &built.params, &StaticSettings::default());
    assert!(report.converged, "{report:?}");
    let independent = max_residual_force_n(&built.state, &built.params);
    assert!(
        independent <= report.tolerance_n,
        "{independent} > {}",
        report.tolerance_n
    );
    assert!(
        built
            .state
            .velocities
            .iter()
            .all(|v| *v == glam::DVec3::ZERO)
    );
    let grid = &built.params.model.grid;
    let col = grid.n_across / 2;
    let x = &built.state.positions;
    let stretched: f64 = (0..grid.n_along - 1)
        .map(|r| (x[grid.index(r + 1, col)] - x[grid.index(r, col)]).length())
        .sum();
    let exact = 0.1 * 9.80665 * 0.5 * 0.5 / (2.0 * 20.0);
    assert!(
        ((stretched - 0.5) - exact).abs() < 0.005 * exact,
        "{:.6} m vs {exact:.6} m",
        stretched - 0.5
    );
    // The check can fail: the unsolved start is far from balanced.
    let start = scene.build(Preset::Reference).expect("builds");
    assert!(max_residual_force_n(&start.state, &start.params) > 1e3 * report.tolerance_n);
}

#[test]
fn unknown_mode_is_an_error_naming_file_line_and_key() {
    let toml = hanging_sheet(20.0, "quasistatic");
    match Scene::from_toml_str(&toml, "sheet.toml") {
        Err(err @ SceneError::Invalid { .. }) => {
            let SceneError::Invalid {
                file, line, field, ..
            } = &err
            else {
                unreachable!()
            };
            assert_eq!(
                (file.as_str(), *line, field.as_str()),
                ("sheet.toml", 14, "sim.mode")
            );
            assert!(err.to_string().contains("quasistatic"), "{err}");
        }
        other => panic!("expected an Invalid error, got {other:?}"),
    }
    let dynamic = Scene::from_toml_str(&hanging_sheet(20.0, "dynamic"), "s").expect("valid");
    assert_eq!(dynamic.mode, SimMode::Dynamic);
}

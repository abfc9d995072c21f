//! The work budget: a run is costed before it starts and refused, with its estimate, when the
//! estimate exceeds the budget.

use lacelab_cloth::{OverBudget, Preset, Scene, SimMode, WorkEstimate};

fn sheet(resolution: &str) -> Scene {
    let toml = format!(
        "[cloth]\nwidth_m = 1.0\nlength_m = 1.0\n{resolution}\norientation = \"hanging\"\n\
         [material]\nbend_rigidity_kes = 0.02\nshear_rigidity_kes = 0.3\nareal_density_gsm = 60.0\n\
         [pin]\nrows = [0]\n[sim]\nduration_s = 10.0\npreset = \"reference\"\ntethers = false\n"
    );
    Scene::from_toml_str(&toml, "sheet.toml").expect("valid")
}

#[test]
fn a_grid_too_fine_for_the_budget_is_refused_with_its_estimate_before_it_runs() {
    let fine = sheet("resolution = [400, 400]")
        .build(Preset::Reference)
        .expect("builds");
    let estimate = fine.work_estimate(SimMode::Dynamic, 10.0, 1.0 / 30.0);
    // 160 000 vertices at the reference preset's capped substep rate: days, not minutes.
    assert!(estimate.estimated_s > 3600.0, "{estimate:?}");
    match estimate.check(3600.0) {
        Err(err @ OverBudget { .. }) => {
            let text = err.to_string();
            assert!(text.contains("would take about"), "{text}");
            assert!(
                text.contains(&format!("{:.0} s", estimate.estimated_s)),
                "{text}"
            );
        }
        Ok(e) => panic!("accepted {e:?}"),
    }
    // Static mode of the same grid is costed by its factorisations and refused as well.
    let statics = fine.work_estimate(SimMode::Static, 10.0, 1.0 / 30.0);
    assert!(statics.check(60.0).is_err(), "{statics:?}");
}

#[test]
fn the_estimate_follows_the_work_and_a_small_run_is_accepted() {
    let small = sheet("resolution = [9, 9]")
        .build(Preset::Draft)
        .expect("builds");
    let one = small.work_estimate(SimMode::Dynamic, 1.0, 1.0 / 30.0);
    let two = small.work_estimate(SimMode::Dynamic, 2.0, 1.0 / 30.0);
    assert!((two.units / one.units - 2.0).abs() < 1e-12);
    let substeps = lacelab_cloth::n_substeps(&small.params, 1.0 / 30.0) as f64;
    assert_eq!(one.units, 81.0 * substeps * 30.0);
    assert!(one.check(1.0).is_ok());
    // Each solver knob adds its measured cost per vertex-substep: the draft preset has one
    // sweep, 2 chain solves along and 1 across.
    let per_unit = |e: lacelab_cloth::WorkEstimate| e.estimated_s / e.units;
    let draft = WorkEstimate::DYNAMIC_S_BASE + 3.0 * WorkEstimate::DYNAMIC_S_PER_CHAIN_SOLVE;
    assert!((per_unit(one) / draft - 1.0).abs() < 1e-12);
    let mut heavier = small;
    heavier.params.solver.iterations = 3;
    heavier.params.solver.bend_solves = 1;
    let more = heavier.work_estimate(SimMode::Dynamic, 1.0, 1.0 / 30.0);
    assert_eq!(more.units, one.units);
    let expected =
        draft + 2.0 * WorkEstimate::DYNAMIC_S_PER_SWEEP + WorkEstimate::DYNAMIC_S_PER_BEND_SOLVE;
    assert!((per_unit(more) / expected - 1.0).abs() < 1e-12);
}

/// The cantilever strip of the refinement study (B = 0.02 gf·cm²/cm, W = 60 g/m², 2 cm wide,
/// overhang 2c beyond two clamped rows) with `n_along` vertices along, at `preset`.
fn cantilever(n_along: usize, sim: &str, preset: Preset) -> lacelab_cloth::BuiltScene {
    let c = 0.014_9;
    let dv = 2.0 * c / (n_along - 2) as f64;
    let toml = format!(
        "[cloth]\nwidth_m = 0.02\nlength_m = {}\nresolution = [5, {n_along}]\n\
         orientation = \"horizontal\"\n[material]\nbend_rigidity_kes = 0.02\n\
         shear_rigidity_kes = 0.3\nareal_density_gsm = 60.0\n[pin]\nrows = [0, 1]\n\
         [sim]\npreset = \"{preset}\"\n{sim}\n[air]\ndrag_coefficient = 0.0\n",
        2.0 * c + dv
    );
    Scene::from_toml_str(&toml, "cantilever.toml")
        .expect("valid")
        .build(preset)
        .expect("builds")
}

/// Where the substep cap leaves the bending unresolved, the scene solves the bending directly
/// by default even at a preset that sweeps it; a scene that asks for the sweep there
/// (`bend_solves = 0`) is flagged. The reference preset solves the bending directly at any
/// grid.
#[test]
fn a_grid_whose_bending_the_substep_cap_cannot_resolve_is_flagged() {
    let dt = 1.0 / 30.0;
    // 11 vertices along: the standard preset's substeps resolve the bending (aim h·ω ≤ 0.5).
    let coarse = cantilever(11, "", Preset::Standard);
    assert_eq!(coarse.unresolved_bending(dt), None);
    assert!(coarse.bending_h_omega(dt) <= 0.501);
    assert_eq!(coarse.params.solver.bend_solves, 0);
    // 41 along: capped at 5000 substeps/s; ω grows as 1/edge², so h·ω is well above the aim.
    let fine = cantilever(41, "", Preset::Standard);
    assert_eq!(fine.params.solver.bend_solves, 1);
    assert_eq!(fine.unresolved_bending(dt), None);
    let swept = cantilever(41, "bend_solves = 0", Preset::Standard);
    let h_omega = swept.unresolved_bending(dt).expect("flagged");
    assert!(h_omega > 1.0, "{h_omega}");
    assert!(swept.params.solver.substeps_per_s >= 4_999.0);
    // The reference preset: direct bending solves where its substeps resolve the bending too.
    let reference = cantilever(21, "", Preset::Reference);
    assert!(reference.bending_h_omega(dt) <= 0.101);
    assert_eq!(reference.params.solver.bend_solves, 1);
    let swept = cantilever(61, "bend_solves = 0", Preset::Reference);
    let h_omega = swept.unresolved_bending(dt).expect("flagged");
    assert!((0.4..1.5).contains(&h_omega), "{h_omega}");
}

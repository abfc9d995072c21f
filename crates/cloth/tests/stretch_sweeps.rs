//! Extra stretch-only sweeps and the direct chain solves: both converge the stretch further
//! within each substep, the chain solves by orders of magnitude.

use lacelab_cloth::{Preset, Scene, step, stretch_residual};

fn strain_after_settling(stretch_sweeps: u32, chain_solves: u32) -> (f64, f64) {
    let toml = format!(
        "[cloth]\nwidth_m = 0.3\nlength_m = 0.5\nresolution = [7, 21]\norientation = \"hanging\"\n\
         [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
         [pin]\nrows = [0]\n[sim]\ndamping_per_s = 10.0\ntethers = false\nstretch_sweeps = {stretch_sweeps}\n\
         along_solves = {chain_solves}\nacross_solves = {chain_solves}\n\
         [air]\ndrag_coefficient = 0.0\n"
    );
    let mut built = Scene::from_toml_str(&toml, "sheet")
        .expect("valid")
        .build(Preset::Draft)
        .expect("builds");
    assert_eq!(built.params.solver.stretch_sweeps, stretch_sweeps);
    for _ in 0..30 {
        step(&mut built.state, &built.params, 1.0 / 30.0);
    }
    let r = stretch_residual(&built.state, &built.params.model);
    (r.rms_strain, r.max_tension)
}

/// A near-inextensible hanging sheet at the draft preset (one sweep per substep leaves it
/// percent-stretched): two extra stretch sweeps cut its rms edge strain by more than a third.
#[test]
fn extra_stretch_sweeps_reduce_the_stretch_residual_of_a_hanging_sheet() {
    let (none, _) = strain_after_settling(0, 0);
    let (two, _) = strain_after_settling(2, 0);
    assert!(two < 0.67 * none, "{two} vs {none}");
}

/// The same sheet with one direct solve per column and per row each substep: the rms strain
/// falls from percent (measured 5.4 %, worst edge 17.7 %) to below 0.05 % (0.002 %), and no
/// edge is stretched by more than 0.2 % (0.005 %).
#[test]
fn chain_solves_hold_a_hanging_sheet_at_its_length() {
    let (sweep, sweep_max) = strain_after_settling(0, 0);
    let (chains, chains_max) = strain_after_settling(0, 1);
    assert!(
        sweep > 0.01 && sweep_max > 0.05,
        "the sweep alone leaves percent: rms {sweep}, max {sweep_max}"
    );
    assert!(chains < 5e-4, "{chains}");
    assert!(chains_max < 2e-3, "{chains_max}");
}

/// An out-of-range number of chain solves is an error naming the file, line and key; the
/// tethers default follows the along solves (on only without them), and an explicit
/// `tethers` wins.
#[test]
fn chain_solve_keys_are_checked_and_set_the_tethers_default() {
    let sheet = |sim: &str| {
        format!(
            "[cloth]\nwidth_m = 0.3\nlength_m = 0.5\nresolution = [7, 21]\norientation = \"hanging\"\n\
             [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
             [pin]\nrows = [0]\n[sim]\n{sim}\n"
        )
    };
    for key in ["along_solves", "across_solves"] {
        match Scene::from_toml_str(&sheet(&format!("{key} = 101")), "sheet.toml") {
            Err(err @ lacelab_cloth::SceneError::Invalid { .. }) => {
                let text = err.to_string();
                assert!(text.starts_with("sheet.toml:13:"), "{text}");
                assert!(text.contains(&format!("sim.{key}")), "{text}");
            }
            other => panic!("expected an Invalid error for {key}, got {other:?}"),
        }
    }
    let tethers = |sim: &str| {
        let built = Scene::from_toml_str(&sheet(sim), "sheet.toml")
            .expect("valid")
            .build(Preset::Draft)
            .expect("builds");
        !built.params.model.tethers.is_empty()
    };
    assert!(!tethers(""));
    assert!(tethers("along_solves = 0"));
    assert!(tethers("tethers = true"));
    assert!(!tethers("along_solves = 0\ntethers = false"));
}

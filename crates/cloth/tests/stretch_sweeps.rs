//! Extra stretch-only sweeps: they converge the stretch further within each substep.

use lacelab_cloth::{Preset, Scene, step, stretch_residual};

fn rms_strain_after_settling(stretch_sweeps: u32) -> f64 {
    let toml = format!(
        "[cloth]\nwidth_m = 0.3\nlength_m = 0.5\nresolution = [7, 21]\norientation = \"hanging\"\n\
         [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
         [pin]\nrows = [0]\n[sim]\ndamping_per_s = 10.0\ntethers = false\nstretch_sweeps = {stretch_sweeps}\n\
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
    stretch_residual(&built.state, &built.params.model).rms_strain
}

/// A near-inextensible hanging sheet at the draft preset (one sweep per substep leaves it
/// percent-stretched): two extra stretch sweeps cut its rms edge strain by more than a third.
#[test]
fn extra_stretch_sweeps_reduce_the_stretch_residual_of_a_hanging_sheet() {
    let none = rms_strain_after_settling(0);
    let two = rms_strain_after_settling(2);
    assert!(two < 0.67 * none, "{two} vs {none}");
}

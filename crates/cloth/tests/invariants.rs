//! Invariants and extremes: pins hold, zero dt is the identity, no energy from nowhere, same
//! seed ⇒ same bits, and no NaN or explosion over the KES and timing ranges.

use lacelab_cloth::{Preset, Scene, SceneError, energy, step, stretch_residual};
use proptest::prelude::*;

fn curtain_toml(resolution: &str, wind: f64, seed: u64) -> String {
    format!(
        "[cloth]\nwidth_m = 0.8\nlength_m = 0.6\n{resolution}\norientation = \"hanging\"\ntop_m = 0.8\n\
         [material]\nbend_rigidity_kes = 0.02\nshear_rigidity_kes = 0.3\nareal_density_gsm = 60.0\n\
         [rod]\nrings = 5\nfullness = 2.0\n[sim]\nseed = {seed}\n\
         [wind]\nspeed_m_s = {wind}\ngust_fraction = 0.6\ngust_period_s = 1.0\n\
         [collide]\nwall_z_m = -0.08\nfloor_y_m = 0.0\n"
    )
}

fn small_curtain(wind: f64, seed: u64) -> lacelab_cloth::BuiltScene {
    let toml = curtain_toml("resolution = [17, 13]", wind, seed);
    Scene::from_toml_str(&toml, "small-curtain")
        .expect("valid")
        .build(Preset::Draft)
        .expect("builds")
}

#[test]
fn pinned_vertices_do_not_move() {
    let mut built = small_curtain(3.0, 1);
    let before = built.state.positions.clone();
    for _ in 0..30 {
        step(&mut built.state, &built.params, 1.0 / 30.0);
    }
    let model = &built.params.model;
    let n_pinned = (0..before.len()).filter(|&i| model.is_pinned(i)).count();
    assert_eq!(n_pinned, 5, "one vertex per ring");
    for i in (0..before.len()).filter(|&i| model.is_pinned(i)) {
        assert_eq!(built.state.positions[i], before[i]);
    }
    // And the rest did move (the test can fail).
    assert!(
        built
            .state
            .positions
            .iter()
            .zip(&before)
            .any(|(a, b)| (*a - *b).length() > 1e-3)
    );
}

#[test]
fn zero_dt_step_is_the_identity() {
    let mut built = small_curtain(2.0, 1);
    for _ in 0..3 {
        step(&mut built.state, &built.params, 1.0 / 30.0);
    }
    let before = built.state.clone();
    step(&mut built.state, &built.params, 0.0);
    assert_eq!(built.state, before);
}

#[test]
fn same_seed_gives_bitwise_identical_frames_and_another_seed_differs() {
    let run = |seed: u64| {
        let mut built = small_curtain(3.0, seed);
        let mut frames = Vec::new();
        for _ in 0..20 {
            step(&mut built.state, &built.params, 1.0 / 30.0);
            frames.push(
                built
                    .state
                    .positions
                    .iter()
                    .flat_map(|p| p.to_array())
                    .map(f64::to_bits)
                    .collect::<Vec<_>>(),
            );
        }
        frames
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

/// Without wind or damping, energy (kinetic + gravity + elastic) does not grow: a flat sheet
/// pinned along one edge falls and swings; allowed growth 1e-6 of m·g·L per frame. The
/// tensile stiffness is lowered to 100 N/m (and tethers off) so that the substep resolves the
/// stretch springs: for a near-rigid constraint ½·C²/α measures the solver residual, not an
/// energy.
#[test]
fn energy_does_not_grow_without_forcing() {
    let toml = "[cloth]\nwidth_m = 0.4\nlength_m = 0.5\nresolution = [9, 11]\norientation = \"horizontal\"\n\
        [material]\nbend_rigidity_kes = 0.1\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
        tensile_stiffness_n_m = 100.0\n[pin]\nrows = [0]\n[sim]\ndamping_per_s = 0.0\nsubsteps_per_s = 2000.0\ntethers = false\n\
        [air]\ndrag_coefficient = 0.0\n";
    let mut built = Scene::from_toml_str(toml, "sheet")
        .expect("valid")
        .build(Preset::Standard)
        .expect("builds");
    let scale = 0.4 * 0.5 * 0.1 * 9.80665 * 0.5;
    let start = energy(&built.state, &built.params);
    let mut previous = start.total_j();
    let mut peak_kinetic: f64 = 0.0;
    for _ in 0..60 {
        step(&mut built.state, &built.params, 1.0 / 60.0);
        let now = energy(&built.state, &built.params);
        let e = now.total_j();
        assert!(
            e <= previous + 1e-6 * scale,
            "energy grew from {previous} to {e}"
        );
        previous = e;
        peak_kinetic = peak_kinetic.max(now.kinetic_j);
    }
    // Not vacuous: the sheet really fell and swung (gravity energy turned into motion), and
    // most of the energy is still there after a second — an over-damped creep or a solver
    // that bleeds energy would also "not grow".
    let fallen = start.gravity_j - energy(&built.state, &built.params).gravity_j;
    assert!(
        fallen > 0.3 * scale,
        "fell only {fallen} J (scale {scale} J)"
    );
    assert!(peak_kinetic > 0.3 * scale, "peak kinetic {peak_kinetic} J");
    let lost = start.total_j() - previous;
    assert!(
        lost < 0.5 * peak_kinetic,
        "lost {lost} J of a peak kinetic {peak_kinetic} J"
    );
}

#[test]
fn scene_errors_name_file_line_and_field() {
    let toml = "[cloth]\nwidth_m = 0.025\nlength_m = -0.06\nresolution = [5, 61]\norientation = \"horizontal\"\n\
        [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n";
    match Scene::from_toml_str(toml, "strip.toml") {
        Err(SceneError::Invalid {
            file, line, field, ..
        }) => {
            assert_eq!(
                (file.as_str(), line, field.as_str()),
                ("strip.toml", 3, "cloth.length_m")
            );
        }
        other => panic!("expected an Invalid error, got {other:?}"),
    }
    let unknown = toml.replace("length_m = -0.06", "length_m = 0.06\nlenght_m = 1.0");
    match Scene::from_toml_str(&unknown, "strip.toml") {
        Err(err @ SceneError::Syntax { line: 4, .. }) => {
            assert!(err.to_string().contains("lenght_m"))
        }
        other => panic!("expected a Syntax error on line 4, got {other:?}"),
    }
    let bad_preset = format!(
        "{}[sim]\npreset = \"fast\"\n",
        toml.replace("-0.06", "0.06")
    );
    match Scene::from_toml_str(&bad_preset, "strip.toml") {
        Err(SceneError::Invalid {
            line: 11, field, ..
        }) => assert_eq!(field, "sim.preset"),
        other => panic!("expected sim.preset on line 11, got {other:?}"),
    }
}

#[test]
fn bundled_scenes_parse_and_build_at_every_preset() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../experiments/lace-curtain/scenes");
    for name in ["curtain.toml", "cantilever-strip.toml"] {
        let scene = Scene::load(&dir.join(name)).expect("bundled scene parses");
        for preset in Preset::ALL {
            let built = scene.build(preset).expect("builds");
            assert!(built.state.positions.iter().all(|p| p.is_finite()));
        }
    }
    let curtain = Scene::load(&dir.join("curtain.toml")).expect("parses");
    let built = curtain.build(Preset::Standard).expect("builds");
    let rings = (0..built.state.positions.len())
        .filter(|&i| built.params.model.is_pinned(i))
        .count();
    assert_eq!(rings, 13);
}

/// One run of the extremes scene at the draft preset (fewest substeps): no NaN, the cloth
/// stays within 2 m of where it hangs, and no edge is stretched or shortened by more than
/// 10 %. With the direct chain solves the worst corner below (B 1e-3, G 10, W 10 g/m²,
/// 24 frames/s, wind 5 m/s) ends at 1.6 % (a shortened edge; the worst stretch 0.9 %), the
/// next (the same with G = 0.05) at 0.45 %; one Gauss–Seidel sweep alone left 21.6 % and
/// 16.9 %. `Err` names the violated bound.
fn run_extreme(b: f64, g: f64, w: f64, fps: f64, wind: f64, seed: u64) -> Result<(), String> {
    let toml = format!(
        "[cloth]\nwidth_m = 0.3\nlength_m = 0.4\nresolution = [7, 9]\norientation = \"hanging\"\ntop_m = 1.0\n\
         [material]\nbend_rigidity_kes = {b}\nshear_rigidity_kes = {g}\nareal_density_gsm = {w}\n\
         [pin]\nrows = [0]\n[sim]\nseed = {seed}\n[wind]\nspeed_m_s = {wind}\ngust_fraction = 1.0\ngust_period_s = 0.5\n"
    );
    let mut built = Scene::from_toml_str(&toml, "extreme")
        .map_err(|e| e.to_string())?
        .build(Preset::Draft)
        .map_err(|e| e.to_string())?;
    let frames = (0.5 * fps).ceil() as usize;
    for _ in 0..frames {
        step(&mut built.state, &built.params, 1.0 / fps);
    }
    let x = &built.state.positions;
    if !x.iter().all(|p| p.is_finite()) || !built.state.velocities.iter().all(|v| v.is_finite()) {
        return Err("non-finite state".into());
    }
    if !x
        .iter()
        .all(|p| p.x.abs() < 2.0 && (p.y - 0.8).abs() < 2.0 && p.z.abs() < 2.0)
    {
        return Err("left the 2 m box".into());
    }
    let residual = stretch_residual(&built.state, &built.params.model);
    if residual.max_strain >= 0.1 {
        return Err(format!("max strain {}", residual.max_strain));
    }
    Ok(())
}

/// The corners of the box the sweep below draws from (a uniform draw never hits them): B 1e-3
/// and 10 gf·cm²/cm, G 0.05 and 10 gf/(cm·deg), W 10 and 500 g/m², 24 and 1000 frames/s, wind
/// 0 and 5 m/s — all 32 combinations.
#[test]
fn corners_of_the_kes_and_timing_ranges_give_no_nan_and_bounded_stretch() {
    for corner in 0..32u32 {
        let pick = |bit: u32, lo: f64, hi: f64| if corner & (1 << bit) == 0 { lo } else { hi };
        let (b, g, w) = (
            pick(0, 1e-3, 10.0),
            pick(1, 0.05, 10.0),
            pick(2, 10.0, 500.0),
        );
        let (fps, wind) = (pick(3, 24.0, 1000.0), pick(4, 0.0, 5.0));
        if let Err(why) = run_extreme(b, g, w, fps, wind, u64::from(corner)) {
            panic!("B {b}, G {g}, W {w}, {fps} fps, wind {wind}: {why}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// Inside the box: B 1e-3…10 gf·cm²/cm, G 0.05…10 gf/(cm·deg), W 10…500 g/m², frame dt
    /// 1/24…1/1000 s, wind 0…5 m/s (log-uniform in B and G).
    #[test]
    fn extremes_give_no_nan_no_explosion_and_bounded_stretch(
        log_b in (1e-3f64).ln()..=(10.0f64).ln(),
        log_g in (0.05f64).ln()..=(10.0f64).ln(),
        w in 10.0f64..=500.0,
        fps in 24.0f64..=1000.0,
        wind in 0.0f64..=5.0,
        seed in 0u64..1000,
    ) {
        let result = run_extreme(log_b.exp(), log_g.exp(), w, fps, wind, seed);
        prop_assert!(result.is_ok(), "{:?}", result);
    }
}

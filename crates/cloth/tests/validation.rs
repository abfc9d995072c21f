//! Validation against exact mechanics (values and sources: docs/reference-values.md, "Cloth
//! mechanics").
//! Tolerances are stated per test; figures per preset come from `examples/report.rs`.

use lacelab_cloth::Preset;
use lacelab_cloth::validation::{
    BESSEL_J0_ZEROS, CANTILEVER_EXACT_DEG, bessel_j0, cantilever_chord_angle_deg, chain_swing,
    hanging_stretch_m,
};

fn exact_angle(l_over_c: f64) -> f64 {
    CANTILEVER_EXACT_DEG
        .iter()
        .find(|(lc, _)| *lc == l_over_c)
        .expect("tabulated")
        .1
}

/// The reference preset's cantilever at l/c = 1.5, 2, 3: (l/c, chord angle, vertices along),
/// computed once for the two tests that need it.
fn reference_cantilevers() -> &'static [(f64, f64, usize)] {
    static RUNS: std::sync::OnceLock<Vec<(f64, f64, usize)>> = std::sync::OnceLock::new();
    RUNS.get_or_init(|| {
        [1.5, 2.0, 3.0]
            .into_iter()
            .map(|l_over_c| {
                let (angle, n_along) = cantilever_chord_angle_deg(l_over_c, Preset::Reference);
                (l_over_c, angle, n_along)
            })
            .collect()
    })
}

/// Reference preset: chord angle within 1° of the exact elastica for l/c = 1.5, 2, 3. The
/// preset chooses edges of 0.2·c (10–17 vertices along), which keeps the test fast; the
/// calibration example shows the error halving at 0.1·c (0.15–0.19°).
#[test]
fn cantilever_matches_exact_elastica_within_one_degree_at_reference() {
    for &(l_over_c, angle, n_along) in reference_cantilevers() {
        let exact = exact_angle(l_over_c);
        assert!(
            (angle - exact).abs() < 1.0,
            "l/c = {l_over_c}: {angle:.3}° vs exact {exact}° ({n_along} vertices along)"
        );
    }
}

/// Coarser presets are measured, not hidden: at each of l/c = 1.5, 2, 3 the cantilever error
/// grows from reference to standard to draft (edges of 0.2·c, 0.5·c and 1·c), and stays within
/// 3° at standard and 15° at draft.
#[test]
fn cantilever_error_grows_as_presets_coarsen() {
    for &(l_over_c, reference_angle, _) in reference_cantilevers() {
        let exact = exact_angle(l_over_c);
        let error = |preset| (cantilever_chord_angle_deg(l_over_c, preset).0 - exact).abs();
        let reference = (reference_angle - exact).abs();
        let (standard, draft) = (error(Preset::Standard), error(Preset::Draft));
        assert!(
            reference < standard && standard < draft,
            "l/c = {l_over_c}: |error| reference {reference:.3}°, standard {standard:.3}°, \
             draft {draft:.3}°"
        );
        assert!(standard < 3.0, "l/c = {l_over_c}: standard {standard:.3}°");
        assert!(draft < 15.0, "l/c = {l_over_c}: draft {draft:.3}°");
    }
}

/// Hanging sheet with a soft tensile stiffness (Y = 20 N/m, so the elastic stretch of 6.1 mm
/// dwarfs the solver's) and no shear stiffness to share the load: within 1 % of
/// ΔL = w·g·L²/(2Y) at the reference preset and within 5 % at every preset (measured −0.4 %,
/// −2.1 %, −4.1 %: the small-step error, proportional to the substep).
#[test]
fn hanging_sheet_stretch_matches_closed_form_at_every_preset() {
    for preset in Preset::ALL {
        let (measured, exact) = hanging_stretch_m(20.0, false, preset);
        let tolerance = if preset == Preset::Reference {
            0.01
        } else {
            0.05
        };
        assert!(
            (measured - exact).abs() < tolerance * exact,
            "{preset}: {measured:.6} m vs {exact:.6} m"
        );
    }
}

/// Near-inextensible default (Y = 1e4 N/m, exact stretch 0.012 mm on 0.5 m): the direct
/// solves along the columns hold the length to within 2 µm at every preset, with or without
/// the long-range attachments (one Gauss–Seidel sweep alone left +29 mm at the draft preset).
#[test]
fn near_inextensible_sheet_stretch_residual_is_small_at_every_preset() {
    for preset in Preset::ALL {
        for tethers in [false, true] {
            let (measured, exact) = hanging_stretch_m(1.0e4, tethers, preset);
            assert!(
                (measured - exact).abs() < 2e-6,
                "{preset}, tethers {tethers}: {measured:.9} m vs {exact:.9} m"
            );
        }
    }
}

#[test]
fn bessel_zeros_are_zeros() {
    for z in BESSEL_J0_ZEROS {
        assert!(bessel_j0(z).abs() < 1e-12);
    }
    assert!((bessel_j0(1.0) - 0.765_197_686_557_966_6).abs() < 1e-14);
}

/// The bending-free hanging strip (1 m, 41 vertices) at `preset`: the first swing frequency
/// within 0.5 % of its exact value and f₂/f₁ within 1 % of 2.295. Returns both swings.
fn assert_chain_frequencies(
    preset: Preset,
) -> (
    lacelab_cloth::validation::ChainSwing,
    lacelab_cloth::validation::ChainSwing,
) {
    let first = chain_swing(1, 41, preset);
    let second = chain_swing(2, 41, preset);
    assert!(
        (first.frequency_hz - first.exact_hz).abs() < 0.005 * first.exact_hz,
        "{preset}: f1 {:.5} Hz vs {:.5}",
        first.frequency_hz,
        first.exact_hz
    );
    let ratio = second.frequency_hz / first.frequency_hz;
    assert!(
        (ratio - 2.2954).abs() < 0.01 * 2.2954,
        "{preset}: f2/f1 = {ratio:.4}"
    );
    (first, second)
}

/// Bending-free hanging strip, 1 m, 41 vertices: the first swing frequency within 0.5 % of
/// f₁ = 0.5993 Hz and f₂/f₁ within 1 % of 2.295 at the reference preset; its numerical
/// damping (log decrement) below 0.02 per period.
#[test]
fn hanging_chain_swings_at_chain_frequencies_at_reference() {
    let (first, second) = assert_chain_frequencies(Preset::Reference);
    assert!((first.exact_hz - 0.5993).abs() < 1e-4);
    assert!(
        first.log_decrement >= -1e-3 && first.log_decrement < 0.02,
        "{first:?}"
    );
    assert!(second.log_decrement < 0.05, "{second:?}");
}

/// The chain's frequencies no longer depend on the preset: with the direct solves along the
/// columns even the draft and standard presets (240 and 480 substeps/s) swing within 0.5 % of
/// f₁ and 1 % of f₂/f₁ (a sweep alone gave 0.565 Hz and 1.54 at draft: too soft).
#[test]
fn hanging_chain_frequencies_hold_at_the_coarse_presets() {
    for preset in [Preset::Draft, Preset::Standard] {
        assert_chain_frequencies(preset);
    }
}

/// Dynamic refinement at the reference preset (2 mm strip, l/c = 2, 1 s under heavy damping):
/// within 0.2° from the study's coarsest edge (0.4c) to 0.05c, where the substep cap (100 000/s)
/// binds, and no finer grid is off by more than 0.01° beyond the coarser one (measured −0.159°,
/// −0.014°, +0.019°, +0.020°; a dynamic run settles 0.02–0.03° from the static solve's angle).
/// The preset solves the bending directly at every grid; the sweep alone drooped like a chain
/// at 0.033c (+4°).
#[test]
fn dynamic_cantilever_error_shrinks_under_refinement_where_the_substep_cap_binds() {
    use lacelab_cloth::validation::cantilever_dynamic;
    let exact = exact_angle(2.0);
    let mut previous = f64::INFINITY;
    for edge in [0.4, 0.2, 0.1, 0.05] {
        let (angle, solver) = cantilever_dynamic(2.0, edge, 0.002, 1.0);
        assert_eq!(solver.bend_solves, 1, "edge {edge}c");
        if edge == 0.05 {
            assert!(solver.substeps_per_s >= 99_999.0);
        }
        let error = (angle - exact).abs();
        assert!(error < 0.2, "edge {edge}c: {angle:.3}° vs {exact}°");
        assert!(
            error <= previous + 0.01,
            "edge {edge}c: error {error:.4}° grew from {previous:.4}°"
        );
        previous = error;
    }
    assert!(previous < 0.05, "0.05c: error {previous:.4}°");
}

//! The optics stages at the edges of the declared ranges (g → ±1, τ → 0 and large, incidence to
//! 89.9°): the model, its LUT and the fit give finite numbers, and the LUT and the fit keep
//! their accuracy. The cloth stage has its own extremes sweep (crates/cloth/tests/invariants.rs).

use lacelab_btdf::{
    BtdfLut, DirectionSet, FitOptions, Side, SynthOptions, WovenBtdfParams, WovenModel,
    direction_from_angles, fit_btdf, measure_lut_error, synth_measurement,
};
use proptest::prelude::*;

fn model(g_diff: f64, g_spec: f64, tau: f64, rho: f64) -> WovenModel {
    WovenModel::baseline(WovenBtdfParams {
        gap_transmittance: 0.04,
        k_d: 0.3,
        k_s: 0.6,
        tau,
        rho,
        g_diff,
        g_spec,
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, .. ProptestConfig::default() })]

    #[test]
    fn optics_at_the_extremes_stay_finite_and_accurate(
        g_diff in -0.999f64..0.999,
        g_spec in prop_oneof![-0.999f64..-0.9, 0.9f64..0.999],
        log_tau in (1e-4f64).ln()..(20.0f64).ln(),
        rho in 0.05f64..1.0,
        seed in 0u64..1000,
    ) {
        let m = model(g_diff, g_spec, log_tau.exp(), rho);
        prop_assert!(m.validate().is_ok());
        // The model at grazing incidence, out to 89.9° on both sides.
        for theta_i in [0.0, 60.0, 85.0, 89.0, 89.9] {
            let wi = direction_from_angles(theta_i, 0.0, Side::Front);
            for theta_o in [0.0, 30.0, 80.0, 89.9] {
                for phi_o in [0.0, 90.0, 180.0] {
                    let wo = direction_from_angles(theta_o, phi_o, Side::Back);
                    let f = m.eval(wi, wo);
                    prop_assert!(f.is_finite() && f >= 0.0, "f({theta_i}°, {theta_o}°, {phi_o}°) = {f}");
                }
            }
        }
        // LUT: finite everywhere it is compared, and within its table accuracy.
        let lut = BtdfLut::bake(&m, 128).expect("bake");
        let acc = measure_lut_error(&m, &lut, DirectionSet::CurtainScene, 4000, seed);
        prop_assert!(acc.mean_relative_error.is_finite() && acc.max_relative_error.is_finite());
        prop_assert!(acc.mean_relative_error < 0.02, "{acc:?}");
        // Fit of noise-free data on a grid reaching 89.9° incidence: the fitted model reproduces
        // the data (relative RMS) and every fitted number is finite.
        let options = SynthOptions {
            theta_i_deg: vec![0.0, 30.0, 60.0, 80.0, 89.9],
            theta_o_deg: (0..10).map(|k| 9.0 * f64::from(k)).collect(),
            phi_o_deg: (0..8).map(|k| 45.0 * f64::from(k)).collect(),
            relative_noise: 0.0,
            seed,
        };
        let samples = synth_measurement(&m, &options);
        prop_assert!(samples.iter().all(|s| s.value.is_finite()));
        let fit = fit_btdf(&samples, &FitOptions::default()).expect("fit");
        prop_assert!(fit.rmse_rel.is_finite() && fit.rmse_abs.is_finite() && fit.bic.is_finite());
        prop_assert!(fit.fitted.iter().all(|v| v.value.is_finite()), "{:?}", fit.fitted);
        prop_assert!(fit.rmse_rel < 0.02, "rmse_rel {} for {:?}", fit.rmse_rel, m);
    }
}

/// Noise-free data on the coarse grid above (up to 89.9° incidence) from two truths that the
/// global search once missed: the fit must reproduce them.
/// - A backward lobe (g = −0.93) sharp enough that its basin's grid RSS is 2.3× the best
///   basin's, while LM from it reaches the exact optimum.
/// - Two near-delta lobes (g = ±0.999): the best basin's LM reaches RSS 5·10⁻¹⁵ only when its
///   evaluation budget runs out, and must still beat a run that converges in a worse basin.
#[test]
fn the_search_keeps_the_best_basin_when_the_grid_or_the_budget_hides_it() {
    let truths = [
        WovenBtdfParams {
            gap_transmittance: 0.07188101047156784,
            k_d: 0.9920702643400656,
            k_s: 0.09607851203771424,
            tau: 0.06653149038543738,
            rho: 0.22609523194612038,
            g_diff: 0.8010264480146257,
            g_spec: -0.9315244834671323,
        },
        WovenBtdfParams {
            gap_transmittance: 0.0,
            k_d: 0.4,
            k_s: 0.5,
            tau: 1e-4,
            rho: 0.8,
            g_diff: 0.999,
            g_spec: -0.999,
        },
    ];
    for (k, p) in truths.into_iter().enumerate() {
        let truth = WovenModel::baseline(p);
        let samples = synth_measurement(
            &truth,
            &SynthOptions {
                theta_i_deg: vec![0.0, 30.0, 60.0, 80.0, 89.9],
                theta_o_deg: (0..10).map(|k| 9.0 * f64::from(k)).collect(),
                phi_o_deg: (0..8).map(|k| 45.0 * f64::from(k)).collect(),
                relative_noise: 0.0,
                seed: 4,
            },
        );
        let fit = fit_btdf(&samples, &FitOptions::default()).expect("fit");
        assert!(
            fit.rmse_rel < 1e-2,
            "truth {k}: relative RMSE {}",
            fit.rmse_rel
        );
    }
}

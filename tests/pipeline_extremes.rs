//! The whole pipeline at the edges of the declared ranges, one drawn fabric and scene per case:
//! fit → LUT → a short cloth simulation → an accurate-path render of its last frame with the
//! fitted optics → the analysis of simulated observers whose latent impressions come from those
//! stages. Ranges: g → ±1, τ 1e-4…20, gap light up to π·I_D = 0.5, incidence to 89.9°, B over
//! four decades (1e-3…10 gf·cm²/cm), G over three (0.05…50 gf/(cm·deg)), W 10–500 g/m², wind
//! 0–5 m/s, observer noise from 1e-6 (every judgement the same) to 5 scale units.
//!
//! Every number each stage hands on is finite, and each stage keeps its stated accuracy: the fit
//! reproduces noise-free data to 2 % RMS in its own residual (relative down to 10⁻³ of the
//! brightest sample, absolute below), the LUT the fitted model to 2 % (mean
//! relative error over the curtain's directions), the cloth stays within 2 m of where it hangs
//! and stretches no edge by 50 % (the blow-up bound of crates/cloth/tests/invariants.rs), the
//! render is finite and non-negative in every pixel, and the analysis gives a finite scale value
//! for every stimulus and, where F is defined, a finite F and p in [0, 1].

use lacelab_analysis::{AnalysisOptions, Method, Scale, SimulationSpec, analyse, simulate};
use lacelab_btdf::{
    BrdfParams, BtdfLut, DirectionSet, FitOptions, MicrofacetDistribution, SynthOptions,
    WovenBtdfParams, WovenModel, fit_btdf, measure_lut_error, optical_summary, synth_measurement,
};
use lacelab_cloth::{
    CacheFrame, CacheHeader, Preset, Scene, step, stretch_residual, vertex_normals,
};
use lacelab_render::{
    AccurateSettings, CameraPreset, CurtainMesh, Display, FabricLook, FabricSize, LacePattern,
    Lighting, Motif, SceneSetup, render_accurate,
};
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Case {
    btdf: WovenBtdfParams,
    brdf: BrdfParams,
    openness: f64,
    bend: f64,
    shear: f64,
    weight_gsm: f64,
    wind: f64,
    noise_sd: f64,
    seed: u64,
}

fn run(case: &Case) -> Result<(), String> {
    // Optics: noise-free measurement on a grid reaching 89.9° incidence, the fit, its LUT.
    let truth = WovenModel::baseline(case.btdf);
    truth.validate().map_err(|e| e.to_string())?;
    let samples = synth_measurement(
        &truth,
        &SynthOptions {
            theta_i_deg: vec![0.0, 30.0, 60.0, 80.0, 89.9],
            theta_o_deg: (0..10).map(|k| 9.0 * f64::from(k)).collect(),
            phi_o_deg: (0..8).map(|k| 45.0 * f64::from(k)).collect(),
            relative_noise: 0.0,
            seed: case.seed,
        },
    );
    if !samples.iter().all(|s| s.value.is_finite()) {
        return Err("a synthetic sample is not finite".into());
    }
    let fit = fit_btdf(&samples, &FitOptions::default()).map_err(|e| format!("fit: {e}"))?;
    if !(fit.rmse_rel.is_finite() && fit.fitted.iter().all(|v| v.value.is_finite())) {
        return Err(format!("fit: non-finite result {:?}", fit.fitted));
    }
    let fitted = fit.model;
    // The fit's own residual (crates/btdf/src/fit.rs, "Residuals"): relative to the data down to
    // 10⁻³ of the brightest sample, absolute below — a near-delta peak over a dim floor spans
    // ten decades, and the floor's samples are fitted to 10⁻³ of the peak, not relatively.
    let peak = samples.iter().fold(0.0f64, |m, s| m.max(s.value.abs()));
    let rms = (samples
        .iter()
        .map(|s| {
            let r = (fitted.eval(s.wi(), s.wo()) - s.value) / s.value.abs().max(1e-3 * peak);
            r * r
        })
        .sum::<f64>()
        / samples.len() as f64)
        .sqrt();
    if !rms.is_finite() || rms >= 0.02 {
        return Err(format!(
            "fit: RMS residual {rms} ≥ 2 % (relative RMSE over all samples {})",
            fit.rmse_rel
        ));
    }
    let lut = BtdfLut::bake(&fitted, 128).map_err(|e| format!("lut: {e}"))?;
    let acc = measure_lut_error(&fitted, &lut, DirectionSet::CurtainScene, 2000, case.seed);
    if !(acc.mean_relative_error.is_finite() && acc.max_relative_error.is_finite()) {
        return Err(format!("lut: non-finite error {acc:?}"));
    }
    if acc.mean_relative_error >= 0.02 {
        return Err(format!("lut: mean relative error {acc:?} ≥ 2 %"));
    }

    // Cloth: a small hanging curtain with the drawn mechanics in the drawn wind.
    let toml = format!(
        "[cloth]\nwidth_m = 0.3\nlength_m = 0.4\nresolution = [7, 9]\norientation = \"hanging\"\ntop_m = 1.0\n\
         [material]\nbend_rigidity_kes = {}\nshear_rigidity_kes = {}\nareal_density_gsm = {}\n\
         [pin]\nrows = [0]\n[sim]\nseed = {}\n[wind]\nspeed_m_s = {}\ngust_fraction = 1.0\ngust_period_s = 0.5\n\
         [collide]\nwall_z_m = -0.3\nfloor_y_m = 0.0\n",
        case.bend, case.shear, case.weight_gsm, case.seed, case.wind
    );
    let scene = Scene::from_toml_str(&toml, "extreme").map_err(|e| e.to_string())?;
    let mut built = scene.build(Preset::Draft).map_err(|e| e.to_string())?;
    let dt = 1.0 / scene.frame_rate_hz;
    let rest = built.state.positions.clone();
    for _ in 0..12 {
        step(&mut built.state, &built.params, dt);
    }
    let x = &built.state.positions;
    if !x.iter().all(|p| p.is_finite()) || !built.state.velocities.iter().all(|v| v.is_finite()) {
        return Err("cloth: non-finite state".into());
    }
    if !x
        .iter()
        .all(|p| p.x.abs() < 2.0 && (p.y - 0.8).abs() < 2.0 && p.z.abs() < 2.0)
    {
        return Err("cloth: left the 2 m box".into());
    }
    let strain = stretch_residual(&built.state, &built.params.model).max_strain;
    if !(strain.is_finite() && strain < 0.5) {
        return Err(format!("cloth: max strain {strain}"));
    }
    let sway = x
        .iter()
        .zip(&rest)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0f64, f64::max);

    // Render: the last frame with the fitted optics, on the accurate path, tiny.
    let model = &built.params.model;
    let to32 = |v: &glam::DVec3| [v.x as f32, v.y as f32, v.z as f32];
    let normals = vertex_normals(x, &model.triangles);
    let header = CacheHeader {
        n_across: built.resolution.n_across as u32,
        n_along: built.resolution.n_along as u32,
        frame_dt_s: dt,
        triangles: model.triangles.clone(),
    };
    let frame = CacheFrame {
        time_s: built.state.time_s,
        positions: x.iter().map(to32).collect(),
        normals: normals.iter().map(to32).collect(),
    };
    let mesh = CurtainMesh::from_cache_frame(
        &header,
        &frame,
        FabricSize {
            width_m: scene.width_m,
            length_m: scene.length_m,
        },
    );
    let pattern = LacePattern::procedural(Motif::for_pattern_name("floral"), case.openness, 0.06)
        .map_err(|e| format!("pattern: {e}"))?;
    let look = FabricLook::new(fitted, case.brdf, pattern).map_err(|e| format!("look: {e}"))?;
    let setup = SceneSetup {
        lighting: Lighting::from_arg("window-noon", lacelab_stimuli::room_of(&scene))
            .map_err(|e| e.to_string())?,
        camera: CameraPreset::Frontal.camera(scene.top_m, scene.length_m),
        look,
        width: 24,
        height: 18,
        display: Display::default(),
    };
    let settings = AccurateSettings {
        samples_per_axis: 1,
        lobe_samples: 2,
        max_layers: 2,
        seed: case.seed,
    };
    let image = render_accurate(&setup, &mesh, &settings, 0);
    if let Some(p) = image
        .pixels
        .iter()
        .find(|p| !p.iter().all(|c| c.is_finite() && *c >= 0.0))
    {
        return Err(format!("render: pixel {p:?}"));
    }
    let mean_luminance =
        image.pixels.iter().map(|p| f64::from(p[1])).sum::<f64>() / image.pixels.len() as f64;

    // Analysis: observers whose latent impressions are the stages' outputs.
    let summary = optical_summary(&fitted.params, Some(&case.brdf));
    let true_values = vec![
        10.0 * sway,
        5.0 * summary.directional_transmittance,
        2.0 * summary.diffuse_transmittance,
        mean_luminance.min(1e3),
        0.0,
    ];
    let responses = simulate(&SimulationSpec {
        method: Method::Ura,
        true_values,
        n_replications: 3,
        n_word_pairs: 1,
        noise_sd: case.noise_sd,
        order_effect: 0.0,
        scale: Scale::FIVE_POINT,
        seed: case.seed,
    })
    .map_err(|e| format!("observers: {e}"))?;
    let analysis =
        analyse(&responses, &AnalysisOptions::default()).map_err(|e| format!("analysis: {e}"))?;
    for w in &analysis.scales {
        if let Some((s, v)) = w
            .scale_values
            .iter()
            .find(|(_, v)| !v.is_some_and(f64::is_finite))
        {
            return Err(format!("analysis: scale value of {s} is {v:?}"));
        }
        for row in &w.anova {
            let finite = row.ss.is_finite()
                && row.ms.is_none_or(f64::is_finite)
                && row.f.is_none_or(f64::is_finite)
                && row.p.is_none_or(|p| (0.0..=1.0).contains(&p));
            if !finite {
                return Err(format!("analysis: ANOVA row {row:?}"));
            }
        }
    }
    Ok(())
}

fn arb_case() -> impl Strategy<Value = Case> {
    (
        (
            prop_oneof![-0.999f64..-0.9, -0.9f64..0.9, 0.9f64..0.999],
            prop_oneof![-0.999f64..-0.9, 0.9f64..0.999],
            (1e-4f64).ln()..(20.0f64).ln(),
            0.05f64..1.0,
            0.0f64..(0.5 / std::f64::consts::PI),
            0.05f64..1.0,
            0.05f64..1.0,
        ),
        (
            0.0f64..1.0,
            0.0f64..1.0,
            0.02f64..1.0,
            prop::bool::ANY,
            0.0f64..0.6,
        ),
        (
            (1e-3f64).ln()..(10.0f64).ln(),
            (0.05f64).ln()..(50.0f64).ln(),
            10.0f64..500.0,
            0.0f64..5.0,
            (1e-6f64).ln()..(5.0f64).ln(),
            0u64..1000,
        ),
    )
        .prop_map(
            |(
                (g_diff, g_spec, log_tau, rho, gap, k_d, k_s),
                (diffuse, specular, roughness, beckmann, openness),
                (log_b, log_g, weight_gsm, wind, log_noise, seed),
            )| Case {
                btdf: WovenBtdfParams {
                    gap_transmittance: gap,
                    k_d,
                    k_s,
                    tau: log_tau.exp(),
                    rho,
                    g_diff,
                    g_spec,
                },
                brdf: BrdfParams {
                    diffuse_reflectance: diffuse,
                    specular_rate: specular,
                    roughness,
                    distribution: if beckmann {
                        MicrofacetDistribution::Beckmann
                    } else {
                        MicrofacetDistribution::Ggx
                    },
                },
                openness,
                bend: log_b.exp(),
                shear: log_g.exp(),
                weight_gsm,
                wind,
                noise_sd: log_noise.exp(),
                seed,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn the_pipeline_at_the_extremes_stays_finite_and_accurate(case in arb_case()) {
        let result = run(&case);
        prop_assert!(result.is_ok(), "{:?}\n{:?}", result, case);
    }
}

/// The corners no uniform draw reaches: g = ±0.999 on both lobes, τ at both ends, the stiffest
/// and the most pliable cloth, the heaviest and the lightest, no wind and the strongest.
#[test]
fn the_pipeline_at_its_corners_stays_finite_and_accurate() {
    for corner in 0..16u32 {
        let pick = |bit: u32, lo: f64, hi: f64| if corner & (1 << bit) == 0 { lo } else { hi };
        let case = Case {
            btdf: WovenBtdfParams {
                gap_transmittance: pick(0, 0.0, 0.15),
                k_d: 0.4,
                k_s: 0.5,
                tau: pick(1, 1e-4, 20.0),
                rho: 0.8,
                g_diff: pick(2, -0.999, 0.999),
                g_spec: pick(3, -0.999, 0.999),
            },
            brdf: BrdfParams {
                diffuse_reflectance: 0.4,
                specular_rate: 0.05,
                roughness: pick(0, 0.02, 1.0),
                distribution: MicrofacetDistribution::Ggx,
            },
            openness: pick(1, 0.0, 0.6),
            bend: pick(2, 1e-3, 10.0),
            shear: pick(3, 0.05, 50.0),
            weight_gsm: pick(0, 10.0, 500.0),
            wind: pick(1, 0.0, 5.0),
            noise_sd: pick(2, 1e-6, 5.0),
            seed: u64::from(corner),
        };
        if let Err(why) = run(&case) {
            panic!("corner {corner}: {why}\n{case:?}");
        }
    }
}

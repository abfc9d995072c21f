//! Both render paths against closed forms: a flat fabric patch facing the camera in a uniform
//! surround of radiance L must show L·(T(wo) + R(wo)), T the BTDF's directional–hemispherical
//! transmittance and R the BRDF's albedo (crates/btdf, by quadrature). The accurate path must be
//! within 0.5 %, the realtime path within 2 %; and the realtime frame is compared with the
//! accurate one on the bundled scene.

mod common;

use common::{fabric, fabric_with_direct, gpu};
use glam::DVec3;
use lacelab_render::{
    AccurateSettings, Camera, CameraPreset, CurtainMesh, Display, FabricLook, LacePattern,
    LightPreset, Lighting, LinearImage, Motif, PrefilterSettings, RealtimeRenderer,
    RealtimeSettings, Room, SceneSetup, ToneMap, compare_images, render_accurate,
};

/// A camera 3 m in front of a 1 m patch, looking at it along `view_deg` from the normal.
fn patch_setup(look: FabricLook, view_deg: f64, l: f64) -> (SceneSetup, CurtainMesh) {
    let a = view_deg.to_radians();
    let camera = Camera {
        position: DVec3::new(3.0 * a.sin(), 1.0, 3.0 * a.cos()),
        target: DVec3::new(0.0, 1.0, 0.0),
        vertical_fov_deg: 8.0,
    };
    let setup = SceneSetup {
        lighting: Lighting::uniform(l),
        camera,
        look,
        width: 48,
        height: 48,
        display: Display {
            exposure: 1.0,
            tone_map: ToneMap::Clamp,
        },
    };
    (setup, CurtainMesh::flat_patch(0.0, 1.0, 0.0, 2.0, 2.0, 4))
}

/// L·(T + R) for the direction toward the camera (the patch subtends < 4°, so one direction).
fn expected(look: &FabricLook, view_deg: f64, l: f64) -> f64 {
    let a = view_deg.to_radians();
    let mu = a.cos();
    // The baseline BTDF is symmetric in (wi, wo): T(wo) is the transmittance for light from the
    // mirrored direction on the other side.
    let t = look
        .btdf
        .hemispherical_transmittance(DVec3::new(-a.sin(), 0.0, -mu));
    l * (t + look.brdf.albedo(mu))
}

/// Realtime settings for a uniform surround, under which every prefiltered map is exact at any
/// size: the smallest maps.
fn uniform_surround_settings() -> RealtimeSettings {
    RealtimeSettings {
        prefilter: PrefilterSettings {
            broad_face: 8,
            narrow_face: 8,
            samples: 16,
        },
        ..RealtimeSettings::default()
    }
}

fn centre_mean(img: &LinearImage) -> f64 {
    img.mean_over(8, 8, 40, 40).x
}

#[test]
fn accurate_patch_shows_l_times_t_plus_r() {
    for (g_spec, view) in [(0.85, 0.0), (0.85, 40.0), (0.98, 20.0)] {
        let (btdf, brdf) = fabric(g_spec);
        let look = FabricLook::new(btdf, brdf, LacePattern::solid()).expect("look");
        let (setup, mesh) = patch_setup(look.clone(), view, 2.0);
        let settings = AccurateSettings {
            samples_per_axis: 2,
            lobe_samples: 16,
            max_layers: 2,
            seed: 7,
        };
        let img = render_accurate(&setup, &mesh, &settings, 0);
        let got = centre_mean(&img);
        let want = expected(&look, view, 2.0);
        assert!(
            (got / want - 1.0).abs() < 0.005,
            "g {g_spec} view {view}°: {got} vs {want}"
        );
    }
}

#[test]
fn accurate_lace_pattern_conserves_the_measured_light() {
    // With holes (openness below and above π·I_D), the pattern-averaged radiance is the same
    // L·(T + R): the holes and I_D never count the gap light twice.
    let (btdf, brdf) = fabric(0.85);
    for h in [0.1, 0.28] {
        // The 48-pixel view spans 2·3 m·tan 4° = 0.4196 m: exactly three pattern tiles, so the
        // image mean is the pattern mean.
        let view_m = 2.0 * 3.0 * 4f64.to_radians().tan();
        let pattern = LacePattern::procedural(Motif::Floral, h, view_m / 3.0).expect("pattern");
        let look = FabricLook::new(btdf, brdf, pattern).expect("look");
        let (setup, mesh) = patch_setup(look.clone(), 0.0, 1.5);
        let settings = AccurateSettings {
            samples_per_axis: 4,
            lobe_samples: 6,
            max_layers: 2,
            seed: 3,
        };
        let img = render_accurate(&setup, &mesh, &settings, 0);
        let got = img.mean_over(0, 0, 48, 48).x;
        let want = expected(&look, 0.0, 1.5);
        assert!((got / want - 1.0).abs() < 0.01, "h {h}: {got} vs {want}");
        // And the holes are visible: pixels differ by far more than the noise.
        let lum: Vec<f64> = (8..40)
            .flat_map(|y| (8..40).map(move |x| (x, y)))
            .map(|(x, y)| img.get(x, y).x)
            .collect();
        let (lo, hi) = lum
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(hi - lo > 0.2 * want, "no visible pattern: {lo}..{hi}");
    }
}

#[test]
fn accurate_frames_do_not_depend_on_the_thread_count() {
    let (btdf, brdf) = fabric(0.9);
    let pattern = LacePattern::procedural(Motif::Floral, 0.28, 0.08).expect("pattern");
    let look = FabricLook::new(btdf, brdf, pattern).expect("look");
    let camera = CameraPreset::Oblique.camera(2.2, 2.0);
    let setup = SceneSetup {
        lighting: Lighting::preset(LightPreset::WindowNoon, Room::bundled()),
        camera,
        look,
        width: 40,
        height: 24,
        display: Display::default(),
    };
    let mut mesh = CurtainMesh::flat_patch(0.0, 1.2, 0.0, 1.2, 2.0, 16);
    for p in &mut mesh.positions {
        p.z = 0.05 * (p.x * 25.0).sin();
    }
    let settings = AccurateSettings::default();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .expect("pool");
    let a = one.install(|| render_accurate(&setup, &mesh, &settings, 5));
    let b = three.install(|| render_accurate(&setup, &mesh, &settings, 5));
    assert_eq!(a, b);
}

#[test]
fn realtime_patch_shows_l_times_t_plus_r() {
    let Some(ctx) = gpu() else { return };
    for (g_spec, view, direct) in [
        (0.85, 0.0, false),
        (0.85, 40.0, false),
        (0.98, 20.0, false),
        (0.85, 0.0, true),
        (0.85, 40.0, true),
    ] {
        let (btdf, brdf) = if direct {
            fabric_with_direct(g_spec)
        } else {
            fabric(g_spec)
        };
        // With a direct term only a pattern at least as open as T_dir has the closed form:
        // the holes then carry all the see-through light along the view. Without holes the
        // yarn holds it as a uniform term at the incident angle, which is not reciprocal, and
        // the two paths are compared with each other instead (below).
        let patterns = if direct {
            vec![LacePattern::procedural(Motif::Net, 0.28, 0.05).expect("pattern")]
        } else {
            vec![
                LacePattern::solid(),
                LacePattern::procedural(Motif::Net, 0.28, 0.05).expect("pattern"),
            ]
        };
        for pattern in patterns {
            let look = FabricLook::new(btdf, brdf, pattern).expect("look");
            let (setup, mesh) = patch_setup(look.clone(), view, 2.0);
            let mut r = RealtimeRenderer::new(&ctx, &setup, &uniform_surround_settings())
                .expect("renderer");
            let img = r.render(&ctx, &mesh).expect("frame");
            let got = centre_mean(&img);
            let want = expected(&look, view, 2.0);
            assert!(
                (got / want - 1.0).abs() < 0.02,
                "g {g_spec} view {view}° h {} direct term {direct}: {got} vs {want}",
                look.openness()
            );
        }
    }
}

#[test]
fn realtime_and_accurate_agree_on_a_direct_term_without_holes() {
    let Some(ctx) = gpu() else { return };
    let (btdf, brdf) = fabric_with_direct(0.85);
    for view in [0.0, 40.0] {
        let look = FabricLook::new(btdf, brdf, LacePattern::solid()).expect("look");
        let (setup, mesh) = patch_setup(look, view, 2.0);
        let accurate = centre_mean(&render_accurate(
            &setup,
            &mesh,
            &AccurateSettings {
                samples_per_axis: 2,
                lobe_samples: 16,
                max_layers: 2,
                seed: 7,
            },
            0,
        ));
        let mut r =
            RealtimeRenderer::new(&ctx, &setup, &uniform_surround_settings()).expect("renderer");
        let realtime = centre_mean(&r.render(&ctx, &mesh).expect("frame"));
        assert!(
            (realtime / accurate - 1.0).abs() < 0.02,
            "view {view}°: realtime {realtime} vs accurate {accurate}"
        );
    }
}

#[test]
fn realtime_frame_is_close_to_the_accurate_frame_and_repeatable() {
    let Some(ctx) = gpu() else { return };
    let (btdf, brdf) = fabric(0.9);
    let pattern = LacePattern::procedural(Motif::Floral, 0.28, 0.08).expect("pattern");
    let look = FabricLook::new(btdf, brdf, pattern).expect("look");
    let setup = SceneSetup {
        lighting: Lighting::preset(LightPreset::WindowNoon, Room::bundled()),
        camera: CameraPreset::Frontal.camera(2.2, 2.0),
        look,
        width: 96,
        height: 64,
        display: Display::default(),
    };
    let mut mesh = CurtainMesh::flat_patch(0.0, 1.2, 0.0, 1.2, 2.0, 24);
    for p in &mut mesh.positions {
        p.z = 0.04 * (p.x * 20.0).sin();
    }
    // Normals of the folded sheet.
    for (p, n) in mesh.positions.iter().zip(mesh.normals.iter_mut()) {
        *n = DVec3::new(-0.04 * 20.0 * (p.x * 20.0).cos(), 0.0, 1.0).normalize();
    }
    let mut r =
        RealtimeRenderer::new(&ctx, &setup, &RealtimeSettings::default()).expect("renderer");
    let fast = r.render(&ctx, &mesh).expect("frame");
    let again = r.render(&ctx, &mesh).expect("frame");
    assert_eq!(
        fast, again,
        "the same frame twice on one adapter must be the same"
    );
    assert_eq!(
        r.render_rgba8(&ctx, &mesh, &setup.display).expect("frame"),
        fast.to_rgba8(&setup.display),
        "the table-encoded frame must be the frame's own encoding"
    );
    let accurate = render_accurate(&setup, &mesh, &AccurateSettings::default(), 0);
    let (diff, _) = compare_images(&fast, &accurate, &setup.display);
    assert!(diff.mean_relative_linear < 0.15, "{diff:?}");
}

//! Fabrics fitted to real Klems files (`../shared/data/klems/` from the repository root; skipped
//! with a message when absent, a failure under `LACELAB_REQUIRE_SHARED=1`), read back from
//! their fabric JSON, render like the closed form: a flat patch facing the camera in a uniform
//! surround of radiance L shows L·(T(wo) + R(wo)) (as in `ground_truth.rs`: the accurate path
//! within 1 % over whole pattern tiles, the realtime path within 2 %).

use std::path::{Path, PathBuf};

use glam::DVec3;
use lacelab_btdf::{
    BrdfFitOptions, FitOptions, KlemsDirection, Observation, fit_brdf_observations,
    fit_btdf_observations, parse_fabric_json, read_klems_xml, select_subset,
};
use lacelab_render::{
    AccurateSettings, Camera, CurtainMesh, Display, FabricLook, GpuContext, LacePattern, Lighting,
    Motif, PrefilterSettings, RealtimeRenderer, RealtimeSettings, SceneSetup, ToneMap,
    render_accurate, require_adapter,
};

#[allow(clippy::print_stderr)]
fn shared_klems() -> Option<Vec<PathBuf>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/klems");
    if !dir.is_dir() {
        assert!(
            std::env::var("LACELAB_REQUIRE_SHARED").as_deref() != Ok("1"),
            "LACELAB_REQUIRE_SHARED=1 but {} is absent (the real Klems files)",
            dir.display()
        );
        eprintln!(
            "skipped: {} is absent (the real Klems files; LACELAB_REQUIRE_SHARED=1 fails instead)",
            dir.display()
        );
        return None;
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("read the shared folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".xml.gz"))
        .collect();
    files.sort();
    Some(files)
}

/// The fabric JSON of `lacelab fit FILE --side both` (the default transmission fit: 40 points,
/// patch averages, the direct term; the BRDF to the Reflection Front patch centres), as text,
/// read back the way the renderer's callers read it.
fn fitted_look(file: &Path, pattern: LacePattern) -> FabricLook {
    let bsdf = read_klems_xml(file).expect("readable");
    let t = bsdf
        .find(KlemsDirection::TransmissionFront, Some("Visible"))
        .expect("transmission");
    let patch = t.to_observations(2, 3);
    let forty: Vec<Observation> = select_subset(&t.to_gonio_samples(), 40)
        .into_iter()
        .map(|i| patch[i].clone())
        .collect();
    let btdf = fit_btdf_observations(&forty, &FitOptions::default()).expect("btdf fit");
    let r = bsdf
        .find(KlemsDirection::ReflectionFront, Some("Visible"))
        .expect("reflection");
    let centres: Vec<Observation> = r
        .to_gonio_samples()
        .iter()
        .map(Observation::point)
        .collect();
    let brdf = fit_brdf_observations(&centres, &BrdfFitOptions::default()).expect("brdf fit");
    let text = serde_json::json!({"btdf": btdf.params(), "model": btdf.model, "brdf": brdf.params})
        .to_string();
    let optics = parse_fabric_json(&text, Path::new("fitted.json")).expect("fabric json");
    // The same model, to the last bits the JSON's decimal text keeps.
    let (a, b) = (optics.btdf.param_vector(), btdf.model.param_vector());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x - y).abs() <= 1e-12 * y.abs().max(1e-300),
            "{a:?} vs {b:?}"
        );
    }
    FabricLook::new(optics.btdf, optics.brdf.expect("brdf"), pattern).expect("look")
}

fn setup(look: FabricLook, view_deg: f64, l: f64) -> (SceneSetup, CurtainMesh) {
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

fn expected(look: &FabricLook, view_deg: f64, l: f64) -> f64 {
    let a = view_deg.to_radians();
    let t = look
        .btdf
        .hemispherical_transmittance(DVec3::new(-a.sin(), 0.0, -a.cos()));
    l * (t + look.brdf.albedo(a.cos()))
}

/// A net open enough to hold every fit's direct term; `tile` m per repeat.
fn net(tile: f64) -> LacePattern {
    LacePattern::procedural(Motif::Net, 0.28, tile).expect("pattern")
}

#[test]
fn accurate_flat_patch_of_every_fitted_real_fabric_shows_l_times_t_plus_r() {
    let Some(files) = shared_klems() else { return };
    // The 48-pixel view spans 2·3 m·tan 4°: three whole tiles, so the image mean is the
    // pattern mean.
    let view_m = 2.0 * 3.0 * 4f64.to_radians().tan();
    for file in &files {
        let look = fitted_look(file, net(view_m / 3.0));
        let (s, mesh) = setup(look.clone(), 0.0, 1.5);
        let settings = AccurateSettings {
            samples_per_axis: 4,
            lobe_samples: 6,
            max_layers: 2,
            seed: 3,
        };
        let got = render_accurate(&s, &mesh, &settings, 0)
            .mean_over(0, 0, 48, 48)
            .x;
        let want = expected(&look, 0.0, 1.5);
        assert!(
            (got / want - 1.0).abs() < 0.01,
            "{}: {got} vs {want} ({:?})",
            file.display(),
            look.btdf
        );
    }
}

#[test]
#[allow(clippy::print_stderr)]
fn realtime_flat_patch_of_every_fitted_real_fabric_shows_l_times_t_plus_r() {
    let Some(files) = shared_klems() else { return };
    let ctx = match GpuContext::new() {
        Ok(Some(ctx)) => ctx,
        Ok(None) if !require_adapter() => {
            eprintln!(
                "skipped: no GPU adapter on this machine (set LACELAB_REQUIRE_ADAPTER=1 to make this a failure)"
            );
            return;
        }
        Ok(None) => panic!("LACELAB_REQUIRE_ADAPTER=1 but wgpu found no adapter"),
        Err(e) => panic!("GPU device failed: {e}"),
    };
    let settings = RealtimeSettings {
        prefilter: PrefilterSettings {
            broad_face: 8,
            narrow_face: 8,
            samples: 16,
        },
        ..RealtimeSettings::default()
    };
    for file in &files {
        let look = fitted_look(file, net(0.05));
        for view in [0.0, 40.0] {
            let (s, mesh) = setup(look.clone(), view, 2.0);
            let mut r = RealtimeRenderer::new(&ctx, &s, &settings).expect("renderer");
            let got = r
                .render(&ctx, &mesh)
                .expect("frame")
                .mean_over(8, 8, 40, 40)
                .x;
            let want = expected(&look, view, 2.0);
            assert!(
                (got / want - 1.0).abs() < 0.02,
                "{} view {view}°: {got} vs {want} ({:?})",
                file.display(),
                look.btdf
            );
        }
    }
}

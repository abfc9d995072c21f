//! Every realtime frame of every bundled stimulus, drawn as a quick bake draws it (draft cloth,
//! 1 s, 160×120, 4× MSAA, the scene's fitted camera), holds a finite radiance ≥ 0 in every
//! pixel. Shading the curtain's silhouettes at the pixel centre extrapolated the vertex
//! attributes past the triangles' edges into large negative values — black specks along the
//! curtain's edges in several stimuli — until they were interpolated at the centroid.

#![allow(clippy::print_stdout)]

use std::path::Path;

use lacelab_cloth::Scene;
use lacelab_render::{
    CurtainMesh, FabricSize, GpuContext, LightPreset, Lighting, RealtimeRenderer, SceneSetup,
    require_adapter,
};
use lacelab_session::Experiment;
use lacelab_stimuli::{
    BakeSettings, fabric_look, room_of, simulate, stimulus_camera, stimulus_scene,
};

#[test]
fn realtime_frames_of_the_bundled_stimuli_have_no_negative_pixels() {
    let ctx = match GpuContext::new().expect("adapter probe") {
        Some(ctx) => ctx,
        None if require_adapter() => panic!("LACELAB_REQUIRE_ADAPTER=1 but no adapter"),
        None => {
            println!("skipped: no GPU adapter (software Vulkan: Mesa lavapipe)");
            return;
        }
    };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let settings = BakeSettings::quick(&experiment);
    let name = experiment.stimuli()[0].scene.clone().expect("scene");
    let base = Scene::load(&dir.join(name)).expect("scene");
    let camera = stimulus_camera(&base, None, &settings).expect("camera");
    let (mut frames, mut worst) = (0usize, f32::INFINITY);
    for (index, stimulus) in experiment.stimuli().iter().enumerate() {
        let scene = stimulus_scene(&experiment, index, &base).expect("stimulus scene");
        let cache = simulate(&scene, settings.cloth_preset, settings.loop_s).expect("cloth");
        let fabric = experiment.fabric(&stimulus.fabric).expect("fabric");
        let setup = SceneSetup {
            lighting: Lighting::preset(LightPreset::WindowNoon, room_of(&scene)),
            camera,
            look: fabric_look(fabric, settings.pattern_tile_m).expect("look"),
            width: settings.width,
            height: settings.height,
            display: settings.display,
        };
        let mut r = RealtimeRenderer::new(&ctx, &setup, &settings.realtime).expect("renderer");
        let size = FabricSize {
            width_m: scene.width_m,
            length_m: scene.length_m,
        };
        for (k, frame) in cache.frames.iter().enumerate() {
            let mesh = CurtainMesh::from_cache_frame(&cache.header, frame, size);
            let image = r.render(&ctx, &mesh).expect("frame");
            for (i, p) in image.pixels.iter().enumerate() {
                assert!(
                    p.iter().all(|c| c.is_finite() && *c >= 0.0),
                    "{} frame {k} pixel ({}, {}) = {p:?}",
                    stimulus.id,
                    i % settings.width as usize,
                    i / settings.width as usize
                );
                worst = worst.min(p[0].min(p[1]).min(p[2]));
            }
            frames += 1;
        }
    }
    println!("{frames} frames, darkest channel {worst}");
}

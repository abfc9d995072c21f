//! A stimulus's cloth scene, the renderer's room and fabric look, and the simulation.

use lacelab_btdf::WovenModel;
use lacelab_cloth::{
    AnimationCache, BEND_KES_TO_NM, CacheFrame, CacheHeader, Preset, SHEAR_KES_TO_N_M_RAD, Scene,
    step, vertex_normals,
};
use lacelab_render::{Bounds, Camera, CameraChoice, FabricLook, LacePattern, Motif, Room};
use lacelab_session::{Experiment, Fabric};

use crate::{BakeError, BakeSettings};

/// A stimulus's cloth scene: `base` with the stimulus's bend (the fabric's warp/weft ratio
/// kept), shear, its fabric's areal density and its seed.
pub fn stimulus_scene(
    experiment: &Experiment,
    index: usize,
    base: &Scene,
) -> Result<Scene, BakeError> {
    let stimulus = &experiment.stimuli()[index];
    let fail = |reason: String| BakeError::Stimulus {
        stimulus: stimulus.id.clone(),
        reason,
    };
    let fabric = experiment.fabric(&stimulus.fabric).ok_or_else(|| {
        fail(format!(
            "names fabric {:?}, which the experiment lacks",
            stimulus.fabric
        ))
    })?;
    let (bend, shear) = experiment.stimulus_kes(index);
    let bend = bend.ok_or_else(|| fail("bend from the optic→motion model: predict it first (lacelab model predict) and give the value".into()))?;
    let shear = shear.ok_or_else(|| {
        fail("shear from the optic→motion model: predict it first and give the value".into())
    })?;
    let kes = &fabric.kes;
    let mean_bend = 0.5 * (kes.bend_warp + kes.bend_weft);
    let mut scene = base.clone();
    scene.material.bend_along_nm = bend * kes.bend_warp / mean_bend * BEND_KES_TO_NM;
    scene.material.bend_across_nm = bend * kes.bend_weft / mean_bend * BEND_KES_TO_NM;
    scene.material.shear_n_m = shear * SHEAR_KES_TO_N_M_RAD;
    scene.material.areal_density_kg_m2 = kes.areal_density_kg_m2();
    scene.seed = stimulus.seed;
    Ok(scene)
}

/// The renderer's room from a cloth scene: its wall and floor planes and the wind's window.
pub fn room_of(scene: &Scene) -> Room {
    let mut room = Room::bundled();
    if let Some(z) = scene.wall_z_m {
        room.wall_z_m = z;
    }
    if let Some(y) = scene.floor_y_m {
        room.floor_y_m = y;
    }
    if let Some(w) = scene.wind.as_ref().and_then(|w| w.window) {
        room.window_x_m = [w.x_min_m, w.x_max_m];
        room.window_y_m = [w.y_min_m, w.y_max_m];
    }
    room
}

/// A fabric's look for the renderer: its optics and a procedural pattern with its openness.
pub fn fabric_look(
    fabric: &Fabric,
    tile_m: f64,
) -> Result<FabricLook, lacelab_render::RenderError> {
    let pattern = LacePattern::procedural(
        Motif::for_pattern_name(&fabric.lace.pattern),
        fabric.lace.openness,
        tile_m,
    )?;
    FabricLook::new(
        WovenModel::baseline(fabric.optics.btdf),
        fabric.optics.brdf,
        pattern,
    )
}

/// Simulates `scene` at `preset` for `loop_s` and returns the cache in memory.
pub fn simulate(scene: &Scene, preset: Preset, loop_s: f64) -> Result<AnimationCache, BakeError> {
    let mut built = scene.build(preset)?;
    let frame_dt_s = 1.0 / scene.frame_rate_hz;
    let n_frames = ((loop_s * scene.frame_rate_hz).round() as usize).max(1);
    let model = &built.params.model;
    let header = CacheHeader {
        n_across: built.resolution.n_across as u32,
        n_along: built.resolution.n_along as u32,
        frame_dt_s,
        triangles: model.triangles.clone(),
    };
    let to32 = |v: &glam::DVec3| [v.x as f32, v.y as f32, v.z as f32];
    let mut frames = Vec::with_capacity(n_frames);
    for _ in 0..n_frames {
        step(&mut built.state, &built.params, frame_dt_s);
        let normals = vertex_normals(&built.state.positions, &built.params.model.triangles);
        frames.push(CacheFrame {
            time_s: built.state.time_s,
            positions: built.state.positions.iter().map(to32).collect(),
            normals: normals.iter().map(to32).collect(),
        });
    }
    Ok(AnimationCache { header, frames })
}

/// The camera every stimulus drawn in `scene` is drawn with: `settings.camera`, where `fit` (the
/// default) is the scene file's `[camera]` table if it has one (`scene_camera`), else
/// [`Camera::fit`] to the bounding box of the scene's own animation (its file's fabric and seed,
/// simulated at the bake's cloth preset and loop) — one framing for all of an experiment's
/// stimuli of that scene, so that a paired comparison does not also compare two framings
/// (framed each to its own animation, the bundled experiment's eight stimuli got eight cameras,
/// 1.61 to 1.87 m from the curtain). It depends only on the scene text and the settings, which
/// every content key covers.
pub fn stimulus_camera(
    scene: &Scene,
    scene_camera: Option<Camera>,
    settings: &BakeSettings,
) -> Result<Camera, BakeError> {
    let bounds = match (settings.camera, scene_camera) {
        (CameraChoice::Fit, None) => {
            Bounds::of_animation(&simulate(scene, settings.cloth_preset, settings.loop_s)?)
        }
        // Not used by the other choices.
        _ => Bounds::hanging(scene.top_m, scene.length_m, scene.width_m),
    };
    Ok(settings.camera.camera(
        scene_camera,
        &bounds,
        scene.top_m,
        scene.length_m,
        settings.width,
        settings.height,
    ))
}

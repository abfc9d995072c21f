//! The default framing on simulated animations of the bundled experiment: one camera for every
//! stimulus of the scene, and every frame's curtain spans at least 60 % of the frame's width and
//! height; the paper's presets stay by name; a
//! scene's `[camera]` table is used; and bakes made with the old default camera are redone.

#![allow(clippy::print_stdout)]

use std::path::{Path, PathBuf};

use glam::DVec3;
use lacelab_cloth::{Preset, Scene};
use lacelab_render::{AccurateSettings, Camera, CameraChoice, RenderPath};
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeSettings, bake, simulate, stimulus_camera, stimulus_scene};

fn experiment_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain")
}

fn frame_points(frame: &lacelab_cloth::CacheFrame) -> impl Iterator<Item = DVec3> + '_ {
    frame
        .positions
        .iter()
        .map(|p| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
}

#[test]
fn the_fitted_camera_frames_every_frame_of_every_stimulus() {
    let dir = experiment_dir();
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let name = experiment.stimuli()[0].scene.clone().expect("scene");
    assert!(
        experiment
            .stimuli()
            .iter()
            .all(|s| s.scene.as_ref() == Some(&name))
    );
    let base = Scene::load(&dir.join(name)).expect("scene");
    let caches: Vec<_> = (0..experiment.stimuli().len())
        .map(|index| {
            let scene = stimulus_scene(&experiment, index, &base).expect("stimulus scene");
            simulate(&scene, Preset::Draft, 1.0).expect("simulate")
        })
        .collect();
    for (w, h) in [(640, 480), (160, 120), (1280, 720)] {
        // One camera for all the stimuli of the scene, as the bake draws them.
        let settings = BakeSettings {
            cloth_preset: Preset::Draft,
            loop_s: 1.0,
            width: w,
            height: h,
            ..BakeSettings::quick(&experiment)
        };
        let cam = stimulus_camera(&base, None, &settings).expect("camera");
        for (index, cache) in caches.iter().enumerate() {
            let mut worst: (f64, f64) = (1.0, 1.0);
            let mut widest: f64 = 0.0;
            for frame in &cache.frames {
                let (fx, fy) = cam.coverage(frame_points(frame), w, h);
                worst = (worst.0.min(fx), worst.1.min(fy));
                widest = widest.max(fx);
            }
            println!(
                "stimulus {index} at {w}×{h}: every frame's curtain spans at least {:.3} × {:.3}, \
                 at most {widest:.3} of the width",
                worst.0, worst.1
            );
            assert!(
                worst.0 >= 0.6 && worst.1 >= 0.6,
                "stimulus {index} at {w}×{h}: the curtain spans {:.3} × {:.3} of the frame",
                worst.0,
                worst.1
            );
            // The room beside it stays in view: even billowing toward the camera it never
            // spans the whole width (the rod's plane spans 72 %).
            assert!(widest < 0.98, "{w}×{h}: {widest:.3}");
        }
        // The paper's frontal framing shows the whole drop and much room: by name still.
        let frontal = stimulus_camera(
            &base,
            None,
            &BakeSettings {
                camera: CameraChoice::Frontal,
                ..settings.clone()
            },
        )
        .expect("camera");
        let (fx, _) = frontal.coverage(frame_points(&caches[0].frames[0]), w, h);
        assert!(fx < 0.6, "frontal {fx}");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).expect("copy");
        }
    }
}

fn tiny(experiment: &Experiment) -> BakeSettings {
    BakeSettings {
        loop_s: 0.1,
        width: 24,
        height: 18,
        path: RenderPath::Accurate,
        accurate: AccurateSettings {
            samples_per_axis: 1,
            lobe_samples: 1,
            max_layers: 2,
            seed: 1,
        },
        preview_max_px: 12,
        ..BakeSettings::quick(experiment)
    }
}

#[test]
fn bakes_with_the_old_framing_are_redone_and_a_scene_camera_is_used() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("lace-curtain");
    copy_dir(&experiment_dir(), &dir);
    let experiment = Experiment::load_dir(&dir).expect("experiment");
    let out = tmp.path().join("baked");
    // What bakes wrote before the fitted framing: the frontal preset, settings `"frontal"`.
    let old = BakeSettings {
        camera: CameraChoice::Frontal,
        ..tiny(&experiment)
    };
    let json = serde_json::to_value(&old).expect("json");
    assert_eq!(json["camera"], "frontal");
    let first = bake(&experiment, &dir, &out, &old, None, &mut |_| {}).expect("bake");
    assert_eq!(first.baked.len(), experiment.stimuli().len());
    let frame0 = |id: &str| std::fs::read(out.join(id).join("frame-0000.png")).expect("frame");
    let id = experiment.stimuli()[0].id.clone();
    let frontal_frame = frame0(&id);
    // The new default frames differently, so every stimulus is redone.
    let new = tiny(&experiment);
    assert_eq!(new.camera, CameraChoice::Fit);
    let second = bake(&experiment, &dir, &out, &new, None, &mut |_| {}).expect("bake");
    assert_eq!(second.baked.len(), experiment.stimuli().len(), "{second:?}");
    assert!(second.reused.is_empty());
    let fitted_frame = frame0(&id);
    assert_ne!(frontal_frame, fitted_frame);

    // A `[camera]` table in the scene file: a new key, and the frames are drawn from it.
    let scene_path = dir.join(experiment.stimuli()[0].scene.clone().expect("scene"));
    let text = std::fs::read_to_string(&scene_path).expect("scene");
    let table = "\n[camera]\nposition = [0.0, 1.2, 3.0]\ntarget = [0.0, 1.2, 0.0]\n\
                 vertical_fov_deg = 40.0\n";
    std::fs::write(&scene_path, format!("{text}{table}")).expect("write");
    let third = bake(&experiment, &dir, &out, &new, None, &mut |_| {}).expect("bake");
    assert_eq!(third.baked.len(), experiment.stimuli().len());
    let table_frame = frame0(&id);
    assert_ne!(table_frame, fitted_frame);
    // The same camera given in the settings draws the same frame (the table was used).
    let custom = BakeSettings {
        camera: CameraChoice::Custom(Camera {
            position: DVec3::new(0.0, 1.2, 3.0),
            target: DVec3::new(0.0, 1.2, 0.0),
            vertical_fov_deg: 40.0,
        }),
        ..tiny(&experiment)
    };
    let out2 = tmp.path().join("baked-custom");
    bake(&experiment, &dir, &out2, &custom, None, &mut |_| {}).expect("bake");
    assert_eq!(
        std::fs::read(out2.join(&id).join("frame-0000.png")).expect("frame"),
        table_frame
    );

    // A malformed table is refused with the file, line and key.
    let bad = format!("{text}\n[camera]\nposition = [0.0, 1.2, 3.0]\ntarget = [0.0, 1.2]\n");
    std::fs::write(&scene_path, &bad).expect("write");
    let err = bake(&experiment, &dir, &out, &new, None, &mut |_| {}).expect_err("bad table");
    let line = bad
        .lines()
        .position(|l| l.starts_with("target"))
        .expect("line")
        + 1;
    let message = err.to_string();
    assert!(
        message.contains(&format!("{}:{line}: `camera.target`", scene_path.display())),
        "{message}"
    );
}

//! Draws one still frame of the bundled curtain on the accurate path, to look at the framing and
//! the sun through the lace.
//!
//! `cargo run -p lacelab-stimuli --example still_frame -- CAMERA OUT.png [WxH] [SAMPLES]`:
//! CAMERA is `fit`, `frontal`, `oblique` or `floor` (from the room's far corner, down onto the
//! floor's sun patch and the curtain); the last frame of a 1 s draft simulation of the
//! bundled curtain scene, the middle fabric, window-noon; SAMPLES supersamples per pixel axis
//! (default 2). Prints the camera and the curtain's share of the frame. With a fifth argument
//! `realtime` it also draws the frame on the realtime path (`OUT-realtime.png`) and prints the
//! mean luminance of both, and their mean difference, over the floor's sun patch (the pixels
//! whose ray meets the floor where the sun reaches it through the window).

#![allow(clippy::print_stdout, clippy::unwrap_used)]

use glam::DVec3;
use lacelab_cloth::{Preset, Scene};
use lacelab_render::{
    AccurateSettings, Bounds, CameraChoice, CurtainMesh, Display, FabricSize, LightPreset,
    Lighting, SceneSetup, render_accurate, write_png,
};
use lacelab_stimuli::{fabric_look, room_of, simulate};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("fit", String::as_str);
    let choice = match name {
        "floor" => CameraChoice::Custom(lacelab_render::Camera {
            position: DVec3::new(1.0, 1.7, 3.6),
            target: DVec3::new(-0.45, 0.35, 0.9),
            vertical_fov_deg: 55.0,
        }),
        _ => CameraChoice::from_name(name).unwrap(),
    };
    let out = std::path::PathBuf::from(args.get(1).map_or("frame.png", String::as_str));
    let (w, h) = args
        .get(2)
        .and_then(|s| s.split_once('x'))
        .map_or((320, 240), |(a, b)| {
            (a.parse().unwrap(), b.parse().unwrap())
        });
    let samples: u32 = args.get(3).map_or(2, |s| s.parse().unwrap());
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
    let experiment = lacelab_session::Experiment::load_dir(&root).unwrap();
    let scene_text = std::fs::read_to_string(root.join("scenes/curtain.toml")).unwrap();
    let scene = Scene::from_toml_str(&scene_text, "curtain.toml").unwrap();
    let fabric = experiment.fabric("middle").unwrap();
    let cache = simulate(&scene, Preset::Draft, 1.0).unwrap();
    let bounds = Bounds::of_animation(&cache);
    let camera = choice.camera(None, &bounds, scene.top_m, scene.length_m, w, h);
    let setup = SceneSetup {
        lighting: Lighting::preset(LightPreset::WindowNoon, room_of(&scene)),
        camera,
        look: fabric_look(fabric, 0.06).unwrap(),
        width: w,
        height: h,
        display: Display::default(),
    };
    let size = FabricSize {
        width_m: scene.width_m,
        length_m: scene.length_m,
    };
    let last = cache.frames.len() - 1;
    let frame = &cache.frames[last];
    let mesh = CurtainMesh::from_cache_frame(&cache.header, frame, size);
    let points = frame
        .positions
        .iter()
        .map(|p| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])));
    let (fx, fy) = camera.coverage(points, w, h);
    println!("bounds {bounds:?}\ncamera {camera:?}\ncurtain spans {fx:.3} × {fy:.3} of the frame");
    let t = std::time::Instant::now();
    let img = render_accurate(
        &setup,
        &mesh,
        &AccurateSettings {
            samples_per_axis: samples,
            lobe_samples: 4,
            max_layers: 4,
            seed: 1,
        },
        0,
    );
    println!("rendered in {:.1} s", t.elapsed().as_secs_f64());
    write_png(&out, w, h, &img.to_rgba8(&setup.display)).unwrap();
    if args.get(4).map(String::as_str) != Some("realtime") {
        return;
    }
    let ctx = lacelab_render::GpuContext::new()
        .unwrap()
        .expect("an adapter");
    let mut renderer =
        lacelab_render::RealtimeRenderer::new(&ctx, &setup, &Default::default()).unwrap();
    let rt = renderer.render(&ctx, &mesh).unwrap();
    let rt_out = out.with_file_name(format!(
        "{}-realtime.png",
        out.file_stem().unwrap().to_string_lossy()
    ));
    write_png(&rt_out, w, h, &rt.to_rgba8(&setup.display)).unwrap();
    let lum = |c: DVec3| 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    let (mut n, mut sum_acc, mut sum_rt, mut sum_diff) = (0usize, 0.0, 0.0, 0.0);
    for y in 0..h {
        for x in 0..w {
            if setup.sees_sun_patch(x, y) {
                let (a, r) = (lum(img.get(x, y)), lum(rt.get(x, y)));
                n += 1;
                sum_acc += a;
                sum_rt += r;
                sum_diff += (a - r).abs();
            }
        }
    }
    let nf = n as f64;
    println!(
        "sun patch: {n} pixels; mean luminance accurate {:.4}, realtime {:.4}; mean |difference| \
         {:.1} % of the accurate mean",
        sum_acc / nf,
        sum_rt / nf,
        100.0 * sum_diff / sum_acc
    );
}

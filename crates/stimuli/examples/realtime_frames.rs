//! Times the realtime path on one stimulus's frames and measures its image difference from the
//! accurate reference of `lacelab tradeoff` (320×240, 8×8 supersamples, 16 lobe samples).
//!
//! `cargo run --release -p lacelab-stimuli --example realtime_frames -- MOTION.anim [FRAMES] [MSAA] [SHADOW_MAP]`
//! renders the first FRAMES frames of a baked stimulus's `motion.anim` (the bundled curtain,
//! middle fabric, window-noon, 640×480, the fitted camera as the bake frames it; MSAA samples
//! and the shadow map's side as given) and prints seconds per frame for the render (draw, read back
//! and encode for the display) and the PNG; `-- quality` prints the tradeoff frame's
//! difference instead (the reference is cached in the temp folder), and `-- quality DIR` also writes
//! the two frames and the map of their luminance difference (white: 10 % of the mean) into DIR.

#![allow(clippy::print_stdout, clippy::unwrap_used)]

use std::time::Instant;

use lacelab_cloth::{Preset, Scene};
use lacelab_render::{
    AccurateSettings, CameraPreset, CurtainMesh, Display, FabricSize, GpuContext, LightPreset,
    Lighting, LinearImage, RealtimeRenderer, RealtimeSettings, SceneSetup, render_accurate,
};
use lacelab_stimuli::{fabric_look, room_of, simulate};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
    let experiment = lacelab_session::Experiment::load_dir(&root).unwrap();
    let scene_text = std::fs::read_to_string(root.join("scenes/curtain.toml")).unwrap();
    let scene = Scene::from_toml_str(&scene_text, "curtain.toml").unwrap();
    let fabric = experiment.fabric("middle").unwrap();
    let ctx = GpuContext::new().unwrap().expect("an adapter");
    println!("adapter: {}", ctx.adapter);
    let size = FabricSize {
        width_m: scene.width_m,
        length_m: scene.length_m,
    };
    let setup_at = |w, h| SceneSetup {
        lighting: Lighting::preset(LightPreset::WindowNoon, room_of(&scene)),
        camera: CameraPreset::Frontal.camera(scene.top_m, scene.length_m),
        look: fabric_look(fabric, 0.06).unwrap(),
        width: w,
        height: h,
        display: Display::default(),
    };
    if args.first().map(String::as_str) == Some("quality") {
        let cache = simulate(&scene, Preset::Draft, 1.0).unwrap();
        let last = cache.frames.len() - 1;
        let mesh = CurtainMesh::from_cache_frame(&cache.header, &cache.frames[last], size);
        let setup = setup_at(320, 240);
        // Keyed by the accurate path's method: a reference drawn before a change to it is stale.
        let cached = std::env::temp_dir().join(format!(
            "lacelab-tradeoff-reference-m{}.f32",
            lacelab_render::ACCURATE_METHOD
        ));
        let reference = match std::fs::read(&cached) {
            Ok(bytes) if bytes.len() == 320 * 240 * 12 => {
                let mut img = LinearImage::new(320, 240);
                for (px, texel) in img.pixels.iter_mut().zip(bytes.chunks_exact(12)) {
                    for (c, b) in px.iter_mut().zip(texel.chunks_exact(4)) {
                        *c = f32::from_le_bytes(b.try_into().unwrap());
                    }
                }
                img
            }
            _ => {
                let t = Instant::now();
                let img = render_accurate(
                    &setup,
                    &mesh,
                    &AccurateSettings {
                        samples_per_axis: 8,
                        lobe_samples: 16,
                        max_layers: 4,
                        seed: 99,
                    },
                    0,
                );
                println!("reference {:.1} s", t.elapsed().as_secs_f64());
                let bytes: Vec<u8> = img
                    .pixels
                    .iter()
                    .flat_map(|p| p.iter().flat_map(|c| c.to_le_bytes()))
                    .collect();
                std::fs::write(&cached, bytes).unwrap();
                img
            }
        };
        let mut r = RealtimeRenderer::new(&ctx, &setup, &RealtimeSettings::default()).unwrap();
        let img = r.render(&ctx, &mesh).unwrap();
        let (d, map) = lacelab_render::compare_images(&img, &reference, &setup.display);
        println!("realtime vs reference: {d:?}");
        if let Some(out) = args.get(1) {
            let out = std::path::Path::new(out);
            std::fs::create_dir_all(out).unwrap();
            let write = |name: &str, rgba: &[u8]| {
                lacelab_render::write_png(&out.join(name), 320, 240, rgba).unwrap();
            };
            write("realtime.png", &img.to_rgba8(&setup.display));
            write("reference.png", &reference.to_rgba8(&setup.display));
            write("difference.png", &map);
            println!(
                "wrote realtime.png, reference.png, difference.png into {}",
                out.display()
            );
        }
        return;
    }
    let file = std::fs::File::open(&args[0]).unwrap();
    let cache = lacelab_cloth::read_cache(std::io::BufReader::new(file)).unwrap();
    let n: usize = args.get(1).map_or(15, |s| s.parse().unwrap());
    let msaa: u32 = args.get(2).map_or(4, |s| s.parse().unwrap());
    let shadow_map: u32 = args
        .get(3)
        .map_or(RealtimeSettings::default().shadow_map, |s| {
            s.parse().unwrap()
        });
    // Framed as the bake frames it (the fitted camera of this animation).
    let mut setup = setup_at(640, 480);
    let bounds = lacelab_render::Bounds::of_animation(&cache);
    setup.camera = lacelab_render::CameraChoice::Fit.camera(
        None,
        &bounds,
        scene.top_m,
        scene.length_m,
        640,
        480,
    );
    let settings = RealtimeSettings {
        msaa,
        shadow_map,
        ..RealtimeSettings::default()
    };
    let mut r = RealtimeRenderer::new(&ctx, &setup, &settings).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (mut render_s, mut png_s) = (0.0, 0.0);
    for (k, frame) in cache.frames.iter().take(n).enumerate() {
        let mesh = CurtainMesh::from_cache_frame(&cache.header, frame, size);
        let t = Instant::now();
        let rgba = r.render_rgba8(&ctx, &mesh, &setup.display).unwrap();
        render_s += t.elapsed().as_secs_f64();
        let t = Instant::now();
        lacelab_render::write_png(&dir.path().join(format!("f{k}.png")), 640, 480, &rgba).unwrap();
        png_s += t.elapsed().as_secs_f64();
    }
    let n = n.min(cache.frames.len()) as f64;
    println!(
        "setup {:.3} s; per frame: render and encode {:.3} s, png {:.3} s",
        r.setup_s,
        render_s / n,
        png_s / n
    );
}

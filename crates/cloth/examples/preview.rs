//! Looks at a simulated frame: front (x–y) and side (z–y) orthographic views of the mesh,
//! flat-shaded by the triangle normals, written as a PNG.
//! `cargo run --release -p lacelab-cloth --example preview -- SCENE.toml PRESET SECONDS OUT.png`
#![allow(clippy::print_stdout)]

use glam::DVec3;
use lacelab_cloth::{Preset, Scene, step};

const SIZE: usize = 600;

fn draw(
    img: &mut [u8],
    width: usize,
    x0: usize,
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    project: impl Fn(DVec3) -> (f64, f64, f64),
    bounds: (f64, f64, f64, f64),
) {
    let (umin, umax, vmin, vmax) = bounds;
    let scale = (SIZE as f64 - 20.0) / (umax - umin).max(vmax - vmin);
    let mut depth = vec![f64::NEG_INFINITY; SIZE * SIZE];
    let to_px = |p: DVec3| {
        let (u, v, d) = project(p);
        (
            10.0 + (u - umin) * scale,
            SIZE as f64 - 10.0 - (v - vmin) * scale,
            d,
        )
    };
    let light = DVec3::new(0.3, 0.5, 1.0).normalize();
    for t in triangles {
        let [a, b, c] = t.map(|k| positions[k as usize]);
        let n = (b - a).cross(c - a).normalize_or_zero();
        let shade = 0.25 + 0.75 * n.dot(light).abs();
        let (pa, pb, pc) = (to_px(a), to_px(b), to_px(c));
        let xmin = pa.0.min(pb.0).min(pc.0).floor().max(0.0) as usize;
        let xmax = (pa.0.max(pb.0).max(pc.0).ceil() as usize).min(SIZE - 1);
        let ymin = pa.1.min(pb.1).min(pc.1).floor().max(0.0) as usize;
        let ymax = (pa.1.max(pb.1).max(pc.1).ceil() as usize).min(SIZE - 1);
        let area = (pb.0 - pa.0) * (pc.1 - pa.1) - (pc.0 - pa.0) * (pb.1 - pa.1);
        if area.abs() < 1e-12 {
            continue;
        }
        for y in ymin..=ymax {
            for x in xmin..=xmax {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let w0 = ((pb.0 - px) * (pc.1 - py) - (pc.0 - px) * (pb.1 - py)) / area;
                let w1 = ((pc.0 - px) * (pa.1 - py) - (pa.0 - px) * (pc.1 - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let d = w0 * pa.2 + w1 * pb.2 + w2 * pc.2;
                let k = y * SIZE + x;
                if d > depth[k] {
                    depth[k] = d;
                    let i = 3 * (y * width + x0 + x);
                    let g = (255.0 * shade) as u8;
                    img[i..i + 3].copy_from_slice(&[
                        g,
                        (g as f64 * 0.95) as u8,
                        (g as f64 * 0.85) as u8,
                    ]);
                }
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, scene_path, preset, seconds, out] = args.as_slice() else {
        println!("usage: preview SCENE.toml PRESET SECONDS OUT.png");
        return;
    };
    let scene = Scene::load(std::path::Path::new(scene_path)).expect("scene");
    let preset: Preset = preset.parse().expect("preset");
    let seconds: f64 = seconds.parse().expect("seconds");
    let mut built = scene.build(preset).expect("build");
    let dt = 1.0 / scene.frame_rate_hz;
    for _ in 0..(seconds / dt).round() as usize {
        step(&mut built.state, &built.params, dt);
    }
    let p = &built.state.positions;
    let tris = &built.params.model.triangles;
    let lo = p.iter().fold(DVec3::splat(f64::INFINITY), |m, q| m.min(*q));
    let hi = p
        .iter()
        .fold(DVec3::splat(f64::NEG_INFINITY), |m, q| m.max(*q));
    println!("bounds {lo:?} .. {hi:?}");
    let width = 2 * SIZE;
    let mut img = vec![40u8; 3 * width * SIZE];
    // Front: looking from the room (+z) towards the wall; side: looking along −x.
    let ymin = lo.y.min(0.0);
    draw(
        &mut img,
        width,
        0,
        p,
        tris,
        |q| (q.x, q.y, q.z),
        (lo.x, hi.x, ymin, hi.y),
    );
    let zmin = lo.z.min(scene.wall_z_m.unwrap_or(lo.z));
    draw(
        &mut img,
        width,
        SIZE,
        p,
        tris,
        |q| (q.z, q.y, -q.x),
        (zmin, zmin + (hi.y - ymin), ymin, hi.y),
    );
    let file = std::fs::File::create(out).expect("create png");
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width as u32, SIZE as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()
        .expect("header")
        .write_image_data(&img)
        .expect("write");
    println!("wrote {out}");
}

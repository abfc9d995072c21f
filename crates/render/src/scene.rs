//! The scene description both paths render, the linear image they produce, and image
//! comparison.

use std::path::Path;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::color::{Display, srgb_encode};
use crate::error::RenderError;
use crate::lighting::Lighting;
use crate::look::FabricLook;

/// Everything but the curtain's shape: light, camera, fabric, image size, display.
#[derive(Debug, Clone)]
pub struct SceneSetup {
    pub lighting: Lighting,
    pub camera: Camera,
    pub look: FabricLook,
    pub width: u32,
    pub height: u32,
    pub display: Display,
}

impl SceneSetup {
    /// Whether pixel (x, y)'s camera ray meets the floor where the window lets the sun reach it
    /// (the floor's sun patch as the room alone would light it, the curtain aside); false
    /// without a room.
    pub fn sees_sun_patch(&self, x: u32, y: u32) -> bool {
        let Some(room) = self.lighting.room else {
            return false;
        };
        let camera = &self.camera;
        let d = camera.ray(
            f64::from(x) + 0.5,
            f64::from(y) + 0.5,
            self.width,
            self.height,
        );
        if d.y >= 0.0 {
            return false;
        }
        let t_floor = (room.floor_y_m - camera.position.y) / d.y;
        let t_wall = if d.z < 0.0 {
            (room.wall_z_m - camera.position.z) / d.z
        } else {
            f64::INFINITY
        };
        let hit = camera.position + d * t_floor;
        t_floor < t_wall && self.lighting.sun_visible_from(hit + DVec3::Y * 1e-9)
    }
}

/// Which renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RenderPath {
    /// wgpu: the BTDF from the baked LUT, prefiltered environment, MSAA.
    Realtime,
    /// CPU: the exact BTDF/BRDF, importance-sampled, supersampled.
    Accurate,
}

impl RenderPath {
    pub fn name(self) -> &'static str {
        match self {
            RenderPath::Realtime => "realtime",
            RenderPath::Accurate => "accurate",
        }
    }
}

/// A frame in linear RGB radiance, row-major from the top left.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl LinearImage {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    pub fn set(&mut self, x: u32, y: u32, c: DVec3) {
        self.pixels[y as usize * self.width as usize + x as usize] =
            [c.x as f32, c.y as f32, c.z as f32];
    }

    pub fn get(&self, x: u32, y: u32) -> DVec3 {
        let c = self.pixels[y as usize * self.width as usize + x as usize];
        DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]))
    }

    /// Tone-mapped 8-bit sRGB, RGBA, opaque.
    pub fn to_rgba8(&self, display: &Display) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.pixels.len() * 4);
        for c in &self.pixels {
            let rgb = display.to_srgb8(DVec3::new(
                f64::from(c[0]),
                f64::from(c[1]),
                f64::from(c[2]),
            ));
            out.extend_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
        }
        out
    }

    /// Mean of each channel over a rectangle (x0..x1, y0..y1).
    pub fn mean_over(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> DVec3 {
        let mut sum = DVec3::ZERO;
        for y in y0..y1 {
            for x in x0..x1 {
                sum += self.get(x, y);
            }
        }
        sum / f64::from((x1 - x0) * (y1 - y0))
    }
}

/// Writes 8-bit RGBA as a PNG (deterministic bytes: fixed compression, no timestamps).
pub fn write_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<(), RenderError> {
    let out = |reason: String| RenderError::Output {
        file: path.to_path_buf(),
        reason,
    };
    let file = std::fs::File::create(path).map_err(|e| out(e.to_string()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header().map_err(|e| out(e.to_string()))?;
    writer
        .write_image_data(rgba)
        .map_err(|e| out(e.to_string()))?;
    writer.finish().map_err(|e| out(e.to_string()))?;
    Ok(())
}

/// How far one image is from a reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImageDifference {
    /// Mean over pixels of |a − b| / (mean luminance of the reference), linear.
    pub mean_relative_linear: f64,
    /// Max over pixels of |a − b| (luminance) / (mean luminance of the reference), linear.
    pub max_relative_linear: f64,
    /// 99th percentile of the same per-pixel measure (the max is a few edge pixels).
    pub p99_relative_linear: f64,
    /// Mean |a − b| over channels in 8-bit sRGB levels after the display transform.
    pub mean_srgb_levels: f64,
    /// Max |a − b| over pixels and channels in 8-bit sRGB levels.
    pub max_srgb_levels: f64,
}

fn luminance(c: DVec3) -> f64 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Compares `a` with `reference` (same size) and returns the difference and an error-map image
/// (8-bit RGBA: black = equal, white = 10 % of the mean luminance or more).
pub fn compare_images(
    a: &LinearImage,
    reference: &LinearImage,
    display: &Display,
) -> (ImageDifference, Vec<u8>) {
    assert_eq!((a.width, a.height), (reference.width, reference.height));
    let n = a.pixels.len();
    let mean_ref = (0..n)
        .map(|k| luminance(reference.get(k as u32 % a.width, k as u32 / a.width)))
        .sum::<f64>()
        / n as f64;
    let scale = if mean_ref > 0.0 { 1.0 / mean_ref } else { 1.0 };
    let mut rel = Vec::with_capacity(n);
    let (ra, rb) = (a.to_rgba8(display), reference.to_rgba8(display));
    let mut map = Vec::with_capacity(n * 4);
    for k in 0..n {
        let (x, y) = (k as u32 % a.width, k as u32 / a.width);
        let d = (luminance(a.get(x, y)) - luminance(reference.get(x, y))).abs() * scale;
        rel.push(d);
        let v = (srgb_encode((d / 0.1).min(1.0)) * 255.0).round() as u8;
        map.extend_from_slice(&[v, v, v, 255]);
    }
    let mean = rel.iter().sum::<f64>() / n as f64;
    let max = rel.iter().copied().fold(0.0, f64::max);
    let mut sorted = rel;
    sorted.sort_by(f64::total_cmp);
    let p99 = sorted[((n as f64 * 0.99) as usize).min(n - 1)];
    let mut sum_levels = 0.0;
    let mut max_levels: f64 = 0.0;
    for k in 0..n * 4 {
        if k % 4 == 3 {
            continue;
        }
        let d = (f64::from(ra[k]) - f64::from(rb[k])).abs();
        sum_levels += d;
        max_levels = max_levels.max(d);
    }
    (
        ImageDifference {
            mean_relative_linear: mean,
            max_relative_linear: max,
            p99_relative_linear: p99,
            mean_srgb_levels: sum_levels / (3 * n) as f64,
            max_srgb_levels: max_levels,
        },
        map,
    )
}

//! The light around the curtain: a sky seen through the window (an equirectangular radiance map,
//! procedural or loaded from a Radiance `.hdr` / PNG file), an optional sun, and the room — a
//! wall with the window opening behind the curtain, a floor, and a dimmer interior fill on the
//! room side. [`Lighting::radiance`] is the one definition both render paths use.
//!
//! Units: linear RGB radiance in W·m⁻²·sr⁻¹ on an arbitrary common scale (the display exposure
//! maps it to the screen); the sun is given by its irradiance on a surface facing it.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::RenderError;

/// An equirectangular RGB radiance map. Column u ↦ azimuth atan2(x, −z) (the window direction
/// −z is the centre column), row v ↦ polar angle from +y (row 0 is the zenith).
#[derive(Debug, Clone, PartialEq)]
pub struct SkyMap {
    pub width: usize,
    pub height: usize,
    /// Row-major linear RGB texels.
    pub texels: Vec<[f32; 3]>,
}

impl SkyMap {
    /// Texel-space coordinates of a unit direction.
    fn coordinates(&self, d: DVec3) -> (f64, f64) {
        let u = d.x.atan2(-d.z) / (2.0 * PI) + 0.5;
        let v = d.y.clamp(-1.0, 1.0).acos() / PI;
        (
            u * self.width as f64 - 0.5,
            (v * self.height as f64 - 0.5).clamp(0.0, self.height as f64 - 1.0),
        )
    }

    /// Bilinear lookup (wrapping in azimuth); the same rule as the shader's.
    pub fn lookup(&self, d: DVec3) -> DVec3 {
        let (x, y) = self.coordinates(d);
        let x0 = x.floor();
        let y0 = y.floor().min(self.height as f64 - 2.0).max(0.0);
        let fx = x - x0;
        let fy = (y - y0).clamp(0.0, 1.0);
        let wrap = |i: f64| (i as i64).rem_euclid(self.width as i64) as usize;
        let (i0, i1) = (wrap(x0), wrap(x0 + 1.0));
        let j0 = y0 as usize;
        let j1 = (j0 + 1).min(self.height - 1);
        let t = |i: usize, j: usize| {
            let c = self.texels[j * self.width + i];
            DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]))
        };
        let top = t(i0, j0) * (1.0 - fx) + t(i1, j0) * fx;
        let bottom = t(i0, j1) * (1.0 - fx) + t(i1, j1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// A map of one constant radiance.
    pub fn constant(rgb: DVec3) -> Self {
        Self {
            width: 4,
            height: 2,
            texels: vec![[rgb.x as f32, rgb.y as f32, rgb.z as f32]; 8],
        }
    }

    /// A map filled from a function of the direction at each texel centre.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(DVec3) -> DVec3) -> Self {
        let mut texels = Vec::with_capacity(width * height);
        for j in 0..height {
            let theta = PI * (j as f64 + 0.5) / height as f64;
            for i in 0..width {
                let phi = 2.0 * PI * ((i as f64 + 0.5) / width as f64 - 0.5);
                let d = DVec3::new(
                    theta.sin() * phi.sin(),
                    theta.cos(),
                    -theta.sin() * phi.cos(),
                );
                let c = f(d);
                texels.push([c.x as f32, c.y as f32, c.z as f32]);
            }
        }
        Self {
            width,
            height,
            texels,
        }
    }

    /// Largest map [`SkyMap::load`] reads, in pixels: an 8K equirectangular map, far finer than
    /// the renderer samples, whose texels take 384 MiB. The cap is checked from the image
    /// header, so a small file declaring a huge image is refused before anything is decoded.
    pub const MAX_WIDTH: u32 = 8192;
    pub const MAX_HEIGHT: u32 = 4096;

    /// Reads an equirectangular map: Radiance `.hdr` (linear radiance as stored) or PNG/other
    /// 8/16-bit image (sRGB-decoded, so 1.0 = white), at most [`SkyMap::MAX_WIDTH`] ×
    /// [`SkyMap::MAX_HEIGHT`] pixels. Errors name the file.
    pub fn load(path: &Path, scale: f64) -> Result<Self, RenderError> {
        let bad = |reason: String| RenderError::Input {
            file: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let image = crate::image_file::decode_capped(&bytes, Self::MAX_WIDTH, Self::MAX_HEIGHT)
            .map_err(|e| {
                bad(format!(
                    "not a readable .hdr or PNG image of at most {}×{} pixels: {e}",
                    Self::MAX_WIDTH,
                    Self::MAX_HEIGHT
                ))
            })?;
        let (width, height) = (image.width() as usize, image.height() as usize);
        if width < 4 || height < 2 {
            return Err(bad(format!(
                "{width}×{height} is too small for an equirectangular map (at least 4×2)"
            )));
        }
        let is_hdr = matches!(image, image::DynamicImage::ImageRgb32F(_));
        let rgb = image.to_rgb32f();
        let mut texels = Vec::with_capacity(width * height);
        for p in rgb.pixels() {
            let mut c = [0f32; 3];
            for (ck, &pk) in c.iter_mut().zip(&p.0) {
                let v = f64::from(pk);
                let lin = if is_hdr {
                    v
                } else {
                    crate::color::srgb_decode(v)
                };
                if !lin.is_finite() || lin < 0.0 {
                    return Err(bad(format!("texel value {v} is not a finite radiance ≥ 0")));
                }
                *ck = (lin * scale) as f32;
            }
            texels.push(c);
        }
        Ok(Self {
            width,
            height,
            texels,
        })
    }
}

/// The sun: a distant disc.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sun {
    /// Unit vector toward the sun (world frame, y up; outside the window is −z).
    pub direction: DVec3,
    /// Irradiance on a surface facing the sun, linear RGB.
    pub irradiance: DVec3,
    /// Angular radius, radians (the real sun: 0.00465).
    pub angular_radius: f64,
}

impl Sun {
    /// Radiance of the disc (irradiance / solid angle).
    pub fn disc_radiance(&self) -> DVec3 {
        let omega = 2.0 * PI * (1.0 - self.angular_radius.cos());
        self.irradiance / omega
    }
}

/// The wall behind the curtain with its window, and the floor (world frame, y up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Plane of the wall, z (m); the curtain hangs in front of it (larger z).
    pub wall_z_m: f64,
    /// The window opening in the wall: x and y ranges (m).
    pub window_x_m: [f64; 2],
    pub window_y_m: [f64; 2],
    /// Floor height, y (m).
    pub floor_y_m: f64,
    /// Radiance of the wall around the window (lit by the room), linear RGB.
    pub wall_radiance: DVec3,
    /// Radiance of the floor away from the sun patch.
    pub floor_radiance: DVec3,
    /// Lambertian albedo of the floor for the sun patch.
    pub floor_albedo: f64,
}

impl Room {
    /// The bundled curtain scene's room (wall at z = −0.12 m, window 1 m × 1.2 m, floor at 0).
    pub fn bundled() -> Self {
        Self {
            wall_z_m: -0.12,
            window_x_m: [-0.5, 0.5],
            window_y_m: [0.9, 2.1],
            floor_y_m: 0.0,
            wall_radiance: DVec3::splat(0.2),
            floor_radiance: DVec3::splat(0.12),
            floor_albedo: 0.3,
        }
    }

    fn in_window(&self, x: f64, y: f64) -> bool {
        (self.window_x_m[0]..=self.window_x_m[1]).contains(&x)
            && (self.window_y_m[0]..=self.window_y_m[1]).contains(&y)
    }
}

/// Everything that lights the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Lighting {
    /// Name for manifests ("window-noon", a file path, "uniform").
    pub name: String,
    /// Sky seen through the window (without the sun disc).
    pub sky: SkyMap,
    pub sun: Option<Sun>,
    /// The room; `None` = the sky map is seen in every direction (a uniform or test surround).
    pub room: Option<Room>,
    /// Radiance of the room interior (directions that meet neither wall nor floor), linear RGB.
    pub fill_radiance: DVec3,
}

/// The bundled light presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LightPreset {
    /// Clear sky, sun 40° high and 20° to the side, behind the curtain.
    WindowNoon,
    /// CIE standard overcast sky, no sun.
    Overcast,
    /// Low warm sun (8° high), warm dim sky, a warm lamp-lit room.
    Evening,
}

impl LightPreset {
    pub const ALL: [LightPreset; 3] = [
        LightPreset::WindowNoon,
        LightPreset::Overcast,
        LightPreset::Evening,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LightPreset::WindowNoon => "window-noon",
            LightPreset::Overcast => "overcast",
            LightPreset::Evening => "evening",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// Unit vector toward a sun at `elevation` above the horizon, `azimuth` from the window normal
/// (−z) toward +x, both in degrees.
pub fn sun_direction(elevation_deg: f64, azimuth_deg: f64) -> DVec3 {
    let (e, a) = (elevation_deg.to_radians(), azimuth_deg.to_radians());
    DVec3::new(e.cos() * a.sin(), e.sin(), -e.cos() * a.cos())
}

const SKY_WIDTH: usize = 256;
const SKY_HEIGHT: usize = 128;

/// A clear sky: a horizon-to-zenith gradient plus a glow around the sun; below the horizon the
/// lit ground outside.
fn clear_sky(zenith: DVec3, horizon: DVec3, ground: DVec3, sun: DVec3, glow: DVec3) -> SkyMap {
    SkyMap::from_fn(SKY_WIDTH, SKY_HEIGHT, |d| {
        if d.y < 0.0 {
            return ground;
        }
        let t = d.y.powf(0.5);
        let base = horizon * (1.0 - t) + zenith * t;
        let cos_sun = d.dot(sun).clamp(-1.0, 1.0);
        base + glow * ((cos_sun - 1.0) * 12.0).exp()
    })
}

impl Lighting {
    /// A preset with the given room.
    pub fn preset(preset: LightPreset, room: Room) -> Self {
        match preset {
            LightPreset::WindowNoon => {
                let direction = sun_direction(40.0, 20.0);
                Lighting {
                    name: preset.name().into(),
                    sky: clear_sky(
                        DVec3::new(0.55, 0.75, 1.25),
                        DVec3::new(1.3, 1.4, 1.5),
                        DVec3::new(0.45, 0.42, 0.36),
                        direction,
                        DVec3::new(1.5, 1.4, 1.2),
                    ),
                    sun: Some(Sun {
                        direction,
                        irradiance: DVec3::new(16.0, 15.2, 14.0),
                        angular_radius: 0.00465,
                    }),
                    room: Some(Room {
                        wall_radiance: DVec3::new(0.21, 0.2, 0.19),
                        floor_radiance: DVec3::new(0.16, 0.13, 0.1),
                        ..room
                    }),
                    fill_radiance: DVec3::new(0.17, 0.17, 0.17),
                }
            }
            LightPreset::Overcast => Lighting {
                name: preset.name().into(),
                // CIE standard overcast: L(θz) = Lz·(1 + 2cosθz)/3.
                sky: SkyMap::from_fn(SKY_WIDTH, SKY_HEIGHT, |d| {
                    if d.y < 0.0 {
                        DVec3::splat(0.3)
                    } else {
                        DVec3::splat(1.8 * (1.0 + 2.0 * d.y) / 3.0)
                    }
                }),
                sun: None,
                room: Some(Room {
                    wall_radiance: DVec3::splat(0.13),
                    floor_radiance: DVec3::splat(0.09),
                    ..room
                }),
                fill_radiance: DVec3::splat(0.11),
            },
            LightPreset::Evening => {
                let direction = sun_direction(8.0, -25.0);
                Lighting {
                    name: preset.name().into(),
                    sky: clear_sky(
                        DVec3::new(0.25, 0.32, 0.55),
                        DVec3::new(1.1, 0.62, 0.35),
                        DVec3::new(0.2, 0.15, 0.1),
                        direction,
                        DVec3::new(2.0, 1.0, 0.4),
                    ),
                    sun: Some(Sun {
                        direction,
                        irradiance: DVec3::new(9.0, 5.0, 2.2),
                        angular_radius: 0.00465,
                    }),
                    room: Some(Room {
                        wall_radiance: DVec3::new(0.12, 0.09, 0.065),
                        floor_radiance: DVec3::new(0.09, 0.065, 0.045),
                        ..room
                    }),
                    fill_radiance: DVec3::new(0.11, 0.085, 0.06),
                }
            }
        }
    }

    /// A sky from an equirectangular image with the window-noon room and fill, no sun.
    pub fn from_image(path: &Path, room: Room) -> Result<Self, RenderError> {
        let noon = Self::preset(LightPreset::WindowNoon, room);
        Ok(Lighting {
            name: path.display().to_string(),
            sky: SkyMap::load(path, 1.0)?,
            sun: None,
            ..noon
        })
    }

    /// `PRESET` or a file path.
    pub fn from_arg(arg: &str, room: Room) -> Result<Self, RenderError> {
        match LightPreset::from_name(arg) {
            Some(p) => Ok(Self::preset(p, room)),
            None => {
                let path = PathBuf::from(arg);
                if !path.exists() {
                    return Err(RenderError::Input {
                        file: path,
                        reason: format!(
                            "is neither a light preset ({}) nor an existing image file",
                            LightPreset::ALL.map(|p| p.name()).join(", ")
                        ),
                    });
                }
                Self::from_image(&path, room)
            }
        }
    }

    /// Radiance `l` from every direction on both sides, no sun, no room (the ground-truth test's
    /// surround).
    pub fn uniform(l: f64) -> Self {
        Lighting {
            name: "uniform".into(),
            sky: SkyMap::constant(DVec3::splat(l)),
            sun: None,
            room: None,
            fill_radiance: DVec3::splat(l),
        }
    }

    /// Whether the sun reaches point `p` through the window (the room's part of the sun's
    /// visibility; the accurate path adds the curtain's shadow, [`Lighting::radiance_lit`]).
    pub fn sun_visible_from(&self, p: DVec3) -> bool {
        let Some(sun) = self.sun else { return false };
        match &self.room {
            None => true,
            Some(room) => {
                let d = sun.direction;
                if d.z >= 0.0 || p.z <= room.wall_z_m {
                    return false;
                }
                let t = (room.wall_z_m - p.z) / d.z;
                let hit = p + d * t;
                room.in_window(hit.x, hit.y)
            }
        }
    }

    /// The sun's irradiance on the floor at `hit` through the window with nothing in the way
    /// (the sun patch of [`Lighting::radiance`]).
    pub fn sun_on_floor(&self, hit: DVec3) -> DVec3 {
        match self.sun {
            Some(sun) if self.sun_visible_from(hit + DVec3::Y * 1e-9) => {
                sun.irradiance * sun.direction.y.max(0.0)
            }
            _ => DVec3::ZERO,
        }
    }

    /// Radiance arriving at `p` from direction `d` (unit, pointing away from `p`), tracing the
    /// room: window (sky, and the sun disc when `with_sun_disc`), wall, floor (with its sun patch),
    /// else the interior fill. The curtain casts no shadow here; the accurate path's
    /// [`Lighting::radiance_lit`] adds it.
    pub fn radiance(&self, p: DVec3, d: DVec3, with_sun_disc: bool) -> DVec3 {
        self.trace_room(p, d, with_sun_disc, None)
    }

    /// [`Lighting::radiance`] with the floor's irradiance from the sun at a floor point given by
    /// `floor_sun` (the accurate path's traces the curtain's shadow and the light its yarn
    /// scatters); the floor adds it to its room radiance as a Lambertian surface of albedo
    /// `floor_albedo`.
    pub fn radiance_lit(
        &self,
        p: DVec3,
        d: DVec3,
        with_sun_disc: bool,
        floor_sun: &mut dyn FnMut(DVec3) -> DVec3,
    ) -> DVec3 {
        self.trace_room(p, d, with_sun_disc, Some(floor_sun))
    }

    fn trace_room(
        &self,
        p: DVec3,
        d: DVec3,
        with_sun_disc: bool,
        floor_sun: Option<&mut dyn FnMut(DVec3) -> DVec3>,
    ) -> DVec3 {
        let sky = |d: DVec3| {
            let mut l = self.sky.lookup(d);
            if with_sun_disc
                && let Some(sun) = self.sun
                && d.dot(sun.direction) >= sun.angular_radius.cos()
            {
                l += sun.disc_radiance();
            }
            l
        };
        let Some(room) = &self.room else {
            return sky(d);
        };
        let t_wall = if d.z < 0.0 && p.z > room.wall_z_m {
            (room.wall_z_m - p.z) / d.z
        } else {
            f64::INFINITY
        };
        let t_floor = if d.y < 0.0 && p.y > room.floor_y_m {
            (room.floor_y_m - p.y) / d.y
        } else {
            f64::INFINITY
        };
        if t_wall < t_floor {
            let hit = p + d * t_wall;
            if room.in_window(hit.x, hit.y) {
                sky(d)
            } else {
                room.wall_radiance
            }
        } else if t_floor.is_finite() {
            let hit = p + d * t_floor;
            let mut l = room.floor_radiance;
            match floor_sun {
                Some(floor_sun) => {
                    if self.sun.is_some() {
                        l += floor_sun(hit) * (room.floor_albedo / PI);
                    }
                }
                None => {
                    if let Some(sun) = self.sun
                        && self.sun_visible_from(hit + DVec3::Y * 1e-9)
                    {
                        l += sun.irradiance * (room.floor_albedo * sun.direction.y.max(0.0) / PI);
                    }
                }
            }
            l
        } else {
            self.fill_radiance
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sky_map_past_the_size_cap_is_refused() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let path = tmp.path().join("wide.png");
        image::RgbImage::new(SkyMap::MAX_WIDTH + 1, 2)
            .save(&path)
            .expect("png");
        let err = SkyMap::load(&path, 1.0).expect_err("too wide");
        assert!(err.to_string().contains("at most 8192×4096"), "{err}");
        image::RgbImage::new(8, 4).save(&path).expect("png");
        assert_eq!(SkyMap::load(&path, 1.0).expect("fits").texels.len(), 32);
    }

    #[test]
    fn constant_map_returns_its_value_everywhere() {
        let m = SkyMap::constant(DVec3::new(0.1, 0.2, 0.3));
        for d in [
            DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            DVec3::new(1.0, 1.0, -1.0).normalize(),
        ] {
            assert!((m.lookup(d) - DVec3::new(0.1, 0.2, 0.3)).length() < 1e-7);
        }
    }

    #[test]
    fn map_lookup_at_texel_centres_returns_the_texel() {
        let f = |d: DVec3| DVec3::new(d.x + 2.0, d.y + 2.0, d.z + 2.0);
        let m = SkyMap::from_fn(64, 32, f);
        // Texel (10, 7)'s centre direction.
        let theta = PI * 7.5 / 32.0;
        let phi = 2.0 * PI * (10.5 / 64.0 - 0.5);
        let d = DVec3::new(
            theta.sin() * phi.sin(),
            theta.cos(),
            -theta.sin() * phi.cos(),
        );
        assert!((m.lookup(d) - f(d)).length() < 1e-6);
    }

    #[test]
    fn sun_shines_through_the_window_only() {
        let l = Lighting::preset(LightPreset::WindowNoon, Room::bundled());
        assert!(l.sun_visible_from(DVec3::new(0.0, 1.5, 0.0)));
        // Far to the side of the window, the wall blocks it.
        assert!(!l.sun_visible_from(DVec3::new(2.0, 1.5, 0.0)));
        // Behind the wall: never.
        assert!(!l.sun_visible_from(DVec3::new(0.0, 1.5, -1.0)));
    }

    #[test]
    fn room_radiance_distinguishes_window_wall_floor_and_fill() {
        let l = Lighting::preset(LightPreset::Overcast, Room::bundled());
        let p = DVec3::new(0.0, 1.5, 0.5);
        let room = l.room.expect("room");
        // Straight at the window: sky.
        assert_eq!(l.radiance(p, -DVec3::Z, false), l.sky.lookup(-DVec3::Z));
        // At the wall beside the window.
        let d = (DVec3::new(1.5, 1.5, -0.12) - p).normalize();
        assert_eq!(l.radiance(p, d, false), room.wall_radiance);
        // Down: floor; up and into the room: fill.
        assert_eq!(l.radiance(p, -DVec3::Y, false), room.floor_radiance);
        assert_eq!(
            l.radiance(p, DVec3::new(0.0, 0.6, 0.8), false),
            l.fill_radiance
        );
    }

    #[test]
    fn sun_disc_carries_the_sun_irradiance() {
        let sun = Sun {
            direction: DVec3::Y,
            irradiance: DVec3::splat(10.0),
            angular_radius: 0.01,
        };
        // ∫ over the disc of L·cosθ ≈ L·Ω for a small disc around the normal.
        let omega = 2.0 * PI * (1.0 - 0.01f64.cos());
        assert!((sun.disc_radiance().x * omega - 10.0).abs() < 1e-9);
    }
}

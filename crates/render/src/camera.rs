//! Pinhole cameras: the framing fitted to the curtain's animation (the default), the presets
//! that frame it as the paper's figures do, and a custom `[camera]` table in a scene file.

use std::path::Path;

use glam::{DMat4, DVec3};
use lacelab_cloth::AnimationCache;
use serde::{Deserialize, Serialize};

use crate::error::RenderError;

/// A pinhole camera (world frame, y up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub position: DVec3,
    pub target: DVec3,
    /// Vertical field of view, degrees.
    pub vertical_fov_deg: f64,
}

/// Camera presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraPreset {
    /// From the room, square on to the curtain, the whole drop in view.
    Frontal,
    /// From the room, 25° to the side, so the folds show depth.
    Oblique,
}

impl CameraPreset {
    pub const ALL: [CameraPreset; 2] = [CameraPreset::Frontal, CameraPreset::Oblique];

    pub fn name(self) -> &'static str {
        match self {
            CameraPreset::Frontal => "frontal",
            CameraPreset::Oblique => "oblique",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The camera for a curtain hanging at z = 0 whose top is at `top_m` and drop `drop_m`.
    pub fn camera(self, top_m: f64, drop_m: f64) -> Camera {
        let centre = DVec3::new(0.0, top_m - 0.5 * drop_m, 0.0);
        let fov: f64 = 42.0;
        // Far enough that the drop plus 10 % fills the vertical field.
        let distance = 0.55 * drop_m * 1.1 / (0.5 * fov.to_radians()).tan();
        let position = match self {
            CameraPreset::Frontal => centre + DVec3::new(0.0, 0.0, distance),
            CameraPreset::Oblique => {
                let a = 25f64.to_radians();
                centre + DVec3::new(distance * a.sin(), 0.0, distance * a.cos())
            }
        };
        Camera {
            position,
            target: centre,
            vertical_fov_deg: fov,
        }
    }
}

/// Vertical field of view of the presets and of the fitted framing, degrees.
pub const DEFAULT_FOV_DEG: f64 = 42.0;

/// Share of the frame's width (or height, where that binds first) that the fitted framing gives
/// the curtain's bounding box: above the 60 % the stimuli need, so that a frame narrower than
/// the whole animation's box still fills 60 %, and below 100 % so that the wall and window
/// beside the curtain stay in view.
pub const FIT_FILL: f64 = 0.72;

/// Grid the fitted framing snaps the bounding box out to, m: animations that differ by less
/// than this in extent (another seed, a slightly different solve) get the very same camera.
pub const FIT_SNAP_M: f64 = 0.05;

/// Margin below the curtain's hem when the whole drop does not fit the frame, as a share of
/// half the frame's height: the hem (whose swing shows bend and shear best) and a strip of floor
/// stay in view, the top of the drop is cropped.
const FIT_HEM_MARGIN: f64 = 0.08;

/// An axis-aligned box (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub min: DVec3,
    pub max: DVec3,
}

impl Bounds {
    /// The box around every vertex of every frame of an animation.
    pub fn of_animation(cache: &AnimationCache) -> Self {
        let mut min = DVec3::splat(f64::INFINITY);
        let mut max = DVec3::splat(f64::NEG_INFINITY);
        for p in cache.frames.iter().flat_map(|f| &f.positions) {
            let p = DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            min = min.min(p);
            max = max.max(p);
        }
        Self { min, max }
    }

    /// The box of a curtain hanging flat at z = 0 from `top_m` with drop `drop_m` and width
    /// `width_m` (for callers without an animation).
    pub fn hanging(top_m: f64, drop_m: f64, width_m: f64) -> Self {
        Self {
            min: DVec3::new(-0.5 * width_m, top_m - drop_m, 0.0),
            max: DVec3::new(0.5 * width_m, top_m, 0.0),
        }
    }

    /// The eight corners.
    pub fn corners(&self) -> [DVec3; 8] {
        let (a, b) = (self.min, self.max);
        [0, 1, 2, 3, 4, 5, 6, 7].map(|k| {
            DVec3::new(
                if k & 1 == 0 { a.x } else { b.x },
                if k & 2 == 0 { a.y } else { b.y },
                if k & 4 == 0 { a.z } else { b.z },
            )
        })
    }

    fn snapped(&self, step: f64) -> Self {
        Self {
            min: (self.min / step).floor() * step,
            max: (self.max / step).ceil() * step,
        }
    }
}

/// How a frame is framed: fitted to the curtain's animation, a named preset, or a given camera.
/// In files: `"fit"`, `"frontal"`, `"oblique"` or `{"custom": {camera}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraChoice {
    /// [`Camera::fit`] to the bounding box of the whole animation (the default); a scene file's
    /// `[camera]` table replaces it (see [`camera_from_scene`]).
    Fit,
    /// [`CameraPreset::Frontal`], the paper's framing.
    Frontal,
    /// [`CameraPreset::Oblique`].
    Oblique,
    /// This camera.
    Custom(Camera),
}

impl CameraChoice {
    /// The names `--camera` takes.
    pub const NAMES: [&'static str; 3] = ["fit", "frontal", "oblique"];

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "fit" => Some(CameraChoice::Fit),
            "frontal" => Some(CameraChoice::Frontal),
            "oblique" => Some(CameraChoice::Oblique),
            _ => None,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            CameraChoice::Fit => "fit",
            CameraChoice::Frontal => "frontal",
            CameraChoice::Oblique => "oblique",
            CameraChoice::Custom(_) => "custom",
        }
    }

    /// The camera for a curtain hanging from `top_m` with drop `drop_m` whose animation spans
    /// `bounds`, at `width`×`height` pixels. `scene_camera` is a scene file's `[camera]` table:
    /// it replaces the fitted framing, not a named preset or a custom camera given here.
    pub fn camera(
        &self,
        scene_camera: Option<Camera>,
        bounds: &Bounds,
        top_m: f64,
        drop_m: f64,
        width: u32,
        height: u32,
    ) -> Camera {
        match *self {
            CameraChoice::Fit => scene_camera.unwrap_or_else(|| Camera::fit(bounds, width, height)),
            CameraChoice::Frontal => CameraPreset::Frontal.camera(top_m, drop_m),
            CameraChoice::Oblique => CameraPreset::Oblique.camera(top_m, drop_m),
            CameraChoice::Custom(c) => c,
        }
    }
}

impl Camera {
    /// The default framing: square on to the curtain from the room, looking level, as close as
    /// makes the back face of the box `bounds` (snapped out to [`FIT_SNAP_M`]) fill
    /// [`FIT_FILL`] of the frame's width — or of its height, where that is reached first — at
    /// this aspect ratio. Where the whole drop then fits, it is centred; else the hem sits just
    /// above the frame's bottom and the top is cropped (a 1.2 m × 2 m curtain at 4:3 cannot fill
    /// 60 % of the width with its whole drop in view). The wall and window beside it stay in
    /// view.
    pub fn fit(bounds: &Bounds, width: u32, height: u32) -> Camera {
        let b = bounds.snapped(FIT_SNAP_M);
        let fov = DEFAULT_FOV_DEG;
        let t = (0.5 * fov.to_radians()).tan();
        let aspect = f64::from(width) / f64::from(height);
        let size = b.max - b.min;
        let centre = 0.5 * (b.min + b.max);
        // Distance from the box's back face, where the rod holds the curtain at its full width
        // (what billows toward the room is nearer and projects wider still).
        let d_width = size.x / (2.0 * FIT_FILL * t * aspect);
        let d_height = size.y / (2.0 * FIT_FILL * t);
        let d = d_width.min(d_height).max(size.z + 0.05);
        // The hem nearest the camera projects lowest.
        let half_view = (d - size.z) * t;
        let y = if 0.5 * size.y <= (1.0 - FIT_HEM_MARGIN) * half_view {
            centre.y
        } else {
            b.min.y + (1.0 - FIT_HEM_MARGIN) * half_view
        };
        let position = DVec3::new(centre.x, y, b.min.z + d);
        Camera {
            position,
            target: DVec3::new(centre.x, y, centre.z),
            vertical_fov_deg: fov,
        }
    }

    /// The share of the frame's width and height that the points' projection spans (their
    /// on-screen bounding box clipped to the frame); points behind the camera are skipped.
    pub fn coverage(
        &self,
        points: impl IntoIterator<Item = DVec3>,
        width: u32,
        height: u32,
    ) -> (f64, f64) {
        let m = self.clip_from_world(width, height);
        let (mut lo, mut hi) = (
            glam::DVec2::splat(f64::INFINITY),
            glam::DVec2::splat(f64::NEG_INFINITY),
        );
        for p in points {
            let c = m * p.extend(1.0);
            if c.w <= 0.0 {
                continue;
            }
            let ndc = glam::DVec2::new(c.x / c.w, c.y / c.w);
            lo = lo.min(ndc);
            hi = hi.max(ndc);
        }
        if lo.x > hi.x {
            return (0.0, 0.0);
        }
        let lo = lo.clamp(glam::DVec2::splat(-1.0), glam::DVec2::splat(1.0));
        let hi = hi.clamp(glam::DVec2::splat(-1.0), glam::DVec2::splat(1.0));
        (0.5 * (hi.x - lo.x), 0.5 * (hi.y - lo.y))
    }

    /// Orthonormal camera basis: right, up, forward.
    pub fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let forward = (self.target - self.position).normalize();
        let right = forward.cross(DVec3::Y).normalize();
        let up = right.cross(forward);
        (right, up, forward)
    }

    /// The unit ray direction through image point (x, y) in pixels (origin top left, y down).
    pub fn ray(&self, x: f64, y: f64, width: u32, height: u32) -> DVec3 {
        let (right, up, forward) = self.basis();
        let half_h = (0.5 * self.vertical_fov_deg.to_radians()).tan();
        let aspect = f64::from(width) / f64::from(height);
        let sx = (2.0 * x / f64::from(width) - 1.0) * half_h * aspect;
        let sy = (1.0 - 2.0 * y / f64::from(height)) * half_h;
        (forward + right * sx + up * sy).normalize()
    }

    /// clip_from_world for the GPU (right-handed, depth 0..1), consistent with [`Camera::ray`].
    pub fn clip_from_world(&self, width: u32, height: u32) -> DMat4 {
        let aspect = f64::from(width) / f64::from(height);
        // wgpu's clip space: y up, depth 0..1 (the D3D convention).
        let proj = glam::dcamera::rh::proj::directx::perspective(
            self.vertical_fov_deg.to_radians(),
            aspect,
            0.05,
            50.0,
        );
        let view = glam::dcamera::rh::view::look_at_mat4(self.position, self.target, DVec3::Y);
        proj * view
    }
}

/// The `[camera]` table of a scene file, if it has one: `position = [x, y, z]` and
/// `target = [x, y, z]` (m, world frame) and `vertical_fov_deg` (1…170, default 42). Other keys
/// of the file are the cloth's; a malformed table is refused with the file, line and key.
pub fn camera_from_scene(text: &str, file: &Path) -> Result<Option<Camera>, RenderError> {
    use toml::Spanned;
    #[derive(Deserialize)]
    struct RawFile {
        camera: Option<Spanned<RawCamera>>,
    }
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawCamera {
        position: Spanned<[f64; 3]>,
        target: Spanned<[f64; 3]>,
        vertical_fov_deg: Option<Spanned<f64>>,
    }
    let line = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
    let err = |offset: usize, key: &str, reason: String| RenderError::Syntax {
        file: file.to_path_buf(),
        line: line(offset),
        key: key.to_string(),
        reason,
    };
    let raw: RawFile = toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start).min(text.len());
        // Name the key on the error's line (`camera.KEY` inside the table).
        let start = text[..offset].rfind('\n').map_or(0, |k| k + 1);
        let own = text[start..].split(['=', '\n']).next().unwrap_or("").trim();
        let in_table = text[..start]
            .lines()
            .rev()
            .find(|l| l.trim_start().starts_with('['))
            .is_some_and(|l| l.trim() == "[camera]");
        let key = if in_table && !own.is_empty() && !own.starts_with('[') {
            format!("camera.{own}")
        } else {
            "camera".to_string()
        };
        err(offset, &key, e.message().to_string())
    })?;
    let Some(table) = raw.camera else {
        return Ok(None);
    };
    let c = table.get_ref();
    let point = |v: &Spanned<[f64; 3]>, key: &str| {
        let p = *v.get_ref();
        if p.iter().all(|x| x.is_finite() && x.abs() <= 1000.0) {
            Ok(DVec3::from_array(p))
        } else {
            Err(err(
                v.span().start,
                key,
                format!("must be three finite coordinates within ±1000 m, got {p:?}"),
            ))
        }
    };
    let position = point(&c.position, "camera.position")?;
    let target = point(&c.target, "camera.target")?;
    let fov = match &c.vertical_fov_deg {
        None => DEFAULT_FOV_DEG,
        Some(v) => {
            let f = *v.get_ref();
            if !(f.is_finite() && (1.0..=170.0).contains(&f)) {
                return Err(err(
                    v.span().start,
                    "camera.vertical_fov_deg",
                    format!("must be in [1, 170] degrees, got {f}"),
                ));
            }
            f
        }
    };
    let view = target - position;
    if view.length() < 1e-6 {
        return Err(err(
            c.target.span().start,
            "camera.target",
            "must differ from camera.position".into(),
        ));
    }
    if view.normalize().y.abs() > 0.999 {
        return Err(err(
            c.target.span().start,
            "camera.target",
            "looks straight up or down, which leaves the image's up direction undefined".into(),
        ));
    }
    Ok(Some(Camera {
        position,
        target,
        vertical_fov_deg: fov,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_rays_agree() {
        let cam = CameraPreset::Oblique.camera(2.2, 2.0);
        let (w, h) = (640, 360);
        let m = cam.clip_from_world(w, h);
        for (x, y) in [(10.5, 20.5), (320.0, 180.0), (600.25, 300.75)] {
            let p = cam.position + cam.ray(x, y, w, h) * 2.7;
            let c = m * p.extend(1.0);
            let ndc = c.truncate() / c.w;
            let px = (ndc.x + 1.0) * 0.5 * f64::from(w);
            let py = (1.0 - ndc.y) * 0.5 * f64::from(h);
            assert!((px - x).abs() < 1e-6 && (py - y).abs() < 1e-6, "{px},{py}");
            assert!((0.0..=1.0).contains(&ndc.z));
        }
    }

    #[test]
    fn presets_look_at_the_curtain_centre() {
        for p in CameraPreset::ALL {
            let cam = p.camera(2.2, 2.0);
            let centre = cam.ray(320.0, 180.0, 640, 360);
            let to_target = (cam.target - cam.position).normalize();
            assert!((centre - to_target).length() < 1e-9);
            assert!(cam.position.z > 1.0);
        }
    }

    #[test]
    fn the_fitted_framing_fills_the_frame_and_leaves_room_around() {
        // The bundled curtain's rod span and drop, folds 10 cm deep, swinging 20 cm into the
        // room, at 4:3 and at a portrait 3:4 where the whole drop fits.
        let bounds = Bounds {
            min: DVec3::new(-0.6, 0.2, -0.05),
            max: DVec3::new(0.6, 2.2, 0.25),
        };
        for (w, h) in [(640, 480), (480, 640), (1280, 720)] {
            let cam = Camera::fit(&bounds, w, h);
            let (fx, fy) = cam.coverage(bounds.corners(), w, h);
            assert!(fx >= 0.6 && fy >= 0.6, "{w}×{h}: {fx} × {fy}");
            // The room beside the curtain is in view: the rod's plane spans less than the
            // whole width.
            let back = bounds.corners().into_iter().filter(|p| p.z < 0.0);
            let (bx, _) = cam.coverage(back, w, h);
            assert!(bx < 0.8, "{w}×{h}: {bx}");
            // The hem is in the frame.
            let hem = cam.coverage(bounds.corners().into_iter().filter(|p| p.y < 1.0), w, h);
            assert!(hem.1 > 0.0);
            let m = cam.clip_from_world(w, h);
            for p in bounds.corners().into_iter().filter(|p| p.y < 1.0) {
                let c = m * p.extend(1.0);
                assert!(c.y / c.w > -1.0, "{w}×{h}: hem below the frame");
            }
        }
        // Boxes within the snap grid get the very same camera.
        let nudged = Bounds {
            min: bounds.min + DVec3::splat(0.004),
            max: bounds.max - DVec3::splat(0.004),
        };
        assert_eq!(
            Camera::fit(&bounds, 640, 480),
            Camera::fit(&nudged, 640, 480)
        );
    }

    #[test]
    fn a_camera_table_round_trips_and_bad_keys_are_refused() {
        let file = Path::new("scene.toml");
        let text = "[cloth]\nwidth_m = 1.0\n\n[camera]\nposition = [0.1, 1.2, 2.5]\n\
                    target = [0.0, 1.1, 0.0]\nvertical_fov_deg = 35.0\n";
        let cam = camera_from_scene(text, file)
            .expect("parse")
            .expect("table");
        assert_eq!(cam.position, DVec3::new(0.1, 1.2, 2.5));
        assert_eq!(cam.target, DVec3::new(0.0, 1.1, 0.0));
        assert_eq!(cam.vertical_fov_deg, 35.0);
        // Written back as a table, it reads the same.
        let back = format!(
            "[camera]\nposition = {:?}\ntarget = {:?}\nvertical_fov_deg = {:?}\n",
            cam.position.to_array(),
            cam.target.to_array(),
            cam.vertical_fov_deg
        );
        assert_eq!(camera_from_scene(&back, file).expect("parse"), Some(cam));
        // And as a choice in JSON (the bake settings' form).
        let choice = CameraChoice::Custom(cam);
        let json = serde_json::to_string(&choice).expect("json");
        assert_eq!(
            serde_json::from_str::<CameraChoice>(&json).expect("back"),
            choice
        );
        assert_eq!(
            serde_json::to_string(&CameraChoice::Fit).expect("json"),
            "\"fit\""
        );
        assert_eq!(
            serde_json::from_str::<CameraChoice>("\"frontal\"").expect("old settings"),
            CameraChoice::Frontal
        );
        assert_eq!(
            camera_from_scene("[cloth]\nwidth_m = 1.0\n", file).expect("none"),
            None
        );
        for (bad, line, key, says) in [
            (
                "[camera]\nposition = [0, 1, 2]\ntarget = [0, 1, 0]\nfov = 30\n",
                4,
                "camera.fov",
                "unknown field `fov`",
            ),
            (
                "[camera]\nposition = [0, 1, 2]\n",
                1,
                "camera",
                "missing field `target`",
            ),
            (
                "[camera]\nposition = [0, 1]\ntarget = [0, 1, 0]\n",
                2,
                "camera.position",
                "",
            ),
            (
                "[camera]\nposition = [0, 1, 2]\ntarget = [0, 1, 0]\nvertical_fov_deg = 200.0\n",
                4,
                "camera.vertical_fov_deg",
                "[1, 170]",
            ),
            (
                "x = 1\n[camera]\nposition = [0, 1, 2]\ntarget = [0, 1, 2]\n",
                4,
                "camera.target",
                "differ",
            ),
            (
                "[camera]\nposition = [0, 1, 2]\ntarget = [0, 5, 2]\n",
                3,
                "camera.target",
                "straight up",
            ),
            (
                "[camera]\nposition = [0, 1e9, 2]\ntarget = [0, 1, 0]\n",
                2,
                "camera.position",
                "±1000",
            ),
        ] {
            let e = camera_from_scene(bad, file).expect_err(bad);
            let RenderError::Syntax {
                line: l,
                key: k,
                reason,
                ..
            } = &e
            else {
                panic!("{e}");
            };
            assert_eq!((*l, k.as_str()), (line, key), "{bad}: {e}");
            assert!(reason.contains(says), "{bad}: {e}");
            assert!(
                e.to_string().starts_with(&format!("scene.toml:{line}: ")),
                "{e}"
            );
        }
    }
}

//! Pinhole cameras and the presets that frame the curtain as the paper's figures do.

use glam::{DMat4, DVec3};
use serde::{Deserialize, Serialize};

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

impl Camera {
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
}

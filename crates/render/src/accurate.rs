//! The accurate path: the exact BTDF and BRDF evaluated per sample on the CPU.
//!
//! Per pixel, s×s stratified supersamples; a camera ray meets the curtain (BVH) or the room.
//! On the curtain, the hole part continues the ray straight on (up to `max_layers` layers of
//! fabric), and the yarn part estimates the scattered light: transmission by one-sample MIS over
//! a mixture of the two HG lobes and a cosine lobe for the residual gap light, reflection by the
//! BRDF's own sampling, the sun as a delta light through the window. Secondary rays see the
//! room, not the curtain (neither path has curtain self-shadowing or inter-reflection).
//!
//! Tiles of 16×16 pixels run in parallel with rayon; every pixel's random numbers come from its
//! own counter-based generator seeded by (seed, frame, pixel), so the image is the same bytes
//! whatever the thread count.

use std::f64::consts::PI;

use glam::DVec3;
pub(crate) use lacelab_btdf::orthonormal_basis;
use rayon::prelude::*;

use crate::mesh::{Bvh, CurtainMesh};
use crate::scene::{LinearImage, SceneSetup};

/// Quality knobs of the accurate path.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AccurateSettings {
    /// Supersamples per pixel along each axis (s×s per pixel).
    pub samples_per_axis: u32,
    /// Secondary samples per supersample for each of transmission and reflection.
    pub lobe_samples: u32,
    /// Fabric layers a ray may pass through holes before the room is taken as seen.
    pub max_layers: u32,
    pub seed: u64,
}

impl Default for AccurateSettings {
    fn default() -> Self {
        Self {
            samples_per_axis: 3,
            lobe_samples: 4,
            max_layers: 4,
            seed: 1,
        }
    }
}

/// SplitMix64: a counter-based generator, one per pixel.
struct Rng(u64);

impl Rng {
    fn new(seed: u64, frame: u64, pixel: u64) -> Self {
        let mut r = Rng(seed
            ^ frame.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ pixel.wrapping_mul(0xD1B5_4A32_D192_ED03));
        r.next();
        r
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

struct Tracer<'a> {
    setup: &'a SceneSetup,
    mesh: &'a CurtainMesh,
    bvh: Bvh,
    settings: AccurateSettings,
    /// Mixture probabilities of the transmission sampler: diffuse lobe, directional lobe,
    /// residual gap (cosine).
    mix: [f64; 3],
}

impl Tracer<'_> {
    fn trace(&self, origin: DVec3, dir: DVec3, layer: u32, rng: &mut Rng) -> DVec3 {
        if layer < self.settings.max_layers
            && let Some(hit) = self
                .bvh
                .intersect(self.mesh, origin, dir, 1e-7, f64::INFINITY)
        {
            let tri = self.mesh.triangles[hit.triangle as usize];
            let (b1, b2) = (hit.b1, hit.b2);
            let b0 = 1.0 - b1 - b2;
            let [i0, i1, i2] = tri.map(|v| v as usize);
            let p = origin + dir * hit.t;
            let n = (self.mesh.normals[i0] * b0
                + self.mesh.normals[i1] * b1
                + self.mesh.normals[i2] * b2)
                .try_normalize()
                .unwrap_or(DVec3::Z);
            let uv = |k: usize| self.mesh.uvs[[i0, i1, i2][k]];
            let u = uv(0)[0] * b0 + uv(1)[0] * b1 + uv(2)[0] * b2;
            let v = uv(0)[1] * b0 + uv(1)[1] * b1 + uv(2)[1] * b2;
            return self.shade(p, n, u, v, -dir, layer, rng);
        }
        self.setup.lighting.radiance(origin, dir, true)
    }

    #[allow(clippy::too_many_arguments)]
    fn shade(
        &self,
        p: DVec3,
        n: DVec3,
        u: f64,
        v: f64,
        wo: DVec3,
        layer: u32,
        rng: &mut Rng,
    ) -> DVec3 {
        let look = &self.setup.look;
        let lighting = &self.setup.lighting;
        // Double-sided: the side facing the viewer is the local +z.
        let n = if n.dot(wo) < 0.0 { -n } else { n };
        let (t, b) = orthonormal_basis(n);
        let to_local = |w: DVec3| DVec3::new(w.dot(t), w.dot(b), w.dot(n));
        let to_world = |w: DVec3| t * w.x + b * w.y + n * w.z;
        let wo_l = to_local(wo);
        let mu_o = wo_l.z.abs().min(1.0);
        let c = look.pattern().coverage_at(u, v);
        let mut out = DVec3::ZERO;

        let hole = (1.0 - c) * look.hole_transmittance(mu_o);
        if hole > 0.0 {
            out += hole * self.trace(p - wo * 1e-6, -wo, layer + 1, rng);
        }
        let yarn = c * look.yarn_weight();
        if yarn <= 0.0 {
            return out;
        }
        let mut scattered = DVec3::ZERO;
        let n_lobe = self.settings.lobe_samples.max(1);
        let inv_n = 1.0 / f64::from(n_lobe);
        // Transmission: one-sample MIS over the mixture.
        if self.mix.iter().sum::<f64>() > 0.0 {
            let (hg_d, hg_s) = (look.diffuse_lobe(), look.directional_lobe());
            for _ in 0..n_lobe {
                let pick = rng.uniform();
                let uu = [rng.uniform(), rng.uniform()];
                let w = if pick < self.mix[0] {
                    hg_d.sample_wo(wo_l, uu).map(|s| s.wo)
                } else if pick < self.mix[0] + self.mix[1] {
                    hg_s.sample_wo(wo_l, uu).map(|s| s.wo)
                } else {
                    // Cosine-weighted on the back side.
                    let r = uu[0].sqrt();
                    let phi = 2.0 * PI * uu[1];
                    Some(DVec3::new(
                        r * phi.cos(),
                        r * phi.sin(),
                        -(1.0 - uu[0]).max(0.0).sqrt(),
                    ))
                };
                let Some(w) = w else { continue };
                if w.z >= 0.0 {
                    continue;
                }
                let pdf = self.mix[0] * hg_d.eval(wo_l, w)
                    + self.mix[1] * hg_s.eval(wo_l, w)
                    + self.mix[2] * (-w.z) / PI;
                if pdf.is_nan() || pdf <= 0.0 {
                    continue;
                }
                let f = look.yarn_btdf(w, wo_l);
                if f > 0.0 {
                    scattered +=
                        lighting.radiance(p, to_world(w), false) * (f * (-w.z) / pdf * inv_n);
                }
            }
        }
        // Reflection: the BRDF's own sampler (both lobes).
        for _ in 0..n_lobe {
            let uu = [rng.uniform(), rng.uniform()];
            if let Some(s) = look.brdf.sample(wo_l, uu) {
                let w = s.wo;
                scattered += lighting.radiance(p, to_world(w), false)
                    * (s.value * w.z.abs() / s.pdf * inv_n);
            }
        }
        // The sun.
        if let Some(sun) = lighting.sun
            && lighting.sun_visible_from(p)
        {
            let s = to_local(sun.direction);
            let f = if s.z < 0.0 {
                look.yarn_btdf(s, wo_l)
            } else {
                look.brdf.eval(s, wo_l)
            };
            scattered += sun.irradiance * (f * s.z.abs());
        }
        out + scattered * yarn
    }
}

/// Renders one frame of `mesh` (frame number `frame` seeds the noise) into linear radiance.
pub fn render_accurate(
    setup: &SceneSetup,
    mesh: &CurtainMesh,
    settings: &AccurateSettings,
    frame: u64,
) -> LinearImage {
    let look = &setup.look;
    let (a_d, a_s) = look.lobe_weights(1.0);
    let r = PI * look.residual_gap(1.0);
    let total = a_d + a_s + r;
    let mix = if total > 0.0 {
        [a_d / total, a_s / total, r / total]
    } else {
        [0.0; 3]
    };
    let tracer = Tracer {
        setup,
        mesh,
        bvh: Bvh::build(mesh),
        settings: *settings,
        mix,
    };
    let (w, h) = (setup.width, setup.height);
    const TILE: u32 = 16;
    let tiles: Vec<(u32, u32)> = (0..h.div_ceil(TILE))
        .flat_map(|ty| (0..w.div_ceil(TILE)).map(move |tx| (tx, ty)))
        .collect();
    let s = settings.samples_per_axis.max(1);
    let inv = 1.0 / f64::from(s * s);
    let rendered: Vec<Vec<(u32, u32, DVec3)>> = tiles
        .par_iter()
        .map(|&(tx, ty)| {
            let mut out = Vec::with_capacity((TILE * TILE) as usize);
            for y in ty * TILE..((ty + 1) * TILE).min(h) {
                for x in tx * TILE..((tx + 1) * TILE).min(w) {
                    let mut rng = Rng::new(
                        settings.seed,
                        frame,
                        u64::from(y) * u64::from(w) + u64::from(x),
                    );
                    let mut sum = DVec3::ZERO;
                    for j in 0..s {
                        for i in 0..s {
                            let px = f64::from(x) + (f64::from(i) + rng.uniform()) / f64::from(s);
                            let py = f64::from(y) + (f64::from(j) + rng.uniform()) / f64::from(s);
                            let dir = setup.camera.ray(px, py, w, h);
                            sum += tracer.trace(setup.camera.position, dir, 0, &mut rng);
                        }
                    }
                    out.push((x, y, sum * inv));
                }
            }
            out
        })
        .collect();
    let mut image = LinearImage::new(w, h);
    for (x, y, c) in rendered.into_iter().flatten() {
        image.set(x, y, c);
    }
    image
}

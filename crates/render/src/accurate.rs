//! The accurate path: the exact BTDF and BRDF evaluated per sample on the CPU.
//!
//! Per pixel, s×s stratified supersamples; a camera ray meets the curtain (BVH) or the room.
//! On the curtain, the hole part continues the ray straight on (up to `max_layers` layers of
//! fabric), and the yarn part estimates the scattered light: transmission by one-sample MIS over
//! a mixture of the two HG lobes and a cosine lobe for the residual gap light, reflection by the
//! BRDF's own sampling, the sun as a delta light through the window. Secondary rays see the
//! room, not the curtain (no inter-reflection), except toward the sun:
//!
//! * **The curtain's shadow.** A shadow ray from a lit point toward the sun crosses the curtain
//!   layer by layer; each lets through only its straight-through share, the holes' (1 − c)·t_h(μ)
//!   at the hit ([`FabricLook::hole_transmittance`], μ the cosine between the ray and the
//!   fabric's normal there). The yarn at the curtain itself is lit so (self-shadowing by its
//!   folds), and so is the floor's sun patch, which therefore carries the pattern and the folds
//!   and moves with them.
//! * **The yarn's scattered sunlight on the floor.** What the yarn transmits (its BTDF, both HG
//!   lobes and the uniform gap term) or reflects of the sun also reaches the floor: a floor point
//!   gathers it by one-sample MIS over directions drawn from the two HG lobes around the sun
//!   direction (where the transmitted lobes point from the floor's side) and a cosine lobe,
//!   each ray crossing up to `max_layers` layers. Holes + yarn is the fabric's hemispherical
//!   transmittance, so the floor receives the sun's power on the curtain times that (test
//!   `a_patch_passes_its_hemispherical_transmittance_to_the_floor`).
//!
//! The wall below the window receives no sun in this room: the sun comes through the window in
//! that very wall, so no sun ray reaches it from the room side.
//!
//! Tiles of 16×16 pixels run in parallel with rayon; every pixel's random numbers come from its
//! own counter-based generator seeded by (seed, frame, pixel), so the image is the same bytes
//! whatever the thread count.

use std::f64::consts::PI;

use glam::DVec3;
pub(crate) use lacelab_btdf::orthonormal_basis;
use rayon::prelude::*;

use crate::look::FabricLook;
use crate::mesh::{Bvh, CurtainMesh, Hit};
use crate::scene::{LinearImage, SceneSetup};

/// Layers a shadow ray toward the sun may cross before the light is taken as blocked.
const MAX_SHADOW_LAYERS: u32 = 16;

/// The revision of the accurate path's method, part of every accurate content key: raise it with
/// any change that changes the accurate frames. 2: the curtain's shadow and scattered sunlight
/// on the floor, and its self-shadowing.
pub const ACCURATE_METHOD: u32 = 2;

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

/// A point on the curtain: position, unit (interpolated) normal, material coordinates.
struct Surface {
    p: DVec3,
    n: DVec3,
    u: f64,
    v: f64,
}

impl Tracer<'_> {
    fn surface(&self, hit: &Hit, origin: DVec3, dir: DVec3) -> Surface {
        let tri = self.mesh.triangles[hit.triangle as usize];
        let (b1, b2) = (hit.b1, hit.b2);
        let b0 = 1.0 - b1 - b2;
        let [i0, i1, i2] = tri.map(|v| v as usize);
        let n =
            (self.mesh.normals[i0] * b0 + self.mesh.normals[i1] * b1 + self.mesh.normals[i2] * b2)
                .try_normalize()
                .unwrap_or(DVec3::Z);
        let uv = |k: usize| self.mesh.uvs[[i0, i1, i2][k]];
        Surface {
            p: origin + dir * hit.t,
            n,
            u: uv(0)[0] * b0 + uv(1)[0] * b1 + uv(2)[0] * b2,
            v: uv(0)[1] * b0 + uv(1)[1] * b1 + uv(2)[1] * b2,
        }
    }

    fn trace(&self, origin: DVec3, dir: DVec3, layer: u32, rng: &mut Rng) -> DVec3 {
        if layer < self.settings.max_layers
            && let Some(hit) = self
                .bvh
                .intersect(self.mesh, origin, dir, 1e-7, f64::INFINITY)
        {
            let s = self.surface(&hit, origin, dir);
            return self.shade(s.p, s.n, s.u, s.v, -dir, layer, rng);
        }
        let gather = 4 * self.settings.lobe_samples.max(1);
        self.room(origin, dir, true, gather, rng)
    }

    /// The room's radiance along a ray, the floor lit by the sun through the curtain
    /// (`gather` samples of the yarn's scattered light per floor point).
    fn room(&self, p: DVec3, d: DVec3, disc: bool, gather: u32, rng: &mut Rng) -> DVec3 {
        let lighting = &self.setup.lighting;
        if lighting.sun.is_none() {
            return lighting.radiance(p, d, disc);
        }
        lighting.radiance_lit(p, d, disc, &mut |x| {
            let (direct, scattered) = self.sun_on_floor(x, gather, rng);
            direct + scattered
        })
    }

    /// The share of the sun's light that crosses the curtain straight on along the ray from
    /// `origin` toward the sun: the product of the holes' straight-through share at each layer.
    fn sun_transmittance(&self, origin: DVec3, dir: DVec3) -> f64 {
        let look = &self.setup.look;
        let mut t = 1.0;
        let mut o = origin;
        for _ in 0..MAX_SHADOW_LAYERS {
            let Some(hit) = self.bvh.intersect(self.mesh, o, dir, 1e-7, f64::INFINITY) else {
                return t;
            };
            let s = self.surface(&hit, o, dir);
            let c = look.pattern().coverage_at(s.u, s.v);
            t *= (1.0 - c) * look.hole_transmittance(s.n.dot(dir).abs().min(1.0));
            if t <= 0.0 {
                return 0.0;
            }
            o = s.p + dir * 1e-6;
        }
        0.0
    }

    /// The sun's irradiance at a curtain point or a floor point `p`: through the window and the
    /// curtain's holes.
    fn sun_reaching(&self, p: DVec3) -> f64 {
        let lighting = &self.setup.lighting;
        match lighting.sun {
            Some(sun) if lighting.sun_visible_from(p) => {
                self.sun_transmittance(p + sun.direction * 1e-6, sun.direction)
            }
            _ => 0.0,
        }
    }

    /// The sun's irradiance on the floor (normal +y) at `x`: (straight through the window and
    /// the curtain's holes, scattered by its yarn — `gather` samples).
    fn sun_on_floor(&self, x: DVec3, gather: u32, rng: &mut Rng) -> (DVec3, DVec3) {
        let Some(sun) = self.setup.lighting.sun else {
            return (DVec3::ZERO, DVec3::ZERO);
        };
        let x = x + DVec3::Y * 1e-9;
        let cos = sun.direction.y.max(0.0);
        let direct = if cos > 0.0 {
            sun.irradiance * (cos * self.sun_reaching(x))
        } else {
            DVec3::ZERO
        };
        if gather == 0 {
            return (direct, DVec3::ZERO);
        }
        let look = &self.setup.look;
        let (hg_d, hg_s) = (look.diffuse_lobe(), look.directional_lobe());
        // The transmission sampler's mixture, with a share of cosine sampling for the BRDF's
        // light off folds that face the floor and for the gap term's spread.
        let lobes = if self.mix.iter().sum::<f64>() > 0.0 {
            self.mix
        } else {
            [0.0, 0.0, 1.0]
        };
        let mix = [0.85 * lobes[0], 0.85 * lobes[1], 0.85 * lobes[2] + 0.15];
        let mut scattered = DVec3::ZERO;
        let n = gather;
        // A transmitted lobe points along the sun's propagation −s; from the floor, the yarn
        // that sends it here lies around +s: sample w around s (light "from" −s).
        let from = -sun.direction;
        for _ in 0..n {
            let pick = rng.uniform();
            let uu = [rng.uniform(), rng.uniform()];
            let w = if pick < mix[0] {
                hg_d.sample_wo(from, uu).map(|s| s.wo)
            } else if pick < mix[0] + mix[1] {
                hg_s.sample_wo(from, uu).map(|s| s.wo)
            } else {
                let r = uu[0].sqrt();
                let phi = 2.0 * PI * uu[1];
                Some(DVec3::new(
                    r * phi.cos(),
                    (1.0 - uu[0]).max(0.0).sqrt(),
                    r * phi.sin(),
                ))
            };
            let Some(w) = w else { continue };
            if w.y <= 0.0 {
                continue;
            }
            let pdf = mix[0] * hg_d.eval(from, w) + mix[1] * hg_s.eval(from, w) + mix[2] * w.y / PI;
            if pdf.is_nan() || pdf <= 0.0 {
                continue;
            }
            scattered += self.yarn_sunlight(x, w) * (w.y / pdf);
        }
        (direct, scattered / f64::from(n))
    }

    /// Radiance of the sun scattered by the curtain's yarn toward `x` along −w, seen from `x`
    /// along `w` through up to `max_layers` layers (the nearer ones' holes pass it on).
    fn yarn_sunlight(&self, x: DVec3, w: DVec3) -> DVec3 {
        let Some(sun) = self.setup.lighting.sun else {
            return DVec3::ZERO;
        };
        let look = &self.setup.look;
        let mut through = 1.0;
        let mut out = DVec3::ZERO;
        let mut o = x;
        for _ in 0..self.settings.max_layers.max(1) {
            let Some(hit) = self.bvh.intersect(self.mesh, o, w, 1e-7, f64::INFINITY) else {
                break;
            };
            let s = self.surface(&hit, o, w);
            let wo = -w;
            let n = if s.n.dot(wo) < 0.0 { -s.n } else { s.n };
            let c = look.pattern().coverage_at(s.u, s.v);
            let yarn = c * look.yarn_weight();
            if yarn > 0.0 {
                let e = self.sun_reaching(s.p);
                if e > 0.0 {
                    let f = sun_bsdf(look, n, sun.direction, wo);
                    out += sun.irradiance * (through * yarn * e * f);
                }
            }
            through *= (1.0 - c) * look.hole_transmittance(n.dot(wo).min(1.0));
            if through <= 0.0 {
                break;
            }
            o = s.p + w * 1e-6;
        }
        out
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
                        self.room(p, to_world(w), false, 1, rng) * (f * (-w.z) / pdf * inv_n);
                }
            }
        }
        // Reflection: the BRDF's own sampler (both lobes).
        for _ in 0..n_lobe {
            let uu = [rng.uniform(), rng.uniform()];
            if let Some(s) = look.brdf.sample(wo_l, uu) {
                let w = s.wo;
                scattered += self.room(p, to_world(w), false, 1, rng)
                    * (s.value * w.z.abs() / s.pdf * inv_n);
            }
        }
        // The sun, through the window and the curtain's other layers.
        if let Some(sun) = lighting.sun {
            let e = self.sun_reaching(p);
            if e > 0.0 {
                scattered += sun.irradiance * (e * sun_bsdf(look, n, sun.direction, wo));
            }
        }
        out + scattered * yarn
    }
}

/// The fabric's response to the sun from `sun` (unit, toward it) seen along `wo` at a point with
/// normal `n` facing `wo`: the yarn BTDF when the sun is behind, the BRDF when in front, times
/// the cosine at the sun; per unit yarn weight and sun irradiance.
fn sun_bsdf(look: &FabricLook, n: DVec3, sun: DVec3, wo: DVec3) -> f64 {
    let (t, b) = orthonormal_basis(n);
    let to_local = |w: DVec3| DVec3::new(w.dot(t), w.dot(b), w.dot(n));
    let (s, wo_l) = (to_local(sun), to_local(wo));
    let f = if s.z < 0.0 {
        look.yarn_btdf(s, wo_l)
    } else {
        look.brdf.eval(s, wo_l)
    };
    f * s.z.abs()
}

impl<'a> Tracer<'a> {
    fn new(setup: &'a SceneSetup, mesh: &'a CurtainMesh, settings: &AccurateSettings) -> Self {
        let look = &setup.look;
        let (a_d, a_s) = look.lobe_weights(1.0);
        let r = PI * look.residual_gap(1.0);
        let total = a_d + a_s + r;
        let mix = if total > 0.0 {
            [a_d / total, a_s / total, r / total]
        } else {
            [0.0; 3]
        };
        Tracer {
            setup,
            mesh,
            bvh: Bvh::build(mesh),
            settings: *settings,
            mix,
        }
    }
}

/// The sun's light on the floor through a curtain, as the accurate path computes it (for
/// checks: the energy it passes, where its pattern falls).
pub struct FloorSun<'a> {
    tracer: Tracer<'a>,
}

impl<'a> FloorSun<'a> {
    pub fn new(setup: &'a SceneSetup, mesh: &'a CurtainMesh, settings: &AccurateSettings) -> Self {
        Self {
            tracer: Tracer::new(setup, mesh, settings),
        }
    }

    /// The sun's irradiance on the floor at `x` (a point of the floor plane): the part that
    /// came straight through the window and the curtain's holes, and an estimate from `samples`
    /// rays (seeded by `seed`; none for 0) of the part its yarn scattered.
    pub fn irradiance(&self, x: DVec3, samples: u32, seed: u64) -> (DVec3, DVec3) {
        let mut rng = Rng::new(self.tracer.settings.seed, seed, 0);
        self.tracer.sun_on_floor(x, samples, &mut rng)
    }
}

/// Renders one frame of `mesh` (frame number `frame` seeds the noise) into linear radiance.
pub fn render_accurate(
    setup: &SceneSetup,
    mesh: &CurtainMesh,
    settings: &AccurateSettings,
    frame: u64,
) -> LinearImage {
    let tracer = Tracer::new(setup, mesh, settings);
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

//! What the realtime path precomputes on the CPU: the environment as seen from the curtain's
//! centre, prefiltered for each lobe into cube maps, and per-fabric 1D tables of how much each
//! lobe transmits or reflects at each viewing angle.
//!
//! The realtime shading is a split sum: the light a lobe sends to the viewer is approximated by
//! (the lobe's directional–hemispherical fraction at this viewing angle, from the tables) ×
//! (the lobe-weighted mean radiance around the lobe's axis, from its prefiltered cube map). It
//! is exact under a uniform surround, which is what the ground-truth tests check; elsewhere its
//! error is what `compare_images` against the accurate path measures. The transmission tables
//! integrate the *baked LUT* (the realtime BTDF), split between the lobes in the model's
//! proportions.

use std::f64::consts::PI;

use glam::DVec3;
use lacelab_btdf::{BtdfLut, HenyeyGreenstein, lobe_width};
use rayon::prelude::*;

use crate::accurate::orthonormal_basis;
use crate::lighting::Lighting;
use crate::look::FabricLook;

/// A cube map of linear RGB, faces in the wgpu/Vulkan order +X, −X, +Y, −Y, +Z, −Z, each
/// `size × size` texels, row-major with rows going down (t increasing).
#[derive(Debug, Clone, PartialEq)]
pub struct CubeMap {
    pub size: usize,
    pub texels: Vec<[f32; 4]>,
}

/// Direction of the centre of texel (i, j) on `face` (the Vulkan cube-map convention).
pub(crate) fn cube_direction(face: usize, size: usize, i: usize, j: usize) -> DVec3 {
    let s = 2.0 * (i as f64 + 0.5) / size as f64 - 1.0;
    let t = 2.0 * (j as f64 + 0.5) / size as f64 - 1.0;
    let d = match face {
        0 => DVec3::new(1.0, -t, -s),
        1 => DVec3::new(-1.0, -t, s),
        2 => DVec3::new(s, 1.0, t),
        3 => DVec3::new(s, -1.0, -t),
        4 => DVec3::new(s, -t, 1.0),
        _ => DVec3::new(-s, -t, -1.0),
    };
    d.normalize()
}

/// Face and texel coordinates (continuous, texel centres at k + ½) of a direction.
pub(crate) fn cube_coordinates(d: DVec3, size: usize) -> (usize, f64, f64) {
    let a = d.abs();
    let (face, sc, tc, ma) = if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 {
            (0, -d.z, -d.y, a.x)
        } else {
            (1, d.z, -d.y, a.x)
        }
    } else if a.y >= a.z {
        if d.y > 0.0 {
            (2, d.x, d.z, a.y)
        } else {
            (3, d.x, -d.z, a.y)
        }
    } else if d.z > 0.0 {
        (4, d.x, -d.y, a.z)
    } else {
        (5, -d.x, -d.y, a.z)
    };
    let u = 0.5 * (sc / ma + 1.0) * size as f64;
    let v = 0.5 * (tc / ma + 1.0) * size as f64;
    (face, u, v)
}

impl CubeMap {
    fn from_fn(size: usize, f: impl Fn(DVec3) -> DVec3 + Sync) -> Self {
        let texels: Vec<[f32; 4]> = (0..6 * size * size)
            .into_par_iter()
            .map(|k| {
                let face = k / (size * size);
                let (j, i) = ((k / size) % size, k % size);
                let c = f(cube_direction(face, size, i, j));
                [c.x as f32, c.y as f32, c.z as f32, 1.0]
            })
            .collect();
        Self { size, texels }
    }

    /// Nearest-texel lookup (tests; the GPU filters bilinearly within a face).
    pub fn lookup_nearest(&self, d: DVec3) -> DVec3 {
        let (face, u, v) = cube_coordinates(d, self.size);
        let i = (u.floor() as usize).min(self.size - 1);
        let j = (v.floor() as usize).min(self.size - 1);
        let c = self.texels[(face * self.size + j) * self.size + i];
        DVec3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]))
    }
}

/// Radical inverse in base 2 (the Hammersley point set's second coordinate).
fn radical_inverse(mut i: u32) -> f64 {
    i = i.reverse_bits();
    f64::from(i) * (1.0 / 4_294_967_296.0)
}

fn hammersley(i: u32, n: u32) -> [f64; 2] {
    [(f64::from(i) + 0.5) / f64::from(n), radical_inverse(i)]
}

/// The four prefiltered environments of one fabric under one lighting, seen from `centre`.
#[derive(Debug, Clone, PartialEq)]
pub struct PrefilteredEnvironment {
    /// Capture point (world), the curtain's centre.
    pub centre: DVec3,
    /// HG(g_diff)-weighted mean radiance around each direction.
    pub diffuse_lobe: CubeMap,
    /// HG(g_spec)-weighted.
    pub directional_lobe: CubeMap,
    /// Cosine-weighted over the hemisphere around each direction (Lambert, residual gap light).
    pub cosine: CubeMap,
    /// GGX/Beckmann split-sum prefilter at the BRDF's roughness.
    pub specular: CubeMap,
}

/// Cube-map face sizes and samples per texel.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrefilterSettings {
    pub broad_face: usize,
    pub narrow_face: usize,
    pub samples: u32,
}

impl Default for PrefilterSettings {
    fn default() -> Self {
        Self {
            broad_face: 32,
            narrow_face: 64,
            samples: 128,
        }
    }
}

impl PrefilteredEnvironment {
    /// The environments seen from `centre`, with the floor's sun patch as the curtain lets it
    /// through on average ([`curtain_sun_share`]): the maps light the curtain's room side, and
    /// the patch there lies in the curtain's shadow.
    pub fn new(
        lighting: &Lighting,
        look: &FabricLook,
        centre: DVec3,
        settings: PrefilterSettings,
    ) -> Self {
        let share = lighting
            .sun
            .map_or(1.0, |sun| curtain_sun_share(look, sun.direction));
        Self::with_floor_sun_share(lighting, look, centre, settings, share)
    }

    /// [`PrefilteredEnvironment::new`] with the floor's sun patch scaled by `share`.
    pub(crate) fn with_floor_sun_share(
        lighting: &Lighting,
        look: &FabricLook,
        centre: DVec3,
        settings: PrefilterSettings,
        share: f64,
    ) -> Self {
        let n = settings.samples.max(1);
        let env = |w: DVec3| {
            lighting.radiance_lit(centre, w, false, &mut |hit| {
                lighting.sun_on_floor(hit) * share
            })
        };
        let hg_mean = |g: f64, axis: DVec3| {
            let hg = HenyeyGreenstein::new(g);
            let (t, b) = orthonormal_basis(axis);
            let mut sum = DVec3::ZERO;
            let mut count = 0.0;
            for i in 0..n {
                if let Some(s) = hg.sample(hammersley(i, n)) {
                    let w = t * s.wo.x + b * s.wo.y + axis * s.wo.z;
                    sum += env(w);
                    count += 1.0;
                }
            }
            if count > 0.0 { sum / count } else { env(axis) }
        };
        let cosine = |axis: DVec3| {
            let (t, b) = orthonormal_basis(axis);
            let mut sum = DVec3::ZERO;
            for i in 0..n {
                let u = hammersley(i, n);
                let r = u[0].sqrt();
                let phi = 2.0 * PI * u[1];
                let w =
                    t * (r * phi.cos()) + b * (r * phi.sin()) + axis * (1.0 - u[0]).max(0.0).sqrt();
                sum += env(w);
            }
            sum / f64::from(n)
        };
        let brdf = look.brdf;
        let specular = |axis: DVec3| {
            // Split-sum prefilter (n = v = r): half vectors from D(h)cosθh, weight n·l.
            let (t, b) = orthonormal_basis(axis);
            let a2 = brdf.roughness.max(1e-4).powi(2);
            let mut sum = DVec3::ZERO;
            let mut weight = 0.0;
            for i in 0..n {
                let u = hammersley(i, n);
                let tan2 = match brdf.distribution {
                    lacelab_btdf::MicrofacetDistribution::Ggx => {
                        a2 * u[0] / (1.0 - u[0]).max(1e-12)
                    }
                    lacelab_btdf::MicrofacetDistribution::Beckmann => -a2 * (-u[0]).ln_1p(),
                };
                let cos_h = 1.0 / (1.0 + tan2).sqrt();
                let sin_h = (1.0 - cos_h * cos_h).max(0.0).sqrt();
                let phi = 2.0 * PI * u[1];
                let h = t * (sin_h * phi.cos()) + b * (sin_h * phi.sin()) + axis * cos_h;
                let l = 2.0 * axis.dot(h) * h - axis;
                let nl = l.dot(axis);
                if nl > 0.0 {
                    sum += env(l) * nl;
                    weight += nl;
                }
            }
            if weight > 0.0 {
                sum / weight
            } else {
                env(axis)
            }
        };
        let p = &look.btdf.params;
        Self {
            centre,
            diffuse_lobe: CubeMap::from_fn(settings.broad_face, |d| hg_mean(p.g_diff, d)),
            directional_lobe: CubeMap::from_fn(settings.narrow_face, |d| hg_mean(p.g_spec, d)),
            cosine: CubeMap::from_fn(settings.broad_face, cosine),
            specular: CubeMap::from_fn(settings.narrow_face, specular),
        }
    }
}

/// Entries of the 1D tables over |cosθo| ∈ [0, 1] (linear, entry k at k/(N−1)).
pub const TABLE_SIZE: usize = 64;

/// Per-fabric 1D tables for the realtime path.
#[derive(Debug, Clone, PartialEq)]
pub struct ShadingTables {
    /// [diffuse-lobe, directional-lobe, residual-gap transmitted fraction, specular albedo] of
    /// the yarn per viewing cosine.
    pub rows: Vec<[f32; 4]>,
}

/// ∫ f(wi, wo)|cosθi| dωi over the back hemisphere (wi.z < 0) for wo with wo.z = `mu_o` > 0,
/// by quadrature around the straight-through axis −wo: the polar angle warped like the LUT
/// (sin(β/2) = w·sinh(t·asinh(1/w)), w the narrowest lobe's width) so narrow lobes are
/// resolved, midpoints in t and in azimuth.
pub(crate) fn transmitted_fraction(mu_o: f64, width: f64, f: impl Fn(DVec3, DVec3) -> f64) -> f64 {
    let mu_o = mu_o.clamp(1e-4, 1.0);
    let wo = DVec3::new((1.0 - mu_o * mu_o).sqrt(), 0.0, mu_o);
    let axis = -wo;
    let (tx, ty) = orthonormal_basis(axis);
    let a = (1.0 / width).asinh();
    let (n_t, n_psi) = (160, 48);
    let mut sum = 0.0;
    for i in 0..n_t {
        let t = (i as f64 + 0.5) / n_t as f64;
        let s = (width * (t * a).sinh()).min(1.0);
        let ds_dt = width * a * (t * a).cosh();
        if s >= 1.0 {
            continue;
        }
        // β = 2 asin s; dω = sinβ dβ dψ = 4 s ds dψ (since sinβ dβ = 4 s ds).
        let cos_b = 1.0 - 2.0 * s * s;
        let sin_b = (1.0 - cos_b * cos_b).max(0.0).sqrt();
        let jac = 4.0 * s * ds_dt / n_t as f64;
        for k in 0..n_psi {
            // Symmetric about the plane of incidence: ψ over [0, π], doubled.
            let psi = PI * (k as f64 + 0.5) / n_psi as f64;
            let wi = axis * cos_b + tx * (sin_b * psi.cos()) + ty * (sin_b * psi.sin());
            if wi.z < 0.0 {
                sum += f(wi, wo) * (-wi.z) * jac * (2.0 * PI / n_psi as f64);
            }
        }
    }
    sum
}

/// The share of a sunbeam toward `sun` (unit) that a curtain hanging in the plane z = const lets
/// through, the fabric's hemispherical transmittance at that incidence: its holes' straight-
/// through part h·t_h(μ) and its yarn's scattered part (1 − h)·w_y·T_y(μ). The reflection maps
/// dim the floor's sun patch by it, the mean of what the shadow map resolves per frame (for a
/// curtain across the window).
pub(crate) fn curtain_sun_share(look: &FabricLook, sun: DVec3) -> f64 {
    let mu = sun.z.abs().max(1e-3);
    let h = look.openness();
    h * look.hole_transmittance(mu)
        + (1.0 - h) * look.yarn_weight() * yarn_transmittance_from(look, mu)
}

/// The yarn's transmitted fraction of light arriving at |cosθi| = `mu`: ∫ f_y(wi, wo)|cosθo| dωo
/// over the far side, the share of a sunbeam on the yarn that it scatters on through the fabric
/// (the same warped quadrature with the roles of the two directions exchanged).
pub(crate) fn yarn_transmittance_from(look: &FabricLook, mu: f64) -> f64 {
    let width = lobe_width(&look.btdf).min(0.5);
    transmitted_fraction(mu, width, |far, near| look.yarn_btdf(near, far))
}

impl ShadingTables {
    /// Tables of `look` whose transmission total comes from `lut`.
    pub fn new(look: &FabricLook, lut: &BtdfLut) -> Self {
        let width = lobe_width(&look.btdf).min(0.5);
        let (hg_d, hg_s) = (look.diffuse_lobe(), look.directional_lobe());
        let rows = (0..TABLE_SIZE)
            .into_par_iter()
            .map(|k| {
                let mu = (k as f64 / (TABLE_SIZE - 1) as f64).max(1e-3);
                let total = transmitted_fraction(mu, width, |wi, wo| {
                    (lut.eval(wi, wo) - look.gap_carried_by_holes(wi.z.abs())).max(0.0)
                });
                let t_d = transmitted_fraction(mu, width, |wi, wo| {
                    look.lobe_weights(wi.z.abs()).0 * hg_d.eval(wi, wo)
                });
                let t_s = transmitted_fraction(mu, width, |wi, wo| {
                    look.lobe_weights(wi.z.abs()).1 * hg_s.eval(wi, wo)
                });
                let t_r = transmitted_fraction(mu, width, |wi, _| look.residual_gap(wi.z.abs()));
                let model = t_d + t_s + t_r;
                let scale = if model > 0.0 { total / model } else { 0.0 };
                let spec = look.brdf.specular_rate * look.brdf.specular_albedo(mu);
                [
                    (t_d * scale) as f32,
                    (t_s * scale) as f32,
                    (t_r * scale) as f32,
                    spec as f32,
                ]
            })
            .collect();
        Self { rows }
    }

    /// Linear interpolation in |cosθo| (the shader's rule).
    pub fn at(&self, mu_o: f64) -> [f64; 4] {
        let x = mu_o.clamp(0.0, 1.0) * (TABLE_SIZE - 1) as f64;
        let i = (x.floor() as usize).min(TABLE_SIZE - 2);
        let f = x - i as f64;
        let (a, b) = (self.rows[i], self.rows[i + 1]);
        std::array::from_fn(|k| f64::from(a[k]) * (1.0 - f) + f64::from(b[k]) * f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pattern::LacePattern;
    use lacelab_btdf::{BrdfParams, MicrofacetDistribution, WovenBtdfParams, WovenModel};

    fn look(g_spec: f64) -> FabricLook {
        FabricLook::new(
            WovenModel::baseline(WovenBtdfParams {
                gap_transmittance: 0.05,
                k_d: 0.45,
                k_s: 0.30,
                tau: 0.8,
                rho: 0.70,
                g_diff: 0.25,
                g_spec,
            }),
            BrdfParams {
                diffuse_reflectance: 0.38,
                specular_rate: 0.05,
                roughness: 0.35,
                distribution: MicrofacetDistribution::Ggx,
            },
            LacePattern::solid(),
        )
        .expect("look")
    }

    #[test]
    fn the_reflection_maps_see_the_floor_sun_patch_dimmed_by_the_curtain() {
        use crate::lighting::{LightPreset, Lighting, Room};
        use crate::pattern::Motif;
        let plain = look(0.6);
        let pattern = LacePattern::procedural(Motif::Floral, 0.2, 0.08).expect("pattern");
        let lace = FabricLook::new(plain.btdf, plain.brdf, pattern).expect("look");
        let lighting = Lighting::preset(LightPreset::WindowNoon, Room::bundled());
        let sun = lighting.sun.expect("a sun").direction;
        // The share against the fabric's own hemispherical transmittance at the sun's incidence
        // (the optics' integral, not the holes-and-yarn split).
        let mu = sun.z.abs();
        let wi = DVec3::new((1.0 - mu * mu).sqrt(), 0.0, mu);
        let share = curtain_sun_share(&lace, sun);
        let t = lace.btdf.hemispherical_transmittance(wi);
        assert!((share / t - 1.0).abs() < 5e-3, "share {share} vs T {t}");
        assert!(share > 0.05 && share < 0.9, "{share}");
        // Every texel of every map: the patch enters scaled by the share, nothing else changes.
        let settings = PrefilterSettings {
            broad_face: 8,
            narrow_face: 8,
            samples: 64,
        };
        let centre = DVec3::new(0.0, 1.2, 0.0);
        let env = |s: Option<f64>| match s {
            None => PrefilteredEnvironment::new(&lighting, &lace, centre, settings),
            Some(s) => {
                PrefilteredEnvironment::with_floor_sun_share(&lighting, &lace, centre, settings, s)
            }
        };
        let (dimmed, full, dark) = (env(None), env(Some(1.0)), env(Some(0.0)));
        let maps = |e: &PrefilteredEnvironment| {
            [
                e.diffuse_lobe.clone(),
                e.directional_lobe.clone(),
                e.cosine.clone(),
                e.specular.clone(),
            ]
        };
        let mut patch_seen = 0.0f64;
        for ((d, f), z) in maps(&dimmed)
            .iter()
            .zip(maps(&full).iter())
            .zip(maps(&dark).iter())
        {
            for ((a, b), c) in d.texels.iter().zip(&f.texels).zip(&z.texels) {
                for k in 0..3 {
                    let (a, b, c) = (f64::from(a[k]), f64::from(b[k]), f64::from(c[k]));
                    patch_seen = patch_seen.max((b - c) / c.max(1e-9));
                    assert!(
                        (a - (c + share * (b - c))).abs() <= 1e-5 * b.max(1e-3),
                        "{a} {b} {c}"
                    );
                }
            }
        }
        assert!(
            patch_seen > 0.2,
            "the floor's sun patch is in the maps: {patch_seen}"
        );
    }

    #[test]
    fn cube_directions_and_coordinates_are_inverse() {
        let size = 16;
        for face in 0..6 {
            for (i, j) in [(0, 0), (3, 11), (15, 15), (8, 2)] {
                let d = cube_direction(face, size, i, j);
                let (f, u, v) = cube_coordinates(d, size);
                assert_eq!(f, face);
                assert!((u - (i as f64 + 0.5)).abs() < 1e-9 && (v - (j as f64 + 0.5)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn warped_quadrature_matches_the_closed_form_transmittance() {
        // The baseline BTDF is symmetric in (wi, wo), so ∫ f|cosθi| dωi = T(wo) of crates/btdf.
        for g_spec in [0.85, 0.97, 0.995] {
            let l = look(g_spec);
            let width = lobe_width(&l.btdf).min(0.5);
            for mu in [1.0, 0.8, 0.5, 0.2] {
                let q = transmitted_fraction(mu, width, |wi, wo| l.btdf.eval(wi, wo));
                let wi = DVec3::new(-(1.0 - mu * mu).sqrt(), 0.0, -mu);
                let exact = l.btdf.hemispherical_transmittance(wi);
                assert!(
                    (q / exact - 1.0).abs() < 2e-3,
                    "g {g_spec} μ {mu}: {q} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn yarn_transmittance_from_an_incidence_matches_brute_force_quadrature() {
        // A midpoint rule over the far hemisphere in cos θ (fine enough for lobes of g ≤ 0.9;
        // narrower ones fall between its rings near the pole).
        for g_spec in [0.5, 0.85, 0.9] {
            let l = look(g_spec);
            for mu in [1.0f64, 0.7, 0.3] {
                let wi = DVec3::new((1.0 - mu * mu).sqrt(), 0.0, mu);
                let brute =
                    crate::look::back_hemisphere_integral(2000, 400, |wo| l.yarn_btdf(wi, wo));
                let q = yarn_transmittance_from(&l, mu);
                assert!(
                    (q / brute - 1.0).abs() < 3e-3,
                    "g {g_spec} μ {mu}: {q} vs {brute}"
                );
            }
        }
    }

    #[test]
    fn prefiltered_maps_of_a_uniform_surround_are_uniform() {
        let l = look(0.9);
        let env = PrefilteredEnvironment::new(
            &Lighting::uniform(0.7),
            &l,
            DVec3::ZERO,
            PrefilterSettings {
                broad_face: 8,
                narrow_face: 8,
                samples: 32,
            },
        );
        for map in [
            &env.diffuse_lobe,
            &env.directional_lobe,
            &env.cosine,
            &env.specular,
        ] {
            for t in &map.texels {
                assert!((f64::from(t[0]) - 0.7).abs() < 1e-6);
            }
        }
    }
}

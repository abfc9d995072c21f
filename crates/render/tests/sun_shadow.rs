//! The sun through the lace in the accurate path, against energy conservation: a flat patch
//! between the sun and a large floor passes onto the floor the sun's power on the patch times
//! the fabric's hemispherical transmittance at that incidence (within 2 %), and the holes' share
//! (straight through) lands inside the patch's footprint, exactly the pattern's open area times
//! the holes' transmittance. Layers shadow each other.

#![allow(clippy::print_stdout)]

mod common;

use glam::DVec3;
use lacelab_render::{
    AccurateSettings, Camera, CurtainMesh, Display, FabricLook, FloorSun, LacePattern, Lighting,
    Motif, PATTERN_TEXELS, Room, SceneSetup, SkyMap, Sun, ToneMap,
};

fn fabric(direct: bool) -> (lacelab_btdf::WovenModel, lacelab_btdf::BrdfParams) {
    if direct {
        common::fabric_with_direct(0.85)
    } else {
        common::fabric(0.85)
    }
}

/// Tile side, m; the patch is two tiles a side so that it holds whole tiles.
const TILE_M: f64 = 0.24;
const SIDE_M: f64 = 2.0 * TILE_M;
/// Patch height above the floor, m, and the z of its centre.
const HEIGHT_M: f64 = 0.03;
const CENTRE_Z_M: f64 = 1.0;

/// A horizontal `SIDE_M` patch at `y`, normal +y, material coordinates u = x + side/2,
/// v = z − (centre − side/2).
fn horizontal_patch(y: f64) -> CurtainMesh {
    let mut mesh = CurtainMesh::flat_patch(0.0, 0.0, 0.0, SIDE_M, SIDE_M, 8);
    for p in &mut mesh.positions {
        *p = DVec3::new(p.x, y, CENTRE_Z_M - p.y);
    }
    for n in &mut mesh.normals {
        *n = DVec3::Y;
    }
    mesh
}

/// Sun at `elevation_deg` from −z, through a window in a wall 5 m behind the patch cut so that
/// every sun ray through it crosses the patch (at height `HEIGHT_M`) and no other does.
fn setup(look: FabricLook, elevation_deg: f64) -> SceneSetup {
    let e = elevation_deg.to_radians();
    let direction = DVec3::new(0.0, e.sin(), -e.cos());
    let wall_z_m = CENTRE_Z_M - 5.0;
    let y_at = |z: f64| HEIGHT_M + e.tan() * (z - wall_z_m);
    let room = Room {
        wall_z_m,
        window_x_m: [-0.5 * SIDE_M, 0.5 * SIDE_M],
        window_y_m: [
            y_at(CENTRE_Z_M - 0.5 * SIDE_M),
            y_at(CENTRE_Z_M + 0.5 * SIDE_M),
        ],
        floor_y_m: 0.0,
        wall_radiance: DVec3::ZERO,
        floor_radiance: DVec3::ZERO,
        floor_albedo: 1.0,
    };
    SceneSetup {
        lighting: Lighting {
            name: "sun only".into(),
            sky: SkyMap::constant(DVec3::ZERO),
            sun: Some(Sun {
                direction,
                irradiance: DVec3::splat(1.0),
                angular_radius: 0.00465,
            }),
            room: Some(room),
            fill_radiance: DVec3::ZERO,
        },
        camera: Camera {
            position: DVec3::new(0.0, 1.0, 3.0),
            target: DVec3::new(0.0, 0.0, CENTRE_Z_M),
            vertical_fov_deg: 40.0,
        },
        look,
        width: 8,
        height: 8,
        display: Display {
            exposure: 1.0,
            tone_map: ToneMap::Clamp,
        },
    }
}

/// (straight-through power inside the footprint, outside it, scattered power) on the floor.
fn floor_power(setup: &SceneSetup, mesh: &CurtainMesh, elevation_deg: f64) -> (f64, f64, f64) {
    let settings = AccurateSettings {
        max_layers: 4,
        seed: 7,
        ..AccurateSettings::default()
    };
    let probe = FloorSun::new(setup, mesh, &settings);
    let shift = HEIGHT_M / elevation_deg.to_radians().tan();
    let (x0, z0) = (-0.5 * SIDE_M, CENTRE_Z_M - 0.5 * SIDE_M + shift);
    // Straight through: at every texel centre of the footprint (the pattern is bilinear
    // between texel centres, so their mean is its exact mean over whole tiles).
    let n = 2 * PATTERN_TEXELS;
    let step = SIDE_M / n as f64;
    let mut inside = 0.0;
    for j in 0..n {
        for i in 0..n {
            let x = DVec3::new(
                x0 + (i as f64 + 0.5) * step,
                0.0,
                z0 + (j as f64 + 0.5) * step,
            );
            let (direct, _) = probe.irradiance(x, 0, 0);
            inside += direct.x * step * step;
        }
    }
    // Outside: a ring of points from 0.5 mm to 20 cm beyond the footprint's edge.
    let mut outside = 0.0;
    for k in 0..400 {
        let d = 0.0005 + 0.2 * f64::from(k) / 400.0;
        let t = f64::from(k) * 0.618_034 % 1.0;
        for x in [
            DVec3::new(x0 - d, 0.0, z0 + t * SIDE_M),
            DVec3::new(x0 + SIDE_M + d, 0.0, z0 + t * SIDE_M),
            DVec3::new(x0 + t * SIDE_M, 0.0, z0 - d),
            DVec3::new(x0 + t * SIDE_M, 0.0, z0 + SIDE_M + d),
        ] {
            outside += probe.irradiance(x, 0, 0).0.x;
        }
    }
    // Scattered: jittered cells, 5 mm near the footprint and 5 cm out to 3 m around it.
    let centre = DVec3::new(0.0, 0.0, CENTRE_Z_M + shift);
    let mut scattered = 0.0;
    let mut seed = 1u64;
    let mut jitter = move || {
        // SplitMix64 → [0, 1).
        seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (inner, outer, fine, coarse): (f64, f64, f64, f64) = (0.6, 3.0, 0.005, 0.05);
    let mut cell = |x: f64, z: f64, size: f64, samples: u32, key: u64| {
        let p = centre + DVec3::new(x + jitter() * size, 0.0, z + jitter() * size);
        probe.irradiance(p, samples, key).1.x * size * size
    };
    let n_fine = (2.0 * inner / fine).round() as i64;
    for j in 0..n_fine {
        for i in 0..n_fine {
            let (x, z) = (-inner + i as f64 * fine, -inner + j as f64 * fine);
            scattered += cell(x, z, fine, 8, (j * n_fine + i) as u64);
        }
    }
    let n_coarse = (2.0 * outer / coarse).round() as i64;
    for j in 0..n_coarse {
        for i in 0..n_coarse {
            let (x, z) = (-outer + i as f64 * coarse, -outer + j as f64 * coarse);
            let inside_inner = x >= -inner - 1e-9
                && x + coarse <= inner + 1e-9
                && z >= -inner - 1e-9
                && z + coarse <= inner + 1e-9;
            if !inside_inner {
                scattered += cell(x, z, coarse, 8, 1_000_000 + (j * n_coarse + i) as u64);
            }
        }
    }
    (inside, outside, scattered)
}

#[test]
fn a_patch_passes_its_hemispherical_transmittance_to_the_floor() {
    for direct in [false, true] {
        let (btdf, brdf) = fabric(direct);
        let motif = if direct { Motif::Net } else { Motif::Floral };
        let pattern = LacePattern::procedural(motif, 0.15, TILE_M).expect("pattern");
        let look = FabricLook::new(btdf, brdf, pattern).expect("look");
        let open = look.openness();
        for elevation_deg in [60.0f64, 35.0] {
            let setup = setup(look.clone(), elevation_deg);
            let mesh = horizontal_patch(HEIGHT_M);
            let (inside, outside, scattered) = floor_power(&setup, &mesh, elevation_deg);
            let i = (90.0 - elevation_deg).to_radians();
            let mu = i.cos();
            // The sun's power on the patch (irradiance 1 on a surface facing it).
            let on_patch = mu * SIDE_M * SIDE_M;
            let total = btdf.hemispherical_transmittance(DVec3::new(i.sin(), 0.0, mu));
            let holes = open * look.hole_transmittance(mu);
            let received = (inside + outside + scattered) / on_patch;
            println!(
                "direct term {direct}, incidence {:.0}°: holes {:.5} (expected {holes:.5}), \
                 outside the footprint {outside:e}, scattered {:.5}, total {received:.5} vs \
                 T = {total:.5} ({:+.3} %)",
                90.0 - elevation_deg,
                inside / on_patch,
                scattered / on_patch,
                (received / total - 1.0) * 100.0
            );
            assert!(
                (inside / on_patch - holes).abs() < 1e-6,
                "holes' share {} vs {holes}",
                inside / on_patch
            );
            assert_eq!(outside, 0.0, "straight-through light outside the footprint");
            assert!(
                (received / total - 1.0).abs() < 0.02,
                "the floor received {received} of the patch's sun, T = {total}"
            );
        }
    }
}

#[test]
fn a_layer_shadows_the_one_below_it() {
    // Solid fabric: nothing passes straight through a layer.
    let (btdf, brdf) = fabric(false);
    let look = FabricLook::new(btdf, brdf, LacePattern::solid()).expect("look");
    let setup = setup(look, 60.0);
    let one = horizontal_patch(HEIGHT_M);
    let mut two = horizontal_patch(HEIGHT_M);
    let upper = horizontal_patch(HEIGHT_M + 0.01);
    let base = two.positions.len() as u32;
    two.positions.extend(&upper.positions);
    two.normals.extend(&upper.normals);
    two.uvs.extend(&upper.uvs);
    two.triangles
        .extend(upper.triangles.iter().map(|t| t.map(|v| v + base)));
    let settings = AccurateSettings::default();
    let (p1, p2) = (
        FloorSun::new(&setup, &one, &settings),
        FloorSun::new(&setup, &two, &settings),
    );
    let below = DVec3::new(0.0, 0.0, CENTRE_Z_M + HEIGHT_M / 60f64.to_radians().tan());
    let (d1, s1) = p1.irradiance(below, 256, 3);
    let (d2, s2) = p2.irradiance(below, 256, 3);
    assert_eq!((d1, d2), (DVec3::ZERO, DVec3::ZERO));
    // One layer scatters the sun onto the floor; under two, the lower one is in the upper's
    // shadow and hides the upper's light.
    assert!(s1.x > 0.1, "{s1}");
    assert_eq!(s2, DVec3::ZERO);
}

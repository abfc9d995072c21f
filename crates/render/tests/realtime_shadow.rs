//! The realtime path's sun shadow (a filtered transmittance shadow map in depth slices) against
//! the accurate path's shadow rays, on a still frame of a pleated lace curtain in front of the
//! window under the window-noon sun, seen from the room's far corner down onto the floor's sun
//! patch: the patch's mean luminance (the light straight through the holes and scattered by the
//! yarn) agrees within 10 %, and its local means (8×8-pixel blocks, which average the accurate
//! path's noise) within 20 % on average. Without the map the realtime patch is the unshadowed
//! sun, several times brighter: the check can fail.

#![allow(clippy::print_stdout)]

mod common;

use common::{fabric, gpu};
use glam::DVec3;
use lacelab_render::{
    AccurateSettings, Camera, CurtainMesh, Display, FabricLook, LacePattern, LightPreset, Lighting,
    LinearImage, Motif, RealtimeRenderer, RealtimeSettings, Room, SceneSetup, render_accurate,
};

fn look() -> FabricLook {
    let (btdf, brdf) = fabric(0.85);
    let pattern = LacePattern::procedural(Motif::Floral, 0.3, 0.06).expect("pattern");
    FabricLook::new(btdf, brdf, pattern).expect("look")
}

/// A curtain 1.3 m wide and 1.8 m long hanging from 2.2 m, in pleats 0.16 m apart and 0.1 m
/// deep, so the sun crosses one, two or three layers.
fn pleated_curtain() -> CurtainMesh {
    let mut mesh = CurtainMesh::flat_patch(0.0, 1.3, 0.05, 1.3, 1.8, 48);
    let k = 2.0 * std::f64::consts::PI / 0.16;
    for (p, n) in mesh.positions.iter_mut().zip(mesh.normals.iter_mut()) {
        p.z = 0.05 + 0.05 * (k * p.x).sin();
        *n = DVec3::new(-0.05 * k * (k * p.x).cos(), 0.0, 1.0).normalize();
    }
    mesh
}

fn setup(width: u32, height: u32) -> SceneSetup {
    SceneSetup {
        lighting: Lighting::preset(LightPreset::WindowNoon, Room::bundled()),
        camera: Camera {
            position: DVec3::new(1.0, 1.7, 3.6),
            target: DVec3::new(-0.45, 0.35, 0.9),
            vertical_fov_deg: 55.0,
        },
        look: look(),
        width,
        height,
        display: Display::default(),
    }
}

fn luminance(c: DVec3) -> f64 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Every pixel a finite radiance ≥ 0 (a silhouette shaded past its triangle's edge once gave
/// large negative ones, black specks after the tone map).
fn assert_physical(image: &LinearImage) {
    for (k, p) in image.pixels.iter().enumerate() {
        assert!(
            p.iter().all(|c| c.is_finite() && *c >= 0.0),
            "pixel ({}, {}) = {p:?}",
            k % image.width as usize,
            k / image.width as usize
        );
    }
}

/// (mean luminance over the sun patch, per 8×8 block wholly inside it the block means).
fn patch_means(setup: &SceneSetup, image: &LinearImage) -> (f64, Vec<f64>) {
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..setup.height {
        for x in 0..setup.width {
            if setup.sees_sun_patch(x, y) {
                sum += luminance(image.get(x, y));
                n += 1;
            }
        }
    }
    assert!(n > 500, "the sun patch covers only {n} pixels");
    let mut blocks = Vec::new();
    for by in 0..setup.height / 8 {
        for bx in 0..setup.width / 8 {
            let pixels: Vec<(u32, u32)> =
                (0..64).map(|k| (bx * 8 + k % 8, by * 8 + k / 8)).collect();
            if pixels.iter().all(|&(x, y)| setup.sees_sun_patch(x, y)) {
                let s: f64 = pixels
                    .iter()
                    .map(|&(x, y)| luminance(image.get(x, y)))
                    .sum();
                blocks.push(s / 64.0);
            }
        }
    }
    (sum / n as f64, blocks)
}

#[test]
fn the_realtime_sun_patch_matches_the_accurate_one() {
    let Some(ctx) = gpu() else { return };
    let setup = setup(240, 180);
    let mesh = pleated_curtain();
    let accurate = render_accurate(
        &setup,
        &mesh,
        &AccurateSettings {
            samples_per_axis: 2,
            lobe_samples: 4,
            max_layers: 4,
            seed: 3,
        },
        0,
    );
    let mut realtime =
        RealtimeRenderer::new(&ctx, &setup, &RealtimeSettings::default()).expect("renderer");
    let shadowed = realtime.render(&ctx, &mesh).expect("frame");
    assert_physical(&shadowed);
    let mut unshadowed = RealtimeRenderer::new(
        &ctx,
        &setup,
        &RealtimeSettings {
            shadow_map: 0,
            ..RealtimeSettings::default()
        },
    )
    .expect("renderer");
    let bare = unshadowed.render(&ctx, &mesh).expect("frame");

    let (acc_mean, acc_blocks) = patch_means(&setup, &accurate);
    let (rt_mean, rt_blocks) = patch_means(&setup, &shadowed);
    let (bare_mean, _) = patch_means(&setup, &bare);
    let block_diff = acc_blocks
        .iter()
        .zip(&rt_blocks)
        .map(|(a, r)| (a - r).abs() / a)
        .sum::<f64>()
        / acc_blocks.len() as f64;
    let mean_diff = (rt_mean - acc_mean).abs() / acc_mean;
    println!(
        "sun patch: accurate {acc_mean:.4}, realtime {rt_mean:.4} ({:.1} %), without the map \
         {bare_mean:.4}; {} blocks of 8×8, mean |difference| {:.1} %",
        100.0 * mean_diff,
        acc_blocks.len(),
        100.0 * block_diff
    );
    assert!(mean_diff < 0.10, "patch mean {rt_mean} vs {acc_mean}");
    assert!(block_diff < 0.20, "block means differ by {block_diff}");
    assert!(acc_blocks.len() >= 8, "{} blocks", acc_blocks.len());
    assert!(
        bare_mean > 2.0 * acc_mean,
        "the unshadowed patch {bare_mean} should be far brighter than {acc_mean}"
    );
}

#[test]
fn the_shadow_moves_with_the_curtain() {
    let Some(ctx) = gpu() else { return };
    let setup = setup(160, 120);
    let mesh = pleated_curtain();
    let mut shifted = mesh.clone();
    for p in &mut shifted.positions {
        p.x += 0.08;
    }
    let mut r =
        RealtimeRenderer::new(&ctx, &setup, &RealtimeSettings::default()).expect("renderer");
    let a = r.render(&ctx, &mesh).expect("frame");
    let b = r.render(&ctx, &shifted).expect("frame");
    assert_physical(&a);
    assert_physical(&b);
    // Half a pleat's shift moves the folds' bright and dark bands on the floor: a good share of
    // the patch's pixels change by more than 10 %.
    let (mut changed, mut n) = (0usize, 0usize);
    for y in 0..setup.height {
        for x in 0..setup.width {
            if setup.sees_sun_patch(x, y) {
                let (la, lb) = (luminance(a.get(x, y)), luminance(b.get(x, y)));
                n += 1;
                if ((la - lb) / la).abs() > 0.1 {
                    changed += 1;
                }
            }
        }
    }
    println!("{changed} of {n} sun-patch pixels changed by more than 10 %");
    assert!(n > 500 && changed * 4 >= n, "{changed} of {n}");
}

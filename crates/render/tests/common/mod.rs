//! What the render tests share: the middle fabric of the bundled experiment (its fitted woven
//! BTDF and its BRDF), the same fabric fitted with a direct term, and the GPU adapter or a
//! reported skip.

// Each test binary uses part of this module.
#![allow(dead_code)]

use lacelab_btdf::{
    BrdfParams, DirectModel, GapModel, MicrofacetDistribution, WovenBtdfParams, WovenModel,
};
use lacelab_render::{GpuContext, require_adapter};

/// The middle fabric with the directional lobe's asymmetry `g_spec`.
pub fn fabric(g_spec: f64) -> (WovenModel, BrdfParams) {
    (
        WovenModel::baseline(WovenBtdfParams {
            gap_transmittance: 0.057,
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
    )
}

/// The same fabric fitted with a direct (see-through) term: less uniform gap light, occluded
/// gaps, and T_dir = 0.14 at normal incidence that the holes carry.
pub fn fabric_with_direct(g_spec: f64) -> (WovenModel, BrdfParams) {
    let (mut btdf, brdf) = fabric(g_spec);
    btdf.params.gap_transmittance = 0.012;
    btdf.gap = GapModel::Occluded { aspect: 0.2 };
    btdf.direct = DirectModel::Holes {
        openness: 0.14,
        aspect: 0.6,
    };
    (btdf, brdf)
}

/// The adapter, or `None` with the reason on stderr where there is none and no test asked for
/// one (`LACELAB_REQUIRE_ADAPTER=1` makes a missing adapter a failure).
#[allow(clippy::print_stderr)]
pub fn gpu() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(Some(ctx)) => Some(ctx),
        Ok(None) if !require_adapter() => {
            eprintln!(
                "skipped: no GPU adapter on this machine (set LACELAB_REQUIRE_ADAPTER=1 to make this a failure)"
            );
            None
        }
        Ok(None) => panic!("LACELAB_REQUIRE_ADAPTER=1 but wgpu found no adapter"),
        Err(e) => panic!("GPU device failed: {e}"),
    }
}

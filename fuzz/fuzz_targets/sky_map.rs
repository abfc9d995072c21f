//! A sky map file (Radiance `.hdr` or PNG): `SkyMap::load`; what it returns is a finite,
//! non-negative map with one texel per pixel.
#![no_main]
#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("sky.img", data);
    if let Ok(sky) = lacelab_render::SkyMap::load(&path, 1.0) {
        assert_eq!(sky.texels.len(), sky.width * sky.height);
        assert!(sky.width <= lacelab_render::SkyMap::MAX_WIDTH as usize);
        assert!(sky.height <= lacelab_render::SkyMap::MAX_HEIGHT as usize);
        assert!(
            sky.texels
                .iter()
                .flatten()
                .all(|v| v.is_finite() && *v >= 0.0)
        );
    }
});

//! A lace pattern tile image: `LacePattern::from_image`; what it returns is a square tile of
//! at most `MAX_SIDE` texels a side with a finite openness.
#![no_main]
#[path = "common.rs"]
mod common;

use lacelab_render::LacePattern;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("pattern.img", data);
    if let Ok(p) = LacePattern::from_image(&path, 0.1) {
        assert_eq!(p.coverage.len(), p.size * p.size);
        assert!(p.size <= LacePattern::MAX_SIDE as usize);
        assert!(p.openness().is_finite());
        assert!(p.coverage_at(0.013, -0.27).is_finite());
    }
});

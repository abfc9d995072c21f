//! A PNG LUT file: `BtdfLut::from_png_bytes`; what it returns is finite.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(lut) = lacelab_btdf::BtdfLut::from_png_bytes(data, std::path::Path::new("l.png")) {
        assert!(lut.log_floor.is_finite(), "{}", lut.log_floor);
        assert!(lut.log_values.iter().all(|v| v.is_finite()));
    }
});

//! A PNG LUT file: `BtdfLut::from_png_bytes`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = lacelab_btdf::BtdfLut::from_png_bytes(data, std::path::Path::new("l.png"));
});

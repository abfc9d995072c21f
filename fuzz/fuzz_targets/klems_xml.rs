//! Klems BSDF XML text: `parse_klems_xml`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = lacelab_btdf::parse_klems_xml(text, std::path::Path::new("k.xml"));
    }
});

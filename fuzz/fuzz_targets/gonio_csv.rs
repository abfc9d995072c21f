//! A goniometric CSV: `parse_gonio_csv`; what it returns is finite.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(samples) = lacelab_btdf::parse_gonio_csv(data, std::path::Path::new("g.csv")) {
        for s in &samples {
            assert!(s.value.is_finite(), "{s:?}");
        }
    }
});

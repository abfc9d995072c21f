//! The fabric feature table CSV of the optic→motion model: `parse_feature_table`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = lacelab_analysis::parse_feature_table(data, "features.csv");
});

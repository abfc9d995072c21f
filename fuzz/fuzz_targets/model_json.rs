//! The optic→motion model JSON: `read_model_json`.
#![no_main]
#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("model.json", data);
    let _ = lacelab_analysis::read_model_json(&path);
});

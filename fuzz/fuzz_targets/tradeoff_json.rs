//! The planner's cached trade-off report (`tradeoff.json`, as `lacelab plan` reads it):
//! `plan::candidates` on the parsed JSON, then `plan::choose` under a tolerance on every key.
#![no_main]

use lacelab_pipeline::plan::{Key, candidates, choose};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(report) = serde_json::from_slice::<serde_json::Value>(data) else {
        return;
    };
    if let Ok(all) = candidates(&report) {
        let tolerances = Key::ALL.into_iter().map(|k| (k, 0.05)).collect();
        let _ = choose(&all, &tolerances);
    }
});

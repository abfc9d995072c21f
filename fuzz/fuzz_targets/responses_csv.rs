//! A responses CSV: `parse_responses_csv` (then the analysis, when it reads).
#![no_main]

use lacelab_analysis::{ReadOptions, parse_responses_csv};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = parse_responses_csv(data, "r.csv", &ReadOptions::default());
});

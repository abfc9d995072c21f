//! An animation cache (`.anim`): `read_cache`. Declared counts must not allocate past what the
//! input holds.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = lacelab_cloth::read_cache(data);
});

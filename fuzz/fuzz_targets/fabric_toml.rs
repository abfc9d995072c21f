//! A fabric file (`fabrics/<id>.toml`): `Fabric::load`.
#![no_main]
#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("fabric.toml", data);
    let _ = lacelab_session::Fabric::load(&path);
});

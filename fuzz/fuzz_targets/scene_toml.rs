//! A scene file: `Scene::from_toml_str`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = lacelab_cloth::Scene::from_toml_str(text, "scene.toml");
    }
});

//! The bundled curtain at the standard preset, as the `speedup` and `costs` examples step it.

use lacelab_cloth::{ClothParams, ClothState, Preset, Scene};

/// Its parameters, its state at rest and its frame interval, s.
pub fn curtain() -> (ClothParams, ClothState, f64) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../experiments/lace-curtain/scenes/curtain.toml"
    );
    let scene = Scene::load(std::path::Path::new(path)).expect("bundled scene");
    let built = scene.build(Preset::Standard).expect("build");
    (built.params, built.state, 1.0 / scene.frame_rate_hz)
}

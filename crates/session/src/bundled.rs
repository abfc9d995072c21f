//! The bundled lace-curtain experiment, compiled into the binary as the default.

use crate::experiment::{EXPERIMENT_FILE, Experiment, load};
use crate::source::EmbeddedSource;

/// `experiments/lace-curtain/experiment.toml` as shipped.
pub const EXPERIMENT_TOML: &str = include_str!("../../../experiments/lace-curtain/experiment.toml");

/// `experiments/lace-curtain/fabrics/*.toml` as shipped: `(path in the folder, contents)`.
pub const FABRICS: [(&str, &str); 3] = [
    (
        "fabrics/stiff-heavy.toml",
        include_str!("../../../experiments/lace-curtain/fabrics/stiff-heavy.toml"),
    ),
    (
        "fabrics/middle.toml",
        include_str!("../../../experiments/lace-curtain/fabrics/middle.toml"),
    ),
    (
        "fabrics/pliable-light.toml",
        include_str!("../../../experiments/lace-curtain/fabrics/pliable-light.toml"),
    ),
];

const FILES: [(&str, &str); 4] = [
    (EXPERIMENT_FILE, EXPERIMENT_TOML),
    FABRICS[0],
    FABRICS[1],
    FABRICS[2],
];

/// The bundled lace-curtain experiment (eight animations, ten word pairs, five points, Ura).
pub fn lace_curtain() -> Experiment {
    load(&EmbeddedSource {
        name: "lace-curtain",
        files: &FILES,
    })
    .expect("the bundled experiment parses (tested in experiment::tests)")
}

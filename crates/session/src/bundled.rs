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

/// The bundled experiment's cloth scenes: `(path in the folder, contents)`.
pub const SCENES: [(&str, &str); 1] = [(
    "scenes/curtain.toml",
    include_str!("../../../experiments/lace-curtain/scenes/curtain.toml"),
)];

/// Writes the bundled experiment (experiment.toml, fabrics, scenes) into `dir`, so that the
/// stages that need files (baking reads the scenes) can run on the default. A file that exists
/// with the same contents is left alone; one that differs is an error naming it, so edits made
/// to a copy are never overwritten.
pub fn write_to(dir: &std::path::Path) -> std::io::Result<()> {
    for (name, text) in FILES.iter().chain(SCENES.iter()) {
        let path = dir.join(name);
        match std::fs::read_to_string(&path) {
            Ok(found) if found == *text => continue,
            Ok(_) => {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    format!(
                        "{} differs from the bundled experiment's {name}; name that folder \
                         explicitly to use it, or remove it",
                        path.display()
                    ),
                ));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(std::io::Error::new(
                    e.kind(),
                    format!("{}: {e}", path.display()),
                ));
            }
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        let tmp = path.with_extension("partial");
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, &path)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_copy_loads_as_the_bundled_experiment_and_is_not_overwritten() {
        let dir = tempfile::tempdir().expect("tempdir");
        write_to(dir.path()).expect("write");
        let loaded = Experiment::load_dir(dir.path()).expect("load");
        assert_eq!(loaded.hash(), lace_curtain().hash());
        assert!(dir.path().join("scenes/curtain.toml").is_file());
        // Writing again is a no-op; an edited copy is refused, not overwritten.
        write_to(dir.path()).expect("rewrite");
        let edited = dir.path().join("fabrics/middle.toml");
        std::fs::write(&edited, "edited").expect("edit");
        let err = write_to(dir.path()).expect_err("edited copy");
        assert!(err.to_string().contains("middle.toml"), "{err}");
        assert_eq!(std::fs::read_to_string(&edited).expect("read"), "edited");
    }
}

//! Shared by the targets: a scratch file per process for the readers that take a path.

use std::path::PathBuf;

/// Write `data` to a per-process scratch file named `name` (a path relative to the scratch
/// folder; its folders are created) and return its path.
pub fn scratch(name: &str, data: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lacelab-fuzz-{}", std::process::id()));
    let path = dir.join(name);
    std::fs::create_dir_all(path.parent().expect("in the scratch folder")).expect("scratch folder");
    std::fs::write(&path, data).expect("scratch file");
    path
}

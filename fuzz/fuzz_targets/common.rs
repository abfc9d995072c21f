//! Shared by the targets: a scratch file per process for the readers that take a path.

use std::path::PathBuf;

/// Write `data` to a per-process scratch file named `name` and return its path.
pub fn scratch(name: &str, data: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lacelab-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    let path = dir.join(name);
    std::fs::write(&path, data).expect("scratch file");
    path
}

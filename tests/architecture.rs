//! ARCHITECTURE.md must stay true: every crate folder has a section in its code map.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The workspace member folders, read from the root Cargo.toml.
fn member_folders() -> Vec<String> {
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).expect("read Cargo.toml");
    let value: toml::Table = manifest.parse().expect("parse Cargo.toml");
    value["workspace"]["members"]
        .as_array()
        .expect("workspace.members")
        .iter()
        .filter_map(|m| m.as_str())
        .filter(|m| *m != ".")
        .map(str::to_owned)
        .collect()
}

#[test]
fn every_crate_folder_is_in_the_code_map() {
    let arch = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let mut folders = member_folders();
    // Folders under crates/ that exist on disk must be members and in the map too.
    for entry in std::fs::read_dir(root().join("crates")).expect("crates/") {
        let entry = entry.expect("dir entry");
        if entry.path().join("Cargo.toml").exists() {
            let name = format!("crates/{}", entry.file_name().to_string_lossy());
            assert!(
                folders.contains(&name),
                "{name} has a Cargo.toml but is not a workspace member"
            );
        }
    }
    folders.sort();
    assert!(!folders.is_empty());
    for folder in folders {
        let heading = format!("### `{folder}`");
        assert!(
            arch.contains(&heading),
            "ARCHITECTURE.md has no code-map section `{heading}` for the crate folder {folder}"
        );
    }
}

#[test]
fn code_map_names_no_missing_folder() {
    let arch = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    for line in arch.lines() {
        if let Some(rest) = line.strip_prefix("### `") {
            let folder = rest.split('`').next().unwrap_or_default();
            assert!(
                root().join(folder).is_dir(),
                "ARCHITECTURE.md maps {folder}, which does not exist"
            );
        }
    }
}

//! The shared cache of finished stimuli by content key (`CACHE/<key>/`).

use std::path::Path;

use crate::BakeError;
use crate::error::io_err;
use crate::manifest::{StimulusEntry, read_entry, write_json};

/// Copies every file of `from` into the new folder `to`.
fn copy_dir(from: &Path, to: &Path) -> Result<(), BakeError> {
    std::fs::create_dir_all(to).map_err(io_err(to))?;
    for item in std::fs::read_dir(from).map_err(io_err(from))? {
        let item = item.map_err(io_err(from))?;
        let target = to.join(item.file_name());
        std::fs::copy(item.path(), &target).map_err(io_err(&target))?;
    }
    Ok(())
}

/// The shared cache holds finished stimulus folders by content key (`CACHE/<key>/`). A hit is
/// copied into `final_dir` under a temporary name (its `stimulus.json` naming this stimulus's
/// id, exactly as a fresh bake writes it) and renamed; returns its entry, or `None` on a miss.
pub(crate) fn copy_from_cache(
    cache: &Path,
    key: &str,
    id: &str,
    out: &Path,
    final_dir: &Path,
) -> Result<Option<StimulusEntry>, BakeError> {
    let source = cache.join(key);
    let Some(mut entry) = read_entry(&source).filter(|e| e.content_key == key) else {
        return Ok(None);
    };
    entry.id = id.to_owned();
    let tmp = out.join(format!(".{id}.partial-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    copy_dir(&source, &tmp)?;
    write_json(&tmp.join("stimulus.json"), &entry)?;
    if final_dir.exists() {
        std::fs::remove_dir_all(final_dir).map_err(io_err(final_dir))?;
    }
    std::fs::rename(&tmp, final_dir).map_err(io_err(final_dir))?;
    Ok(Some(entry))
}

/// Puts a finished stimulus folder into the cache under its key, through a temporary name. When
/// another shard stored the same key first, its copy stays (the contents are the same).
pub(crate) fn store_in_cache(cache: &Path, key: &str, finished: &Path) -> Result<(), BakeError> {
    let target = cache.join(key);
    if read_entry(&target).is_some_and(|e| e.content_key == key) {
        return Ok(());
    }
    let tmp = cache.join(format!(
        ".{key}.partial-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    ));
    copy_dir(finished, &tmp)?;
    if target.exists() {
        // An incomplete folder left by a killed run: replace it.
        let _ = std::fs::remove_dir_all(&target);
    }
    if std::fs::rename(&tmp, &target).is_err() {
        // Another process renamed its copy into place in between: keep that one.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(())
}

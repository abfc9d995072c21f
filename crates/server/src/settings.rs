//! How the experiment runs online: the `[online]` table of `experiment.toml`, read by the
//! session crate (`lacelab_session::online`, described in docs/server.md).

use std::path::Path;

pub use lacelab_session::online::{
    Completion, OnlineSettings, ParticipantsSection, ResumePolicy, Returning,
};

/// A file name researchers may reach for; the settings are read only from `experiment.toml`.
pub const OLD_ONLINE_FILE: &str = "online.toml";

/// Refuses an experiment folder that still has a separate `online.toml` (its settings would
/// otherwise be ignored without a word).
pub fn refuse_separate_file(dir: &Path) -> Result<(), String> {
    let path = dir.join(OLD_ONLINE_FILE);
    if path.is_file() {
        return Err(format!(
            "{}: the online settings belong in the [online] table of experiment.toml \
             ([online.participants], [online.resume], [online.completion]); move them there \
             and remove this file",
            path.display()
        ));
    }
    Ok(())
}

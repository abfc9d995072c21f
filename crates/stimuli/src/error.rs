//! What can go wrong while baking.

use std::path::{Path, PathBuf};

/// What can go wrong while baking.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    #[error("stimulus {stimulus}: {reason}")]
    Stimulus { stimulus: String, reason: String },
    #[error(transparent)]
    Scene(#[from] lacelab_cloth::SceneError),
    #[error(transparent)]
    Render(#[from] lacelab_render::RenderError),
    #[error("{}: {reason}", file.display())]
    Io { file: PathBuf, reason: String },
}

pub(crate) fn io_err(file: &Path) -> impl FnOnce(std::io::Error) -> BakeError + '_ {
    move |e| BakeError::Io {
        file: file.to_path_buf(),
        reason: e.to_string(),
    }
}

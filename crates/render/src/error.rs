//! What can go wrong while rendering; every input error names its file.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// An input file (animation cache, fabric, environment or pattern image) is missing or bad.
    #[error("{}: {reason}", file.display())]
    Input { file: PathBuf, reason: String },
    /// A malformed value in a text file, with its line and dotted key.
    #[error("{}:{line}: `{key}` {reason}", file.display())]
    Syntax {
        file: PathBuf,
        line: usize,
        key: String,
        reason: String,
    },
    /// A value given in code or on the command line is out of range.
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
    /// A frame or file could not be written.
    #[error("writing {}: {reason}", file.display())]
    Output { file: PathBuf, reason: String },
    /// The GPU device failed (lost, out of memory, shader rejected).
    #[error("GPU: {0}")]
    Gpu(String),
}

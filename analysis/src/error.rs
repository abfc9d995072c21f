//! The crate's error type. Every variant names what was wrong and, for file input, where.

use std::path::PathBuf;

/// Errors from reading ratings, analysing them, fitting models and writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A CSV file is malformed at a given line (1-based, counting the header as line 1).
    #[error("{file}:{line}: field `{field}`: {message}")]
    Csv {
        /// File name (or a description of the source).
        file: String,
        /// 1-based line number (0 when the error is not tied to one line).
        line: u64,
        /// The column concerned.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A JSON input (analysis results, fitted parameters, model) is malformed.
    #[error("{file}: {message}")]
    Json {
        /// File name.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The data cannot support the requested analysis.
    #[error("word pair `{word_pair}`: {message}")]
    Design {
        /// The word pair concerned (empty for a whole-file problem).
        word_pair: String,
        /// What is wrong.
        message: String,
    },
    /// A regression or model fit is impossible (too few rows, missing columns, rank deficiency).
    #[error("{what}: {message}")]
    Fit {
        /// What was being fitted.
        what: String,
        /// What is wrong.
        message: String,
    },
    /// An invalid argument (unknown method name, bad scale …).
    #[error("{name}: {message}")]
    Invalid {
        /// The argument.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// A plot could not be drawn.
    #[error("plot {path}: {message}")]
    Plot {
        /// The output file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl AnalysisError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn csv(
        file: &str,
        line: u64,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self::Csv {
            file: file.to_owned(),
            line,
            field: field.into(),
            message: message.into(),
        }
    }
}

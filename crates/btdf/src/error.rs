//! Errors of the data side of the crate: goniometric CSV and Klems XML.
//!
//! Every variant names the file; those that come from one place in the file also name the line
//! and the field, so a person can go straight to the bad value.

use std::path::PathBuf;

/// Reading or writing measured data (goniometric CSV, Klems BSDF XML) failed.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be opened, read or written.
    #[error("{file}: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The CSV layer failed (unbalanced quotes, a row with the wrong number of fields, …).
    #[error("{file}, line {line}: {message}")]
    Csv {
        file: PathBuf,
        line: u64,
        message: String,
    },
    /// A required column is missing from the header.
    #[error("{file}, line 1: missing column `{column}` (header must contain {expected})")]
    MissingColumn {
        file: PathBuf,
        column: &'static str,
        expected: &'static str,
    },
    /// The file has a header but no data rows, or is empty altogether.
    #[error("{file}: no samples (a header line and at least one data row are needed)")]
    Empty { file: PathBuf },
    /// A field holds a value that is not acceptable.
    #[error("{file}, line {line}, field `{field}`: {reason} (got `{value}`)")]
    BadField {
        file: PathBuf,
        line: u64,
        field: String,
        value: String,
        reason: String,
    },
    /// The XML is not well formed.
    #[error("{file}, line {line}: malformed XML: {message}")]
    Xml {
        file: PathBuf,
        line: u64,
        message: String,
    },
    /// An element the format requires is absent.
    #[error("{file}: missing <{element}> in {context}")]
    MissingElement {
        file: PathBuf,
        element: &'static str,
        context: String,
    },
    /// A scattering matrix does not hold basis-size² numbers.
    #[error(
        "{file}, line {line}: <ScatteringData> of {context} holds {found} values, expected {expected} ({n_rows}×{n_cols})"
    )]
    WrongCount {
        file: PathBuf,
        line: u64,
        context: String,
        found: usize,
        expected: usize,
        n_rows: usize,
        n_cols: usize,
    },
    /// The angle basis is unknown or inconsistent.
    #[error("{file}: angle basis `{basis}`: {reason}")]
    BadBasis {
        file: PathBuf,
        basis: String,
        reason: String,
    },
}

impl DataError {
    pub(crate) fn io(file: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            file: file.into(),
            source,
        }
    }
}

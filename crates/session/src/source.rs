//! Where experiment files come from (a folder or the embedded copy), and how a byte offset in a
//! TOML file becomes the line and dotted field name that an error message shows.

use std::path::{Path, PathBuf};

use crate::error::ExperimentError;

/// The files of one experiment: `experiment.toml`, `fabrics/<id>.toml`, scenes.
pub(crate) trait Source {
    /// The name to show for `rel` in messages.
    fn display(&self, rel: &str) -> PathBuf;
    /// The contents of `rel`, `Ok(None)` when there is no such file.
    fn read(&self, rel: &str) -> Result<Option<String>, ExperimentError>;
    /// Whether `rel` exists; `None` when this source cannot tell (embedded copies).
    fn exists(&self, rel: &str) -> Option<bool>;
    /// Relative paths of the `*.toml` files in folder `dir`, sorted.
    fn list_toml(&self, dir: &str) -> Result<Vec<String>, ExperimentError>;
}

/// An experiment folder on disk.
pub(crate) struct DirSource<'a>(pub &'a Path);

impl Source for DirSource<'_> {
    fn display(&self, rel: &str) -> PathBuf {
        self.0.join(rel)
    }

    fn read(&self, rel: &str) -> Result<Option<String>, ExperimentError> {
        let path = self.0.join(rel);
        match std::fs::read_to_string(&path) {
            Ok(text) => Ok(Some(text)),
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(ExperimentError::Io { file: path, source }),
        }
    }

    fn exists(&self, rel: &str) -> Option<bool> {
        Some(self.0.join(rel).is_file())
    }

    fn list_toml(&self, dir: &str) -> Result<Vec<String>, ExperimentError> {
        let path = self.0.join(dir);
        let entries = match std::fs::read_dir(&path) {
            Ok(entries) => entries,
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => return Err(ExperimentError::Io { file: path, source }),
        };
        let mut names = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|source| ExperimentError::Io {
                file: path.clone(),
                source,
            })?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.ends_with(".toml") && entry.path().is_file() {
                names.push(format!("{dir}/{name}"));
            }
        }
        names.sort();
        Ok(names)
    }
}

/// Files compiled into the binary: `(relative path, contents)`.
pub(crate) struct EmbeddedSource {
    pub name: &'static str,
    pub files: &'static [(&'static str, &'static str)],
}

impl Source for EmbeddedSource {
    fn display(&self, rel: &str) -> PathBuf {
        PathBuf::from(format!("bundled:{}/{rel}", self.name))
    }

    fn read(&self, rel: &str) -> Result<Option<String>, ExperimentError> {
        Ok(self
            .files
            .iter()
            .find(|(path, _)| *path == rel)
            .map(|(_, text)| (*text).to_owned()))
    }

    fn exists(&self, _rel: &str) -> Option<bool> {
        None
    }

    fn list_toml(&self, dir: &str) -> Result<Vec<String>, ExperimentError> {
        let prefix = format!("{dir}/");
        let mut names: Vec<String> = self
            .files
            .iter()
            .map(|(path, _)| *path)
            .filter(|p| {
                p.strip_prefix(&prefix)
                    .is_some_and(|rest| !rest.contains('/'))
            })
            .filter(|p| p.ends_with(".toml"))
            .map(str::to_owned)
            .collect();
        names.sort();
        Ok(names)
    }
}

/// 1-based line of byte `offset` in `text`.
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    let offset = offset.min(text.len());
    text.as_bytes()[..offset]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The dotted key path of the key written on the line containing `offset`, e.g.
/// `stimuli[2].bend`, found from the line's `key =` and the nearest table header above it.
/// Good enough for messages; it does not try to understand inline tables.
pub(crate) fn field_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let line = &text[line_start..line_end];
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_owned())
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    let header = table_header_before(text, line_start, line);
    match (header, key) {
        (Some(h), Some(k)) => format!("{h}.{k}"),
        (Some(h), None) => h,
        (None, Some(k)) => k,
        (None, None) => "(top level)".to_owned(),
    }
}

/// The header (`a`, `a.b` or `items[3]`) of the table that a line belongs to.
fn table_header_before(text: &str, line_start: usize, line: &str) -> Option<String> {
    let this_line = line.trim();
    let before = &text[..line_start];
    let header_line = if this_line.starts_with('[') {
        Some(this_line)
    } else {
        before
            .lines()
            .rev()
            .map(str::trim)
            .find(|l| l.starts_with('['))
    }?;
    if let Some(name) = header_line
        .strip_prefix("[[")
        .and_then(|s| s.split("]]").next())
    {
        let name = name.trim();
        // Index of this array-of-tables entry: how many such headers precede it.
        let upto = if this_line.starts_with('[') {
            before
        } else {
            &text[..line_start]
        };
        let count = upto
            .lines()
            .filter(|l| {
                l.trim()
                    .strip_prefix("[[")
                    .and_then(|s| s.split("]]").next())
                    .is_some_and(|n| n.trim() == name)
            })
            .count();
        let index = if this_line.starts_with("[[") {
            count
        } else {
            count.saturating_sub(1)
        };
        return Some(format!("{name}[{index}]"));
    }
    header_line
        .strip_prefix('[')
        .and_then(|s| s.split(']').next())
        .map(|s| s.trim().to_owned())
}

/// An `Invalid` error at byte `offset` of `text` (field taken from the text).
pub(crate) fn invalid_at(
    file: &Path,
    text: &str,
    offset: usize,
    message: impl Into<String>,
) -> ExperimentError {
    ExperimentError::Invalid {
        file: file.to_owned(),
        line: line_of(text, offset),
        field: field_at(text, offset),
        message: message.into(),
    }
}

/// An `Invalid` error with an explicit field name.
pub(crate) fn invalid_field(
    file: &Path,
    text: &str,
    offset: usize,
    field: impl Into<String>,
    message: impl Into<String>,
) -> ExperimentError {
    ExperimentError::Invalid {
        file: file.to_owned(),
        line: line_of(text, offset),
        field: field.into(),
        message: message.into(),
    }
}

/// A TOML syntax or shape error (unknown key, wrong type, missing field) as an `Invalid`.
pub(crate) fn from_toml(file: &Path, text: &str, err: &toml::de::Error) -> ExperimentError {
    let offset = err.span().map_or(0, |s| s.start);
    invalid_at(file, text, offset, err.message().trim().to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "id = \"x\"\n[scale]\npoints = 4\n[[stimuli]]\nid = \"A\"\n[[stimuli]]\nid = \"B\"\nbend = 3\n";

    #[test]
    fn lines_are_one_based() {
        assert_eq!(line_of(TEXT, 0), 1);
        assert_eq!(line_of(TEXT, TEXT.find("points").expect("in text")), 3);
    }

    #[test]
    fn field_names_follow_tables_and_array_entries() {
        assert_eq!(field_at(TEXT, 0), "id");
        assert_eq!(
            field_at(TEXT, TEXT.find("points").expect("in text")),
            "scale.points"
        );
        assert_eq!(
            field_at(TEXT, TEXT.find("\"A\"").expect("in text")),
            "stimuli[0].id"
        );
        assert_eq!(
            field_at(TEXT, TEXT.find("bend").expect("in text")),
            "stimuli[1].bend"
        );
        assert_eq!(
            field_at(TEXT, TEXT.rfind("[[stimuli]]").expect("in text")),
            "stimuli[1]"
        );
    }
}

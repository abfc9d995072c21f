//! Reading a fabric's optics from the JSON `lacelab fit` writes (and the hand-written variants
//! of it): one read gives the BTDF and, when the file has one, the BRDF.
//!
//! The BTDF is taken from the first of `model` (a [`WovenModel`], extensions and direct term
//! included), `btdf` (a [`WovenModel`] or the paper's seven [`WovenBtdfParams`]) or the object
//! itself that parses; the BRDF from `brdf` ([`BrdfParams`]), absent when the file has no such
//! key. A `brdf` entry that does not parse is an error, not an absent BRDF.

use std::path::{Path, PathBuf};

use crate::params::{BrdfParams, WovenBtdfParams};
use crate::woven::WovenModel;

/// The optics of one fabric JSON.
#[derive(Debug, Clone, PartialEq)]
pub struct FabricOptics {
    pub btdf: WovenModel,
    /// The reflection side, when the file has a `brdf` entry.
    pub brdf: Option<BrdfParams>,
}

/// Why a fabric JSON could not be read; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum FabricJsonError {
    #[error("{file}: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}, line {line}, column {column}: not JSON: {message}")]
    NotJson {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error(
        "{file}: no woven BTDF parameters found (expected a `model` or `btdf` entry, or the \
         parameters themselves): {reason}"
    )]
    NoBtdf { file: PathBuf, reason: String },
    #[error("{file}, field `{field}`: {message}")]
    BadField {
        file: PathBuf,
        field: &'static str,
        message: String,
    },
}

/// Read the optics of the fabric JSON at `path` (see the module doc).
pub fn read_fabric_json(path: &Path) -> Result<FabricOptics, FabricJsonError> {
    let text = std::fs::read_to_string(path).map_err(|source| FabricJsonError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_fabric_json(&text, path)
}

/// [`read_fabric_json`] on text already read; `file` is only used in errors.
pub fn parse_fabric_json(text: &str, file: &Path) -> Result<FabricOptics, FabricJsonError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| FabricJsonError::NotJson {
            file: file.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
    let candidates = [value.get("model"), value.get("btdf"), Some(&value)];
    let mut btdf = None;
    for candidate in candidates.into_iter().flatten() {
        if let Ok(model) = serde_json::from_value::<WovenModel>(candidate.clone()) {
            btdf = Some(model);
            break;
        }
        if let Ok(params) = serde_json::from_value::<WovenBtdfParams>(candidate.clone()) {
            btdf = Some(WovenModel::baseline(params));
            break;
        }
    }
    let Some(btdf) = btdf else {
        // Say why the most likely candidate failed.
        let target = value.get("btdf").unwrap_or(&value);
        let reason = serde_json::from_value::<WovenBtdfParams>(target.clone())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        return Err(FabricJsonError::NoBtdf {
            file: file.to_path_buf(),
            reason,
        });
    };
    let brdf = value
        .get("brdf")
        .map(|b| serde_json::from_value::<BrdfParams>(b.clone()))
        .transpose()
        .map_err(|e| FabricJsonError::BadField {
            file: file.to_path_buf(),
            field: "brdf",
            message: e.to_string(),
        })?;
    Ok(FabricOptics { btdf, brdf })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::woven::{DirectModel, GapModel};

    const PARAMS: &str = r#"{"gap_transmittance": 0.02, "k_d": 0.3, "k_s": 0.5, "tau": 0.4,
        "rho": 0.8, "g_diff": 0.2, "g_spec": 0.9}"#;
    const BRDF: &str = r#"{"diffuse_reflectance": 0.3, "specular_rate": 0.05,
        "roughness": 0.3, "distribution": "ggx"}"#;

    fn parse(text: &str) -> Result<FabricOptics, FabricJsonError> {
        parse_fabric_json(text, Path::new("fabric.json"))
    }

    #[test]
    fn one_read_gives_the_btdf_with_its_direct_term_and_the_brdf() {
        let text = format!(
            r#"{{"btdf": {PARAMS}, "brdf": {BRDF}, "model": {{"params": {PARAMS},
                "gap": {{"kind": "occluded", "aspect": 0.2}},
                "direct": {{"kind": "holes", "openness": 0.05, "aspect": 0.4}}}}}}"#
        );
        let o = parse(&text).expect("fit JSON");
        assert_eq!(o.btdf.gap, GapModel::Occluded { aspect: 0.2 });
        assert_eq!(
            o.btdf.direct,
            DirectModel::Holes {
                openness: 0.05,
                aspect: 0.4
            }
        );
        let brdf = o.brdf.expect("brdf");
        assert_eq!(brdf.specular_rate, 0.05);
        // The bare parameters: the paper's model, no reflection side.
        let bare = parse(PARAMS).expect("bare");
        assert_eq!(bare.btdf.direct, DirectModel::None);
        assert_eq!(bare.brdf, None);
    }

    #[test]
    fn bad_files_name_the_file_and_what_is_wrong() {
        let err = parse("{\n  \"btdf\": [1,\n").expect_err("truncated");
        assert!(
            matches!(err, FabricJsonError::NotJson { line: 3, .. }),
            "{err}"
        );
        let err = parse(r#"{"btdf": {"k_d": 1}}"#).expect_err("incomplete");
        assert!(err.to_string().contains("gap_transmittance"), "{err}");
        assert!(err.to_string().starts_with("fabric.json"), "{err}");
        let err = parse(&format!(
            r#"{{"btdf": {PARAMS}, "brdf": {{"roughness": 2}}}}"#
        ))
        .expect_err("bad brdf");
        assert!(err.to_string().contains("field `brdf`"), "{err}");
        let err = read_fabric_json(Path::new("/nonexistent/fabric.json")).expect_err("missing");
        assert!(
            err.to_string().contains("/nonexistent/fabric.json"),
            "{err}"
        );
    }
}

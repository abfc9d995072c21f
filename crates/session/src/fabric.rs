//! Fabric files: `fabrics/<id>.toml` in an experiment folder. Optics deserialize into the btdf
//! crate's parameter types, KES values into the cloth crate's [`KesValues`].

use std::path::Path;

use lacelab_btdf::{BrdfParams, WovenBtdfParams};
use lacelab_cloth::KesValues;
use serde::{Deserialize, Serialize};

use crate::error::ExperimentError;
use crate::source::{from_toml, invalid_field};

/// A fabric sample: how it scatters light, how it moves, what it is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fabric {
    /// Human-readable name, e.g. "Stiff, heavy sample".
    pub name: String,
    /// Where the values come from (measurement, literature, representative choice).
    pub provenance: String,
    pub optics: Optics,
    /// KES mechanics in KES units (gf·cm²/cm, gf/(cm·deg), mg/cm²).
    pub kes: KesValues,
    pub yarn: Yarn,
    pub lace: Lace,
}

/// The fabric's optics: transmission (the paper's woven BTDF) and reflection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Optics {
    pub btdf: WovenBtdfParams,
    pub brdf: BrdfParams,
}

/// Yarn geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Yarn {
    /// Warp yarn thickness (diameter), mm.
    pub warp_thickness_mm: f64,
    /// Weft yarn thickness (diameter), mm.
    pub weft_thickness_mm: f64,
}

/// The lace pattern.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lace {
    /// Name of the pattern, e.g. "marquisette".
    pub pattern: String,
    /// Open-area fraction of the pattern (gaps between yarns), in [0, 1).
    pub openness: f64,
}

impl Fabric {
    /// Reads and parses a fabric file (`fabrics/<id>.toml`); errors name the file, line and
    /// field.
    pub fn load(path: &Path) -> Result<Fabric, ExperimentError> {
        let text = std::fs::read_to_string(path).map_err(|source| ExperimentError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parse a fabric file. `file` is only used in messages.
    pub fn parse(file: &Path, text: &str) -> Result<Fabric, ExperimentError> {
        let fabric: Fabric = toml::from_str(text).map_err(|e| from_toml(file, text, &e))?;
        refuse_unknown_optics_keys(file, text)?;
        fabric.check(file, text)?;
        Ok(fabric)
    }

    /// Range checks that serde cannot express; the message names the field.
    fn check(&self, file: &Path, text: &str) -> Result<(), ExperimentError> {
        let b = &self.optics.btdf;
        let r = &self.optics.brdf;
        let k = &self.kes;
        let checks: [(&str, &str, f64, bool, &str); 16] = [
            (
                "optics.btdf",
                "gap_transmittance",
                b.gap_transmittance,
                (0.0..=1.0).contains(&b.gap_transmittance),
                "in [0, 1]",
            ),
            ("optics.btdf", "k_d", b.k_d, b.k_d >= 0.0, "≥ 0"),
            ("optics.btdf", "k_s", b.k_s, b.k_s >= 0.0, "≥ 0"),
            ("optics.btdf", "tau", b.tau, b.tau >= 0.0, "≥ 0"),
            ("optics.btdf", "rho", b.rho, b.rho >= 0.0, "≥ 0"),
            (
                "optics.btdf",
                "g_diff",
                b.g_diff,
                b.g_diff.abs() < 1.0,
                "in (−1, 1)",
            ),
            (
                "optics.btdf",
                "g_spec",
                b.g_spec,
                b.g_spec.abs() < 1.0,
                "in (−1, 1)",
            ),
            (
                "optics.brdf",
                "diffuse_reflectance",
                r.diffuse_reflectance,
                (0.0..=1.0).contains(&r.diffuse_reflectance),
                "in [0, 1]",
            ),
            (
                "optics.brdf",
                "specular_rate",
                r.specular_rate,
                (0.0..=1.0).contains(&r.specular_rate),
                "in [0, 1]",
            ),
            (
                "optics.brdf",
                "roughness",
                r.roughness,
                r.roughness > 0.0 && r.roughness <= 1.0,
                "in (0, 1]",
            ),
            (
                "kes",
                "bend_warp",
                k.bend_warp,
                k.bend_warp > 0.0,
                "> 0 (gf·cm²/cm)",
            ),
            (
                "kes",
                "bend_weft",
                k.bend_weft,
                k.bend_weft > 0.0,
                "> 0 (gf·cm²/cm)",
            ),
            ("kes", "shear", k.shear, k.shear > 0.0, "> 0 (gf/(cm·deg))"),
            (
                "kes",
                "weight_mg_cm2",
                k.weight_mg_cm2,
                k.weight_mg_cm2 > 0.0,
                "> 0 (mg/cm²)",
            ),
            (
                "yarn",
                "warp_thickness_mm",
                self.yarn.warp_thickness_mm,
                self.yarn.warp_thickness_mm > 0.0,
                "> 0 mm",
            ),
            (
                "yarn",
                "weft_thickness_mm",
                self.yarn.weft_thickness_mm,
                self.yarn.weft_thickness_mm > 0.0,
                "> 0 mm",
            ),
        ];
        let openness = (
            "lace",
            "openness",
            self.lace.openness,
            (0.0..1.0).contains(&self.lace.openness),
            "in [0, 1)",
        );
        for (table, key, value, ok, range) in checks.into_iter().chain([openness]) {
            // `ok` is false for NaN too, since every comparison with NaN is false.
            if !ok {
                let offset = key_offset(text, table, key);
                return Err(invalid_field(
                    file,
                    text,
                    offset,
                    format!("{table}.{key}"),
                    format!("{value} is out of range: must be {range}"),
                ));
            }
        }
        for (key, value) in [
            ("bend_hysteresis", k.bend_hysteresis),
            ("shear_hysteresis", k.shear_hysteresis),
        ] {
            if let Some(v) = value.filter(|v| v.is_nan() || *v < 0.0) {
                return Err(invalid_field(
                    file,
                    text,
                    key_offset(text, "kes", key),
                    format!("kes.{key}"),
                    format!("{v} is out of range: must be ≥ 0"),
                ));
            }
        }
        Ok(())
    }
}

/// The btdf crate's parameter types accept unknown keys; a misspelt optics key must not be
/// silently replaced by nothing, so the two optics tables are checked against their fields.
fn refuse_unknown_optics_keys(file: &Path, text: &str) -> Result<(), ExperimentError> {
    const BTDF: [&str; 7] = [
        "gap_transmittance",
        "k_d",
        "k_s",
        "tau",
        "rho",
        "g_diff",
        "g_spec",
    ];
    const BRDF: [&str; 4] = [
        "diffuse_reflectance",
        "specular_rate",
        "roughness",
        "distribution",
    ];
    let table: toml::Table = toml::from_str(text).map_err(|e| from_toml(file, text, &e))?;
    let Some(optics) = table.get("optics").and_then(toml::Value::as_table) else {
        return Ok(());
    };
    for (name, known) in [("btdf", &BTDF[..]), ("brdf", &BRDF[..])] {
        let Some(sub) = optics.get(name).and_then(toml::Value::as_table) else {
            continue;
        };
        if let Some(key) = sub.keys().find(|k| !known.contains(&k.as_str())) {
            let table_name = format!("optics.{name}");
            return Err(invalid_field(
                file,
                text,
                key_offset(text, &table_name, key),
                format!("{table_name}.{key}"),
                format!(
                    "unknown field `{key}`, expected one of {}",
                    known.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// Byte offset of `key =` inside `[table]` (best effort, for messages; 0 if not found).
fn key_offset(text: &str, table: &str, key: &str) -> usize {
    let header = format!("[{table}]");
    let start = text.find(&header).unwrap_or(0);
    text[start..]
        .lines()
        .scan(start, |pos, line| {
            let here = *pos;
            *pos += line.len() + 1;
            Some((here, line))
        })
        .find(|(_, line)| {
            line.trim_start()
                .strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map_or(start, |(offset, _)| offset)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> String {
        crate::bundled::FABRICS[1].1.to_owned()
    }

    #[test]
    fn bundled_fabric_parses() {
        let fabric = Fabric::parse(Path::new("f.toml"), &sample()).expect("parses");
        assert!(fabric.kes.bend_warp > 0.0);
    }

    #[test]
    fn out_of_range_value_names_file_line_and_field() {
        let text = sample().replace("g_spec = ", "g_spec = 1.5 #");
        let err = Fabric::parse(Path::new("fabrics/x.toml"), &text).expect_err("g_spec 1.5");
        let line = text
            .lines()
            .position(|l| l.starts_with("g_spec"))
            .expect("g_spec line")
            + 1;
        match err {
            ExperimentError::Invalid {
                file,
                line: l,
                field,
                ..
            } => {
                assert_eq!(file, Path::new("fabrics/x.toml"));
                assert_eq!(field, "optics.btdf.g_spec");
                assert_eq!(l, line);
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn misspelt_optics_key_is_refused() {
        let text = sample().replace("k_s = ", "k_spec = 0.1\nk_s = ");
        let err = Fabric::parse(Path::new("f.toml"), &text).expect_err("k_spec");
        assert!(err.to_string().contains("optics.btdf.k_spec"), "{err}");
    }

    #[test]
    fn unknown_key_is_refused_with_its_line() {
        let text = sample().replace("[yarn]", "[yarn]\ncolour = \"white\"");
        let err = Fabric::parse(Path::new("f.toml"), &text).expect_err("unknown key");
        let msg = err.to_string();
        assert!(msg.contains("colour"), "{msg}");
        assert!(msg.contains("yarn.colour"), "{msg}");
    }
}

//! The named features the optic→motion model reads from a fabric file (`lacelab model
//! predict`, the catalogue's cards): the optical summary at normal incidence, computed with
//! `lacelab_btdf::optical_summary`.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context as _;
use lacelab_analysis::OPTICAL_FEATURES;
use lacelab_btdf::{BrdfParams, WovenBtdfParams, optical_summary};

/// Named optical features of a fabric file: a fabric TOML (`[optics]`, and the bend and shear
/// of its `[kes]`), a fit or fabric JSON (`"btdf"`, optional `"brdf"`), or a JSON object of
/// named numbers taken as they are.
pub fn fabric_features(path: &Path) -> anyhow::Result<BTreeMap<String, f64>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let from_params = |btdf: WovenBtdfParams, brdf: Option<BrdfParams>| {
        let s = optical_summary(&btdf, brdf.as_ref());
        let values = [
            s.specular_reflectance,
            s.diffuse_reflectance,
            s.directional_transmittance,
            s.diffuse_transmittance,
        ];
        OPTICAL_FEATURES
            .iter()
            .map(|n| (*n).to_owned())
            .zip(values)
            .collect::<BTreeMap<_, _>>()
    };
    if path.extension().is_some_and(|e| e == "toml") {
        let value: toml::Value =
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let optics = value
            .get("optics")
            .with_context(|| format!("{}: no [optics]", path.display()))?;
        let btdf: WovenBtdfParams = optics
            .get("btdf")
            .with_context(|| format!("{}: no [optics.btdf]", path.display()))?
            .clone()
            .try_into()
            .with_context(|| format!("{}: [optics.btdf]", path.display()))?;
        let brdf: Option<BrdfParams> = optics
            .get("brdf")
            .map(|b| b.clone().try_into())
            .transpose()
            .with_context(|| format!("{}: [optics.brdf]", path.display()))?;
        let mut features = from_params(btdf, brdf);
        // A fabric's own mechanics, by the experiment's rule: bend = the warp/weft mean.
        if let Some(kes) = value.get("kes") {
            let get = |k: &str| kes.get(k).and_then(|v| v.as_float());
            if let (Some(warp), Some(weft)) = (get("bend_warp"), get("bend_weft")) {
                features.insert("bend_gf_cm2_per_cm".to_owned(), 0.5 * (warp + weft));
            }
            if let Some(shear) = get("shear") {
                features.insert("shear_gf_per_cm_deg".to_owned(), shear);
            }
        }
        return Ok(features);
    }
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if let Some(btdf) = value.get("btdf") {
        let btdf: WovenBtdfParams = serde_json::from_value(btdf.clone())
            .with_context(|| format!("{}: \"btdf\"", path.display()))?;
        let brdf: Option<BrdfParams> = value
            .get("brdf")
            .filter(|b| !b.is_null())
            .map(|b| serde_json::from_value(b.clone()))
            .transpose()
            .with_context(|| format!("{}: \"brdf\"", path.display()))?;
        return Ok(from_params(btdf, brdf));
    }
    let object = value
        .as_object()
        .with_context(|| format!("{}: expected a JSON object", path.display()))?;
    object
        .iter()
        .filter_map(|(k, v)| v.as_f64().map(|v| Ok((k.clone(), v))))
        .collect::<anyhow::Result<_>>()
}

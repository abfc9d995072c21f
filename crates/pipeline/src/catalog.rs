//! The curtain catalogue (`lacelab catalog`): per fabric its animation under the chosen light
//! (baked as `lacelab bake` does, shardable and cached), its optics, its KES values (given, and
//! predicted from its optics by the model, marked so, with the residual SD) and its predicted
//! impressions, as static pages sorted by name and by each impression ([`crate::catalog_page`]).
//! A fabric table (such as the bundled `fabric-catalog.csv`: optical summary and KES values per
//! fabric) adds one card per row: a row has no BTDF/BRDF, so its curtain moves with the row's
//! bend and shear but is drawn with a stand-in look (default the bundled middle fabric), which
//! its card says.
//!
//! [`write_stimulus_experiment`] writes the experiment folder such a bake reads; the demo's
//! held-out bake uses it too.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_analysis::read_model_json;
use lacelab_session::{Experiment, Fabric, bundled};
use lacelab_stimuli::{BakeOutcome, BakeScope, Progress, Shard};

use crate::catalog_page::{CatalogEntry, Quantity, write_catalog};

/// What goes into a catalogue.
#[derive(Debug, Clone)]
pub struct CatalogOptions {
    /// Fabric files (`[optics]`, `[kes]`, `[yarn]`, `[lace]`, as in an experiment's fabrics/);
    /// each one's id is its file name without `.toml`.
    pub fabrics: Vec<PathBuf>,
    /// A fabric table (`fabric,<optical features>,…,bend_gf_cm2_per_cm,shear_gf_per_cm_deg`):
    /// one more card per row.
    pub catalog: Option<PathBuf>,
    /// The look (and weight) the table's rows are drawn with (`None`: the bundled middle fabric).
    pub look: Option<PathBuf>,
    /// Optic→motion model JSON: predicted KES values and impressions.
    pub model: Option<PathBuf>,
    /// Light: window-noon, overcast, evening, or an equirectangular .hdr/.png sky (`None`: the
    /// experiment's).
    pub light: Option<String>,
    /// Cloth scene of the curtain (`None`: the bundled curtain).
    pub scene: Option<PathBuf>,
    /// Small, fast animations (draft cloth, 1 s, 160×120).
    pub quick: bool,
    /// Bake only this part of the animations; the pages are written by a run of all parts.
    pub shard: Option<Shard>,
    /// Shared cache of finished animations by content key.
    pub cache: Option<PathBuf>,
    /// Output folder (pages, stimuli/, experiment/).
    pub out: PathBuf,
}

/// What [`build`] reports while it works.
#[derive(Debug)]
pub enum CatalogProgress<'a> {
    /// A step of the animations' bake.
    Bake(Progress),
    /// The bake is done (the pages come next, unless other shards remain).
    Baked {
        outcome: &'a BakeOutcome,
        stimuli_dir: &'a Path,
    },
}

/// What [`build`] did.
#[derive(Debug)]
pub struct CatalogOutcome {
    pub bake: BakeOutcome,
    pub stimuli_dir: PathBuf,
    /// The pages written, `index.html` first; `None` when other shards remain to be baked.
    pub pages: Option<Vec<PathBuf>>,
}

/// One stimulus of a generated experiment: an id, its fabric, and bend/shear overrides
/// (`None`: the fabric's own KES values).
pub struct StimulusSpec<'a> {
    pub id: &'a str,
    pub fabric: &'a str,
    pub bend: Option<f64>,
    pub shear: Option<f64>,
}

/// Writes an experiment folder for baking: the bundled experiment's protocol with these
/// stimuli (same wind seed, the curtain scene `scene_text`, no practice), the fabric files
/// `fabrics` (`(id, text)`) into `fabrics/`; each file through a temporary name.
pub fn write_stimulus_experiment(
    dir: &Path,
    id: &str,
    title: &str,
    stimuli: &[StimulusSpec<'_>],
    fabrics: &[(String, String)],
    scene_text: &str,
) -> anyhow::Result<()> {
    let write = |rel: &str, text: &str| -> anyhow::Result<()> {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        Ok(crate::write_atomic(&path, text.as_bytes())?)
    };
    for (fabric, text) in fabrics {
        write(&format!("fabrics/{fabric}.toml"), text)?;
    }
    write("scenes/curtain.toml", scene_text)?;
    let mut table: toml::Table = bundled::EXPERIMENT_TOML
        .parse()
        .context("the bundled experiment.toml")?;
    let stimuli: Vec<toml::Value> = stimuli
        .iter()
        .map(|s| {
            let mut t = toml::Table::new();
            t.insert("id".into(), s.id.into());
            t.insert("fabric".into(), s.fabric.into());
            t.insert("seed".into(), 1.into());
            t.insert("scene".into(), "scenes/curtain.toml".into());
            if let Some(b) = s.bend {
                t.insert("bend".into(), b.into());
            }
            if let Some(g) = s.shear {
                t.insert("shear".into(), g.into());
            }
            t.into()
        })
        .collect();
    table.insert("id".into(), id.into());
    table.insert("title".into(), title.into());
    table.insert("stimuli".into(), toml::Value::Array(stimuli));
    table.insert("practice".into(), toml::Value::Array(Vec::new()));
    let text = toml::to_string(&table).context("writing the experiment")?;
    write(lacelab_session::EXPERIMENT_FILE, &text)
}

/// The numeric fields of a serialisable parameter set, by name, with a prefix.
fn numeric_fields<T: serde::Serialize>(prefix: &str, value: &T) -> Vec<(String, f64)> {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_object().cloned())
        .map(|m| {
            m.into_iter()
                .filter_map(|(k, v)| v.as_f64().map(|v| (format!("{prefix}{k}"), v)))
                .collect()
        })
        .unwrap_or_default()
}

/// A row of `--catalog`: its optical features and mechanics.
struct TableRow {
    id: String,
    features: std::collections::BTreeMap<String, f64>,
    bend: f64,
    shear: f64,
}

/// The stand-in look's id in the generated experiment.
const STAND_IN: &str = "stand-in-look";

fn table_rows(path: &Path) -> anyhow::Result<Vec<TableRow>> {
    let table = lacelab_analysis::read_feature_table(path)?;
    let need = |name: &str| {
        table.column(name).with_context(|| {
            format!(
                "{}: no column `{name}` (a catalogue row needs its bend and shear)",
                path.display()
            )
        })
    };
    let (bend, shear) = (need("bend_gf_cm2_per_cm")?, need("shear_gf_per_cm_deg")?);
    let mut rows = Vec::new();
    for (r, id) in table.ids.iter().enumerate() {
        anyhow::ensure!(
            bend[r] > 0.0 && shear[r] > 0.0,
            "{}: row `{id}`: bend {} and shear {} must be > 0 to simulate",
            path.display(),
            bend[r],
            shear[r]
        );
        let features = table
            .names
            .iter()
            .zip(&table.columns)
            .map(|(n, c)| (n.clone(), c[r]))
            .collect();
        rows.push(TableRow {
            id: id.clone(),
            features,
            bend: bend[r],
            shear: shear[r],
        });
    }
    Ok(rows)
}

/// Builds the catalogue: writes its experiment into `out/experiment/`, bakes the animations into
/// `out/stimuli/` (`on_progress` hears of the bake, and of its outcome before the pages are
/// written), and writes the pages unless other shards remain.
pub fn build(
    options: &CatalogOptions,
    on_progress: &mut dyn FnMut(CatalogProgress<'_>),
) -> anyhow::Result<CatalogOutcome> {
    let mut fabrics = Vec::new();
    let mut ids = BTreeSet::new();
    for path in &options.fabrics {
        let fabric = Fabric::load(path)?;
        let id = path
            .file_stem()
            .and_then(|s| s.to_str())
            .with_context(|| format!("{}: no usable file name", path.display()))?
            .to_owned();
        anyhow::ensure!(
            ids.insert(id.clone()),
            "{}: a second fabric with the id `{id}` (ids are the file names)",
            path.display()
        );
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        fabrics.push((id, text, fabric, path.clone()));
    }
    let rows = match &options.catalog {
        Some(p) => table_rows(p)?,
        None => Vec::new(),
    };
    for row in &rows {
        anyhow::ensure!(
            ids.insert(row.id.clone()) && row.id != STAND_IN,
            "{}: row `{}` has the id of another fabric",
            options
                .catalog
                .as_deref()
                .unwrap_or(Path::new(""))
                .display(),
            row.id
        );
    }
    anyhow::ensure!(
        fabrics.len() + rows.len() >= 2,
        "a catalogue needs at least two fabrics (files, or rows of --catalog); got {}",
        fabrics.len() + rows.len()
    );
    // The stand-in look of the table's rows.
    let stand_in = if rows.is_empty() {
        None
    } else {
        let (path, text) = match &options.look {
            Some(p) => (
                p.display().to_string(),
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            ),
            None => (
                "the bundled middle fabric".to_owned(),
                bundled::FABRICS
                    .iter()
                    .find(|(p, _)| *p == "fabrics/middle.toml")
                    .map(|(_, t)| (*t).to_owned())
                    .context("the bundled middle fabric")?,
            ),
        };
        let fabric = Fabric::parse(Path::new(&path), &text)?;
        Some((path, text, fabric))
    };
    let scene_text = match &options.scene {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?
        }
        None => bundled::SCENES[0].1.to_owned(),
    };
    let experiment_dir = options.out.join("experiment");
    let mut specs: Vec<StimulusSpec<'_>> = fabrics
        .iter()
        .map(|(id, ..)| StimulusSpec {
            id,
            fabric: id,
            bend: None,
            shear: None,
        })
        .collect();
    specs.extend(rows.iter().map(|r| StimulusSpec {
        id: &r.id,
        fabric: STAND_IN,
        bend: Some(r.bend),
        shear: Some(r.shear),
    }));
    let mut texts: Vec<(String, String)> = fabrics
        .iter()
        .map(|(id, text, ..)| (id.clone(), text.clone()))
        .collect();
    if let Some((_, text, _)) = &stand_in {
        texts.push((STAND_IN.to_owned(), text.clone()));
    }
    write_stimulus_experiment(
        &experiment_dir,
        "catalog",
        "Curtain catalogue",
        &specs,
        &texts,
        &scene_text,
    )?;
    let experiment = Experiment::load_dir(&experiment_dir)?;
    let mut settings = crate::bake::base_settings(&experiment, options.quick);
    if let Some(l) = &options.light {
        settings.light.clone_from(l);
    }
    let stimuli_dir = options.out.join("stimuli");
    let outcome = crate::bake::bake(
        &experiment,
        &experiment_dir,
        &stimuli_dir,
        &settings,
        BakeScope {
            shard: options.shard.unwrap_or(Shard::ALL),
            cache: options.cache.as_deref(),
        },
        &mut |p| on_progress(CatalogProgress::Bake(p)),
    )?;
    on_progress(CatalogProgress::Baked {
        outcome: &outcome,
        stimuli_dir: &stimuli_dir,
    });
    if !outcome.other_shards.is_empty() {
        return Ok(CatalogOutcome {
            bake: outcome,
            stimuli_dir,
            pages: None,
        });
    }

    let model = options
        .model
        .as_deref()
        .map(|p| read_model_json(p).with_context(|| format!("reading {}", p.display())))
        .transpose()?;
    let mut entries = Vec::new();
    for (id, _, fabric, path) in &fabrics {
        let kes = &fabric.kes;
        let given = Quantity::given;
        let kes_given = vec![
            given(
                "bend (warp/weft mean)",
                0.5 * (kes.bend_warp + kes.bend_weft),
                "gf·cm²/cm",
            ),
            given("shear", kes.shear, "gf/(cm·deg)"),
            given("weight", kes.weight_mg_cm2, "mg/cm²"),
        ];
        let features = crate::features::fabric_features(path)?;
        let (mut kes_predicted, mut impressions, mut warnings) =
            (Vec::new(), Vec::new(), Vec::new());
        if let Some(m) = &model {
            let p = m
                .predict(&features)
                .with_context(|| format!("predicting {}", path.display()))?;
            (kes_predicted, impressions, warnings) = predicted_quantities(p);
        }
        entries.push(CatalogEntry {
            id: id.clone(),
            name: fabric.name.clone(),
            provenance: fabric.provenance.clone(),
            preview: format!("stimuli/{id}/preview.png"),
            animation: format!(
                "{id} under {} light, its own KES values, {:.1} s loop, {}×{}",
                settings.light, settings.loop_s, settings.width, settings.height
            ),
            optics: numeric_fields("btdf.", &fabric.optics.btdf)
                .into_iter()
                .chain(numeric_fields("brdf.", &fabric.optics.brdf))
                .collect(),
            features: features
                .iter()
                .filter(|(k, _)| lacelab_analysis::OPTICAL_FEATURES.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), *v))
                .collect(),
            kes_given,
            kes_predicted,
            impressions,
            warnings,
        });
    }
    if let Some((look_name, _, look)) = &stand_in {
        for row in &rows {
            let given = Quantity::given;
            let (kes_predicted, impressions, warnings) = match &model {
                Some(m) => {
                    let p = m
                        .predict(&row.features)
                        .with_context(|| format!("predicting catalogue row `{}`", row.id))?;
                    predicted_quantities(p)
                }
                None => (Vec::new(), Vec::new(), Vec::new()),
            };
            entries.push(CatalogEntry {
                id: row.id.clone(),
                name: format!("catalogue row {}", row.id),
                provenance: format!(
                    "From the fabric table {}: its optical summary and KES values. The table gives no BTDF/BRDF, so the animation is drawn with the look and weight of {look_name} ({}).",
                    options.catalog
                        .as_deref()
                        .and_then(Path::file_name)
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
                    look.name
                ),
                preview: format!("stimuli/{}/preview.png", row.id),
                animation: format!(
                    "{}: the table's bend and shear, stand-in look, {} light, {:.1} s loop, {}×{}",
                    row.id, settings.light, settings.loop_s, settings.width, settings.height
                ),
                optics: Vec::new(),
                features: row
                    .features
                    .iter()
                    .filter(|(k, _)| lacelab_analysis::OPTICAL_FEATURES.contains(&k.as_str()))
                    .map(|(k, v)| (k.clone(), *v))
                    .collect(),
                kes_given: vec![
                    given("bend", row.bend, "gf·cm²/cm"),
                    given("shear", row.shear, "gf/(cm·deg)"),
                    given(
                        "weight (the stand-in look's)",
                        look.kes.weight_mg_cm2,
                        "mg/cm²",
                    ),
                ],
                kes_predicted,
                impressions,
                warnings,
            });
        }
    }
    let mut notes = vec![format!(
        "{} fabrics; animations: cloth preset {}, {:.1} s loops, {}×{}, light {}.",
        entries.len(),
        settings.cloth_preset,
        settings.loop_s,
        settings.width,
        settings.height,
        settings.light
    )];
    notes.push(match &options.model {
        Some(p) => format!(
            "KES values marked \"predicted\" and the impressions come from the optic→motion model {}; each ± is that model's residual SD.",
            p.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        ),
        None => "No model given (--model): only the KES values in the fabric files are shown.".into(),
    });
    let pages = write_catalog(&options.out, "Curtain catalogue", &notes, &entries)?;
    Ok(CatalogOutcome {
        bake: outcome,
        stimuli_dir,
        pages: Some(pages),
    })
}

/// The predicted KES values, impressions and warnings of a prediction, for a card.
fn predicted_quantities(
    p: lacelab_analysis::Prediction,
) -> (Vec<Quantity>, Vec<Quantity>, Vec<String>) {
    let kes = p
        .outputs
        .iter()
        .map(|o| Quantity {
            name: o.name.clone(),
            value: o.value,
            unit: o.unit.clone(),
            sd: o.residual_sd,
        })
        .collect();
    let impressions = p
        .impressions
        .iter()
        .map(|i| Quantity {
            name: i.word_pair.clone(),
            value: i.value,
            unit: "scale value".into(),
            sd: i.residual_sd,
        })
        .collect();
    (kes, impressions, p.warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(out: &Path, fabrics: Vec<PathBuf>) -> CatalogOptions {
        CatalogOptions {
            fabrics,
            catalog: None,
            look: None,
            model: None,
            light: None,
            scene: None,
            quick: true,
            shard: None,
            cache: None,
            out: out.to_path_buf(),
        }
    }

    #[test]
    fn a_catalogue_of_one_fabric_is_refused_before_anything_is_written() {
        let dir = tempfile::tempdir().expect("test");
        let fabric = dir.path().join("middle.toml");
        let text = bundled::FABRICS
            .iter()
            .find(|(p, _)| *p == "fabrics/middle.toml")
            .expect("test")
            .1;
        std::fs::write(&fabric, text).expect("test");
        let out = dir.path().join("out");
        let e = build(&options(&out, vec![fabric]), &mut |_| {}).expect_err("test");
        assert!(e.to_string().contains("at least two fabrics"), "{e}");
        assert!(!out.exists());
    }

    #[test]
    fn a_missing_fabric_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("test");
        let missing = dir.path().join("missing.toml");
        let e = build(
            &options(&dir.path().join("out"), vec![missing.clone(), missing]),
            &mut |_| {},
        )
        .expect_err("test");
        assert!(format!("{e:#}").contains("missing.toml"), "{e:#}");
    }

    #[test]
    fn the_stimulus_experiment_loads_with_the_given_stimuli_and_overrides() {
        let dir = tempfile::tempdir().expect("test");
        let (_, middle) = bundled::FABRICS
            .iter()
            .find(|(p, _)| *p == "fabrics/middle.toml")
            .expect("test");
        write_stimulus_experiment(
            dir.path(),
            "two",
            "Two stimuli",
            &[
                StimulusSpec {
                    id: "own",
                    fabric: "middle",
                    bend: None,
                    shear: None,
                },
                StimulusSpec {
                    id: "given",
                    fabric: "middle",
                    bend: Some(0.02),
                    shear: Some(0.5),
                },
            ],
            &[("middle".to_owned(), (*middle).to_owned())],
            bundled::SCENES[0].1,
        )
        .expect("test");
        let experiment = Experiment::load_dir(dir.path()).expect("test");
        assert_eq!(experiment.id(), "two");
        let ids: Vec<&str> = experiment.stimuli().iter().map(|s| s.id.as_str()).collect();
        assert_eq!(ids, ["own", "given"]);
    }
}

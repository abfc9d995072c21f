//! `lacelab catalog FABRIC.toml... [--model MODEL.json] [--light L] [--quick] -o DIR`: the
//! curtain catalogue — per fabric its animation under the chosen light (baked as `lacelab bake`
//! does, with `--shard`/`--cache` for many machines), its optics, its KES values (given, and
//! predicted from its optics by the model, marked so, with the residual SD) and its predicted
//! impressions, as static pages sorted by name and by each impression (lacelab-pipeline).
//! `--catalog CSV` adds the rows of a fabric table (such as the bundled `fabric-catalog.csv`:
//! optical summary and KES values per fabric): a row has no BTDF/BRDF, so its curtain moves with
//! the row's bend and shear but is drawn with a stand-in look (`--look`, default the bundled
//! middle fabric), which its card says.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_analysis::read_model_json;
use lacelab_pipeline::catalog_page::{CatalogEntry, Quantity, write_catalog};
use lacelab_session::{Experiment, Fabric, bundled};
use lacelab_stimuli::{BakeScope, BakeSettings, Shard};

use super::{bake, model};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Fabric files (`[optics]`, `[kes]`, `[yarn]`, `[lace]`, as in an experiment's fabrics/);
    /// each one's id is its file name without `.toml`.
    pub fabrics: Vec<PathBuf>,
    /// A fabric table (`fabric,<optical features>,…,bend_gf_cm2_per_cm,shear_gf_per_cm_deg`):
    /// one more card per row.
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// The look (and weight) the table's rows are drawn with (default: the bundled middle
    /// fabric).
    #[arg(long)]
    pub look: Option<PathBuf>,
    /// Optic→motion model (`lacelab model export`): predicted KES values and impressions.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Light: window-noon, overcast, evening, or an equirectangular .hdr/.png sky.
    #[arg(long)]
    pub light: Option<String>,
    /// Cloth scene of the curtain (default: the bundled curtain).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Small, fast animations (draft cloth, 1 s, 160×120).
    #[arg(long)]
    pub quick: bool,
    /// Bake only part K of N of the animations (see `lacelab bake --shard`); the pages are
    /// written by a run without --shard.
    #[arg(long, value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Shared cache of finished animations by content key.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Output folder (pages, stimuli/, experiment/).
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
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
/// `fabrics` (`(id, text)`) into `fabrics/`.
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
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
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

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut fabrics = Vec::new();
    let mut ids = BTreeSet::new();
    for path in &args.fabrics {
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
    let rows = match &args.catalog {
        Some(p) => table_rows(p)?,
        None => Vec::new(),
    };
    for row in &rows {
        anyhow::ensure!(
            ids.insert(row.id.clone()) && row.id != STAND_IN,
            "{}: row `{}` has the id of another fabric",
            args.catalog.as_deref().unwrap_or(Path::new("")).display(),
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
        let (path, text) = match &args.look {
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
    let scene_text = match &args.scene {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?
        }
        None => bundled::SCENES[0].1.to_owned(),
    };
    let experiment_dir = args.out.join("experiment");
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
    let mut settings = if args.quick {
        BakeSettings::quick(&experiment)
    } else {
        BakeSettings::standard(&experiment)
    };
    if let Some(l) = &args.light {
        settings.light.clone_from(l);
    }
    let stimuli_dir = args.out.join("stimuli");
    let outcome = bake::bake_with_progress(
        &experiment,
        &experiment_dir,
        &stimuli_dir,
        &settings,
        BakeScope {
            shard: args.shard.unwrap_or(Shard::ALL),
            cache: args.cache.as_deref(),
        },
    )?;
    bake::print_outcome(&outcome, &stimuli_dir);
    if !outcome.other_shards.is_empty() {
        println!(
            "the pages are written by `lacelab catalog` without --shard once every shard is done"
        );
        return Ok(());
    }

    let model = args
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
        let features = model::fabric_features(path)?;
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
                    args.catalog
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
    notes.push(match &args.model {
        Some(p) => format!(
            "KES values marked \"predicted\" and the impressions come from the optic→motion model {}; each ± is that model's residual SD.",
            p.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        ),
        None => "No model given (--model): only the KES values in the fabric files are shown.".into(),
    });
    let pages = write_catalog(&args.out, "Curtain catalogue", &notes, &entries)?;
    println!(
        "wrote {} pages; open {}",
        pages.len(),
        args.out.join("index.html").display()
    );
    Ok(())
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

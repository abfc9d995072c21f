//! The curtain catalogue (`lacelab catalog`): per fabric its animation under each chosen light
//! (baked as `lacelab bake` does, one stimulus folder per light, shardable and cached), its optics, its KES values (given, and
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
use lacelab_stimuli::{BakeOutcome, BakeScope, Progress, Shard, bake_shard};

use crate::catalog_light::{CatalogLight, resolve_lights};
use crate::catalog_page::{Animation, CatalogEntry, Quantity, write_catalog};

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
    /// Lights, each window-noon, overcast, evening, or an equirectangular .hdr/.png sky; every
    /// fabric is baked under each, into `stimuli/<light's folder>/` (empty: the experiment's
    /// light alone). A light given twice is refused ([`resolve_lights`]).
    pub lights: Vec<String>,
    /// Cloth scene of the curtain (`None`: the bundled curtain).
    pub scene: Option<PathBuf>,
    /// Small, fast animations (draft cloth, 1 s, 160×120).
    pub quick: bool,
    /// Bake only this part of the animations (of every fabric under every light, split by
    /// content key); the pages are written by a run of all parts.
    pub shard: Option<Shard>,
    /// Shared cache of finished animations by content key.
    pub cache: Option<PathBuf>,
    /// Output folder (pages, stimuli/<light>/, experiment/).
    pub out: PathBuf,
}

/// What [`build`] reports while it works.
#[derive(Debug)]
pub enum CatalogProgress<'a> {
    /// A step of the bake under the light being baked.
    Bake(Progress),
    /// The bake under one light is done (then the next light's; after the last, the pages,
    /// unless other shards remain).
    Baked {
        light: &'a CatalogLight,
        outcome: &'a BakeOutcome,
        stimuli_dir: &'a Path,
    },
}

/// The bake of every fabric under one light.
#[derive(Debug)]
pub struct LightBake {
    pub light: CatalogLight,
    /// `out/stimuli/<light.folder>/`: a whole stimulus set (with its manifest once complete).
    pub stimuli_dir: PathBuf,
    pub outcome: BakeOutcome,
}

/// What [`build`] did.
#[derive(Debug)]
pub struct CatalogOutcome {
    /// One bake per light, in the order the lights were given.
    pub bakes: Vec<LightBake>,
    /// The pages written, `index.html` first; `None` when other shards remain to be baked
    /// (under any light).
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

/// Builds the catalogue: checks the lights, writes its experiment into `out/experiment/`, bakes
/// the animations under each light into `out/stimuli/<light's folder>/` (`on_progress` hears of
/// each bake, and of its outcome before the next light's), and writes the pages unless other
/// shards remain under some light. Every bake takes the same shard: a shard owns an animation by
/// its content key, which covers the light, so the shards split all (fabric, light) animations
/// together.
pub fn build(
    options: &CatalogOptions,
    on_progress: &mut dyn FnMut(CatalogProgress<'_>),
) -> anyhow::Result<CatalogOutcome> {
    // Before anything is written: a bad light stops the catalogue, naming the argument.
    let given_lights = if options.lights.is_empty() {
        None
    } else {
        Some(resolve_lights(&options.lights)?)
    };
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
    let settings = crate::bake::base_settings(&experiment, options.quick);
    let lights = match given_lights {
        Some(l) => l,
        None => resolve_lights(std::slice::from_ref(&settings.light))?,
    };
    let gpu = crate::bake::gpu_for(&settings)?;
    let mut bakes = Vec::with_capacity(lights.len());
    for light in &lights {
        let mut settings = settings.clone();
        settings.light.clone_from(&light.arg);
        let stimuli_dir = options.out.join("stimuli").join(&light.folder);
        let outcome = bake_shard(
            &experiment,
            &experiment_dir,
            &stimuli_dir,
            &settings,
            gpu.as_ref(),
            BakeScope {
                shard: options.shard.unwrap_or(Shard::ALL),
                cache: options.cache.as_deref(),
            },
            &mut |p| on_progress(CatalogProgress::Bake(p)),
        )?;
        on_progress(CatalogProgress::Baked {
            light,
            outcome: &outcome,
            stimuli_dir: &stimuli_dir,
        });
        bakes.push(LightBake {
            light: light.clone(),
            stimuli_dir,
            outcome,
        });
    }
    if bakes.iter().any(|b| !b.outcome.other_shards.is_empty()) {
        return Ok(CatalogOutcome { bakes, pages: None });
    }
    // What a card's animations show; `what` says what moves the curtain.
    let animation = |what: &str| {
        let under = match lights.len() {
            1 => "Its animation".to_owned(),
            n => format!("Its animations under {n} lights, side by side"),
        };
        format!(
            "{under}: {what}, {:.1} s loop, {}×{}.",
            settings.loop_s, settings.width, settings.height
        )
    };
    // A fabric's (or row's) animations, one per light.
    let animations = |id: &str| -> Vec<Animation> {
        lights
            .iter()
            .map(|l| Animation {
                light: l.label.clone(),
                preview: format!("stimuli/{}/{id}/preview.png", l.folder),
            })
            .collect()
    };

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
            animation: animation("its own KES values"),
            animations: animations(id),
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
                animation: animation("the table's bend and shear and the stand-in look"),
                animations: animations(&row.id),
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
    let light_list = lights
        .iter()
        .map(|l| format!("{} (stimuli/{}/)", l.label, l.folder))
        .collect::<Vec<_>>()
        .join(", ");
    let mut notes = vec![format!(
        "{} fabrics; animations: cloth preset {}, {:.1} s loops, {}×{}, under {}: {light_list}{}.",
        entries.len(),
        settings.cloth_preset,
        settings.loop_s,
        settings.width,
        settings.height,
        match lights.len() {
            1 => "one light".to_owned(),
            n => format!("{n} lights"),
        },
        if lights.len() > 1 {
            "; each card shows them side by side"
        } else {
            ""
        }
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
        bakes,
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
            lights: Vec::new(),
            scene: None,
            quick: true,
            shard: None,
            cache: None,
            out: out.to_path_buf(),
        }
    }

    /// Two bundled fabrics written into `dir`.
    fn two_fabrics(dir: &Path) -> Vec<PathBuf> {
        ["middle", "stiff-heavy"]
            .map(|id| {
                let text = bundled::FABRICS
                    .iter()
                    .find(|(p, _)| *p == format!("fabrics/{id}.toml"))
                    .expect("test")
                    .1;
                let path = dir.join(format!("{id}.toml"));
                std::fs::write(&path, text).expect("test");
                path
            })
            .into()
    }

    fn with_lights(mut o: CatalogOptions, lights: &[&str]) -> CatalogOptions {
        o.lights = lights.iter().map(|l| (*l).to_owned()).collect();
        o
    }

    /// Where CI requires an adapter (lavapipe), the bakes must have drawn on it.
    fn check_path(outcome: &CatalogOutcome) {
        if lacelab_render::require_adapter() {
            for b in &outcome.bakes {
                assert_eq!(b.outcome.fallback, None, "{}", b.light.arg);
            }
        }
    }

    #[test]
    fn every_card_shows_every_light_and_a_second_run_bakes_nothing() {
        let dir = tempfile::tempdir().expect("test");
        let out = dir.path().join("out");
        let lights = ["window-noon", "overcast"];
        let o = with_lights(options(&out, two_fabrics(dir.path())), &lights);
        let first = build(&o, &mut |_| {}).expect("test");
        check_path(&first);
        assert!(first.pages.is_some());
        assert_eq!(first.bakes.len(), 2);
        for (b, light) in first.bakes.iter().zip(lights) {
            assert_eq!(b.light.folder, light);
            assert_eq!(b.stimuli_dir, out.join("stimuli").join(light));
            assert_eq!(b.outcome.baked, ["middle", "stiff-heavy"], "{light}");
            assert!(b.stimuli_dir.join("manifest.json").is_file(), "{light}");
        }
        let index = std::fs::read_to_string(out.join("index.html")).expect("test");
        for id in ["middle", "stiff-heavy"] {
            let card = &index[index.find(&format!("<h2>{id}: ")).expect("card")..];
            let card = &card[..card[4..].find("<h2>").map_or(card.len(), |i| i + 4)];
            assert!(
                card.contains(
                    "<p>Its animations under 2 lights, side by side: its own KES values,"
                ),
                "{card}"
            );
            for light in lights {
                let preview = out.join(format!("stimuli/{light}/{id}/preview.png"));
                assert!(preview.is_file(), "{}", preview.display());
                assert!(
                    card.contains(&format!(
                        "<img src=\"stimuli/{light}/{id}/preview.png\" alt=\"Light: {light}\">"
                    )),
                    "{id} under {light}: {card}"
                );
            }
        }
        // The light changes the pictures.
        let preview = |light: &str| {
            std::fs::read(out.join(format!("stimuli/{light}/middle/preview.png"))).expect("test")
        };
        assert_ne!(preview("window-noon"), preview("overcast"));

        let second = build(&o, &mut |_| {}).expect("test");
        for b in &second.bakes {
            assert!(
                b.outcome.baked.is_empty(),
                "{}: {:?}",
                b.light.arg,
                b.outcome
            );
            assert_eq!(b.outcome.reused.len(), 2, "{}", b.light.arg);
        }
        assert_eq!(
            std::fs::read_to_string(out.join("index.html")).expect("test"),
            index,
            "the same inputs write the same page"
        );
    }

    #[test]
    fn a_shared_cache_gives_a_light_baked_before_to_a_new_catalogue_beside_an_odd_sky_path() {
        let dir = tempfile::tempdir().expect("test");
        let cache = dir.path().join("cache");
        let fabrics = two_fabrics(dir.path());
        let mut a = with_lights(
            options(&dir.path().join("a"), fabrics.clone()),
            &["evening"],
        );
        a.cache = Some(cache.clone());
        build(&a, &mut |_| {}).expect("test");
        // A sky image whose path has spaces, quotes and URL characters.
        let skies = dir.path().join("my skies");
        std::fs::create_dir(&skies).expect("test");
        let sky = skies.join("dusk #2 (it's \"blue\") & more.png");
        let texels: Vec<u8> = (0..16 * 8)
            .flat_map(|i| [40, 60 + (i % 16) as u8 * 8, 200, 255])
            .collect();
        lacelab_render::write_png(&sky, 16, 8, &texels).expect("test");
        let sky = sky.display().to_string();
        let mut b = with_lights(
            options(&dir.path().join("b"), fabrics),
            &["evening", sky.as_str()],
        );
        b.cache = Some(cache);
        let outcome = build(&b, &mut |_| {}).expect("test");
        check_path(&outcome);
        let (evening, image) = (&outcome.bakes[0].outcome, &outcome.bakes[1]);
        assert!(
            evening.baked.is_empty() && evening.from_cache.len() == 2,
            "{evening:?}"
        );
        assert_eq!(image.outcome.baked.len(), 2, "{:?}", image.outcome);
        let folder = &image.light.folder;
        assert!(folder.starts_with("sky-dusk-2-it-s-blue-more-"), "{folder}");
        let index = std::fs::read_to_string(dir.path().join("b/index.html")).expect("test");
        for id in ["middle", "stiff-heavy"] {
            assert!(
                index.contains(&format!(
                    "<img src=\"stimuli/{folder}/{id}/preview.png\" alt=\"Light: sky image dusk #2 (it&#39;s &quot;blue&quot;) &amp; more.png\">"
                )),
                "{index}"
            );
        }
        // The page names the image by its file name, not by where it lies.
        assert!(!index.contains("my skies"), "{index}");
    }

    #[test]
    fn shards_split_every_fabric_under_every_light_and_only_a_complete_run_writes_pages() {
        let dir = tempfile::tempdir().expect("test");
        let out = dir.path().join("out");
        let lights = ["window-noon", "evening"];
        let o = with_lights(options(&out, two_fabrics(dir.path())), &lights);
        let mut owners = BTreeSet::new();
        let mut incomplete = 0;
        for k in 1..=2 {
            let shard = Shard::parse(&format!("{k}/2")).expect("test");
            let had_pages = out.join("index.html").exists();
            let run = build(
                &CatalogOptions {
                    shard: Some(shard),
                    ..o.clone()
                },
                &mut |_| {},
            )
            .expect("test");
            check_path(&run);
            let others: usize = run.bakes.iter().map(|b| b.outcome.other_shards.len()).sum();
            for b in &run.bakes {
                for id in &b.outcome.baked {
                    assert!(
                        owners.insert((b.light.folder.clone(), id.clone())),
                        "{id} under {} baked by two shards",
                        b.light.arg
                    );
                }
            }
            // A shard writes pages only when it owned every animation.
            assert_eq!(run.pages.is_some(), others == 0, "shard {k}/2");
            if others > 0 {
                incomplete += 1;
                assert_eq!(
                    out.join("index.html").exists(),
                    had_pages,
                    "shard {k}/2 wrote pages"
                );
            }
        }
        assert!(incomplete >= 1, "one of two shards lacks something");
        assert_eq!(
            owners.len(),
            4,
            "every (light, fabric) by one shard: {owners:?}"
        );
        let last = build(&o, &mut |_| {}).expect("test");
        assert!(last.bakes.iter().all(|b| b.outcome.baked.is_empty()));
        assert!(last.pages.is_some() && out.join("index.html").is_file());
    }

    #[test]
    fn a_bad_light_is_refused_before_anything_is_written_or_baked() {
        let dir = tempfile::tempdir().expect("test");
        let out = dir.path().join("out");
        let fabrics = two_fabrics(dir.path());
        for (lights, says) in [
            (&["overcast", "noon"][..], "--light \"noon\""),
            (&["overcast", "no such sky.hdr"][..], "no such sky.hdr"),
            (&["overcast", "evening", "overcast"][..], "same light"),
        ] {
            let e = build(
                &with_lights(options(&out, fabrics.clone()), lights),
                &mut |_| {},
            )
            .expect_err("test");
            assert!(format!("{e:#}").contains(says), "{lights:?}: {e:#}");
            assert!(!out.exists(), "{lights:?}");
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

//! The curtain catalogue: static pages with one card per fabric — its animation under each light
//! of the catalogue (side by side, each captioned with its light), optics, KES values (given, and
//! predicted from its optics where a model is given, marked so), and its predicted impressions —
//! sorted by name (`index.html`) and by each impression (`by-<word pair>.html`, most of the word
//! pair's first pole first). Sorting is done by writing one page per order, so the pages need no
//! script.

use std::path::{Path, PathBuf};

use crate::demo_page::PageError;
use crate::html::{Cell, Figure, Page};
use crate::write_atomic;

/// A value with its unit and, for a prediction, its uncertainty.
#[derive(Debug, Clone, PartialEq)]
pub struct Quantity {
    pub name: String,
    pub value: f64,
    pub unit: String,
    /// Residual SD of the model that predicted it (`None` for a given value).
    pub sd: Option<f64>,
}

impl Quantity {
    /// A given (measured, not predicted) value: no uncertainty.
    pub fn given(name: &str, value: f64, unit: &str) -> Self {
        Self {
            name: name.into(),
            value,
            unit: unit.into(),
            sd: None,
        }
    }
}

/// One animation of a card: the fabric under one light.
#[derive(Debug, Clone, PartialEq)]
pub struct Animation {
    /// The light, as its caption names it (`Light: <light>`).
    pub light: String,
    /// Relative path of its animated preview.
    pub preview: String,
}

/// One fabric of the catalogue.
#[derive(Debug, Clone, PartialEq)]
pub struct CatalogEntry {
    /// Id (the fabric file's stem).
    pub id: String,
    pub name: String,
    pub provenance: String,
    /// What its animations show besides the light (mechanics used, loop, size), above them.
    pub animation: String,
    /// Its animations, one per light, in the order the lights were given: side by side, each
    /// captioned with its light.
    pub animations: Vec<Animation>,
    /// BTDF and BRDF parameters, by name.
    pub optics: Vec<(String, f64)>,
    /// The optical summary (features the model reads).
    pub features: Vec<(String, f64)>,
    /// KES values from the fabric file.
    pub kes_given: Vec<Quantity>,
    /// KES values predicted from the optics by the optic→motion model.
    pub kes_predicted: Vec<Quantity>,
    /// Predicted impressions (scale values) per word pair.
    pub impressions: Vec<Quantity>,
    /// The model's warnings (inputs outside its fitted range).
    pub warnings: Vec<String>,
}

/// The page file of a sort order: `index.html` by name, `by-<stem>.html` by an impression.
pub fn page_name(impression: Option<&str>) -> String {
    match impression {
        None => "index.html".into(),
        Some(w) => format!("by-{}.html", lacelab_analysis::plot_file_stem(w)),
    }
}

fn impression_of(entry: &CatalogEntry, word_pair: &str) -> Option<f64> {
    entry
        .impressions
        .iter()
        .find(|q| q.name == word_pair)
        .map(|q| q.value)
}

fn quantity_rows(qs: &[Quantity], decimals: usize) -> Vec<Vec<Cell>> {
    qs.iter()
        .map(|q| {
            vec![
                Cell::from(format!("{} ({})", q.name, q.unit)),
                Cell::Number(Some(q.value), decimals),
                Cell::Number(q.sd, decimals),
            ]
        })
        .collect()
}

fn page(
    title: &str,
    notes: &[String],
    entries: &[&CatalogEntry],
    word_pairs: &[String],
    sorted_by: Option<&str>,
) -> Result<Page, PageError> {
    let mut page = Page::new(title);
    page.list(notes);
    let lead = match sorted_by {
        None => "Sorted by name. Sort by:".to_owned(),
        Some(w) => format!("Sorted by the predicted {w} scale value, highest first. Sort by:"),
    };
    let mut links = vec![(page_name(None), "name".to_owned())];
    links.extend(word_pairs.iter().map(|w| (page_name(Some(w)), w.clone())));
    page.links(&lead, &links)?;
    let mut header = vec!["fabric"];
    header.extend(word_pairs.iter().map(String::as_str));
    let rows: Vec<Vec<Cell>> = entries
        .iter()
        .map(|e| {
            let mut row = vec![Cell::from(e.id.as_str())];
            row.extend(
                word_pairs
                    .iter()
                    .map(|w| Cell::Number(impression_of(e, w), 3)),
            );
            row
        })
        .collect();
    if !word_pairs.is_empty() {
        page.heading("Predicted impressions");
        page.table(&header, &rows);
    }
    for e in entries {
        page.heading(&format!("{}: {}", e.id, e.name));
        page.paragraph(&e.provenance);
        page.paragraph(&e.animation);
        let figures: Vec<Figure> = e
            .animations
            .iter()
            .map(|a| Figure {
                src: a.preview.clone(),
                caption: format!("Light: {}", a.light),
            })
            .collect();
        page.gallery(&figures)?;
        page.subheading("Optics");
        let optics: Vec<Vec<Cell>> = e
            .optics
            .iter()
            .chain(&e.features)
            .map(|(k, v)| vec![Cell::from(k.as_str()), Cell::Number(Some(*v), 4)])
            .collect();
        page.table(&["parameter or feature", "value"], &optics);
        page.subheading("Mechanics (KES)");
        page.table(&["given", "value", "±"], &quantity_rows(&e.kes_given, 4));
        if !e.kes_predicted.is_empty() {
            page.table(
                &["predicted from the optics", "value", "± residual SD"],
                &quantity_rows(&e.kes_predicted, 4),
            );
        }
        if !e.warnings.is_empty() {
            page.list(&e.warnings);
        }
        if !e.impressions.is_empty() {
            page.subheading("Predicted impressions (from its given mechanics and optics)");
            page.table(
                &["word pair", "scale value", "± residual SD"],
                &quantity_rows(&e.impressions, 3),
            );
        }
    }
    Ok(page)
}

/// Writes `index.html` and one `by-<word pair>.html` per impression into `dir` (atomically,
/// after checking that every file they refer to exists); returns the pages written.
pub fn write_catalog(
    dir: &Path,
    title: &str,
    notes: &[String],
    entries: &[CatalogEntry],
) -> Result<Vec<PathBuf>, PageError> {
    let mut word_pairs: Vec<String> = Vec::new();
    for e in entries {
        for q in &e.impressions {
            if !word_pairs.contains(&q.name) {
                word_pairs.push(q.name.clone());
            }
        }
    }
    let mut orders: Vec<Option<&str>> = vec![None];
    orders.extend(word_pairs.iter().map(|w| Some(w.as_str())));
    let mut pages = Vec::new();
    for order in orders {
        let mut sorted: Vec<&CatalogEntry> = entries.iter().collect();
        match order {
            None => sorted.sort_by(|a, b| a.id.cmp(&b.id)),
            Some(w) => sorted.sort_by(|a, b| {
                let (x, y) = (impression_of(a, w), impression_of(b, w));
                // Highest first; a fabric without the value last.
                y.unwrap_or(f64::NEG_INFINITY)
                    .total_cmp(&x.unwrap_or(f64::NEG_INFINITY))
                    .then_with(|| a.id.cmp(&b.id))
            }),
        }
        let page = page(title, notes, &sorted, &word_pairs, order)?;
        if let Some(missing) = page
            .references()
            .iter()
            .filter(|r| !r.ends_with(".html"))
            .find(|r| !dir.join(r).is_file())
        {
            return Err(PageError::Missing {
                path: dir.join(missing),
            });
        }
        let path = dir.join(page_name(order));
        write_atomic(&path, page.finish().as_bytes())?;
        pages.push(path);
    }
    Ok(pages)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(id: &str, heavy: f64) -> CatalogEntry {
        CatalogEntry {
            id: id.into(),
            name: format!("{id} fabric"),
            provenance: "test".into(),
            animation: "its own KES values".into(),
            animations: ["window-noon", "overcast"]
                .map(|light| Animation {
                    light: light.into(),
                    preview: format!("stimuli/{light}/{id}/preview.png"),
                })
                .into(),
            optics: vec![("k_d".into(), 0.4)],
            features: vec![("specular_reflectance".into(), 0.05)],
            kes_given: vec![Quantity {
                name: "bend".into(),
                value: 0.02,
                unit: "gf·cm²/cm".into(),
                sd: None,
            }],
            kes_predicted: Vec::new(),
            impressions: vec![Quantity {
                name: "heavy_light".into(),
                value: heavy,
                unit: "scale value".into(),
                sd: Some(0.1),
            }],
            warnings: Vec::new(),
        }
    }

    #[test]
    fn one_page_per_order_sorted_highest_first_and_every_file_checked() {
        let dir = tempfile::tempdir().expect("tempdir");
        let entries = [entry("a", -0.5), entry("b", 0.9), entry("c", 0.1)];
        let e = write_catalog(dir.path(), "t", &[], &entries).expect_err("no previews yet");
        assert!(e.to_string().contains("preview.png"), "{e}");
        for id in ["a", "b", "c"] {
            for light in ["window-noon", "overcast"] {
                let folder = dir.path().join("stimuli").join(light).join(id);
                std::fs::create_dir_all(&folder).expect("mkdir");
                std::fs::write(folder.join("preview.png"), b"png").expect("write");
            }
        }
        let pages = write_catalog(dir.path(), "t", &[], &entries).expect("pages");
        assert_eq!(pages.len(), 2);
        let by_heavy =
            std::fs::read_to_string(dir.path().join("by-heavy_light.html")).expect("page");
        let pos = |id: &str| {
            by_heavy
                .find(&format!("<h2>{id}: {id} fabric</h2>"))
                .expect("card")
        };
        assert!(pos("b") < pos("c") && pos("c") < pos("a"), "{by_heavy}");
        let index = std::fs::read_to_string(dir.path().join("index.html")).expect("page");
        assert!(index.contains("href=\"by-heavy_light.html\""));
        // Each card shows every light, side by side, each captioned with its light.
        for id in ["a", "b", "c"] {
            for light in ["window-noon", "overcast"] {
                assert!(
                    index.contains(&format!(
                        "<img src=\"stimuli/{light}/{id}/preview.png\" alt=\"Light: {light}\"><figcaption>Light: {light}</figcaption>"
                    )),
                    "{index}"
                );
            }
        }
    }
}

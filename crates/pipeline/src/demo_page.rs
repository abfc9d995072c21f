//! The demo's `index.html`: one page that shows what a run produced, built from the files in
//! the run's folder.
//!
//! Layout it reads (paths relative to the run's folder; [`DemoLayout`] names them):
//!
//! - `stimuli/manifest.json` and `stimuli/<id>/preview.png`: the baked stimuli (animated PNG);
//! - the optics fit JSON and its plot (`optics/<fabric>.fit.json`, `.fit.png`);
//! - `analysis/analysis.json` and `analysis/scale_<word pair>.png`, `regression_<word pair>.png`;
//! - `model/model.json`, `model/regression_<output>.png` and the prediction JSON of the held-out
//!   fabric, with its own baked stimuli (measured vs predicted mechanics).
//!
//! Every file the page refers to must exist: [`write_demo_index`] checks them before writing
//! and names the first one missing.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::html::{Cell, Figure, NotLocal, Page};
use crate::{WriteError, write_atomic};

/// Where the demo wrote each result, relative to its output folder.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoLayout {
    /// Baked stimuli of the experiment (a folder with `manifest.json`).
    pub stimuli: String,
    /// The fit JSON of the measured fabric.
    pub fit_json: String,
    /// The fit's plot.
    pub fit_plot: String,
    /// Analysis folder (`analysis.json` and its plots).
    pub analysis: String,
    /// Model folder (`model.json` and its plots).
    pub model: String,
    /// Prediction JSON of the held-out fabric (`lacelab model predict --json`).
    pub prediction: String,
    /// Baked stimuli of the held-out fabric (measured vs predicted mechanics).
    pub held_out_stimuli: String,
}

/// What the page says that is not in the files.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoFacts {
    /// The experiment's id and title.
    pub experiment: String,
    /// Lines on how the run was made (settings, time per stage).
    pub run: Vec<String>,
    /// The held-out fabric's name and why it is a fair test.
    pub held_out: String,
    /// The held-out fabric's known (KES) values per motion output name, in the output's unit.
    pub held_out_known: Vec<(String, f64)>,
}

/// What can go wrong while writing the page.
#[derive(Debug, thiserror::Error)]
pub enum PageError {
    #[error("{}: {reason}", path.display())]
    Read { path: PathBuf, reason: String },
    #[error("the page refers to {}, which the run did not write", path.display())]
    Missing { path: PathBuf },
    #[error(transparent)]
    NotLocal(#[from] NotLocal),
    #[error(transparent)]
    Write(#[from] WriteError),
}

fn read_json(dir: &Path, rel: &str) -> Result<Value, PageError> {
    let path = dir.join(rel);
    let text = std::fs::read_to_string(&path).map_err(|e| PageError::Read {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| PageError::Read {
        path,
        reason: e.to_string(),
    })
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => "—".into(),
        other => other.to_string(),
    }
}

/// The stimuli of a baked set as a gallery of their animated previews.
fn stimuli_gallery(page: &mut Page, dir: &Path, rel: &str) -> Result<(), PageError> {
    let manifest = read_json(dir, &format!("{rel}/manifest.json"))?;
    let empty = Vec::new();
    let stimuli = manifest["stimuli"].as_array().unwrap_or(&empty);
    let figures: Vec<Figure> = stimuli
        .iter()
        .map(|s| {
            let mechanics = match (num(&s["bend_kes"]), num(&s["shear_kes"])) {
                (Some(b), Some(g)) => format!("B = {b:.4} gf·cm²/cm, G = {g:.3} gf/(cm·deg)"),
                _ => "its fabric's own KES values".into(),
            };
            Figure {
                src: format!("{rel}/{}/preview.png", text(&s["id"])),
                caption: format!(
                    "{}: {}, {mechanics}; {} frames at {:.0} Hz, {}×{}, {} path ({})",
                    text(&s["id"]),
                    text(&s["fabric"]),
                    text(&s["frames"]),
                    num(&s["frame_rate_hz"]).unwrap_or(f64::NAN),
                    text(&s["width"]),
                    text(&s["height"]),
                    text(&s["path"]),
                    text(&s["adapter"]),
                ),
            }
        })
        .collect();
    page.gallery(&figures)?;
    Ok(())
}

fn optics_section(page: &mut Page, dir: &Path, layout: &DemoLayout) -> Result<(), PageError> {
    let fit = read_json(dir, &layout.fit_json)?;
    page.heading("Optics: the measured fabric's BTDF fit");
    let f = &fit["fit"];
    page.paragraph(&format!(
        "{} model fitted to {} of {} samples ({} points): relative RMSE {:.4} on the fitted points, {:.4} on all samples; converged: {}.",
        text(&f["fit_model"]),
        text(&f["n_points"]),
        text(&f["n_samples_in_file"]),
        text(&f["points"]),
        num(&f["rmse_rel"]).unwrap_or(f64::NAN),
        num(&f["rmse_rel_all_samples"]).unwrap_or(f64::NAN),
        text(&f["converged"]),
    ));
    if let Some(params) = fit["btdf"].as_object() {
        let rows: Vec<Vec<Cell>> = params
            .iter()
            .filter_map(|(k, v)| {
                v.as_f64()
                    .map(|v| vec![Cell::from(k.as_str()), Cell::Number(Some(v), 4)])
            })
            .collect();
        page.table(&["parameter", "fitted"], &rows);
    }
    page.figure(&layout.fit_plot, "Measured vs fitted BTDF (Fig. 3 style)")?;
    page.link(
        &layout.fit_json,
        "the fit JSON (parameters, uncertainty, correlation)",
    )?;
    Ok(())
}

/// The ordinal scalings of one word pair (`scalings` in the analysis JSON, when the run fitted
/// them) beside Scheffé's values: one row per stimulus, highest Scheffé value first, each
/// ordinal value with its standard error, and the rank agreement of the two orders.
fn ordinal_beside_scheffe(page: &mut Page, analysis: &Value, scale: &Value) {
    let word_pair = &scale["word_pair"];
    let empty = Vec::new();
    let fits: Vec<&Value> = analysis["scalings"]
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .filter(|f| &f["word_pair"] == word_pair)
        .collect();
    if fits.is_empty() {
        return;
    }
    let Some(values) = scale["scale_values"].as_object() else {
        return;
    };
    let mut stimuli: Vec<(&String, Option<f64>)> =
        values.iter().map(|(id, v)| (id, num(v))).collect();
    stimuli.sort_by(|a, b| {
        b.1.unwrap_or(f64::NEG_INFINITY)
            .total_cmp(&a.1.unwrap_or(f64::NEG_INFINITY))
    });
    let mut header = vec!["stimulus".to_owned(), "Scheffé".to_owned()];
    for f in &fits {
        header.push(format!("{} ({})", text(&f["scaling"]), text(&f["link"])));
        header.push("se".into());
    }
    let rows: Vec<Vec<Cell>> = stimuli
        .iter()
        .map(|(id, v)| {
            let mut row = vec![Cell::from(id.as_str()), Cell::Number(*v, 3)];
            for f in &fits {
                let stimulus = f["stimuli"]
                    .as_array()
                    .unwrap_or(&empty)
                    .iter()
                    .find(|s| s["stimulus"].as_str() == Some(id.as_str()));
                row.push(Cell::Number(stimulus.and_then(|s| num(&s["value"])), 3));
                row.push(Cell::Number(stimulus.and_then(|s| num(&s["se"])), 3));
            }
            row
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    page.table(&header, &rows);
    let agreement: Vec<String> = analysis["scaling_comparisons"]
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .filter(|c| &c["word_pair"] == word_pair && c["a"] == "scheffe")
        .map(|c| {
            let tau = num(&c["kendall_tau"]).map_or("undefined".to_owned(), |t| format!("{t:.3}"));
            let n = c["disagreements"].as_array().map_or(0, Vec::len);
            format!(
                "Kendall τ between Scheffé's order and {}'s: {tau}; pairs ordered oppositely \
                 beyond both uncertainties: {n}",
                text(&c["b"])
            )
        })
        .collect();
    page.paragraph(
        "Ordinal scale values (cumulative link model of the ratings, latent units, centred to \
         sum to zero) beside Scheffé's (rating units): the orders should agree; the spacing need \
         not, since the ordinal model estimates the category boundaries instead of taking the \
         ratings as equally spaced numbers.",
    );
    if !agreement.is_empty() {
        page.list(&agreement);
    }
}

fn analysis_section(page: &mut Page, dir: &Path, rel: &str) -> Result<(), PageError> {
    let analysis = read_json(dir, &format!("{rel}/analysis.json"))?;
    page.heading("Scale values, yardsticks and ANOVA");
    page.paragraph(&format!(
        "Scheffé's method ({}) on {}.",
        text(&analysis["method"]),
        text(&analysis["source"])
            .rsplit('/')
            .next()
            .unwrap_or_default()
    ));
    page.link(
        &format!("{rel}/report.md"),
        "the analysis report (Markdown)",
    )?;
    let empty = Vec::new();
    for w in analysis["scales"].as_array().unwrap_or(&empty) {
        let name = text(&w["word_pair"]);
        page.subheading(&name);
        page.figure(
            &format!(
                "{rel}/scale_{}.png",
                lacelab_analysis::plot_file_stem(&name)
            ),
            &format!(
                "{name}: scale values with the yardsticks Y(0.05) = {:.3}, Y(0.01) = {:.3}",
                num(&w["yardstick"]["0.05"]).unwrap_or(f64::NAN),
                num(&w["yardstick"]["0.01"]).unwrap_or(f64::NAN)
            ),
        )?;
        let rows: Vec<Vec<Cell>> = w["anova"]
            .as_array()
            .unwrap_or(&empty)
            .iter()
            .map(|r| {
                vec![
                    Cell::from(text(&r["term"])),
                    Cell::Number(num(&r["ss"]), 3),
                    Cell::from(text(&r["df"])),
                    Cell::Number(num(&r["ms"]), 3),
                    Cell::Number(num(&r["f"]), 2),
                    Cell::Number(num(&r["p"]), 4),
                ]
            })
            .collect();
        page.table(&["term", "SS", "df", "MS", "F", "p"], &rows);
        ordinal_beside_scheffe(page, &analysis, w);
    }
    let regressions = analysis["regressions"].as_array().unwrap_or(&empty);
    if !regressions.is_empty() {
        page.heading("Impressions regressed on bend, shear and optics");
        let mut rows = Vec::new();
        let mut figures = Vec::new();
        for r in regressions {
            let response = text(&r["response"]);
            let terms: Vec<String> = r["coefficients"]
                .as_array()
                .unwrap_or(&empty)
                .iter()
                .map(|c| {
                    format!(
                        "{} {:+.3}",
                        text(&c["name"]),
                        num(&c["estimate"]).unwrap_or(f64::NAN)
                    )
                })
                .collect();
            rows.push(vec![
                Cell::from(response.clone()),
                Cell::from(terms.join(", ")),
                Cell::Number(num(&r["r_squared"]), 3),
                Cell::Number(num(&r["adj_r_squared"]), 3),
            ]);
            figures.push(Figure {
                src: format!(
                    "{rel}/regression_{}.png",
                    lacelab_analysis::plot_file_stem(&response)
                ),
                caption: format!("{response}: observed vs predicted scale values"),
            });
        }
        page.table(&["word pair", "model", "R²", "adj. R²"], &rows);
        page.gallery(&figures)?;
    }
    Ok(())
}

fn model_section(
    page: &mut Page,
    dir: &Path,
    layout: &DemoLayout,
    facts: &DemoFacts,
) -> Result<(), PageError> {
    let rel = &layout.model;
    let model = read_json(dir, &format!("{rel}/model.json"))?;
    page.heading("The optic→motion model");
    page.paragraph(&format!(
        "Fitted on {}. Each fabric's leave-one-out error is the error of predicting it from a fit without it.",
        text(&model["fitted_on"]).rsplit('/').next().unwrap_or_default()
    ));
    let empty = Vec::new();
    let outputs = model["outputs"].as_array().unwrap_or(&empty);
    let mut rows = Vec::new();
    let mut figures = Vec::new();
    for o in outputs {
        let name = text(&o["name"]);
        let coefficients: Vec<String> = o["coefficients"]
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(k, v)| {
                        let c = v.as_f64().unwrap_or(f64::NAN);
                        let sign = if c < 0.0 { '−' } else { '+' };
                        format!("{sign} {:.4}·{k}", c.abs())
                    })
                    .collect()
            })
            .unwrap_or_default();
        let ranges: Vec<String> = o["inputs"]
            .as_array()
            .unwrap_or(&empty)
            .iter()
            .map(|r| {
                format!(
                    "{} ∈ [{:.4}, {:.4}]",
                    text(&r["name"]),
                    num(&r["min"]).unwrap_or(f64::NAN),
                    num(&r["max"]).unwrap_or(f64::NAN)
                )
            })
            .collect();
        rows.push(vec![
            Cell::from(format!("{name} ({})", text(&o["unit"]))),
            Cell::from(format!(
                "{:.4} {}",
                num(&o["intercept"]).unwrap_or(f64::NAN),
                coefficients.join(" ")
            )),
            Cell::Number(num(&o["r_squared"]), 3),
            Cell::Number(num(&o["residual_sd"]), 4),
            Cell::Number(num(&o["loo_rmse"]), 4),
            Cell::from(text(&o["n"])),
            Cell::from(ranges.join("; ")),
        ]);
        let plot = format!(
            "{rel}/regression_{}.png",
            lacelab_analysis::plot_file_stem(&name)
        );
        if dir.join(&plot).is_file() {
            figures.push(Figure {
                src: plot,
                caption: format!("{name}: catalogue value vs fitted"),
            });
        }
    }
    page.table(
        &[
            "output",
            "model",
            "R²",
            "residual SD",
            "LOO RMSE",
            "fabrics",
            "fitted range",
        ],
        &rows,
    );
    page.gallery(&figures)?;
    page.link(&format!("{rel}/model.json"), "the exported model JSON")?;

    let prediction = read_json(dir, &layout.prediction)?;
    page.heading("Prediction for a fabric held out of the fit");
    page.paragraph(&facts.held_out);
    let mut rows = Vec::new();
    for p in prediction["outputs"].as_array().unwrap_or(&empty) {
        let name = text(&p["name"]);
        let known = facts
            .held_out_known
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v);
        let value = num(&p["value"]);
        let error = match (value, known) {
            (Some(v), Some(k)) => Some(v - k),
            _ => None,
        };
        rows.push(vec![
            Cell::from(format!("{name} ({})", text(&p["unit"]))),
            Cell::Number(value, 4),
            Cell::Number(num(&p["residual_sd"]), 4),
            Cell::Number(known, 4),
            Cell::Number(error, 4),
        ]);
    }
    page.table(
        &[
            "output",
            "predicted",
            "± residual SD",
            "known (KES)",
            "error",
        ],
        &rows,
    );
    let warnings: Vec<String> = prediction["warnings"]
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .map(text)
        .collect();
    if warnings.is_empty() {
        page.paragraph("Every optical input lies inside the range the model was fitted on.");
    } else {
        page.list(&warnings);
    }
    let impressions: Vec<Vec<Cell>> = prediction["impressions"]
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .map(|m| {
            vec![
                Cell::from(text(&m["word_pair"])),
                Cell::Number(num(&m["value"]), 3),
                Cell::Number(num(&m["residual_sd"]), 3),
            ]
        })
        .collect();
    if !impressions.is_empty() {
        page.subheading("Predicted impressions");
        page.table(&["word pair", "scale value", "± residual SD"], &impressions);
    }
    page.subheading("Its animation: measured mechanics vs predicted from its optics");
    stimuli_gallery(page, dir, &layout.held_out_stimuli)?;
    page.link(&layout.prediction, "the prediction JSON")?;
    Ok(())
}

/// Builds the page from the run in `dir` (see the module doc) without writing it.
pub fn demo_page(dir: &Path, layout: &DemoLayout, facts: &DemoFacts) -> Result<Page, PageError> {
    let mut page = Page::new(&format!("lacelab demo: {}", facts.experiment));
    page.list(&facts.run);
    page.heading("The stimuli, as participants see them");
    page.paragraph(
        "Each animation loops; in a session two are shown side by side, the first on the left.",
    );
    stimuli_gallery(&mut page, dir, &layout.stimuli)?;
    optics_section(&mut page, dir, layout)?;
    analysis_section(&mut page, dir, &layout.analysis)?;
    model_section(&mut page, dir, layout, facts)?;
    Ok(page)
}

/// Writes `dir/index.html` (atomically) after checking that every file it refers to exists;
/// returns its path.
pub fn write_demo_index(
    dir: &Path,
    layout: &DemoLayout,
    facts: &DemoFacts,
) -> Result<PathBuf, PageError> {
    let page = demo_page(dir, layout, facts)?;
    if let Some(missing) = page.references().iter().find(|r| !dir.join(r).is_file()) {
        return Err(PageError::Missing {
            path: dir.join(missing),
        });
    }
    let path = dir.join("index.html");
    write_atomic(&path, page.finish().as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ordinal_values_stand_beside_scheffes_in_scheffes_order() {
        let analysis: Value = serde_json::from_str(
            r#"{"scales": [{"word_pair": "stiff", "scale_values": {"A": -0.5, "B": 0.7, "C": -0.2}}],
                "scalings": [{"word_pair": "stiff", "scaling": "ordinal", "link": "probit",
                  "stimuli": [{"stimulus": "A", "value": -0.61, "se": 0.08},
                              {"stimulus": "B", "value": 0.93, "se": 0.09},
                              {"stimulus": "C", "value": -0.32, "se": 0.07}]},
                  {"word_pair": "other", "scaling": "ordinal", "link": "probit", "stimuli": []}],
                "scaling_comparisons": [{"word_pair": "stiff", "a": "scheffe", "b": "ordinal",
                  "kendall_tau": 1.0, "disagreements": []}]}"#,
        )
        .expect("json");
        let mut page = Page::new("t");
        ordinal_beside_scheffe(&mut page, &analysis, &analysis["scales"][0]);
        let html = page.finish();
        assert!(html.contains("<th>ordinal (probit)</th>"), "{html}");
        let (b, c, a) = (
            html.find("0.930").expect("B"),
            html.find("-0.320").expect("C"),
            html.find("-0.610").expect("A"),
        );
        assert!(b < c && c < a, "rows in Scheffé's order: {html}");
        assert!(
            html.contains(
                "Kendall τ between Scheffé&#39;s order and ordinal&#39;s: 1.000; pairs ordered \
                 oppositely beyond both uncertainties: 0"
            ),
            "{html}"
        );

        // Without ordinal fits the page keeps Scheffé's table alone.
        let mut page = Page::new("t");
        let plain: Value = serde_json::from_str(r#"{"scales": []}"#).expect("json");
        ordinal_beside_scheffe(&mut page, &plain, &analysis["scales"][0]);
        assert!(!page.finish().contains("ordinal"));
    }
}

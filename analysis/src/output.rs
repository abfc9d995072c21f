//! Writers: analysis JSON, the Markdown report, and plots (PNG and SVG via plotters, text in the
//! bundled Ubuntu Light font registered once — no system fonts, so output does not depend on
//! the machine).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::analysis::Analysis;
use crate::error::AnalysisError;
use crate::regression::Regression;
use crate::scheffe::WordPairAnalysis;
use crate::selection::ModelChoice;

const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        // The bytes are a valid TTF shipped with epaint; failure would be a packaging bug.
        let ok = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        )
        .is_ok();
        debug_assert!(ok, "bundled font must parse");
    });
}

/// Writes the analysis JSON (docs/formats.md), pretty-printed.
pub fn write_analysis_json(analysis: &Analysis, path: &Path) -> Result<(), AnalysisError> {
    let text = serde_json::to_string_pretty(analysis).expect("an analysis always serialises");
    std::fs::write(path, text + "\n").map_err(|e| AnalysisError::io(path, e))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".to_owned(), |v| format!("{v:.digits$}"))
}

fn p_text(p: Option<f64>) -> String {
    match p {
        Some(p) if p < 0.001 => "< 0.001".to_owned(),
        Some(p) => format!("{p:.3}"),
        None => "–".to_owned(),
    }
}

/// The ordinal scalings of one word pair beside Scheffé's values, with their agreement.
fn write_scalings_markdown(s: &mut String, analysis: &Analysis, w: &crate::WordPairAnalysis) {
    let fits: Vec<&crate::ScalingFit> = analysis
        .scalings
        .iter()
        .filter(|f| f.word_pair == w.word_pair)
        .collect();
    if fits.is_empty() {
        return;
    }
    let mut header = String::from("\n| stimulus | Scheffé |");
    let mut rule = String::from("|---|---:|");
    for f in &fits {
        let _ = write!(header, " {} ({}) ± se |", f.scaling, f.link);
        rule.push_str("---:|");
    }
    let _ = writeln!(s, "{header}\n{rule}");
    for id in &w.stimuli {
        let mut row = format!(
            "| {id} | {} |",
            opt(w.scale_values.get(id).copied().flatten(), 4)
        );
        for f in &fits {
            let cell =
                f.stimuli
                    .iter()
                    .find(|r| &r.stimulus == id)
                    .map_or("null".to_owned(), |r| match r.value {
                        Some(v) => format!("{v:.4} ± {}", opt(r.se, 4)),
                        None => "null".to_owned(),
                    });
            let _ = write!(row, " {cell} |");
        }
        let _ = writeln!(s, "{row}");
    }
    let _ = writeln!(s);
    for f in &fits {
        let thresholds: Vec<String> = if f.participant_thresholds.is_empty() {
            f.thresholds
                .iter()
                .map(|t| format!("{}|{} {:.3}", t.below, t.above, t.value))
                .collect()
        } else {
            vec![format!(
                "per participant ({} participants, in the JSON)",
                f.participant_thresholds.len()
            )]
        };
        let effect = f
            .participants
            .as_ref()
            .map_or(String::new(), |p| format!(", {}", p.summary()));
        let _ = writeln!(
            s,
            "- {} ({}): thresholds {}; log-likelihood {:.3}, AIC {:.2}, BIC {:.2}{effect}; \
             values centred to sum to zero",
            f.scaling,
            f.link,
            thresholds.join(", "),
            f.log_likelihood,
            f.aic,
            f.bic
        );
        for note in &f.notes {
            let _ = writeln!(s, "  - Note: {note}");
        }
    }
    for c in analysis
        .scaling_comparisons
        .iter()
        .filter(|c| c.word_pair == w.word_pair)
    {
        let _ = writeln!(
            s,
            "- Kendall τ({}, {}) = {} over {} stimuli",
            c.a,
            c.b,
            opt(c.kendall_tau, 3),
            c.n_stimuli
        );
        for [high, low] in &c.disagreements {
            let _ = writeln!(
                s,
                "  - **Warning**: {} puts {high} above {low}, {} below, both beyond their uncertainty",
                c.a, c.b
            );
        }
    }
}

/// Renders the Markdown report (scale values, ANOVA, yardsticks, significant pairs, the ordinal
/// scalings beside Scheffé's, regressions, notes).
pub fn report_markdown(analysis: &Analysis) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Paired-comparison analysis\n");
    let _ = writeln!(s, "- Responses: `{}`", analysis.source);
    let _ = writeln!(
        s,
        "- Method: **{}** ({})",
        analysis.method,
        match analysis.method_source {
            crate::analysis::MethodSource::Given => "given",
            crate::analysis::MethodSource::Inferred => "inferred from the design",
        }
    );
    let h = analysis.scale.half_width;
    let _ = writeln!(
        s,
        "- Scale: −{h}..+{h}; a positive rating means the first-presented stimulus shows more of the positive pole"
    );
    for note in &analysis.notes {
        let _ = writeln!(s, "- Note: {note}");
    }
    for w in &analysis.scales {
        let _ = writeln!(s, "\n## {}\n", w.word_pair);
        let _ = writeln!(
            s,
            "{} participants, {} judgements; computed by {}.\n",
            w.n_participants,
            w.n_judgements,
            match w.path {
                crate::scheffe::SolvePath::ClosedForm =>
                    "the closed forms (complete balanced data)",
                crate::scheffe::SolvePath::LeastSquares =>
                    "least squares (incomplete or unbalanced data)",
            }
        );
        let mut values: Vec<(&String, &Option<f64>)> = w.scale_values.iter().collect();
        values.sort_by(|a, b| {
            b.1.unwrap_or(f64::NEG_INFINITY)
                .total_cmp(&a.1.unwrap_or(f64::NEG_INFINITY))
        });
        let _ = writeln!(s, "| stimulus | scale value |\n|---|---:|");
        for (name, v) in values {
            let _ = writeln!(s, "| {name} | {} |", opt(*v, 4));
        }
        let _ = writeln!(
            s,
            "\n| term | SS | df | MS | F | p |\n|---|---:|---:|---:|---:|---:|"
        );
        for r in &w.anova {
            let _ = writeln!(
                s,
                "| {} | {:.4} | {} | {} | {} | {} |",
                r.term,
                r.ss,
                r.df,
                opt(r.ms, 4),
                opt(r.f, 3),
                p_text(r.p)
            );
        }
        let _ = writeln!(
            s,
            "\nYardsticks: Y(0.05) = {}, Y(0.01) = {}.\n",
            opt(w.yardstick.at_05, 4),
            opt(w.yardstick.at_01, 4)
        );
        for (level, pairs) in [
            ("5 %", &w.significant_pairs.at_05),
            ("1 %", &w.significant_pairs.at_01),
        ] {
            let list: Vec<String> = pairs.iter().map(|[a, b]| format!("{a} > {b}")).collect();
            let _ = writeln!(
                s,
                "- Significant at {level}: {}",
                if list.is_empty() {
                    "none".to_owned()
                } else {
                    list.join(", ")
                }
            );
        }
        for note in &w.notes {
            let _ = writeln!(s, "- Note: {note}");
        }
        if let Some(b) = analysis
            .bootstrap
            .iter()
            .find(|b| b.word_pair == w.word_pair)
        {
            let _ = writeln!(
                s,
                "\nBootstrap ({} resamples of participants, seed {}), {:.0} % percentile intervals:\n\n| stimulus | low | high | SE |\n|---|---:|---:|---:|",
                b.n_resamples,
                b.seed,
                100.0 * b.level
            );
            for i in &b.intervals {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} |",
                    i.stimulus,
                    opt(i.low, 4),
                    opt(i.high, 4),
                    opt(i.se, 4)
                );
            }
        }
        write_scalings_markdown(&mut s, analysis, w);
        if !w.participants.is_empty() {
            let _ = writeln!(
                s,
                "\n| participant | r with group | circular triads | flagged |\n|---|---:|---:|---|"
            );
            for p in &w.participants {
                let _ = writeln!(
                    s,
                    "| {} | {} | {}/{} | {} |",
                    p.participant,
                    opt(p.correlation_with_group, 3),
                    p.circular_triads,
                    p.max_circular_triads,
                    if p.flagged { "**yes**" } else { "no" }
                );
            }
        }
    }
    if let Some(first) = analysis.model_choice.first() {
        model_choice_markdown(&mut s, analysis, first);
    }
    for r in &analysis.regressions {
        let _ = writeln!(
            s,
            "\n## Regression: {} on {}\n",
            r.response,
            r.coefficients
                .iter()
                .skip(1)
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(
            s,
            "n = {}, R² = {}, adjusted R² = {}, F = {} (p {}), residual SD = {}.\n",
            r.n,
            opt(r.r_squared, 3),
            opt(r.adj_r_squared, 3),
            opt(r.f, 3),
            p_text(r.f_p),
            opt(r.residual_sd, 4)
        );
        let _ = writeln!(
            s,
            "| term | estimate | SE | t | p | std. β | VIF |\n|---|---:|---:|---:|---:|---:|---:|"
        );
        for c in &r.coefficients {
            let _ = writeln!(
                s,
                "| {} | {:.5} | {} | {} | {} | {} | {} |",
                c.name,
                c.estimate,
                opt(c.se, 5),
                opt(c.t, 3),
                p_text(c.p),
                opt(c.standardized_beta, 3),
                opt(c.vif, 2)
            );
        }
    }
    s
}

fn set_text(names: &[String]) -> String {
    if names.is_empty() {
        "(intercept only)".to_owned()
    } else {
        names.join(", ")
    }
}

/// The model-choice section: what the design can estimate (once; it is the same design for
/// every word pair unless stimuli are missing), then per word pair the chosen model, its
/// runner-up and the five best subsets.
fn model_choice_markdown(s: &mut String, analysis: &Analysis, first: &ModelChoice) {
    let a = &first.aliasing;
    let _ = writeln!(
        s,
        "\n## Model choice (AICc over all subsets, leave-one-out beside it)\n"
    );
    let _ = writeln!(
        s,
        "Candidates: {}. Identifiable: {}. Subsets of up to {} predictors, n = {}.\n",
        set_text(&a.candidates),
        set_text(&a.identifiable),
        first.max_predictors,
        first.n
    );
    for alias in &a.aliased {
        let _ = writeln!(
            s,
            "- **aliased**: `{}` — its effect cannot be told apart from {}.",
            alias.relation(),
            if alias.combination.is_empty() {
                "the intercept (it is constant)".to_owned()
            } else {
                alias
                    .combination
                    .iter()
                    .map(|t| format!("`{}`", t.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
    }
    let vif: Vec<String> = a
        .vif
        .iter()
        .map(|v| format!("{} {:.2}", v.name, v.vif))
        .collect();
    let _ = writeln!(
        s,
        "- VIF of the identifiable predictors: {}.",
        vif.join(", ")
    );
    let _ = writeln!(
        s,
        "\n| word pair | chosen | R² | LOO RMSE | std. β | weight | runner-up (ΔAICc) | LOO best |\n|---|---|---:|---:|---|---:|---|---|"
    );
    for c in &analysis.model_choice {
        let chosen: Vec<String> = c
            .chosen_predictors()
            .iter()
            .map(|p| (*p).to_owned())
            .collect();
        let betas: Vec<String> = c.chosen.coefficients[1..]
            .iter()
            .map(|k| format!("{} {}", k.name, opt(k.standardized_beta, 2)))
            .collect();
        let runner = c.runner_up.as_ref().map_or("–".to_owned(), |r| {
            format!("{} ({})", set_text(&r.predictors), opt(r.delta_aicc, 2))
        });
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            c.response,
            set_text(&chosen),
            opt(c.chosen.r_squared, 3),
            opt(c.ranking[0].loo_rmse, 3),
            if betas.is_empty() {
                "–".to_owned()
            } else {
                betas.join("; ")
            },
            opt(c.ranking[0].akaike_weight, 2),
            runner,
            c.loo_best.as_deref().map_or("–".to_owned(), set_text)
        );
    }
    for c in &analysis.model_choice {
        let _ = writeln!(
            s,
            "\n### {}: best subsets\n\n| predictors | R² | AICc | ΔAICc | weight | LOO RMSE |\n|---|---:|---:|---:|---:|---:|",
            c.response
        );
        for m in c.ranking.iter().take(5) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} |",
                set_text(&m.predictors),
                opt(m.r_squared, 3),
                opt(m.aicc, 2),
                opt(m.delta_aicc, 2),
                opt(m.akaike_weight, 3),
                opt(m.loo_rmse, 4)
            );
        }
    }
}

/// Writes the Markdown report.
pub fn write_report_markdown(analysis: &Analysis, path: &Path) -> Result<(), AnalysisError> {
    std::fs::write(path, report_markdown(analysis)).map_err(|e| AnalysisError::io(path, e))
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> AnalysisError {
    AnalysisError::Plot {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

fn draw_scale<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    w: &WordPairAnalysis,
    method: &str,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let shown: Vec<(&String, f64)> = w
        .scale_values
        .iter()
        .filter_map(|(k, v)| v.map(|v| (k, v)))
        .collect();
    let lo = shown.iter().map(|(_, v)| *v).fold(0.0f64, f64::min);
    let hi = shown.iter().map(|(_, v)| *v).fold(0.0f64, f64::max);
    let y05 = w.yardstick.at_05.unwrap_or(0.0);
    let y01 = w.yardstick.at_01.unwrap_or(0.0);
    let span = (hi - lo).max(y01).max(0.1);
    let (x0, x1) = (
        lo - 0.12 * span,
        (hi + 0.12 * span).max(lo + y01 + 0.05 * span),
    );
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{} — scale values ({method})", w.word_pair),
            (FONT, 26),
        )
        .margin(20)
        .x_label_area_size(40)
        .build_cartesian_2d(x0..x1, -1.0f64..1.0f64)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .disable_y_axis()
        .x_desc("scale value (alpha)")
        .x_label_formatter(&|v| format!("{:.1}", if v.abs() < 1e-9 { 0.0 } else { *v }))
        .max_light_lines(1)
        .label_style((FONT, 16))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new(
            [(x0, 0.0), (x1, 0.0)],
            BLACK.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?;
    let mut sorted = shown.clone();
    sorted.sort_by(|a, b| a.1.total_cmp(&b.1));
    for (k, (name, v)) in sorted.iter().enumerate() {
        let label_y = if k % 2 == 0 { 0.22 } else { 0.5 };
        chart
            .draw_series([PathElement::new(
                [(*v, 0.0), (*v, label_y - 0.04)],
                BLUE.stroke_width(1),
            )])
            .map_err(|e| e.to_string())?;
        chart
            .draw_series([Circle::new((*v, 0.0), 6, BLUE.filled())])
            .map_err(|e| e.to_string())?;
        chart
            .draw_series([Text::new(
                (*name).clone(),
                (*v, label_y),
                (FONT, 18)
                    .into_font()
                    .color(&BLACK)
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Bottom,
                    )),
            )])
            .map_err(|e| e.to_string())?;
    }
    for (y, value, label, color) in [
        (-0.45, w.yardstick.at_05, "Y(0.05)", RED),
        (-0.75, w.yardstick.at_01, "Y(0.01)", MAGENTA),
    ] {
        match value {
            Some(len) => {
                chart
                    .draw_series(LineSeries::new(
                        [(lo, y), (lo + len, y)],
                        color.stroke_width(4),
                    ))
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series([Text::new(
                        format!("{label} = {len:.3}"),
                        (lo, y + 0.2),
                        (FONT, 16).into_font().color(&color),
                    )])
                    .map_err(|e| e.to_string())?;
            }
            None => {
                chart
                    .draw_series([Text::new(
                        format!("{label} undefined (see notes)"),
                        (lo, y + 0.2),
                        (FONT, 16).into_font().color(&color),
                    )])
                    .map_err(|e| e.to_string())?;
            }
        }
    }
    let _ = (y05, y01);
    root.present().map_err(|e| e.to_string())
}

fn draw_observed_predicted<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    r: &Regression,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let all = r.observed.iter().chain(&r.fitted);
    let lo = all.clone().copied().fold(f64::INFINITY, f64::min);
    let hi = all.copied().fold(f64::NEG_INFINITY, f64::max);
    let pad = 0.1 * (hi - lo).max(1e-6);
    let (a, b) = (lo - pad, hi + pad);
    let predictors: Vec<&str> = r
        .coefficients
        .iter()
        .skip(1)
        .map(|c| c.name.as_str())
        .collect();
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "{}: observed vs predicted (R² = {})",
                r.response,
                opt(r.r_squared, 3)
            ),
            (FONT, 24),
        )
        .margin(20)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(a..b, a..b)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(format!("predicted from {}", predictors.join(" + ")))
        .y_desc("observed")
        .max_light_lines(1)
        .label_style((FONT, 15))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new(
            [(a, a), (b, b)],
            BLACK.mix(0.5).stroke_width(1),
        ))
        .map_err(|e| e.to_string())?;
    for ((label, obs), fit) in r.labels.iter().zip(&r.observed).zip(&r.fitted) {
        let point = EmptyElement::at((*fit, *obs))
            + Circle::new((0, 0), 5, BLUE.filled())
            + Text::new(
                label.clone(),
                (8, -18),
                (FONT, 15).into_font().color(&BLACK),
            );
        chart.draw_series([point]).map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// The file-name stem of a word pair's or response's plots (`scale_<stem>.png`,
/// `regression_<stem>.png`): ASCII letters, digits, `-` and `_` kept, anything else `_`.
pub fn plot_file_stem(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Writes `scale_<word_pair>.png/.svg` per word pair and `regression_<response>.png/.svg` per
/// regression into `dir`; returns the files written.
pub fn write_plots(analysis: &Analysis, dir: &Path) -> Result<Vec<PathBuf>, AnalysisError> {
    register_font();
    let mut written = Vec::new();
    for w in &analysis.scales {
        let stem = format!("scale_{}", plot_file_stem(&w.word_pair));
        let png = dir.join(format!("{stem}.png"));
        {
            let root = BitMapBackend::new(&png, (900, 360)).into_drawing_area();
            draw_scale(&root, w, analysis.method.name()).map_err(|e| plot_error(&png, e))?;
        }
        let svg = dir.join(format!("{stem}.svg"));
        {
            let root = SVGBackend::new(&svg, (900, 360)).into_drawing_area();
            draw_scale(&root, w, analysis.method.name()).map_err(|e| plot_error(&svg, e))?;
        }
        written.extend([png, svg]);
    }
    for r in &analysis.regressions {
        written.extend(write_regression_plot(r, dir)?);
    }
    Ok(written)
}

/// Writes `regression_<response>.png/.svg` (observed vs predicted) into `dir`.
pub fn write_regression_plot(r: &Regression, dir: &Path) -> Result<Vec<PathBuf>, AnalysisError> {
    register_font();
    let stem = format!("regression_{}", plot_file_stem(&r.response));
    let png = dir.join(format!("{stem}.png"));
    {
        let root = BitMapBackend::new(&png, (640, 560)).into_drawing_area();
        draw_observed_predicted(&root, r).map_err(|e| plot_error(&png, e))?;
    }
    let svg = dir.join(format!("{stem}.svg"));
    {
        let root = SVGBackend::new(&svg, (640, 560)).into_drawing_area();
        draw_observed_predicted(&root, r).map_err(|e| plot_error(&svg, e))?;
    }
    Ok(vec![png, svg])
}

/// Writes `analysis.json`, `report.md` and the plots into `dir` (created if needed); returns
/// every file written.
pub fn write_outputs(analysis: &Analysis, dir: &Path) -> Result<Vec<PathBuf>, AnalysisError> {
    std::fs::create_dir_all(dir).map_err(|e| AnalysisError::io(dir, e))?;
    let json = dir.join("analysis.json");
    write_analysis_json(analysis, &json)?;
    let report = dir.join("report.md");
    write_report_markdown(analysis, &report)?;
    let mut files = vec![json, report];
    files.extend(write_plots(analysis, dir)?);
    Ok(files)
}

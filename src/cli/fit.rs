//! `lacelab fit DATA [--points N|all] [-o FABRIC.json]`: fit the woven BTDF (the paper's eq. (3),
//! optionally with its extensions) to a goniometric CSV or the transmission matrix of a Klems
//! BSDF XML file, write the parameters with uncertainties and fit statistics as JSON, and a
//! plot like the paper's Fig. 3 (measured vs fitted BTDF in the plane of incidence) next to it.
//!
//! FABRIC.json: `btdf` (WovenBtdfParams, the paper's seven fields), `model` (WovenModel: the
//! same plus the extensions that were fitted), `fit` (what was fitted and how well), `plot`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use lacelab_btdf::{
    BtdfFit, FitModel, FitOptions, GonioSample, KlemsDirection, read_gonio_csv, read_klems_xml,
    select_subset,
};
use serde_json::json;

#[path = "fit_plot.rs"]
mod fit_plot;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Goniometric CSV, or a Klems BSDF XML file (.xml / .xml.gz) whose transmission matrix is
    /// fitted at the patch centres.
    pub data: PathBuf,
    /// How many samples to fit: a number (the paper fits ~40, chosen to keep both the
    /// directional and the diffuse component) or `all`.
    #[arg(long, default_value = "40")]
    pub points: String,
    /// Output JSON (default: DATA's name with `.fit.json`). The plot goes next to it as `.png`.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Model: the paper's (`baseline`), an extension, or `auto` (fit all four, keep the one with
    /// the lowest BIC, i.e. an extension only if it measurably helps).
    #[arg(long, value_enum, default_value_t = ModelArg::Baseline)]
    pub model: ModelArg,
    /// τ held fixed (only k·e^{−τ}·ρ is identifiable; ignored by the secant-path models, which
    /// fit τ).
    #[arg(long, default_value_t = 0.0)]
    pub tau: f64,
    /// ρ held fixed (only k·ρ is identifiable).
    #[arg(long, default_value_t = 1.0)]
    pub rho: f64,
    /// Klems files: the band to fit (default: Visible if present, else the first).
    #[arg(long)]
    pub wavelength: Option<String>,
    /// Do not write the plot.
    #[arg(long)]
    pub no_plot: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelArg {
    Baseline,
    OccludedGap,
    SecantPath,
    OccludedSecant,
    Auto,
}

fn is_klems(path: &Path) -> anyhow::Result<bool> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    if name.ends_with(".xml") || name.ends_with(".xml.gz") || name.ends_with(".gz") {
        return Ok(true);
    }
    let mut head = [0u8; 64];
    let n = {
        use std::io::Read;
        let mut f =
            std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        f.read(&mut head)
            .with_context(|| format!("reading {}", path.display()))?
    };
    let head = &head[..n];
    Ok(head.starts_with(&[0x1f, 0x8b]) || head.trim_ascii_start().starts_with(b"<"))
}

/// The samples of DATA and a line saying where they came from.
fn read_samples(args: &Args) -> anyhow::Result<(Vec<GonioSample>, String)> {
    if !is_klems(&args.data)? {
        let s = read_gonio_csv(&args.data)?;
        let source = format!("goniometric CSV, {} samples", s.len());
        return Ok((s, source));
    }
    let bsdf = read_klems_xml(&args.data)?;
    let dir = KlemsDirection::TransmissionFront;
    let matrix = match &args.wavelength {
        Some(w) => bsdf.find(dir, Some(w)).with_context(|| {
            format!(
                "{}: no Transmission Front matrix for band `{w}`",
                args.data.display()
            )
        })?,
        None => bsdf
            .find(dir, Some("Visible"))
            .or_else(|| bsdf.find(dir, None))
            .with_context(|| format!("{}: no Transmission Front matrix", args.data.display()))?,
    };
    let s = matrix.to_gonio_samples();
    let source = format!(
        "Klems {} Transmission Front, basis {} ({} incident × {} outgoing patch centres)",
        matrix.wavelength,
        matrix.incident_basis.name,
        matrix.n_in(),
        matrix.n_out()
    );
    Ok((s, source))
}

fn fitted_json(fit: &BtdfFit) -> serde_json::Value {
    json!({
        "fit_model": fit.fit_model,
        "converged": fit.converged(),
        "termination": fit.report.termination,
        "weighting": fit.weighting,
        "n_points": fit.n_points,
        "parameters": fit.fitted,
        "products": {"a_d": fit.a_d, "a_s": fit.a_s},
        "rss": fit.report.rss,
        "rmse": fit.report.rmse(),
        "rmse_abs_per_sr": fit.rmse_abs,
        "rmse_rel": fit.rmse_rel,
        "bic": fit.bic,
        "iterations": fit.report.n_iterations,
        "evaluations": fit.report.n_evaluations,
        "jacobians": fit.report.n_jacobians,
        "uncertainty": fit.report.uncertainty,
        "correlation": fit.report.uncertainty.correlation(),
        "starts": fit.starts,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (samples, source) = read_samples(&args)?;
    let n_in_file = samples.len();
    let chosen: Vec<GonioSample> = match args.points.trim() {
        "all" => samples.clone(),
        n => {
            let n: usize = n.parse().ok().filter(|&n| n > 0).with_context(|| {
                format!("--points must be a positive number or `all`, got `{n}`")
            })?;
            if n >= samples.len() {
                samples.clone()
            } else {
                select_subset(&samples, n)
                    .into_iter()
                    .map(|i| samples[i].clone())
                    .collect()
            }
        }
    };
    let models: Vec<FitModel> = match args.model {
        ModelArg::Baseline => vec![FitModel::Baseline],
        ModelArg::OccludedGap => vec![FitModel::OccludedGap],
        ModelArg::SecantPath => vec![FitModel::SecantPath],
        ModelArg::OccludedSecant => vec![FitModel::OccludedSecant],
        ModelArg::Auto => FitModel::ALL.to_vec(),
    };
    let mut fits = Vec::new();
    for m in &models {
        let options = FitOptions {
            model: *m,
            fixed_tau: args.tau,
            fixed_rho: args.rho,
            ..FitOptions::default()
        };
        let fit = lacelab_btdf::fit_btdf(&chosen, &options)
            .with_context(|| format!("fitting {} to {}", m.as_str(), args.data.display()))?;
        fits.push(fit);
    }
    let best = fits
        .iter()
        .filter(|f| f.converged())
        .min_by(|a, b| a.bic.total_cmp(&b.bic))
        .or_else(|| fits.iter().min_by(|a, b| a.bic.total_cmp(&b.bic)))
        .context("no fit ran")?
        .clone();

    let output = args
        .output
        .clone()
        .unwrap_or_else(|| args.data.with_extension("fit.json"));
    let plot_path = output.with_extension("png");
    // Quality on every sample of the file, not only the fitted ones.
    let (mut sq_rel, mut n_rel) = (0.0, 0usize);
    for s in samples.iter().filter(|s| s.value > 0.0) {
        let d = best.model.eval(s.wi(), s.wo()) / s.value - 1.0;
        sq_rel += d * d;
        n_rel += 1;
    }
    let rmse_rel_all = (sq_rel / n_rel.max(1) as f64).sqrt();

    let mut fit_json = fitted_json(&best);
    fit_json["source"] = json!(args.data.display().to_string());
    fit_json["source_kind"] = json!(source);
    fit_json["n_samples_in_file"] = json!(n_in_file);
    fit_json["points"] = json!(args.points.trim());
    fit_json["fixed"] = json!({"tau": if matches!(best.fit_model, FitModel::SecantPath | FitModel::OccludedSecant) { serde_json::Value::Null } else { json!(args.tau) }, "rho": args.rho});
    fit_json["rmse_rel_all_samples"] = json!(rmse_rel_all);
    if fits.len() > 1 {
        fit_json["comparison"] = json!(
            fits.iter()
                .map(
                    |f| json!({"fit_model": f.fit_model, "converged": f.converged(),
                "rss": f.report.rss, "rmse_rel": f.rmse_rel, "bic": f.bic,
                "n_params": f.fitted.len()})
                )
                .collect::<Vec<_>>()
        );
    }
    let mut doc = json!({
        "btdf": best.params(),
        "model": best.model,
        "fit": fit_json,
    });
    if !args.no_plot {
        fit_plot::plot_fit(&plot_path, &samples, &chosen, &best)
            .with_context(|| format!("writing {}", plot_path.display()))?;
        doc["plot"] = json!(plot_path.display().to_string());
    }
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&output, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("writing {}", output.display()))?;

    println!("{}: {source}", args.data.display());
    println!(
        "fitted {} of {} samples with the {} model: {:?} after {} iterations ({} evaluations)",
        best.n_points,
        n_in_file,
        best.fit_model.as_str(),
        best.report.termination,
        best.report.n_iterations,
        best.report.n_evaluations
    );
    for v in best.fitted.iter().chain([&best.a_d, &best.a_s]) {
        match v.standard_error {
            Some(se) => println!("  {:<18} {:>12.6} ± {:.6}", v.name, v.value, se),
            None => println!("  {:<18} {:>12.6} (no standard error)", v.name, v.value),
        }
    }
    if let lacelab_btdf::Uncertainty::Unavailable { reason } = &best.report.uncertainty {
        println!("  covariance unavailable: {reason}");
    }
    println!(
        "  RSS {:.6e}, relative RMSE {:.4} (fitted points), {:.4} (all samples), BIC {:.1}",
        best.report.rss, best.rmse_rel, rmse_rel_all, best.bic
    );
    if fits.len() > 1 {
        for f in &fits {
            println!(
                "  model {:<16} BIC {:>10.1}  relative RMSE {:.4}{}",
                f.fit_model.as_str(),
                f.bic,
                f.rmse_rel,
                if f.fit_model == best.fit_model {
                    "  ← kept"
                } else {
                    ""
                }
            );
        }
    }
    println!("wrote {}", output.display());
    if !args.no_plot {
        println!("wrote {}", plot_path.display());
    }
    if !best.converged() {
        bail!(
            "the fit did not converge ({:?}); the parameters in {} are the best found, not an optimum",
            best.report.termination,
            output.display()
        );
    }
    Ok(())
}

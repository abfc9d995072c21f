//! `lacelab fit DATA [--side transmission|reflection|both] [--points N|all] [-o FABRIC.json]`:
//! fit the woven BTDF (the paper's eq. (3), optionally with its extensions) to the transmission
//! rows of a goniometric CSV or the Transmission Front matrix of a Klems BSDF XML file, and/or
//! the BRDF (Lambert + GGX/Beckmann) to its reflection rows / Reflection Front matrix; write the
//! parameters with uncertainties and fit statistics as JSON, and plots like the paper's Fig. 3
//! (measured vs fitted in the plane of incidence) next to it.
//!
//! FABRIC.json: `btdf` (WovenBtdfParams, the paper's seven fields), `model` (WovenModel: the
//! same plus the extensions that were fitted), `fit` (what was fitted and how well), `plot`;
//! with the reflection side `brdf` (BrdfParams), `brdf_fit` and `brdf_plot`. `both` therefore
//! writes what `lacelab lut` (`model`/`btdf`) and `lacelab model predict` (`btdf` + `brdf`) read.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use lacelab_btdf::{
    BrdfFit, BrdfFitOptions, BtdfFit, FitModel, FitOptions, GonioSample, KlemsDirection,
    KlemsMatrix, Observation, SampleKind, fit_brdf_observations, fit_btdf_observations,
    hemispherical_by_quadrature, read_gonio_csv, read_klems_xml, select_subset,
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
    /// Which side to fit: the BTDF to transmission data, the BRDF to reflection data, or both
    /// (one fabric JSON with both).
    #[arg(long, value_enum, default_value_t = SideArg::Transmission)]
    pub side: SideArg,
    /// Klems files: compare each matrix entry with the model averaged over its incident and
    /// outgoing patches (`patch`, what the entry is) or evaluated at the patch centres
    /// (`centre`, faster; wrong for lobes narrower than a patch).
    #[arg(long, value_enum, default_value_t = KlemsObservation::Patch)]
    pub klems_observation: KlemsObservation,
    /// Goniometric CSV: half-angle of the detector aperture in degrees; each sample is then
    /// compared with the model averaged over that cone (0 = point samples).
    #[arg(long, default_value_t = 0.0)]
    pub aperture_deg: f64,
    /// The direct (unscattered) transmission through the holes, a delta straight through:
    /// `auto` fits it when the data can see it (Klems patch averages, a detector aperture),
    /// `fit` insists (an error for point samples), `off` leaves it out (the paper's model).
    #[arg(long, value_enum, default_value_t = DirectArg::Auto)]
    pub direct: DirectArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DirectArg {
    Auto,
    Fit,
    Off,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SideArg {
    Transmission,
    Reflection,
    Both,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum KlemsObservation {
    Patch,
    Centre,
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

/// One side of the data: samples (nominal directions, for the subset choice and the plot),
/// the observations the fit compares with (same order), where they came from, and the measured
/// normal-incidence hemispherical value with the incidence it is at.
struct SideData {
    samples: Vec<GonioSample>,
    observations: Vec<Observation>,
    source: String,
    hemispherical: Option<(f64, f64)>,
    /// Klems: projected solid angles of the outgoing patches (for the quadrature of the
    /// predictions at incident patch 0, the first `n_out` observations).
    klems_lambdas: Option<Vec<f64>>,
}

/// Check the values of one side before fitting: finite, ≥ 0, not all zero. `locate(k)` says
/// where value k is in the file.
fn check_values(
    path: &Path,
    block: &str,
    values: impl Iterator<Item = f64>,
    locate: impl Fn(usize) -> String,
) -> anyhow::Result<()> {
    let mut n = 0;
    let mut any = false;
    for (k, v) in values.enumerate() {
        if !v.is_finite() {
            bail!(
                "{}: {block}, {}: value {v} is not a finite number",
                path.display(),
                locate(k)
            );
        }
        if v < 0.0 {
            bail!(
                "{}: {block}, {}: value {v} is negative (a BSDF is ≥ 0)",
                path.display(),
                locate(k)
            );
        }
        any |= v > 0.0;
        n += 1;
    }
    if n > 0 && !any {
        bail!(
            "{}: {block}: all {n} values are zero, there is nothing to fit",
            path.display()
        );
    }
    Ok(())
}

fn klems_side(
    args: &Args,
    bsdf: &lacelab_btdf::KlemsBsdf,
    dir: KlemsDirection,
) -> anyhow::Result<SideData> {
    let path = &args.data;
    let matrix: &KlemsMatrix = match &args.wavelength {
        Some(w) => bsdf.find(dir, Some(w)).with_context(|| {
            format!(
                "{}: no {} matrix for band `{w}`",
                path.display(),
                dir.as_str()
            )
        })?,
        None => bsdf
            .find(dir, Some("Visible"))
            .or_else(|| bsdf.find(dir, None))
            .with_context(|| {
                format!(
                    "{}: no {} block (the file has: {})",
                    path.display(),
                    dir.as_str(),
                    bsdf.matrices
                        .iter()
                        .map(|m| format!("{} {}", m.wavelength, m.direction.as_str()))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?,
    };
    let block = format!("<WavelengthData> {} {}", matrix.wavelength, dir.as_str());
    let n_in = matrix.n_in();
    check_values(path, &block, matrix.values.iter().copied(), |k| {
        format!(
            "outgoing patch {} × incident patch {}",
            k / n_in + 1,
            k % n_in + 1
        )
    })?;
    let samples = matrix.to_gonio_samples();
    let observations = match args.klems_observation {
        KlemsObservation::Centre => samples.iter().map(Observation::point).collect(),
        KlemsObservation::Patch => matrix.to_observations(2, 3),
    };
    let source = format!(
        "Klems {} {}, basis {} ({} incident × {} outgoing patches, {})",
        matrix.wavelength,
        dir.as_str(),
        matrix.incident_basis.name,
        matrix.n_in(),
        matrix.n_out(),
        match args.klems_observation {
            KlemsObservation::Centre => "model at the patch centres",
            KlemsObservation::Patch => "model averaged over both patches",
        }
    );
    Ok(SideData {
        samples,
        observations,
        source,
        hemispherical: Some((0.0, matrix.hemispherical(0))),
        klems_lambdas: Some(matrix.outgoing_basis.projected_solid_angles()),
    })
}

fn csv_side(
    path: &Path,
    all: &[GonioSample],
    kind: SampleKind,
    aperture_deg: f64,
) -> anyhow::Result<SideData> {
    if !(aperture_deg.is_finite() && (0.0..45.0).contains(&aperture_deg)) {
        bail!("--aperture-deg must be in [0, 45) degrees, got {aperture_deg}");
    }
    let rows: Vec<(usize, &GonioSample)> = all
        .iter()
        .enumerate()
        .filter(|(_, s)| s.kind == kind)
        .collect();
    if rows.is_empty() {
        bail!(
            "{}: no {} rows (column `kind`; {} rows in the file, none of them {})",
            path.display(),
            kind.as_str(),
            all.len(),
            kind.as_str()
        );
    }
    check_values(
        path,
        &format!("{} rows", kind.as_str()),
        rows.iter().map(|r| r.1.value),
        |k| {
            format!(
                "data row {} (line {}), field `value`",
                rows[k].0 + 1,
                rows[k].0 + 2
            )
        },
    )?;
    let samples: Vec<GonioSample> = rows.iter().map(|r| r.1.clone()).collect();
    let theta0 = samples
        .iter()
        .map(|s| s.theta_i_deg)
        .fold(f64::INFINITY, f64::min);
    let hemispherical = hemispherical_by_quadrature(&samples, theta0).map(|h| (theta0, h));
    Ok(SideData {
        observations: samples
            .iter()
            .map(|s| Observation::with_aperture(s, aperture_deg, 3))
            .collect(),
        source: if aperture_deg > 0.0 {
            format!(
                "goniometric CSV, {} {} samples, detector aperture ±{aperture_deg}°",
                samples.len(),
                kind.as_str()
            )
        } else {
            format!(
                "goniometric CSV, {} {} samples",
                samples.len(),
                kind.as_str()
            )
        },
        samples,
        hemispherical,
        klems_lambdas: None,
    })
}

/// The data of the requested sides (transmission, reflection).
fn read_sides(args: &Args) -> anyhow::Result<(Option<SideData>, Option<SideData>)> {
    let want_t = args.side != SideArg::Reflection;
    let want_r = args.side != SideArg::Transmission;
    if !is_klems(&args.data)? {
        let all = read_gonio_csv(&args.data)?;
        let t = want_t
            .then(|| {
                csv_side(
                    &args.data,
                    &all,
                    SampleKind::Transmission,
                    args.aperture_deg,
                )
            })
            .transpose()?;
        let r = want_r
            .then(|| csv_side(&args.data, &all, SampleKind::Reflection, args.aperture_deg))
            .transpose()?;
        return Ok((t, r));
    }
    let bsdf = read_klems_xml(&args.data)?;
    let t = want_t
        .then(|| klems_side(args, &bsdf, KlemsDirection::TransmissionFront))
        .transpose()?;
    let r = want_r
        .then(|| klems_side(args, &bsdf, KlemsDirection::ReflectionFront))
        .transpose()?;
    Ok((t, r))
}

fn fitted_json(fit: &BtdfFit) -> serde_json::Value {
    json!({
        "fit_model": fit.fit_model,
        "converged": fit.converged(),
        "termination": fit.report.termination,
        "weighting": fit.weighting,
        "n_points": fit.n_points,
        "parameters": fit.fitted,
        "direct_fitted": fit.model.direct != lacelab_btdf::DirectModel::None,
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
        "scan": fit.scan,
        "per_incidence": fit.per_incidence,
        "at_bounds": fit.at_bounds,
    })
}

/// Hemispherical value of the data by quadrature, of the fitted model's predictions at the same
/// observations by the same quadrature (isolates misfit from quadrature error), and of the
/// fitted model analytically.
fn hemispherical_json(
    side: &SideData,
    predicted: &[f64],
    analytic: impl Fn(f64) -> f64,
    klems: Option<&[f64]>,
) -> serde_json::Value {
    let Some((theta_i, measured)) = side.hemispherical else {
        return serde_json::Value::Null;
    };
    let fitted_quadrature = match klems {
        // Klems: Σ_o Λ_o M[o][0] over the predictions for incident patch 0.
        Some(lambdas) => Some(
            lambdas
                .iter()
                .zip(predicted)
                .map(|(l, f)| l * f)
                .sum::<f64>(),
        ),
        None => {
            let pred: Vec<GonioSample> = side
                .samples
                .iter()
                .zip(predicted)
                .map(|(s, &v)| GonioSample {
                    value: v,
                    ..s.clone()
                })
                .collect();
            hemispherical_by_quadrature(&pred, theta_i)
        }
    };
    json!({"theta_i_deg": theta_i, "measured": measured,
           "fitted_same_quadrature": fitted_quadrature, "fitted_analytic": analytic(theta_i)})
}

fn choose(side: &SideData, points: &str, transmission: bool) -> anyhow::Result<Vec<usize>> {
    let all: Vec<usize> = (0..side.samples.len()).collect();
    match points {
        "all" => Ok(all),
        n => {
            let n: usize = n.parse().ok().filter(|&n| n > 0).with_context(|| {
                format!("--points must be a positive number or `all`, got `{n}`")
            })?;
            if n >= side.samples.len() || !transmission {
                Ok(all)
            } else {
                Ok(select_subset(&side.samples, n))
            }
        }
    }
}

fn brdf_json(fit: &BrdfFit) -> serde_json::Value {
    json!({
        "converged": fit.converged(),
        "termination": fit.report.termination,
        "weighting": fit.weighting,
        "n_points": fit.n_points,
        "parameters": fit.fitted,
        "distribution": fit.params.distribution,
        "distributions_compared": fit.compared.iter().map(|(d, rss)| json!({"distribution": d, "rss": rss})).collect::<Vec<_>>(),
        "rss": fit.report.rss,
        "rmse_abs_per_sr": fit.rmse_abs,
        "rmse_rel": fit.rmse_rel,
        "bic": fit.bic,
        "iterations": fit.report.n_iterations,
        "evaluations": fit.report.n_evaluations,
        "uncertainty": fit.report.uncertainty,
        "correlation": fit.report.uncertainty.correlation(),
        "per_incidence": fit.per_incidence,
        "at_bounds": fit.at_bounds,
    })
}

fn print_values(values: &[&lacelab_btdf::FittedValue]) {
    for v in values {
        match v.standard_error {
            Some(se) => println!("  {:<20} {:>12.6} ± {:.6}", v.name, v.value, se),
            None => println!("  {:<20} {:>12.6} (no standard error)", v.name, v.value),
        }
    }
}

fn print_trust(
    correlation: Option<Vec<Vec<f64>>>,
    names: &[&str],
    at_bounds: &[lacelab_btdf::BoundWarning],
    per_incidence: &[lacelab_btdf::IncidenceResiduals],
    hemispherical: &serde_json::Value,
) {
    for w in at_bounds {
        println!(
            "  warning: {} = {} sits on its {} bound {} (its standard error is not a two-sided interval)",
            w.name, w.value, w.side, w.bound
        );
    }
    if let Some(c) = correlation {
        println!("  correlation:");
        for (i, row) in c.iter().enumerate() {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:>6.2}")).collect();
            println!("    {:<20} {}", names[i], cells.join(" "));
        }
    }
    println!("  residuals by incidence (θi: n, mean rel, rms rel, max |rel|):");
    for r in per_incidence {
        println!(
            "    {:>6.2}°: {:>5} {:>+8.4} {:>8.4} {:>8.4}",
            r.theta_i_deg, r.n_points, r.mean_rel, r.rmse_rel, r.max_abs_rel
        );
    }
    if let Some(m) = hemispherical.get("measured") {
        println!(
            "  hemispherical at θi = {}°: measured {:.5}, fitted (same quadrature) {}, fitted (analytic) {:.5}",
            hemispherical["theta_i_deg"],
            m.as_f64().unwrap_or(f64::NAN),
            hemispherical["fitted_same_quadrature"]
                .as_f64()
                .map_or("n/a".to_owned(), |v| format!("{v:.5}")),
            hemispherical["fitted_analytic"]
                .as_f64()
                .unwrap_or(f64::NAN)
        );
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (t_side, r_side) = read_sides(&args)?;
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| args.data.with_extension("fit.json"));
    let mut doc = json!({});
    let mut not_converged = Vec::new();
    let mut written = Vec::new();

    if let Some(side) = &t_side {
        let idx = choose(side, args.points.trim(), true)?;
        let chosen_obs: Vec<Observation> =
            idx.iter().map(|&i| side.observations[i].clone()).collect();
        let chosen: Vec<GonioSample> = idx.iter().map(|&i| side.samples[i].clone()).collect();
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
                direct: match args.direct {
                    DirectArg::Auto => lacelab_btdf::DirectFit::Auto,
                    DirectArg::Fit => lacelab_btdf::DirectFit::Fit,
                    DirectArg::Off => lacelab_btdf::DirectFit::Off,
                },
                ..FitOptions::default()
            };
            let fit = fit_btdf_observations(&chosen_obs, &options).with_context(|| {
                format!(
                    "fitting {} to {} ({})",
                    m.as_str(),
                    args.data.display(),
                    side.source
                )
            })?;
            fits.push(fit);
        }
        let best = fits
            .iter()
            .filter(|f| f.converged())
            .min_by(|a, b| a.bic.total_cmp(&b.bic))
            .or_else(|| fits.iter().min_by(|a, b| a.bic.total_cmp(&b.bic)))
            .context("no fit ran")?
            .clone();
        // Quality on every observation of the file, not only the fitted ones.
        let predicted: Vec<f64> = side
            .observations
            .iter()
            .map(|o| o.predict(&best.model))
            .collect();
        let (mut sq_rel, mut n_rel) = (0.0, 0usize);
        for (o, f) in side.observations.iter().zip(&predicted) {
            if o.value > 0.0 {
                sq_rel += (f / o.value - 1.0).powi(2);
                n_rel += 1;
            }
        }
        let rmse_rel_all = (sq_rel / n_rel.max(1) as f64).sqrt();
        let hemi = hemispherical_json(
            side,
            &predicted,
            |t| {
                best.model
                    .hemispherical_transmittance(lacelab_btdf::direction_from_angles(
                        t,
                        0.0,
                        lacelab_btdf::Side::Front,
                    ))
            },
            side.klems_lambdas.as_deref(),
        );
        let mut fit_json = fitted_json(&best);
        fit_json["source"] = json!(args.data.display().to_string());
        fit_json["source_kind"] = json!(side.source);
        fit_json["n_samples_in_file"] = json!(side.samples.len());
        fit_json["points"] = json!(args.points.trim());
        fit_json["fixed"] = json!({"tau": if matches!(best.fit_model, FitModel::SecantPath | FitModel::OccludedSecant) { serde_json::Value::Null } else { json!(args.tau) }, "rho": args.rho});
        fit_json["rmse_rel_all_samples"] = json!(rmse_rel_all);
        fit_json["hemispherical_transmittance"] = hemi.clone();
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
        doc["btdf"] = json!(best.params());
        doc["model"] = json!(best.model);
        doc["fit"] = fit_json;
        if !args.no_plot {
            let plot_path = output.with_extension("png");
            fit_plot::plot_fit(
                &plot_path,
                &side.samples,
                &chosen,
                SampleKind::Transmission,
                &|s| best.model.eval(s.wi(), s.wo()),
                &format!(
                    "Measured (dots; filled = fitted) vs fitted BTDF, {} model, rel. RMSE {:.3}",
                    best.fit_model.as_str(),
                    best.rmse_rel
                ),
            )
            .with_context(|| format!("writing {}", plot_path.display()))?;
            doc["plot"] = json!(plot_path.display().to_string());
            written.push(plot_path);
        }

        println!("{}: {}", args.data.display(), side.source);
        println!(
            "transmission: fitted {} of {} samples with the {} model: {:?} after {} iterations ({} evaluations; scan of {} × {} (g_diff, g_spec), {} basins)",
            best.n_points,
            side.samples.len(),
            best.fit_model.as_str(),
            best.report.termination,
            best.report.n_iterations,
            best.report.n_evaluations,
            best.scan.grid_size,
            best.scan.grid_size,
            best.scan.n_basins
        );
        let values: Vec<&lacelab_btdf::FittedValue> =
            best.fitted.iter().chain([&best.a_d, &best.a_s]).collect();
        print_values(&values);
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
        let names: Vec<&str> = best.fitted.iter().map(|v| v.name).collect();
        print_trust(
            best.report.uncertainty.correlation(),
            &names,
            &best.at_bounds,
            &best.per_incidence,
            &hemi,
        );
        if !best.converged() {
            not_converged.push(format!("transmission ({:?})", best.report.termination));
        }
    }

    if let Some(side) = &r_side {
        let fit = fit_brdf_observations(&side.observations, &BrdfFitOptions::default())
            .with_context(|| {
                format!(
                    "fitting the BRDF to {} ({})",
                    args.data.display(),
                    side.source
                )
            })?;
        let predicted: Vec<f64> = side
            .observations
            .iter()
            .map(|o| {
                o.probes
                    .iter()
                    .map(|p| p.weight * fit.params.eval(p.wi, p.wo))
                    .sum()
            })
            .collect();
        let hemi = hemispherical_json(
            side,
            &predicted,
            |t| fit.params.albedo(t.to_radians().cos()),
            side.klems_lambdas.as_deref(),
        );
        let mut j = brdf_json(&fit);
        j["source"] = json!(args.data.display().to_string());
        j["source_kind"] = json!(side.source);
        j["hemispherical_reflectance"] = hemi.clone();
        doc["brdf"] = json!(fit.params);
        doc["brdf_fit"] = j;
        if !args.no_plot {
            let plot_path = output.with_extension("brdf.png");
            fit_plot::plot_fit(
                &plot_path,
                &side.samples,
                &side.samples,
                SampleKind::Reflection,
                &|s| fit.params.eval(s.wi(), s.wo()),
                &format!(
                    "Measured (dots) vs fitted BRDF, {:?}, rel. RMSE {:.3}",
                    fit.params.distribution, fit.rmse_rel
                ),
            )
            .with_context(|| format!("writing {}", plot_path.display()))?;
            doc["brdf_plot"] = json!(plot_path.display().to_string());
            written.push(plot_path);
        }
        println!("{}: {}", args.data.display(), side.source);
        println!(
            "reflection: fitted {} samples with Lambert + {:?}: {:?} after {} iterations",
            fit.n_points, fit.params.distribution, fit.report.termination, fit.report.n_iterations
        );
        let values: Vec<&lacelab_btdf::FittedValue> = fit.fitted.iter().collect();
        print_values(&values);
        println!(
            "  RSS {:.6e}, relative RMSE {:.4}, BIC {:.1}",
            fit.report.rss, fit.rmse_rel, fit.bic
        );
        let names: Vec<&str> = fit.fitted.iter().map(|v| v.name).collect();
        print_trust(
            fit.report.uncertainty.correlation(),
            &names,
            &fit.at_bounds,
            &fit.per_incidence,
            &hemi,
        );
        if !fit.converged() {
            not_converged.push(format!("reflection ({:?})", fit.report.termination));
        }
    }

    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&output, serde_json::to_string_pretty(&doc)? + "\n")
        .with_context(|| format!("writing {}", output.display()))?;
    println!("wrote {}", output.display());
    for p in &written {
        println!("wrote {}", p.display());
    }
    if !not_converged.is_empty() {
        bail!(
            "the fit did not converge: {}; the parameters in {} are the best found, not an optimum",
            not_converged.join(", "),
            output.display()
        );
    }
    Ok(())
}

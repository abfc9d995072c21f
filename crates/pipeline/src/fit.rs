//! The fit stage: the woven BTDF (the paper's eq. (3), optionally with its extensions) fitted to
//! the transmission rows of a goniometric CSV or the Transmission Front matrix of a Klems BSDF
//! XML file, and/or the BRDF (Lambert + GGX/Beckmann) to its reflection rows / Reflection Front
//! matrix; the parameters with uncertainties and fit statistics written as a fabric JSON, and
//! plots like the paper's Fig. 3 (measured vs fitted in the plane of incidence) next to it.
//!
//! The fabric JSON: `btdf` (WovenBtdfParams, the paper's seven fields), `model` (WovenModel:
//! the same plus the extensions that were fitted), `fit` (what was fitted and how well), `plot`;
//! with the reflection side `brdf` (BrdfParams), `brdf_fit` and `brdf_plot`. Both sides
//! therefore give what the LUT bake (`model`/`btdf`) and the model's prediction (`btdf` +
//! `brdf`) read.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use lacelab_btdf::{
    BelowFloor, BrdfFit, BrdfFitOptions, BtdfFit, DirectFit, FitModel, FitOptions, GonioSample,
    KlemsDirection, KlemsMatrix, LmReport, Observation, OptimalityStatus, SampleKind,
    fit_brdf_observations, fit_btdf_observations, hemispherical_by_quadrature, read_gonio_csv,
    read_klems_xml, select_subset,
};
use serde_json::json;

use crate::write_atomic;

/// Which side of the data to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitSide {
    /// The BTDF to transmission data.
    Transmission,
    /// The BRDF to reflection data.
    Reflection,
    /// Both, into one fabric JSON.
    Both,
}

/// What a Klems matrix entry is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KlemsObservation {
    /// The model averaged over the entry's incident and outgoing patches (what the entry is).
    Patch,
    /// The model at the patch centres (faster; wrong for lobes narrower than a patch).
    Centre,
}

/// What to fit and where to write it.
#[derive(Debug, Clone)]
pub struct FitFileOptions {
    /// Goniometric CSV or Klems BSDF XML (.xml / .xml.gz).
    pub data: PathBuf,
    /// `all` or a positive number of samples (a subset keeping both the directional and the
    /// diffuse component; the paper fits ~40).
    pub points: String,
    /// Fabric JSON to write; `None`: the data's name with `.fit.json`.
    pub output: Option<PathBuf>,
    /// The transmission models to fit; the converged one with the lowest BIC is kept.
    pub models: Vec<FitModel>,
    /// τ held fixed (the secant-path models fit it).
    pub tau: f64,
    /// ρ held fixed.
    pub rho: f64,
    /// Klems files: the band to fit (`None`: Visible if present, else the first).
    pub wavelength: Option<String>,
    /// Write the plots next to the JSON.
    pub plot: bool,
    pub side: FitSide,
    pub klems_observation: KlemsObservation,
    /// Goniometric CSV: half-angle of the detector aperture in degrees (0 = point samples).
    pub aperture_deg: f64,
    /// The direct (unscattered) transmission through the holes.
    pub direct: DirectFit,
    /// The values at or below 10⁻³ of the largest: weighted at that floor, or left out.
    pub below_floor: BelowFloor,
}

/// The transmission side's fit.
#[derive(Debug, Clone)]
pub struct TransmissionReport {
    /// Where the data came from, in words.
    pub source: String,
    /// Samples of this side in the file.
    pub n_samples: usize,
    /// The kept fit.
    pub best: BtdfFit,
    /// Every model's fit, in the order asked for.
    pub fits: Vec<BtdfFit>,
    /// Relative RMSE of the kept fit over every sample of the file.
    pub rmse_rel_all: f64,
    /// The `hemispherical_transmittance` entry of the JSON (null without a measured value).
    pub hemispherical: serde_json::Value,
}

/// The reflection side's fit.
#[derive(Debug, Clone)]
pub struct ReflectionReport {
    pub source: String,
    pub fit: BrdfFit,
    /// The `hemispherical_reflectance` entry of the JSON.
    pub hemispherical: serde_json::Value,
}

/// What [`fit_file`] fitted and wrote.
#[derive(Debug, Clone)]
pub struct FitOutcome {
    /// The fabric JSON written.
    pub output: PathBuf,
    /// The plots written, in order.
    pub plots: Vec<PathBuf>,
    pub transmission: Option<TransmissionReport>,
    pub reflection: Option<ReflectionReport>,
    /// The sides whose best fit is not at an optimum by the optimality test
    /// ([`lacelab_btdf::Optimality`]), in words (the files are written anyway, with the best
    /// parameters found).
    pub not_converged: Vec<String>,
    /// The sides whose best fit stopped near an optimum but not at it (a Gauss–Newton step
    /// would lower the RSS by more than 10⁻⁶ and at most 10⁻³ of itself), in words.
    pub near_optimum: Vec<String>,
}

impl FitOutcome {
    /// The error a run ends with when a fit is not at an optimum (and, with `strict`, also
    /// when one only stopped near it).
    pub fn check(&self, strict: bool) -> anyhow::Result<()> {
        if !self.not_converged.is_empty() {
            bail!(
                "the fit did not converge: {}; the parameters in {} are the best found, not an optimum",
                self.not_converged.join(", "),
                self.output.display()
            );
        }
        if strict && !self.near_optimum.is_empty() {
            bail!(
                "--strict: the fit stopped near an optimum, not at it: {}; the parameters are in {}",
                self.near_optimum.join(", "),
                self.output.display()
            );
        }
        Ok(())
    }

    /// [`FitOutcome::check`] without `strict`.
    pub fn convergence_error(&self) -> anyhow::Result<()> {
        self.check(false)
    }

    /// One line per side that stopped near an optimum, for a warning.
    pub fn warnings(&self) -> Vec<String> {
        self.near_optimum
            .iter()
            .map(|s| format!("warning: the fit stopped near an optimum, not at it: {s}"))
            .collect()
    }
}

/// How a side's fit ended, in words: the stopping rule and the optimality test.
fn describe(side: &str, report: &LmReport) -> String {
    match report.optimality {
        Some(o) => format!(
            "{side} ({:?}; a Gauss–Newton step would remove {:.1e} of the RSS, projected gradient {:.1e})",
            report.termination, o.predicted_reduction, o.projected_gradient
        ),
        None => format!(
            "{side} ({:?}; optimality not evaluable)",
            report.termination
        ),
    }
}

/// Records `report`'s side in `not_converged` or `near_optimum` unless it converged.
fn classify(
    side: &str,
    report: &LmReport,
    not_converged: &mut Vec<String>,
    near: &mut Vec<String>,
) {
    if report.converged() {
        return;
    }
    match report.optimality_status() {
        Some(OptimalityStatus::Near) => near.push(describe(side, report)),
        _ => not_converged.push(describe(side, report)),
    }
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
    options: &FitFileOptions,
    bsdf: &lacelab_btdf::KlemsBsdf,
    dir: KlemsDirection,
) -> anyhow::Result<SideData> {
    let path = &options.data;
    let matrix: &KlemsMatrix = match &options.wavelength {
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
    let observations = match options.klems_observation {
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
        match options.klems_observation {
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
fn read_sides(options: &FitFileOptions) -> anyhow::Result<(Option<SideData>, Option<SideData>)> {
    let want_t = options.side != FitSide::Reflection;
    let want_r = options.side != FitSide::Transmission;
    if !is_klems(&options.data)? {
        let all = read_gonio_csv(&options.data)?;
        let t = want_t
            .then(|| {
                csv_side(
                    &options.data,
                    &all,
                    SampleKind::Transmission,
                    options.aperture_deg,
                )
            })
            .transpose()?;
        let r = want_r
            .then(|| {
                csv_side(
                    &options.data,
                    &all,
                    SampleKind::Reflection,
                    options.aperture_deg,
                )
            })
            .transpose()?;
        return Ok((t, r));
    }
    let bsdf = read_klems_xml(&options.data)?;
    let t = want_t
        .then(|| klems_side(options, &bsdf, KlemsDirection::TransmissionFront))
        .transpose()?;
    let r = want_r
        .then(|| klems_side(options, &bsdf, KlemsDirection::ReflectionFront))
        .transpose()?;
    Ok((t, r))
}

fn fitted_json(fit: &BtdfFit) -> serde_json::Value {
    json!({
        "fit_model": fit.fit_model,
        "converged": fit.converged(),
        "termination": fit.report.termination,
        "optimality": fit.report.optimality,
        "optimality_status": fit.report.optimality_status(),
        "weighting": fit.weighting,
        "below_floor": fit.below_floor,
        "n_points": fit.n_points,
        "parameters": fit.fitted,
        "direct_fitted": fit.model.direct != lacelab_btdf::DirectModel::None,
        "products": {"a_d": fit.a_d, "a_s": fit.a_s},
        "rss": fit.report.rss,
        "rmse": fit.report.rmse(),
        "rmse_abs_per_sr": fit.rmse_abs,
        "rmse_rel": fit.rmse_rel,
        "rms_rel_floored": fit.rms_rel_floored,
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
        "optimality": fit.report.optimality,
        "optimality_status": fit.report.optimality_status(),
        "weighting": fit.weighting,
        "n_points": fit.n_points,
        "parameters": fit.fitted,
        "distribution": fit.params.distribution,
        "distributions_compared": fit.compared.iter().map(|(d, rss)| json!({"distribution": d, "rss": rss})).collect::<Vec<_>>(),
        "rss": fit.report.rss,
        "rmse_abs_per_sr": fit.rmse_abs,
        "rmse_rel": fit.rmse_rel,
        "rms_rel_floored": fit.rms_rel_floored,
        "bic": fit.bic,
        "iterations": fit.report.n_iterations,
        "evaluations": fit.report.n_evaluations,
        "uncertainty": fit.report.uncertainty,
        "correlation": fit.report.uncertainty.correlation(),
        "per_incidence": fit.per_incidence,
        "at_bounds": fit.at_bounds,
    })
}

/// Fits the requested sides and writes the fabric JSON (through a temporary file) and the
/// plots; a fit that did not converge is reported in the outcome, not as an error.
pub fn fit_file(options: &FitFileOptions) -> anyhow::Result<FitOutcome> {
    let (t_side, r_side) = read_sides(options)?;
    let output = options
        .output
        .clone()
        .unwrap_or_else(|| options.data.with_extension("fit.json"));
    let mut doc = json!({});
    let mut not_converged = Vec::new();
    let mut near_optimum = Vec::new();
    let mut written = Vec::new();
    let mut transmission = None;
    let mut reflection = None;

    if let Some(side) = &t_side {
        let idx = choose(side, options.points.trim(), true)?;
        let chosen_obs: Vec<Observation> =
            idx.iter().map(|&i| side.observations[i].clone()).collect();
        let chosen: Vec<GonioSample> = idx.iter().map(|&i| side.samples[i].clone()).collect();
        let mut fits = Vec::new();
        for m in &options.models {
            let fit_options = FitOptions {
                model: *m,
                fixed_tau: options.tau,
                fixed_rho: options.rho,
                direct: options.direct,
                below_floor: options.below_floor,
                ..FitOptions::default()
            };
            let fit = fit_btdf_observations(&chosen_obs, &fit_options).with_context(|| {
                format!(
                    "fitting {} to {} ({})",
                    m.as_str(),
                    options.data.display(),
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
        fit_json["source"] = json!(options.data.display().to_string());
        fit_json["source_kind"] = json!(side.source);
        fit_json["n_samples_in_file"] = json!(side.samples.len());
        fit_json["points"] = json!(options.points.trim());
        fit_json["fixed"] = json!({"tau": if matches!(best.fit_model, FitModel::SecantPath | FitModel::OccludedSecant) { serde_json::Value::Null } else { json!(options.tau) }, "rho": options.rho});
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
        if options.plot {
            let plot_path = output.with_extension("png");
            crate::fit_plot::plot_fit(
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

        classify(
            "transmission",
            &best.report,
            &mut not_converged,
            &mut near_optimum,
        );
        transmission = Some(TransmissionReport {
            source: side.source.clone(),
            n_samples: side.samples.len(),
            best,
            fits,
            rmse_rel_all,
            hemispherical: hemi,
        });
    }

    if let Some(side) = &r_side {
        let fit = fit_brdf_observations(&side.observations, &BrdfFitOptions::default())
            .with_context(|| {
                format!(
                    "fitting the BRDF to {} ({})",
                    options.data.display(),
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
        j["source"] = json!(options.data.display().to_string());
        j["source_kind"] = json!(side.source);
        j["hemispherical_reflectance"] = hemi.clone();
        doc["brdf"] = json!(fit.params);
        doc["brdf_fit"] = j;
        if options.plot {
            let plot_path = output.with_extension("brdf.png");
            crate::fit_plot::plot_fit(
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
        classify(
            "reflection",
            &fit.report,
            &mut not_converged,
            &mut near_optimum,
        );
        reflection = Some(ReflectionReport {
            source: side.source.clone(),
            fit,
            hemispherical: hemi,
        });
    }

    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    write_atomic(
        &output,
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    Ok(FitOutcome {
        output,
        plots: written,
        transmission,
        reflection,
        not_converged,
        near_optimum,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{BuiltinTruth, MeasureOptions, synth};

    fn options(data: PathBuf, points: &str) -> FitFileOptions {
        FitFileOptions {
            data,
            points: points.to_owned(),
            output: None,
            models: vec![FitModel::Baseline],
            tau: 0.0,
            rho: 1.0,
            wavelength: None,
            plot: true,
            side: FitSide::Transmission,
            klems_observation: KlemsObservation::Patch,
            aperture_deg: 0.0,
            direct: DirectFit::Auto,
            below_floor: BelowFloor::Floored,
        }
    }

    fn measured(dir: &Path) -> PathBuf {
        let data = dir.join("m.csv");
        synth(&MeasureOptions {
            model: None,
            truth: BuiltinTruth::Lace,
            seed: 1,
            noise: 0.02,
            output: data.clone(),
        })
        .expect("test");
        data
    }

    #[test]
    fn a_forty_point_fit_writes_the_fabric_json_and_its_plot() {
        let dir = tempfile::tempdir().expect("test");
        let outcome = fit_file(&options(measured(dir.path()), "40")).expect("test");
        assert_eq!(outcome.output, dir.path().join("m.fit.json"));
        assert_eq!(outcome.plots, [dir.path().join("m.fit.png")]);
        let t = outcome.transmission.as_ref().expect("test");
        assert_eq!((t.best.n_points, t.n_samples), (40, 2400));
        assert!(outcome.reflection.is_none());
        assert!(outcome.convergence_error().is_ok());
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&outcome.output).expect("test"))
                .expect("test");
        assert_eq!(doc["fit"]["n_points"], 40);
        assert!(doc["btdf"].is_object() && doc["model"].is_object());
        // Only the two outputs and the data: no temporary is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).expect("test").count(), 3);
    }

    #[test]
    fn a_bad_point_count_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("test");
        let e = fit_file(&options(measured(dir.path()), "zero")).expect_err("test");
        assert!(e.to_string().contains("`zero`"), "{e}");
    }

    #[test]
    fn a_fit_near_an_optimum_warns_fails_only_when_strict_and_one_not_at_it_fails() {
        let outcome = |not: &[&str], near: &[&str]| FitOutcome {
            output: PathBuf::from("f.json"),
            plots: Vec::new(),
            transmission: None,
            reflection: None,
            not_converged: not.iter().map(|s| (*s).to_owned()).collect(),
            near_optimum: near.iter().map(|s| (*s).to_owned()).collect(),
        };
        let ok = outcome(&[], &[]);
        assert!(ok.check(false).is_ok() && ok.check(true).is_ok());
        assert!(ok.warnings().is_empty());
        let near = outcome(&[], &["transmission"]);
        assert!(near.check(false).is_ok());
        let e = near.check(true).expect_err("strict");
        assert!(e.to_string().contains("--strict"), "{e}");
        assert_eq!(near.warnings().len(), 1);
        let not = outcome(&["reflection"], &[]);
        assert!(not.check(false).is_err() && not.check(true).is_err());
    }
}

//! `lacelab fit DATA [--side transmission|reflection|both] [--points N|all] [-o FABRIC.json]`:
//! fit the woven BTDF (the paper's eq. (3), optionally with its extensions) and/or the BRDF to a
//! goniometric CSV or a Klems BSDF XML file (lacelab-pipeline's `fit`, which says what the
//! fabric JSON holds), and print the parameters, their uncertainties and the fit statistics.
//! Exit status: 0 when every fit is at an optimum of its bounded problem (the optimality test,
//! whatever stopping rule fired), 0 with a warning on stderr when one only stopped near an
//! optimum (1 with `--strict`), 1 when one is not at an optimum; the files are written in every
//! case.

use std::path::PathBuf;

use lacelab_btdf::{BelowFloor, DirectFit, FitModel};
use lacelab_pipeline::fit;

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
    /// Values at or below 10⁻³ of the largest: weight them at that floor (`floored`, their
    /// absolute error counts) or leave them out (`excluded`: the fit then minimises the
    /// floored relative RMS it reports).
    #[arg(long, value_enum, default_value_t = BelowFloorArg::Floored)]
    pub below_floor: BelowFloorArg,
    /// Fail (exit 1) also when a fit only stopped near an optimum (by default that is a
    /// warning and the exit status is 0).
    #[arg(long)]
    pub strict: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BelowFloorArg {
    Floored,
    Excluded,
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

fn print_optimality(report: &lacelab_btdf::LmReport) {
    if let Some(o) = &report.optimality {
        println!(
            "  optimality: {:?} (a Gauss–Newton step would remove {:.2e} of the RSS; projected gradient {:.2e}; {} parameters held on a bound)",
            o.status(),
            o.predicted_reduction,
            o.projected_gradient,
            o.n_active_bounds
        );
    }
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
    let options = fit::FitFileOptions {
        data: args.data,
        points: args.points,
        output: args.output,
        models: match args.model {
            ModelArg::Baseline => vec![FitModel::Baseline],
            ModelArg::OccludedGap => vec![FitModel::OccludedGap],
            ModelArg::SecantPath => vec![FitModel::SecantPath],
            ModelArg::OccludedSecant => vec![FitModel::OccludedSecant],
            ModelArg::Auto => FitModel::ALL.to_vec(),
        },
        tau: args.tau,
        rho: args.rho,
        wavelength: args.wavelength,
        plot: !args.no_plot,
        side: match args.side {
            SideArg::Transmission => fit::FitSide::Transmission,
            SideArg::Reflection => fit::FitSide::Reflection,
            SideArg::Both => fit::FitSide::Both,
        },
        klems_observation: match args.klems_observation {
            KlemsObservation::Patch => fit::KlemsObservation::Patch,
            KlemsObservation::Centre => fit::KlemsObservation::Centre,
        },
        aperture_deg: args.aperture_deg,
        direct: match args.direct {
            DirectArg::Auto => DirectFit::Auto,
            DirectArg::Fit => DirectFit::Fit,
            DirectArg::Off => DirectFit::Off,
        },
        below_floor: match args.below_floor {
            BelowFloorArg::Floored => BelowFloor::Floored,
            BelowFloorArg::Excluded => BelowFloor::Excluded,
        },
    };
    let outcome = fit::fit_file(&options)?;
    print_outcome(&options, &outcome);
    for w in outcome.warnings() {
        eprintln!("{w}");
    }
    outcome.check(args.strict)
}

/// What `lacelab fit` prints (the demo prints it too): each side's fit, then the files written.
pub fn print_outcome(options: &fit::FitFileOptions, outcome: &fit::FitOutcome) {
    if let Some(t) = &outcome.transmission {
        let best = &t.best;
        println!("{}: {}", options.data.display(), t.source);
        println!(
            "transmission: fitted {} of {} samples with the {} model: {:?} after {} iterations ({} evaluations; scan of {} × {} (g_diff, g_spec), {} basins)",
            best.n_points,
            t.n_samples,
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
            "  RSS {:.6e}, relative RMSE {:.4} (fitted points), {:.4} (all samples), floored relative RMS {:.4} (values above 10⁻³ of the largest), BIC {:.1}",
            best.report.rss, best.rmse_rel, t.rmse_rel_all, best.rms_rel_floored, best.bic
        );
        print_optimality(&best.report);
        if t.fits.len() > 1 {
            for f in &t.fits {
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
            &t.hemispherical,
        );
    }
    if let Some(r) = &outcome.reflection {
        let fit = &r.fit;
        println!("{}: {}", options.data.display(), r.source);
        println!(
            "reflection: fitted {} samples with Lambert + {:?}: {:?} after {} iterations",
            fit.n_points, fit.params.distribution, fit.report.termination, fit.report.n_iterations
        );
        let values: Vec<&lacelab_btdf::FittedValue> = fit.fitted.iter().collect();
        print_values(&values);
        println!(
            "  RSS {:.6e}, relative RMSE {:.4}, floored relative RMS {:.4}, BIC {:.1}",
            fit.report.rss, fit.rmse_rel, fit.rms_rel_floored, fit.bic
        );
        print_optimality(&fit.report);
        let names: Vec<&str> = fit.fitted.iter().map(|v| v.name).collect();
        print_trust(
            fit.report.uncertainty.correlation(),
            &names,
            &fit.at_bounds,
            &fit.per_incidence,
            &r.hemispherical,
        );
    }
    println!("wrote {}", outcome.output.display());
    for p in &outcome.plots {
        println!("wrote {}", p.display());
    }
}

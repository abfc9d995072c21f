//! Fit benchmarks: the 40-point and 2400-point BTDF fits (targets: median < 0.5 ms and < 20 ms),
//! the global search on 2400 OGM-3 and 21 025 Klems Full samples of a backward-lobe truth
//! (`scripts/scipy_global.py` runs scipy's bounded least squares from a grid of starts on the
//! same files, `global_*.csv`),
//! the same problems from one fixed naive start (the scipy comparison in
//! `scripts/scipy_fit.py` runs exactly these), and our LM vs the levenberg-marquardt crate on
//! Moré–Garbow–Hillstrom problems.
//!
//! Before timing, it writes the data and the start to `$CARGO_TARGET_TMPDIR/btdf-fit/` and
//! prints the final RSS of each fixed-start run, so the script can be compared with it.

#![allow(clippy::print_stdout)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use lacelab_btdf::lm::{self, LeastSquares, LmOptions};
use lacelab_btdf::mgh::{Mgh, MghProblem};
use lacelab_btdf::{
    BtdfProblem, FitOptions, GonioSample, KlemsBasis, KlemsDirection, KlemsMatrix, SynthOptions,
    Weighting, WovenBtdfParams, WovenModel, fit_btdf, lace_like_truth, select_subset,
    synth_measurement, with_relative_noise, write_gonio_csv,
};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

/// The naive start shared with the scipy script: I_D, a_d, a_s, g_diff, g_spec.
const NAIVE_START: [f64; 5] = [0.02, 0.1, 0.1, 0.1, 0.5];

fn datasets() -> (Vec<GonioSample>, Vec<GonioSample>) {
    let all = synth_measurement(&lace_like_truth(), &SynthOptions::default());
    let subset = select_subset(&all, 40)
        .into_iter()
        .map(|i| all[i].clone())
        .collect();
    (all, subset)
}

fn out_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("btdf-fit");
    std::fs::create_dir_all(&dir).expect("create bench output folder");
    dir
}

fn fixed_start(problem: &BtdfProblem, bounded: bool) -> lm::LmReport {
    let options = LmOptions {
        bounds: bounded.then(|| problem.bounds()),
        ..FitOptions::default().lm
    };
    lm::minimize(problem, &NAIVE_START, &options)
}

fn report_and_write(all: &[GonioSample], subset: &[GonioSample]) {
    let dir = out_dir();
    write_gonio_csv(&dir.join("all.csv"), all).expect("write all.csv");
    write_gonio_csv(&dir.join("subset40.csv"), subset).expect("write subset40.csv");
    std::fs::write(
        dir.join("start.json"),
        serde_json::to_string(&NAIVE_START).expect("json"),
    )
    .expect("write start.json");
    println!("data and start written to {}", dir.display());
    for (name, data) in [("40", subset), ("2400", all)] {
        let problem = BtdfProblem::new(data, &FitOptions::default()).expect("problem");
        let multi = fit_btdf(data, &FitOptions::default()).expect("fit");
        println!(
            "{name:>4} points, fit_btdf (multi-start, bounded): RSS {:.9e} {:?}",
            multi.report.rss, multi.report.termination
        );
        for bounded in [true, false] {
            let rep = fixed_start(&problem, bounded);
            println!(
                "{name:>4} points, naive start, {}: RSS {:.9e} {:?}, {} evaluations, x = {:?}",
                if bounded { "bounded" } else { "unbounded" },
                rep.rss,
                rep.termination,
                rep.n_evaluations,
                rep.params
            );
        }
    }
    println!("MGH: F at the end, ours vs the levenberg-marquardt crate (analytic Jacobians)");
    for p in MghProblem::ALL {
        let mgh = Mgh {
            problem: p,
            analytic: true,
        };
        let ours = lm::minimize(&mgh, &p.start(), &LmOptions::default());
        let (theirs, rep) = crate_minimize(mgh);
        println!(
            "  {:<20} ours {:.10e} ({:?}, {} ev) | crate {:.10e} ({:?}, {} ev)",
            p.name(),
            ours.rss,
            ours.termination,
            ours.n_evaluations,
            theirs,
            rep.termination,
            rep.number_of_evaluations
        );
    }
}

/// An MGH problem through the levenberg-marquardt crate's interface.
struct CrateProblem {
    p: Mgh,
    x: DVector<f64>,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for CrateProblem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;
    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }
    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        let mut r = vec![0.0; self.p.n_residuals()];
        self.p.residuals(self.x.as_slice(), &mut r)?;
        Some(DVector::from_vec(r))
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let (m, n) = (self.p.n_residuals(), self.p.n_params());
        let mut j = vec![0.0; m * n];
        self.p.jacobian(self.x.as_slice(), &mut j)?;
        Some(DMatrix::from_row_slice(m, n, &j))
    }
}

fn crate_minimize(p: Mgh) -> (f64, levenberg_marquardt::MinimizationReport<f64>) {
    let start = CrateProblem {
        p,
        x: DVector::from_vec(p.problem.start()),
    };
    let (done, rep) = LevenbergMarquardt::new().minimize(start);
    let f = done.residuals().map_or(f64::NAN, |r| r.norm_squared());
    (f, rep)
}

fn bench_btdf(c: &mut Criterion) {
    let (all, subset) = datasets();
    report_and_write(&all, &subset);
    let mut g = c.benchmark_group("btdf_fit");
    g.sample_size(30);
    g.bench_function("40_points", |b| {
        b.iter(|| fit_btdf(black_box(&subset), &FitOptions::default()))
    });
    g.bench_function("2400_points", |b| {
        b.iter(|| fit_btdf(black_box(&all), &FitOptions::default()))
    });
    for (name, data) in [("40", &subset), ("2400", &all)] {
        let problem = BtdfProblem::new(data, &FitOptions::default()).expect("problem");
        g.bench_function(format!("naive_start_unbounded_{name}"), |b| {
            b.iter(|| fixed_start(black_box(&problem), false))
        });
        g.bench_function(format!("naive_start_bounded_{name}"), |b| {
            b.iter(|| fixed_start(black_box(&problem), true))
        });
    }
    g.finish();
}

/// The backward-diffuse-lobe truth of the fit tests on the two layouts, 2 % noise.
fn global_datasets() -> [(&'static str, Vec<GonioSample>); 2] {
    let truth = WovenModel::baseline(WovenBtdfParams::from_products(
        0.012, 0.25, 0.40, -0.09, 0.87,
    ));
    let ogm = synth_measurement(
        &truth,
        &SynthOptions {
            seed: 7,
            ..SynthOptions::default()
        },
    );
    let klems = KlemsMatrix::from_fn(
        "Visible",
        KlemsDirection::TransmissionFront,
        &KlemsBasis::full(),
        |wi, wo| truth.eval(wi, wo),
    );
    let klems = with_relative_noise(klems.to_gonio_samples(), 0.02, 3);
    [("ogm3_2400", ogm), ("klems_full_21025", klems)]
}

fn bench_global(c: &mut Criterion) {
    let dir = out_dir();
    // Data weights (the objective scipy minimises too).
    let options = FitOptions {
        weighting: Weighting::Relative,
        ..FitOptions::default()
    };
    let sets = global_datasets();
    for (name, data) in &sets {
        write_gonio_csv(&dir.join(format!("global_{name}.csv")), data).expect("write csv");
        let f = fit_btdf(data, &options).expect("fit");
        println!(
            "global {name}: RSS {:.9e} {:?}, x = {:?} ({} basins)",
            f.report.rss, f.report.termination, f.report.params, f.scan.n_basins
        );
    }
    let mut g = c.benchmark_group("btdf_global");
    g.sample_size(10);
    for (name, data) in &sets {
        g.bench_function(*name, |b| b.iter(|| fit_btdf(black_box(data), &options)));
    }
    g.finish();
}

fn bench_mgh(c: &mut Criterion) {
    let mut g = c.benchmark_group("mgh");
    g.sample_size(30);
    for p in [
        MghProblem::Rosenbrock,
        MghProblem::Meyer,
        MghProblem::BrownBadlyScaled,
    ] {
        let mgh = Mgh {
            problem: p,
            analytic: true,
        };
        g.bench_function(format!("ours/{}", p.name()), |b| {
            b.iter(|| lm::minimize(black_box(&mgh), &p.start(), &LmOptions::default()))
        });
        g.bench_function(format!("levenberg_marquardt_crate/{}", p.name()), |b| {
            b.iter(|| crate_minimize(black_box(mgh)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_btdf, bench_global, bench_mgh);
criterion_main!(benches);

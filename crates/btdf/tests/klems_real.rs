//! The woven BTDF fitted to real Klems files (`../shared/data/klems/` from the repository root,
//! read in place; skipped with a message when the folder is absent, a failure under
//! `LACELAB_REQUIRE_SHARED=1`).
//!
//! The reference is scipy's `least_squares(method="trf", x_scale="jac")` from four starts on the
//! same model and residual (`crates/btdf/scripts/scipy_klems.py`, which prints these values):
//! the paper's model at the patch centres without a direct term, residual
//! (f − y)/max(y, 10⁻³·max y), bounds I_D, a_d, a_s ∈ [0, 1], g ∈ [−0.99, 0.999]. The metric is the
//! floored relative RMS, the RMS of that residual over the entries with y > 10⁻³·max y.

use std::path::PathBuf;

use lacelab_btdf::lm::LeastSquares;

use lacelab_btdf::{
    BelowFloor, BtdfProblem, DirectFit, FitOptions, KlemsDirection, KlemsMatrix, Observation,
    Weighting, fit_btdf_observations, read_klems_xml,
};

/// (file stem, scipy metric with the entries below the floor excluded, with them floored).
const SCIPY: [(&str, f64, f64); 5] = [
    ("hunter-douglas-urban-loft-river-stone", 0.6392, 0.6392),
    ("mermet-e-screen-5pct-white-white", 0.4151, 0.4151),
    ("nysan-greenscreen-eco-1pct-pewter", 0.4394, 0.4394),
    (
        "rollease-acmeda-silverscreen-2pct-dark-gray",
        0.2187,
        0.3995,
    ),
    ("roman-shade-flat-fold-genbsdf", 0.0645, 0.0645),
];

/// The shared Klems folder, or None (with a message) when it is absent and not required.
#[allow(clippy::print_stderr)]
fn shared_klems() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/klems");
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("LACELAB_REQUIRE_SHARED").as_deref() == Ok("1") {
        panic!(
            "LACELAB_REQUIRE_SHARED=1 but {} is absent (the real Klems files)",
            dir.display()
        );
    }
    eprintln!(
        "skipped: {} is absent (the real Klems files; set LACELAB_REQUIRE_SHARED=1 to fail instead)",
        dir.display()
    );
    None
}

fn transmission(dir: &std::path::Path, stem: &str) -> KlemsMatrix {
    let path = dir.join(format!("{stem}.xml.gz"));
    let bsdf = read_klems_xml(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bsdf.find(KlemsDirection::TransmissionFront, Some("Visible"))
        .unwrap_or_else(|| panic!("{}: no Visible Transmission Front", path.display()))
        .clone()
}

#[test]
fn the_centre_fit_reaches_the_scipy_reference_on_every_real_file() {
    let Some(dir) = shared_klems() else { return };
    for (stem, excluded, floored) in SCIPY {
        let m = transmission(&dir, stem);
        let obs: Vec<Observation> = m
            .to_gonio_samples()
            .iter()
            .map(Observation::point)
            .collect();
        for (below_floor, reference) in [
            (BelowFloor::Excluded, excluded),
            (BelowFloor::Floored, floored),
        ] {
            let f = fit_btdf_observations(
                &obs,
                &FitOptions {
                    direct: DirectFit::Off,
                    below_floor,
                    weighting: Weighting::Relative,
                    ..FitOptions::default()
                },
            )
            .expect("fit runs");
            assert!(
                f.rms_rel_floored <= 1.01 * reference,
                "{stem} ({below_floor:?}): floored relative RMS {} vs scipy {reference} ({:?}, {:?})",
                f.rms_rel_floored,
                f.report.termination,
                f.report.params
            );
            assert!(
                f.converged(),
                "{stem} ({below_floor:?}): {:?} {:?}",
                f.report.termination,
                f.report.optimality
            );
        }
    }
}

#[test]
fn the_patch_averaged_fit_with_the_direct_term_is_never_worse_than_the_centre_model() {
    let Some(dir) = shared_klems() else { return };
    for (stem, ..) in SCIPY {
        let m = transmission(&dir, stem);
        let centre_obs: Vec<Observation> = m
            .to_gonio_samples()
            .iter()
            .map(Observation::point)
            .collect();
        let patch_obs = m.to_observations(2, 3);
        // Data weights, so that both fits are judged by one objective.
        let options = FitOptions {
            weighting: Weighting::Relative,
            ..FitOptions::default()
        };
        let centre = fit_btdf_observations(
            &centre_obs,
            &FitOptions {
                direct: DirectFit::Off,
                ..options.clone()
            },
        )
        .expect("centre fit");
        let patch = fit_btdf_observations(&patch_obs, &options).expect("patch fit");
        assert!(patch.model.direct != lacelab_btdf::DirectModel::None);
        // The centre model (no direct term: openness 0) evaluated as patch averages.
        let problem = BtdfProblem::from_observations(&patch_obs, &options).expect("problem");
        let mut r = vec![0.0; problem.n_residuals()];
        problem
            .residuals(&problem.free_vector(&centre.model), &mut r)
            .expect("defined");
        let centre_rss: f64 = r.iter().map(|v| v * v).sum();
        assert!(
            patch.report.rss <= centre_rss * (1.0 + 1e-9),
            "{stem}: patch + direct RSS {} vs the centre model's {centre_rss} (floored relative RMS {} vs {})",
            patch.report.rss,
            patch.rms_rel_floored,
            centre.rms_rel_floored
        );
        assert!(patch.converged(), "{stem}: {:?}", patch.report.optimality);
    }
}

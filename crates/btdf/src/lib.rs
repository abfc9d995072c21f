//! Fabric optics for lacelab.
//!
//! The principal types are [`HenyeyGreenstein`] (the phase-function lobe), [`WovenBtdfParams`]
//! (the paper's eq. (3) woven-fabric BTDF) and [`BrdfParams`] (the reflection side); together
//! they summarise into an [`OpticalSummary`] ([`optical_summary`]), the handful of numbers the
//! impression analysis and the optic→motion model use. [`WovenModel`] is the woven BTDF with the
//! named extensions ([`GapModel`], [`PathLength`]) that the fit compares with the paper's
//! baseline, and [`BtdfLut`] is that BTDF baked into the 2D table the real-time renderer reads.
//! Measured data (goniometric CSV, Klems XML) and the Levenberg–Marquardt fit sit beside them.
//!
//! # Direction convention (written once, here)
//!
//! Local frame: the fabric lies in the xy plane, its front normal is +z. Both direction vectors
//! point *away* from the surface (pbrt style): `wi` points toward the light, `wo` toward the
//! viewer/detector. Light therefore propagates along `−wi`. Transmission means `wo.z` has the
//! opposite sign to `wi.z`.
//!
//! The Henyey–Greenstein angle θ is measured between the incident *propagation* direction `−wi`
//! and `wo` (θ = 0 forward): `cosθ = −wi·wo`, so `1 − cosθ = |wi + wo|²/2` (computed that way,
//! without cancellation). For the BTDF the lobe axis is the straight-through continuation `−wi`.
//!
//! Angles in files people read (goniometric CSV) are degrees: `theta_i` is measured from the
//! normal on the light side, `theta_o` from the normal on the outgoing side (so 0..90° for both
//! transmission and reflection), `phi_i`/`phi_o` are the azimuths of the vectors `wi` and `wo`.
//! Straight-through transmission and mirror reflection are both at `theta_o = theta_i`,
//! `phi_o = phi_i + 180°`.

// Models, LUT and summary.
mod brdf;
mod fabric_json;
mod hg;
mod lut;
mod params;
mod quad;
mod summary;
mod woven;

pub use fabric_json::{FabricJsonError, FabricOptics, parse_fabric_json, read_fabric_json};
pub use hg::{G_MAX, HenyeyGreenstein, Sample, orthonormal_basis};
pub use lut::{
    BtdfLut, DirectionSet, LutAccuracy, LutError, MAX_LUT_SIZE, lobe_width, measure_lut_error,
};
pub use params::{BrdfParams, MicrofacetDistribution, OpticalSummary, ParamError, WovenBtdfParams};
pub use summary::optical_summary;
pub use woven::{
    DirectModel, GapModel, PathLength, Side, WovenModel, direction_from_angles, hole_overlap,
    is_transmission,
};

// Measured data, Klems import, Levenberg–Marquardt and fitting.
mod brdf_fit;
mod error;
mod fit;
mod fit_common;
mod gonio;
mod klems;
pub mod lm;
pub mod mgh;
mod observe;
pub mod scan;
mod subset;
mod synth;
mod trust;

pub use brdf_fit::{
    BrdfFit, BrdfFitOptions, BrdfProblem, ROUGHNESS_MIN, fit_brdf, fit_brdf_observations,
};
pub use error::DataError;
pub use fit::{
    BelowFloor, BtdfFit, BtdfProblem, DirectFit, FitError, FitModel, FitOptions, FittedValue,
    G_BOUND, ScanSummary, StartOutcome, Weighting, fit_btdf, fit_btdf_observations,
};
pub use gonio::{
    GonioSample, SampleKind, parse_gonio_csv, read_gonio_csv, write_gonio_csv, write_gonio_csv_to,
};
pub use klems::{
    KlemsBasis, KlemsBsdf, KlemsDirection, KlemsLayout, KlemsMatrix, KlemsMatrixSummary,
    KlemsPatch, KlemsRing, KlemsSummary, MAX_KLEMS_XML_BYTES, parse_klems_xml, read_klems_xml,
    write_klems_xml,
};
pub use lm::{LmReport, Optimality, OptimalityStatus, Termination, Uncertainty};
pub use observe::{DirectProbe, Observation, Probe};
pub use subset::{angle_from_straight_through_deg, select_subset};
pub use synth::{
    SynthOptions, lace_like_truth, shade_like_truth, synth_grid, synth_measurement,
    with_relative_noise,
};
pub use trust::{
    BoundWarning, IncidenceResiduals, bound_warnings, hemispherical_by_quadrature,
    residuals_by_incidence,
};

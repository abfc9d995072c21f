//! The woven-fabric BTDF of the paper, eq. (3), as a full 4D function, and its named
//! extensions.
//!
//! # What `eval` returns
//!
//! A BTDF f(wi, wo) in 1/sr (directions as in the crate doc): transmitted radiance
//! dL_o = f·L_i·|cosθi|·dω_i. The transmitted fraction of the power arriving from `wi` is
//! T(wi) = ∫_{back} f·|cosθo| dωo ([`WovenBtdfParams::hemispherical_transmittance`]).
//!
//! # The baseline, eq. (3), read faithfully
//!
//! `I_out = I_D + k_d·I_in·e^{−τ}·ph_diff·ρ + k_s·I_in·e^{−τ}·ph_spec·ρ` with I_in = 1 and ph the
//! Henyey–Greenstein phase function (1/sr) of the angle θ between the straight-through direction
//! −wi and wo (cosθ = −wi·wo):
//!
//! f(wi, wo) = I_D + a_d·p(g_diff; θ) + a_s·p(g_spec; θ),  a_d = k_d·e^{−τ}·ρ, a_s = k_s·e^{−τ}·ρ,
//!
//! for transmission pairs (wi.z and wo.z of opposite sign), and 0 otherwise: this is a BTDF only,
//! the backward half of each HG lobe is discarded (not moved into the BRDF), so each k weighs the
//! whole-sphere lobe and a lobe transmits k·e^{−τ}·ρ·C(g) at normal incidence, C(g) =
//! [`HenyeyGreenstein::forward_cosine_fraction`].
//!
//! **Gap light I_D.** The paper adds I_D as a constant: the light that passes through the gaps
//! between yarns, without scattering. Faithfully, the baseline treats `gap_transmittance` as a
//! constant BTDF value in 1/sr, the same for every transmitted direction and every incidence
//! ([`GapModel::Uniform`]); it transmits π·I_D of the incident power at every incidence. This is
//! what the paper's formula says, not what gaps physically do (light through a gap continues
//! straight on, and a fabric of finite thickness closes its gaps at oblique incidence); with
//! g_diff → 0 the diffuse lobe is the constant 1/(4π) and I_D becomes collinear with a_d.
//!
//! The model is the same whichever side the light comes from (only |cosθi| enters).
//!
//! # Extensions ([`WovenModel`])
//!
//! - [`GapModel::Occluded`]: the gap light falls off with incidence as the open fraction of a
//!   layer whose gaps are `aspect` times narrower than the layer is thick,
//!   O(θi) = max(0, 1 − aspect·tanθi) (aspect = 0 is the baseline; aspect = 0.18 closes the gaps
//!   at 80°). Fabric shades lose most of their gap light between 0° and 80°.
//! - [`PathLength::Secant`]: the yarn attenuation follows the slant path through the layer,
//!   e^{−τ/|cosθi|} instead of e^{−τ}; grazing light is absorbed. This makes τ separable from
//!   k·ρ with data at several incidences. (Non-reciprocal: it uses the incident direction only.)
//!
//! Both are parameters of [`WovenModel`] with their own eval and gradient, so the fit can compare
//! the baseline with each extension on the same data.

use std::f64::consts::PI;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::hg::{HenyeyGreenstein, one_minus_cos};
use crate::params::{ParamError, WovenBtdfParams};

/// Which side of the fabric a direction in a goniometric file lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The front half-space, +z (the side of the front normal).
    Front,
    /// The back half-space, −z.
    Back,
}

/// Unit vector for a polar angle `theta_deg` measured from the normal *on the given side* and an
/// azimuth `phi_deg` (degrees, as in the goniometric CSV; see the crate doc):
/// (sinθ cosφ, sinθ sinφ, ±cosθ), + for [`Side::Front`].
///
/// For a transmission row, `wi = direction_from_angles(theta_i, phi_i, Side::Front)` and
/// `wo = direction_from_angles(theta_o, phi_o, Side::Back)`; for a reflection row both are
/// `Front`. Straight-through is then θo = θi, φo = φi + 180°.
pub fn direction_from_angles(theta_deg: f64, phi_deg: f64, side: Side) -> DVec3 {
    let (st, ct) = theta_deg.to_radians().sin_cos();
    let (sp, cp) = phi_deg.to_radians().sin_cos();
    let z = match side {
        Side::Front => ct,
        Side::Back => -ct,
    };
    DVec3::new(st * cp, st * sp, z)
}

/// True when `wi` and `wo` lie strictly on opposite sides of the fabric.
pub fn is_transmission(wi: DVec3, wo: DVec3) -> bool {
    wi.z * wo.z < 0.0
}

/// How the gap light I_D depends on the incidence (the shape over outgoing directions stays the
/// paper's uniform one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum GapModel {
    /// The paper: I_D at every incidence.
    #[default]
    Uniform,
    /// I_D·max(0, 1 − aspect·tanθi): the open fraction of gaps `aspect` = thickness / gap width
    /// (dimensionless, ≥ 0) seen at incidence θi. A fitted parameter of [`WovenModel`].
    Occluded { aspect: f64 },
}

/// The optical path through the yarn layer in the attenuation e^{−τ·path}.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PathLength {
    /// The paper: e^{−τ} whatever the incidence.
    #[default]
    Fixed,
    /// e^{−τ/|cosθi|}, the slant path of the incident light (|cosθi| floored at 1e-6).
    Secant,
}

/// The direct (unscattered) transmission: the light that passes the holes of the fabric without
/// touching a yarn and goes on straight through, −wi. As a BTDF it is a delta,
/// T_dir(θi)·δ(wo, −wi)/|cosθo|, so it is not part of [`WovenModel::eval`] (a point sample
/// never sees it); an observation over a finite outgoing region that holds −wi (a Klems
/// diagonal patch, a detector aperture around straight through) sees T_dir/Λ, Λ the region's
/// projected solid angle. [`WovenModel::hemispherical_transmittance`] includes it.
///
/// # Straight cylindrical holes
///
/// A layer of thickness t with holes of diameter D (aspect a = t/D, straight walls) and open
/// area fraction O at normal incidence. A ray at incidence θi that enters a hole at the point p
/// of its upper disc leaves the layer at p + t·tanθi·ê (ê the horizontal direction of travel)
/// and passes only if that point lies in the lower disc. The fraction of the upper disc that
/// passes is the overlap of two discs of radius R = D/2 whose centres are d = t·tanθi apart,
/// divided by πR²: the lens area 2R²·acos(d/2R) − (d/2)·√(4R² − d²), so with x = d/D = a·tanθi
///
/// T_dir(θi) = O·C(x),  C(x) = (2/π)·(acos x − x·√(1 − x²)) for x < 1, 0 beyond,
///
/// C(0) = 1, C ≈ 1 − 4x/π for small x, dC/dx = −(4/π)·√(1 − x²). It does not depend on the
/// azimuth (the holes are round), so the model stays a function of (θi, θ) alone; the holes
/// close at tanθi = 1/a. Tested against a Monte Carlo of rays through one hole.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DirectModel {
    /// No direct transmission (the paper's model; or data that cannot see it).
    #[default]
    None,
    /// Round straight holes: open fraction `openness` ∈ [0, 1] at normal incidence, `aspect`
    /// = layer thickness / hole diameter ≥ 0.
    Holes { openness: f64, aspect: f64 },
}

/// C(x) of [`DirectModel`] and dC/dx: the open fraction of a round straight hole whose exit is
/// shifted by x diameters.
pub fn hole_overlap(x: f64) -> (f64, f64) {
    let x = x.max(0.0);
    if x >= 1.0 {
        return (0.0, 0.0);
    }
    let s = (1.0 - x * x).sqrt();
    let two_over_pi = 2.0 / PI;
    (two_over_pi * (x.acos() - x * s), -2.0 * two_over_pi * s)
}

impl DirectModel {
    /// T_dir for |cosθi| = `cos_theta_i` and its derivatives with respect to (openness, aspect).
    pub fn transmittance_with_gradient(&self, cos_theta_i: f64) -> (f64, [f64; 2]) {
        match *self {
            DirectModel::None => (0.0, [0.0; 2]),
            DirectModel::Holes { openness, aspect } => {
                let mu = cos_theta_i.abs().clamp(MU_MIN, 1.0);
                let tan = (1.0 - mu * mu).max(0.0).sqrt() / mu;
                let (c, dc) = hole_overlap(aspect * tan);
                (openness * c, [c, openness * dc * tan])
            }
        }
    }

    /// T_dir(θi) for |cosθi| = `cos_theta_i`: the fraction of the incident power that passes
    /// straight through.
    pub fn transmittance(&self, cos_theta_i: f64) -> f64 {
        self.transmittance_with_gradient(cos_theta_i).0
    }
}

/// The woven BTDF with the chosen extensions. `WovenModel::baseline(p)` evaluates exactly as
/// `p.eval`.
///
/// Its parameter vector (for fitting) is the 7 fields of [`WovenBtdfParams`] in declaration
/// order followed by the extensions' own parameters ([`WovenModel::param_names`]): the gap
/// aspect, then the direct term's openness and hole aspect.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WovenModel {
    pub params: WovenBtdfParams,
    #[serde(default)]
    pub gap: GapModel,
    #[serde(default)]
    pub path_length: PathLength,
    /// The unscattered light through the holes (a delta straight through, not part of `eval`).
    #[serde(default)]
    pub direct: DirectModel,
}

/// |cosθi| below this is treated as this in the secant path and tanθi (keeps both finite).
const MU_MIN: f64 = 1e-6;

/// The most parameters a [`WovenModel`] has (7 + gap aspect + the direct term's two).
pub(crate) const MAX_PARAMS: usize = 10;

impl WovenModel {
    /// The paper's model: uniform gap light, fixed path.
    pub fn baseline(params: WovenBtdfParams) -> Self {
        Self {
            params,
            gap: GapModel::Uniform,
            path_length: PathLength::Fixed,
            direct: DirectModel::None,
        }
    }

    /// Checks the parameters ([`WovenBtdfParams::validate`]) and the extensions' own
    /// (`aspect` finite and ≥ 0; the direct term's openness in [0, 1] and hole aspect ≥ 0); the
    /// error names the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.params.validate()?;
        if let GapModel::Occluded { aspect } = self.gap
            && !(aspect >= 0.0 && aspect.is_finite())
        {
            return Err(ParamError::OutOfRange {
                field: "gap_aspect",
                value: aspect,
                expected: "a finite number >= 0",
            });
        }
        if let DirectModel::Holes { openness, aspect } = self.direct {
            if !(0.0..=1.0).contains(&openness) {
                return Err(ParamError::OutOfRange {
                    field: "direct_openness",
                    value: openness,
                    expected: "a number in [0, 1]",
                });
            }
            if !(aspect >= 0.0 && aspect.is_finite()) {
                return Err(ParamError::OutOfRange {
                    field: "hole_aspect",
                    value: aspect,
                    expected: "a finite number >= 0",
                });
            }
        }
        Ok(())
    }

    /// Index of the gap aspect in the parameter vector, if the model has one.
    fn gap_aspect_index(&self) -> Option<usize> {
        matches!(self.gap, GapModel::Occluded { .. }).then_some(7)
    }

    /// Index of the direct term's openness (the hole aspect follows it), if the model has one.
    fn direct_index(&self) -> Option<usize> {
        matches!(self.direct, DirectModel::Holes { .. })
            .then(|| 7 + usize::from(self.gap_aspect_index().is_some()))
    }

    /// Number of parameters: 7, plus 1 for [`GapModel::Occluded`], plus 2 for
    /// [`DirectModel::Holes`].
    pub fn n_params(&self) -> usize {
        7 + usize::from(self.gap_aspect_index().is_some())
            + 2 * usize::from(self.direct_index().is_some())
    }

    /// Names of the parameters in vector order.
    pub fn param_names(&self) -> Vec<&'static str> {
        let mut names = WovenBtdfParams::PARAM_NAMES.to_vec();
        if let GapModel::Occluded { .. } = self.gap {
            names.push("gap_aspect");
        }
        if let DirectModel::Holes { .. } = self.direct {
            names.extend(["direct_openness", "hole_aspect"]);
        }
        names
    }

    /// The parameters in vector order.
    pub fn param_vector(&self) -> Vec<f64> {
        let mut p = self.params.to_array().to_vec();
        if let GapModel::Occluded { aspect } = self.gap {
            p.push(aspect);
        }
        if let DirectModel::Holes { openness, aspect } = self.direct {
            p.extend([openness, aspect]);
        }
        p
    }

    /// The same model with parameters taken from `p` (vector order); missing trailing entries keep
    /// their current values, extra entries are ignored.
    pub fn with_param_vector(&self, p: &[f64]) -> Self {
        let mut base = self.params.to_array();
        for (b, v) in base.iter_mut().zip(p) {
            *b = *v;
        }
        let at =
            |i: Option<usize>, current: f64| i.and_then(|i| p.get(i).copied()).unwrap_or(current);
        let gap = match self.gap {
            GapModel::Uniform => GapModel::Uniform,
            GapModel::Occluded { aspect } => GapModel::Occluded {
                aspect: at(self.gap_aspect_index(), aspect),
            },
        };
        let direct = match self.direct {
            DirectModel::None => DirectModel::None,
            DirectModel::Holes { openness, aspect } => {
                let d = self.direct_index();
                DirectModel::Holes {
                    openness: at(d, openness),
                    aspect: at(d.map(|i| i + 1), aspect),
                }
            }
        };
        Self {
            params: WovenBtdfParams::from_array(base),
            gap,
            path_length: self.path_length,
            direct,
        }
    }

    /// The direct transmittance T_dir(θi) for |cosθi| = `cos_theta_i` ([`DirectModel`]).
    pub fn direct_transmittance(&self, cos_theta_i: f64) -> f64 {
        self.direct.transmittance(cos_theta_i)
    }

    /// T_dir(θi) and its gradient with respect to the parameter vector written into `grad`
    /// (entries other than the direct term's are set to 0; `grad` should have
    /// [`WovenModel::n_params`] entries).
    pub fn direct_transmittance_with_gradient(&self, cos_theta_i: f64, grad: &mut [f64]) -> f64 {
        grad.iter_mut().for_each(|g| *g = 0.0);
        let (t, d) = self.direct.transmittance_with_gradient(cos_theta_i);
        if let Some(i) = self.direct_index() {
            for (k, dk) in d.iter().enumerate() {
                if let Some(g) = grad.get_mut(i + k) {
                    *g = *dk;
                }
            }
        }
        t
    }

    /// Gap-light factor O(θi) for |cosθi| = `cos_theta_i`, and its derivative w.r.t. `aspect`.
    pub fn gap_factor(&self, cos_theta_i: f64) -> (f64, f64) {
        match self.gap {
            GapModel::Uniform => (1.0, 0.0),
            GapModel::Occluded { aspect } => {
                if aspect == 0.0 {
                    return (1.0, 0.0);
                }
                let mu = cos_theta_i.abs().clamp(MU_MIN, 1.0);
                let tan = (1.0 - mu * mu).max(0.0).sqrt() / mu;
                let open = 1.0 - aspect * tan;
                if open > 0.0 { (open, -tan) } else { (0.0, 0.0) }
            }
        }
    }

    /// Path-length multiplier of τ for |cosθi| = `cos_theta_i`: 1, or 1/max(|cosθi|, 1e-6).
    pub fn path_factor(&self, cos_theta_i: f64) -> f64 {
        match self.path_length {
            PathLength::Fixed => 1.0,
            PathLength::Secant => 1.0 / cos_theta_i.abs().clamp(MU_MIN, 1.0),
        }
    }

    /// The BTDF in 1/sr (see the module doc); 0 unless `wi`, `wo` are a transmission pair.
    pub fn eval(&self, wi: DVec3, wo: DVec3) -> f64 {
        if !is_transmission(wi, wo) {
            return 0.0;
        }
        self.eval_incidence_and_angle(wi.z, one_minus_cos(wi, wo))
    }

    /// The model as a function of the two variables it depends on: |cosθi| = `cos_theta_i` and
    /// the scattering angle from straight through, 1 − cosθ = `one_minus_cos` ∈ [0, 2].
    /// [`WovenModel::eval`] is this for transmission pairs; the LUT is baked from it (it is also
    /// defined where no transmission pair has that angle, which keeps interpolation smooth at
    /// the edge of the reachable region).
    pub fn eval_incidence_and_angle(&self, cos_theta_i: f64, one_minus_cos: f64) -> f64 {
        let p = &self.params;
        let p_d = HenyeyGreenstein::new(p.g_diff).eval_one_minus_cos(one_minus_cos);
        let p_s = HenyeyGreenstein::new(p.g_spec).eval_one_minus_cos(one_minus_cos);
        let (open, _) = self.gap_factor(cos_theta_i);
        let att = (-p.tau * self.path_factor(cos_theta_i)).exp();
        p.gap_transmittance * open + att * p.rho * (p.k_d * p_d + p.k_s * p_s)
    }

    /// The BTDF and its gradient with respect to the parameter vector
    /// ([`WovenModel::param_names`]) written into `grad` (which should have
    /// [`WovenModel::n_params`] entries; extra entries are left untouched). Analytic.
    pub fn eval_with_gradient(&self, wi: DVec3, wo: DVec3, grad: &mut [f64]) -> f64 {
        let mut local = [0.0; MAX_PARAMS];
        let value = self.eval_with_gradient_array(wi, wo, &mut local);
        for (g, l) in grad.iter_mut().zip(&local[..self.n_params()]) {
            *g = *l;
        }
        value
    }

    fn eval_with_gradient_array(&self, wi: DVec3, wo: DVec3, grad: &mut [f64; MAX_PARAMS]) -> f64 {
        *grad = [0.0; MAX_PARAMS];
        if !is_transmission(wi, wo) {
            return 0.0;
        }
        let p = &self.params;
        let omc = one_minus_cos(wi, wo);
        let (p_d, dp_d) = HenyeyGreenstein::new(p.g_diff).eval_and_dg_one_minus_cos(omc);
        let (p_s, dp_s) = HenyeyGreenstein::new(p.g_spec).eval_and_dg_one_minus_cos(omc);
        let (open, dopen) = self.gap_factor(wi.z);
        let path = self.path_factor(wi.z);
        let att = (-p.tau * path).exp();
        let lobes = p.k_d * p_d + p.k_s * p_s;
        let scattered = att * p.rho * lobes;
        grad[..7].copy_from_slice(&[
            open,
            att * p.rho * p_d,
            att * p.rho * p_s,
            -path * scattered,
            att * lobes,
            att * p.rho * p.k_d * dp_d,
            att * p.rho * p.k_s * dp_s,
        ]);
        if let Some(i) = self.gap_aspect_index() {
            grad[i] = p.gap_transmittance * dopen;
        }
        p.gap_transmittance * open + scattered
    }

    /// T(wi) = ∫_{back} f(wi, wo)·|cosθo| dωo + T_dir(θi), the transmitted fraction of the
    /// power arriving from `wi` (any side): π·I_D·O(θi) for the gap light plus, per lobe,
    /// k·ρ·e^{−τ·path}·[`HenyeyGreenstein::transmitted_cosine_fraction`], plus the direct
    /// transmittance ([`DirectModel`]).
    pub fn hemispherical_transmittance(&self, wi: DVec3) -> f64 {
        let p = &self.params;
        let mu = wi.z.abs() / wi.length();
        let (open, _) = self.gap_factor(mu);
        let att = (-p.tau * self.path_factor(mu)).exp();
        let t_d = HenyeyGreenstein::new(p.g_diff).transmitted_cosine_fraction(mu);
        let t_s = HenyeyGreenstein::new(p.g_spec).transmitted_cosine_fraction(mu);
        PI * p.gap_transmittance * open
            + att * p.rho * (p.k_d * t_d + p.k_s * t_s)
            + self.direct.transmittance(mu)
    }
}

impl WovenBtdfParams {
    /// The paper's eq. (3) as a BTDF in 1/sr (see the `woven` module doc for the exact reading,
    /// including the gap light): f = I_D + a_d·p(g_diff; θ) + a_s·p(g_spec; θ), cosθ = −wi·wo,
    /// for a transmission pair (wi.z·wo.z < 0), else 0. `wi`, `wo` unit, in the crate's
    /// convention.
    pub fn eval(&self, wi: DVec3, wo: DVec3) -> f64 {
        WovenModel::baseline(*self).eval(wi, wo)
    }

    /// [`WovenBtdfParams::eval`] and its analytic gradient with respect to the 7 fields in
    /// declaration order (gap_transmittance, k_d, k_s, tau, rho, g_diff, g_spec). The k_d, k_s,
    /// τ, ρ columns are linearly dependent (only a_d, a_s are identifiable). Zero for
    /// non-transmission pairs; the g entries are 0 where |g| is clamped (see `hg`).
    pub fn eval_with_gradient(&self, wi: DVec3, wo: DVec3) -> (f64, [f64; 7]) {
        let mut grad = [0.0; MAX_PARAMS];
        let value = WovenModel::baseline(*self).eval_with_gradient_array(wi, wo, &mut grad);
        let mut out = [0.0; 7];
        out.copy_from_slice(&grad[..7]);
        (value, out)
    }

    /// [`WovenBtdfParams::eval`] for a transmission row of a goniometric file (degrees; light on
    /// the front side, detector on the back; see [`direction_from_angles`]).
    pub fn eval_transmission_deg(
        &self,
        theta_i_deg: f64,
        phi_i_deg: f64,
        theta_o_deg: f64,
        phi_o_deg: f64,
    ) -> f64 {
        self.eval(
            direction_from_angles(theta_i_deg, phi_i_deg, Side::Front),
            direction_from_angles(theta_o_deg, phi_o_deg, Side::Back),
        )
    }

    /// T(wi) = ∫_{back} f·|cosθo| dωo for light from `wi`; in the baseline
    /// π·I_D + a_d·T_HG(g_diff, θi) + a_s·T_HG(g_spec, θi).
    pub fn hemispherical_transmittance(&self, wi: DVec3) -> f64 {
        WovenModel::baseline(*self).hemispherical_transmittance(wi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quad;
    use proptest::prelude::*;

    fn sample_params() -> WovenBtdfParams {
        WovenBtdfParams {
            gap_transmittance: 0.02,
            k_d: 0.3,
            k_s: 0.5,
            tau: 0.4,
            rho: 0.8,
            g_diff: 0.2,
            g_spec: 0.85,
        }
    }

    fn models() -> Vec<WovenModel> {
        let p = sample_params();
        vec![
            WovenModel::baseline(p),
            WovenModel {
                params: p,
                gap: GapModel::Occluded { aspect: 0.3 },
                path_length: PathLength::Fixed,
                direct: DirectModel::None,
            },
            WovenModel {
                params: p,
                gap: GapModel::Uniform,
                path_length: PathLength::Secant,
                direct: DirectModel::None,
            },
            WovenModel {
                params: p,
                gap: GapModel::Occluded { aspect: 0.15 },
                path_length: PathLength::Secant,
                direct: DirectModel::Holes {
                    openness: 0.06,
                    aspect: 0.4,
                },
            },
            WovenModel {
                params: p,
                gap: GapModel::Uniform,
                path_length: PathLength::Fixed,
                direct: DirectModel::Holes {
                    openness: 0.1,
                    aspect: 0.8,
                },
            },
        ]
    }

    #[test]
    fn direction_convention_matches_the_crate_doc() {
        let wi = direction_from_angles(30.0, 40.0, Side::Front);
        let straight = direction_from_angles(30.0, 220.0, Side::Back);
        assert!((straight + wi).length() < 1e-15);
        let mirror = direction_from_angles(30.0, 220.0, Side::Front);
        let reflected = DVec3::new(-wi.x, -wi.y, wi.z);
        assert!((mirror - reflected).length() < 1e-15);
        assert!((wi.length() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn baseline_is_eq3_written_out() {
        let p = sample_params();
        let wi = direction_from_angles(25.0, 10.0, Side::Front);
        let wo = direction_from_angles(40.0, 150.0, Side::Back);
        let cos_theta = -wi.dot(wo);
        let hg =
            |g: f64| (1.0 - g * g) / (4.0 * PI * (1.0 + g * g - 2.0 * g * cos_theta).powf(1.5));
        let expected = p.gap_transmittance
            + p.k_d * (-p.tau).exp() * hg(p.g_diff) * p.rho
            + p.k_s * (-p.tau).exp() * hg(p.g_spec) * p.rho;
        assert!((p.eval(wi, wo) - expected).abs() < 1e-12 * expected);
        assert_eq!(
            p.eval_transmission_deg(25.0, 10.0, 40.0, 150.0),
            p.eval(wi, wo)
        );
        // Reflection pairs are not the BTDF's.
        let wr = direction_from_angles(40.0, 150.0, Side::Front);
        assert_eq!(p.eval(wi, wr), 0.0);
        // Same from the back side.
        assert!((p.eval(-wi, -wo) - expected).abs() < 1e-12 * expected);
    }

    #[test]
    fn products_are_what_the_baseline_depends_on() {
        let p = sample_params();
        let q = WovenBtdfParams::from_products(
            p.gap_transmittance,
            p.a_d(),
            p.a_s(),
            p.g_diff,
            p.g_spec,
        );
        let wi = direction_from_angles(10.0, 0.0, Side::Front);
        for theta_o in [0.0, 10.0, 45.0, 80.0] {
            let wo = direction_from_angles(theta_o, 180.0, Side::Back);
            assert!((p.eval(wi, wo) - q.eval(wi, wo)).abs() < 1e-14);
        }
        // With the secant path, τ is no longer absorbed by the products at oblique incidence.
        let secant = |params| WovenModel {
            path_length: PathLength::Secant,
            ..WovenModel::baseline(params)
        };
        let wi = direction_from_angles(60.0, 0.0, Side::Front);
        let wo = direction_from_angles(60.0, 180.0, Side::Back);
        assert!((secant(p).eval(wi, wo) - secant(q).eval(wi, wo)).abs() > 1e-3);
    }

    fn check_gradient(model: &WovenModel, wi: DVec3, wo: DVec3) {
        let n = model.n_params();
        let mut grad = vec![0.0; n];
        let value = model.eval_with_gradient(wi, wo, &mut grad);
        assert!((value - model.eval(wi, wo)).abs() <= 1e-14 * value.max(1.0));
        let p0 = model.param_vector();
        for k in 0..n {
            let h = 1e-6 * p0[k].abs().max(1e-2);
            let mut plus = p0.clone();
            plus[k] += h;
            let mut minus = p0.clone();
            minus[k] -= h;
            let fd = (model.with_param_vector(&plus).eval(wi, wo)
                - model.with_param_vector(&minus).eval(wi, wo))
                / (2.0 * h);
            assert!(
                (grad[k] - fd).abs() <= 1e-6 * fd.abs().max(1e-4),
                "{:?} {}: analytic {} vs fd {fd}",
                model.gap,
                model.param_names()[k],
                grad[k]
            );
        }
    }

    #[test]
    fn gradient_matches_central_differences() {
        for model in models() {
            for (ti, pi, to, po) in [
                (0.0, 0.0, 0.0, 0.0),
                (20.0, 30.0, 25.0, 200.0),
                (45.0, 0.0, 45.0, 180.0),
                (60.0, 90.0, 10.0, 90.0),
                (75.0, 0.0, 70.0, 180.0),
            ] {
                let wi = direction_from_angles(ti, pi, Side::Front);
                let wo = direction_from_angles(to, po, Side::Back);
                check_gradient(&model, wi, wo);
            }
        }
        // The fixed-size baseline API agrees with the model's.
        let p = sample_params();
        let wi = direction_from_angles(20.0, 30.0, Side::Front);
        let wo = direction_from_angles(25.0, 200.0, Side::Back);
        let (v, g) = p.eval_with_gradient(wi, wo);
        let mut g2 = [0.0; 7];
        let v2 = WovenModel::baseline(p).eval_with_gradient(wi, wo, &mut g2);
        assert_eq!((v, g), (v2, g2));
        let wr = direction_from_angles(25.0, 200.0, Side::Front);
        assert_eq!(p.eval_with_gradient(wi, wr), (0.0, [0.0; 7]));
    }

    /// ∫_{back} f |cosθo| dωo by 2D Gauss–Legendre in (θo, φo), pieces refined near the lobe.
    fn brute_transmittance(model: &WovenModel, theta_i_deg: f64) -> f64 {
        let wi = direction_from_angles(theta_i_deg, 0.0, Side::Front);
        quad::integrate_composite(0.0, PI / 2.0, 24, |theta_o| {
            let (st, ct) = theta_o.sin_cos();
            quad::integrate_composite(0.0, 2.0 * PI, 24, |phi| {
                let wo = DVec3::new(st * phi.cos(), st * phi.sin(), -ct);
                model.eval(wi, wo)
            }) * ct
                * st
        }) + model.direct_transmittance(wi.z)
    }

    #[test]
    fn hemispherical_transmittance_matches_quadrature() {
        for model in models() {
            for theta_i in [0.0, 30.0, 60.0, 80.0] {
                let wi = direction_from_angles(theta_i, 0.0, Side::Front);
                let semi = model.hemispherical_transmittance(wi);
                let brute = brute_transmittance(&model, theta_i);
                assert!(
                    (semi - brute).abs() < 1e-5 * brute,
                    "{model:?} θi {theta_i}: {semi} vs {brute}"
                );
            }
        }
    }

    #[test]
    fn normal_incidence_transmittance_has_a_closed_form() {
        let p = sample_params();
        let c = |g| HenyeyGreenstein::new(g).forward_cosine_fraction();
        let expected = PI * p.gap_transmittance + p.a_d() * c(p.g_diff) + p.a_s() * c(p.g_spec);
        let t = p.hemispherical_transmittance(DVec3::Z);
        assert!((t - expected).abs() < 1e-12, "{t} vs {expected}");
        // Extensions change nothing at normal incidence but add the direct term's openness.
        for model in models() {
            let t2 = model.hemispherical_transmittance(DVec3::Z);
            let open = match model.direct {
                DirectModel::None => 0.0,
                DirectModel::Holes { openness, .. } => openness,
            };
            assert!((t2 - expected - open).abs() < 1e-12);
        }
    }

    #[test]
    fn validation_names_the_bad_field() {
        assert_eq!(models()[3].validate(), Ok(()));
        let mut m = models()[1];
        m.gap = GapModel::Occluded { aspect: -0.1 };
        let err = m.validate().expect_err("negative aspect");
        assert!(err.to_string().contains("gap_aspect"), "{err}");
        m = models()[0];
        m.params.g_spec = f64::NAN;
        let err = m.validate().expect_err("NaN g");
        assert!(err.to_string().contains("g_spec"), "{err}");
        m.params.g_spec = 0.5;
        m.params.tau = -1.0;
        assert!(m.validate().expect_err("τ < 0").to_string().contains("tau"));
        let mut m = models()[4];
        m.direct = DirectModel::Holes {
            openness: 1.5,
            aspect: 0.3,
        };
        assert!(
            m.validate()
                .expect_err("O > 1")
                .to_string()
                .contains("direct_openness")
        );
        m.direct = DirectModel::Holes {
            openness: 0.1,
            aspect: f64::NAN,
        };
        assert!(
            m.validate()
                .expect_err("NaN")
                .to_string()
                .contains("hole_aspect")
        );
    }

    /// Monte Carlo of the hole geometry: rays at incidence θ through one round straight hole of
    /// diameter 1 in a layer of thickness `aspect`, entry points uniform on the upper disc
    /// (seeded); the fraction whose exit point lies in the lower disc.
    fn hole_fraction_by_monte_carlo(aspect: f64, theta_deg: f64, phi_deg: f64, n: usize) -> f64 {
        let shift = aspect * theta_deg.to_radians().tan();
        let (dx, dy) = (
            shift * phi_deg.to_radians().cos(),
            shift * phi_deg.to_radians().sin(),
        );
        // A small LCG is enough for uniform points; the seed fixes the draw.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut inside, mut passed) = (0usize, 0usize);
        while inside < n {
            let (x, y) = (uniform() - 0.5, uniform() - 0.5);
            if x * x + y * y > 0.25 {
                continue;
            }
            inside += 1;
            let (ex, ey) = (x + dx, y + dy);
            if ex * ex + ey * ey <= 0.25 {
                passed += 1;
            }
        }
        passed as f64 / n as f64
    }

    #[test]
    fn round_holes_pass_what_a_monte_carlo_of_the_geometry_passes() {
        let n = 200_000;
        for (aspect, theta, phi) in [
            (0.5, 20.0f64, 0.0),
            (0.5, 50.0, 37.0),
            (1.2, 30.0, 120.0),
            (0.2, 70.0, 250.0),
            (2.0, 10.0, 300.0),
        ] {
            let direct = DirectModel::Holes {
                openness: 1.0,
                aspect,
            };
            let closed = direct.transmittance(theta.to_radians().cos());
            let mc = hole_fraction_by_monte_carlo(aspect, theta, phi, n);
            // Binomial standard error ≤ 0.5/√n ≈ 1.1e-3.
            assert!(
                (closed - mc).abs() < 4.5e-3,
                "aspect {aspect}, θ {theta}°: closed form {closed} vs Monte Carlo {mc}"
            );
        }
        // Closed at tanθ = 1/aspect, open at normal incidence, scaled by the openness.
        let d = DirectModel::Holes {
            openness: 0.07,
            aspect: 0.5,
        };
        assert!((d.transmittance(1.0) - 0.07).abs() < 1e-15);
        assert_eq!(d.transmittance((2.0f64).atan().cos() - 1e-9), 0.0);
        assert_eq!(DirectModel::None.transmittance(0.5), 0.0);
        let (c0, dc0) = hole_overlap(0.0);
        assert!((c0 - 1.0).abs() < 1e-15 && (dc0 + 4.0 / PI).abs() < 1e-15);
    }

    #[test]
    fn direct_gradient_matches_central_differences() {
        for model in &models()[3..] {
            let n = model.n_params();
            let p0 = model.param_vector();
            for theta in [0.0f64, 25.0, 50.0, 65.0] {
                let mu = theta.to_radians().cos();
                let mut grad = vec![0.0; n];
                let t = model.direct_transmittance_with_gradient(mu, &mut grad);
                assert_eq!(t, model.direct_transmittance(mu));
                for k in 0..n {
                    let h = 1e-6 * p0[k].abs().max(1e-2);
                    let (mut plus, mut minus) = (p0.clone(), p0.clone());
                    plus[k] += h;
                    minus[k] -= h;
                    let fd = (model.with_param_vector(&plus).direct_transmittance(mu)
                        - model.with_param_vector(&minus).direct_transmittance(mu))
                        / (2.0 * h);
                    assert!(
                        (grad[k] - fd).abs() <= 1e-6 * fd.abs().max(1e-4),
                        "θ {theta} {}: {} vs {fd}",
                        model.param_names()[k],
                        grad[k]
                    );
                }
            }
        }
    }

    #[test]
    fn occluded_gaps_close_at_the_cutoff_angle() {
        let model = WovenModel {
            gap: GapModel::Occluded { aspect: 0.18 },
            ..WovenModel::baseline(sample_params())
        };
        let mu = |deg: f64| deg.to_radians().cos();
        assert_eq!(model.gap_factor(1.0).0, 1.0);
        assert!((model.gap_factor(mu(45.0)).0 - 0.82).abs() < 1e-12);
        assert_eq!(model.gap_factor(mu(80.0)).0, 0.0);
        assert_eq!(model.gap_factor(0.0).0, 0.0);
    }

    #[test]
    fn serde_round_trip_and_defaults() {
        let model = models()[3];
        let json = serde_json::to_string(&model).expect("serialise");
        let back: WovenModel = serde_json::from_str(&json).expect("parse");
        assert_eq!(back, model);
        let only_params = format!(
            "{{\"params\": {}}}",
            serde_json::to_string(&sample_params()).expect("serialise")
        );
        let base: WovenModel = serde_json::from_str(&only_params).expect("parse");
        assert_eq!(base, WovenModel::baseline(sample_params()));
    }

    proptest! {
        #[test]
        fn eval_is_finite_and_nonnegative_everywhere(
            ti in 0.0f64..=90.0, pi in 0.0f64..360.0, to in 0.0f64..=90.0, po in 0.0f64..360.0,
            g_d in -1.0f64..=1.0, g_s in -1.0f64..=1.0, tau in 0.0f64..10.0, which in 0usize..5,
        ) {
            let mut model = models()[which];
            model.params.g_diff = g_d;
            model.params.g_spec = g_s;
            model.params.tau = tau;
            let wi = direction_from_angles(ti, pi, Side::Front);
            let wo = direction_from_angles(to, po, Side::Back);
            let mut grad = [0.0; MAX_PARAMS];
            let v = model.eval_with_gradient(wi, wo, &mut grad);
            prop_assert!(v.is_finite() && v >= 0.0, "f = {v}");
            prop_assert!(grad.iter().all(|g| g.is_finite()), "{grad:?}");
            let t = model.hemispherical_transmittance(wi);
            prop_assert!(t.is_finite() && t >= 0.0);
        }
    }
}

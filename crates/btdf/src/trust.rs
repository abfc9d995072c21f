//! What a user needs to trust a fit: residuals per incidence, parameters that sit on a bound,
//! and hemispherical values of the data by quadrature next to those of the fitted model.

use std::f64::consts::PI;

use serde::Serialize;

use crate::gonio::GonioSample;
use crate::lm::Bound;

/// Residual summary of the observations at one nominal incidence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IncidenceResiduals {
    pub theta_i_deg: f64,
    pub n_points: usize,
    /// Mean of (f − y)/y over the points with y > 0 (a sign tells a systematic misfit).
    pub mean_rel: f64,
    /// √mean((f − y)/y)² over the points with y > 0.
    pub rmse_rel: f64,
    /// Largest |f − y|/y.
    pub max_abs_rel: f64,
}

/// Per-incidence residual summary of predictions `f` against data `y` (grouped by θi to 0.01°,
/// in increasing θi).
pub fn residuals_by_incidence(
    theta_i_deg: &[f64],
    y: &[f64],
    f: &[f64],
) -> Vec<IncidenceResiduals> {
    let mut keys: Vec<i64> = theta_i_deg
        .iter()
        .map(|t| (t * 100.0).round() as i64)
        .collect();
    keys.sort_unstable();
    keys.dedup();
    keys.iter()
        .map(|&key| {
            let (mut n, mut s, mut s2, mut mx, mut n_rel) = (0, 0.0, 0.0, 0.0f64, 0usize);
            for ((t, &yk), &fk) in theta_i_deg.iter().zip(y).zip(f) {
                if (t * 100.0).round() as i64 != key {
                    continue;
                }
                n += 1;
                if yk > 0.0 {
                    let d = (fk - yk) / yk;
                    s += d;
                    s2 += d * d;
                    mx = mx.max(d.abs());
                    n_rel += 1;
                }
            }
            let nr = n_rel.max(1) as f64;
            IncidenceResiduals {
                theta_i_deg: key as f64 / 100.0,
                n_points: n,
                mean_rel: s / nr,
                rmse_rel: (s2 / nr).sqrt(),
                max_abs_rel: mx,
            }
        })
        .collect()
}

/// A fitted parameter that ended on (or within 10⁻⁶ of the range, or of 10⁻⁹ absolute, from)
/// one of its bounds: its standard error then describes a one-sided situation and the value
/// may be a limit, not an estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundWarning {
    pub name: &'static str,
    pub value: f64,
    pub bound: f64,
    /// "lower" or "upper".
    pub side: &'static str,
}

/// The parameters among `names`/`values` that sit on their `bounds`.
pub fn bound_warnings(
    names: &[&'static str],
    values: &[f64],
    bounds: &[Bound],
) -> Vec<BoundWarning> {
    let mut out = Vec::new();
    for ((&name, &value), b) in names.iter().zip(values).zip(bounds) {
        let span = if b.lower.is_finite() && b.upper.is_finite() {
            b.upper - b.lower
        } else {
            value.abs().max(1.0)
        };
        let tol = (1e-6 * span).max(1e-9);
        if b.lower.is_finite() && value - b.lower <= tol {
            out.push(BoundWarning {
                name,
                value,
                bound: b.lower,
                side: "lower",
            });
        } else if b.upper.is_finite() && b.upper - value <= tol {
            out.push(BoundWarning {
                name,
                value,
                bound: b.upper,
                side: "upper",
            });
        }
    }
    out
}

/// Hemispherical value (transmittance or reflectance) from the samples of one incidence by the
/// midpoint rule on their own grid: the distinct θo are rings bounded half-way to their
/// neighbours (0° and 90° at the ends); the samples of a ring share its projected solid angle
/// π(sin²θ_hi − sin²θ_lo) equally. Σ value × cell. `None` when no sample has this incidence.
pub fn hemispherical_by_quadrature(samples: &[GonioSample], theta_i_deg: f64) -> Option<f64> {
    let at: Vec<&GonioSample> = samples
        .iter()
        .filter(|s| (s.theta_i_deg - theta_i_deg).abs() < 1e-6)
        .collect();
    if at.is_empty() {
        return None;
    }
    let mut rings: Vec<f64> = at.iter().map(|s| s.theta_o_deg).collect();
    rings.sort_by(f64::total_cmp);
    rings.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let mut total = 0.0;
    for (k, &t) in rings.iter().enumerate() {
        let lo = if k == 0 {
            0.0
        } else {
            0.5 * (rings[k - 1] + t)
        };
        let hi = if k + 1 == rings.len() {
            90.0
        } else {
            0.5 * (t + rings[k + 1])
        };
        let s2 = |d: f64| d.to_radians().sin().powi(2);
        let ring_lambda = PI * (s2(hi) - s2(lo));
        let in_ring: Vec<&&GonioSample> = at
            .iter()
            .filter(|s| (s.theta_o_deg - t).abs() < 1e-9)
            .collect();
        let mean = in_ring.iter().map(|s| s.value).sum::<f64>() / in_ring.len() as f64;
        total += ring_lambda * mean;
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadrature_of_a_lambertian_sample_grid_is_its_albedo() {
        // f = 0.3/π on a 6° grid of θo: ∫ f cosθ dω = 0.3 exactly for any ring split.
        let mut s = Vec::new();
        for k in 0..15 {
            for j in 0..20 {
                s.push(GonioSample::transmission(
                    0.0,
                    0.0,
                    6.0 * k as f64,
                    18.0 * j as f64,
                    0.3 / PI,
                ));
            }
        }
        let t = hemispherical_by_quadrature(&s, 0.0).expect("incidence present");
        assert!((t - 0.3).abs() < 1e-12, "{t}");
        assert!(hemispherical_by_quadrature(&s, 12.0).is_none());
    }

    #[test]
    fn residual_summary_groups_by_incidence_and_signs_the_misfit() {
        let t = [0.0, 0.0, 12.0, 12.0];
        let y = [1.0, 2.0, 1.0, 1.0];
        let f = [1.1, 2.2, 0.9, 0.9];
        let r = residuals_by_incidence(&t, &y, &f);
        assert_eq!(r.len(), 2);
        assert!((r[0].mean_rel - 0.1).abs() < 1e-12);
        assert!((r[1].mean_rel + 0.1).abs() < 1e-12);
        assert_eq!(r[1].n_points, 2);
    }

    #[test]
    fn values_on_a_bound_are_flagged() {
        let w = bound_warnings(
            &["a", "b", "c"],
            &[0.0, 0.5, 0.9995],
            &[
                Bound::at_least(0.0),
                Bound::at_least(0.0),
                Bound::between(-0.9995, 0.9995),
            ],
        );
        assert_eq!(w.len(), 2);
        assert_eq!((w[0].name, w[0].side), ("a", "lower"));
        assert_eq!((w[1].name, w[1].side), ("c", "upper"));
    }
}

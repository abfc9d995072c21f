//! A generic Levenberg–Marquardt least-squares solver that returns a report.
//!
//! Minimises F(x) = Σ_k r_k(x)² for any model implementing [`LeastSquares`]. The step solves
//! the damped problem min ‖J h + r‖² + μ‖D h‖² by QR of the stacked matrix [J; √μ D] (no
//! normal equations, so badly scaled problems keep their precision), with Moré's scaling
//! D² = running maximum of diag(JᵀJ) and Nielsen's damping update. Box bounds are handled by
//! MINUIT's reparameterisation (the solver walks an unbounded internal variable); the
//! covariance is reported for the external parameters.
//!
//! Termination is explicit ([`Termination`]): only the `Converged*` reasons count as success.
//! A residual function that returns `None` marks parameters invalid: at the start that ends the
//! fit with [`Termination::InvalidStart`]; during the fit the step is rejected and damped.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// A least-squares problem: residuals and, optionally, their Jacobian.
pub trait LeastSquares {
    /// Number of parameters n.
    fn n_params(&self) -> usize;
    /// Number of residuals m.
    fn n_residuals(&self) -> usize;
    /// Write the residuals at `x` into `r` (length m). `None` when `x` is not a valid
    /// parameter vector (or the model cannot be evaluated there).
    fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()>;
    /// Write the Jacobian ∂r_k/∂x_j at `x` into `jac` row-major (`jac[k * n + j]`). Return
    /// `None` if there is no analytic Jacobian; the solver then uses forward differences.
    fn jacobian(&self, x: &[f64], jac: &mut [f64]) -> Option<()> {
        let _ = (x, jac);
        None
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The residuals are (numerically) zero.
    ConvergedZeroResidual,
    /// Relative reduction of F, actual and predicted, below `ftol`.
    ConvergedFtol,
    /// Relative step size below `xtol`.
    ConvergedXtol,
    /// Every Jacobian column is orthogonal to the residual vector to within `gtol`.
    ConvergedGtol,
    /// The evaluation budget ran out before a convergence test passed.
    LostPatience,
    /// The damping grew without bound and no step reduced F, although no convergence test
    /// passed (a kink, noise in the residuals, or a bound-limited valley).
    NoImprovementPossible,
    /// The residual function rejected the starting point.
    InvalidStart,
    /// Non-finite numbers appeared in the Jacobian or the linear algebra.
    Numerical,
}

impl Termination {
    pub fn converged(self) -> bool {
        matches!(
            self,
            Self::ConvergedZeroResidual
                | Self::ConvergedFtol
                | Self::ConvergedXtol
                | Self::ConvergedGtol
        )
    }
}

/// Box bounds for one parameter; either side may be infinite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bound {
    pub lower: f64,
    pub upper: f64,
}

impl Bound {
    pub const FREE: Self = Self {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
    };
    pub fn at_least(lower: f64) -> Self {
        Self {
            lower,
            upper: f64::INFINITY,
        }
    }
    pub fn between(lower: f64, upper: f64) -> Self {
        Self { lower, upper }
    }

    // MINUIT transforms: x = l − 1 + √(z²+1) (lower only), u + 1 − √(z²+1) (upper only),
    // l + (u−l)(sin z + 1)/2 (both). Each maps ℝ onto the closed interval.
    fn external(self, z: f64) -> f64 {
        match (self.lower.is_finite(), self.upper.is_finite()) {
            (false, false) => z,
            (true, false) => self.lower - 1.0 + (z * z + 1.0).sqrt(),
            (false, true) => self.upper + 1.0 - (z * z + 1.0).sqrt(),
            (true, true) => self.lower + (self.upper - self.lower) * 0.5 * (z.sin() + 1.0),
        }
    }
    fn d_external(self, z: f64) -> f64 {
        match (self.lower.is_finite(), self.upper.is_finite()) {
            (false, false) => 1.0,
            (true, false) => z / (z * z + 1.0).sqrt(),
            (false, true) => -z / (z * z + 1.0).sqrt(),
            (true, true) => (self.upper - self.lower) * 0.5 * z.cos(),
        }
    }
    /// `x` clamped into the interval and moved off a finite bound by a small margin.
    fn nudge_inside(self, x: f64) -> f64 {
        let x = x.clamp(self.lower, self.upper);
        let margin = if self.lower.is_finite() && self.upper.is_finite() {
            1e-6 * (self.upper - self.lower)
        } else {
            1e-6 * x.abs().max(1e-3)
        };
        if self.lower.is_finite() && x - self.lower < margin {
            self.lower + margin
        } else if self.upper.is_finite() && self.upper - x < margin {
            self.upper - margin
        } else {
            x
        }
    }

    fn internal(self, x: f64) -> f64 {
        // Inverse transforms, with x clamped into the interval first.
        let x = x.clamp(self.lower, self.upper);
        match (self.lower.is_finite(), self.upper.is_finite()) {
            (false, false) => x,
            (true, false) => ((x - self.lower + 1.0).powi(2) - 1.0).max(0.0).sqrt(),
            (false, true) => ((self.upper - x + 1.0).powi(2) - 1.0).max(0.0).sqrt(),
            (true, true) => (2.0 * (x - self.lower) / (self.upper - self.lower) - 1.0)
                .clamp(-1.0, 1.0)
                .asin(),
        }
    }
}

/// Solver settings. The defaults are MINPACK's (tolerances √ε-ish) with a budget of
/// 200·(n+1) residual evaluations.
#[derive(Debug, Clone, PartialEq)]
pub struct LmOptions {
    pub ftol: f64,
    pub xtol: f64,
    pub gtol: f64,
    /// Maximum residual evaluations (Jacobian evaluations by differences count as n).
    pub max_evaluations: usize,
    /// Per-parameter bounds; `None` = unbounded.
    pub bounds: Option<Vec<Bound>>,
    /// Initial damping relative to the scaling.
    pub initial_damping: f64,
    /// Compute the covariance at the end (one more Jacobian and an SVD). Multi-start callers
    /// switch it off for the starts and call [`uncertainty_at`] for the winner.
    pub uncertainty: bool,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            ftol: 1e-12,
            xtol: 1e-12,
            gtol: 1e-12,
            max_evaluations: 0,
            bounds: None,
            initial_damping: 1e-3,
            uncertainty: true,
        }
    }
}

/// Covariance at the optimum, or why it is not available.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Uncertainty {
    /// cov = s²(JᵀJ)⁻¹ with s² = RSS/(m−n), from the SVD of J at the optimum.
    Estimated {
        /// Residual variance s².
        residual_variance: f64,
        /// n×n covariance, row-major rows.
        covariance: Vec<Vec<f64>>,
        /// √diag(cov).
        standard_errors: Vec<f64>,
        /// σ_max/σ_min of J (scaled by column norms): large means nearly unidentifiable.
        condition_number: f64,
    },
    /// J is rank deficient (or m ≤ n): some parameter combination is not determined.
    Unavailable { reason: String },
}

impl Uncertainty {
    pub fn standard_errors(&self) -> Option<&[f64]> {
        match self {
            Self::Estimated {
                standard_errors, ..
            } => Some(standard_errors),
            Self::Unavailable { .. } => None,
        }
    }

    /// Correlation matrix from the covariance.
    pub fn correlation(&self) -> Option<Vec<Vec<f64>>> {
        match self {
            Self::Estimated {
                covariance,
                standard_errors,
                ..
            } => Some(
                covariance
                    .iter()
                    .enumerate()
                    .map(|(i, row)| {
                        row.iter()
                            .enumerate()
                            .map(|(j, c)| c / (standard_errors[i] * standard_errors[j]))
                            .collect()
                    })
                    .collect(),
            ),
            Self::Unavailable { .. } => None,
        }
    }
}

/// The outcome of a fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LmReport {
    /// Best parameters found (the start when `InvalidStart`).
    pub params: Vec<f64>,
    pub termination: Termination,
    /// Residual evaluations, including those spent on finite differences.
    pub n_evaluations: usize,
    /// Jacobian evaluations (analytic or by differences).
    pub n_jacobians: usize,
    /// Accepted steps.
    pub n_iterations: usize,
    /// Σ r² at `params` (∞ when `InvalidStart`).
    pub rss: f64,
    pub n_residuals: usize,
    pub uncertainty: Uncertainty,
}

impl LmReport {
    pub fn converged(&self) -> bool {
        self.termination.converged()
    }
    /// √(RSS/m).
    pub fn rmse(&self) -> f64 {
        (self.rss / self.n_residuals.max(1) as f64).sqrt()
    }
}

/// Internal view of a problem: internal variables z ↦ external x through the bounds.
struct Wrapped<'a, P: LeastSquares> {
    problem: &'a P,
    bounds: Vec<Bound>,
    n: usize,
    m: usize,
    evaluations: usize,
}

impl<P: LeastSquares> Wrapped<'_, P> {
    fn external(&self, z: &[f64]) -> Vec<f64> {
        z.iter()
            .zip(&self.bounds)
            .map(|(&z, b)| b.external(z))
            .collect()
    }

    fn residuals(&mut self, x: &[f64], r: &mut [f64]) -> Option<()> {
        self.evaluations += 1;
        self.problem.residuals(x, r)?;
        r.iter().all(|v| v.is_finite()).then_some(())
    }

    /// Jacobian w.r.t. the external x (analytic or forward differences staying in bounds).
    fn jacobian_x(&mut self, x: &[f64], r: &[f64]) -> Option<DMatrix<f64>> {
        let (m, n) = (self.m, self.n);
        let mut buf = vec![0.0; m * n];
        if self.problem.jacobian(x, &mut buf).is_some() {
            return Some(DMatrix::from_row_slice(m, n, &buf));
        }
        let mut jac = DMatrix::zeros(m, n);
        let mut xp = x.to_vec();
        let mut rp = vec![0.0; m];
        for j in 0..n {
            let b = self.bounds[j];
            let mut h = f64::EPSILON.sqrt() * x[j].abs().max(1e-8);
            if x[j] + h > b.upper {
                h = -h; // step inward from an upper bound
            }
            xp[j] = x[j] + h;
            let h = xp[j] - x[j]; // the step actually represented
            self.residuals(&xp, &mut rp)?;
            for k in 0..m {
                jac[(k, j)] = (rp[k] - r[k]) / h;
            }
            xp[j] = x[j];
        }
        Some(jac)
    }
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Minimise Σ r(x)² from `x0`.
pub fn minimize<P: LeastSquares>(problem: &P, x0: &[f64], options: &LmOptions) -> LmReport {
    let n = problem.n_params();
    let m = problem.n_residuals();
    assert_eq!(x0.len(), n, "start vector has the wrong length");
    let bounds = options
        .bounds
        .clone()
        .unwrap_or_else(|| vec![Bound::FREE; n]);
    assert_eq!(bounds.len(), n, "bounds have the wrong length");
    let max_evaluations = if options.max_evaluations == 0 {
        200 * (n + 1)
    } else {
        options.max_evaluations
    };
    let mut w = Wrapped {
        problem,
        bounds,
        n,
        m,
        evaluations: 0,
    };
    // A start on a bound has dx/dz = 0 there and could never leave it: move it inside.
    let x0: Vec<f64> = x0
        .iter()
        .zip(&w.bounds)
        .map(|(&x, b)| b.nudge_inside(x))
        .collect();
    let mut z: Vec<f64> = x0
        .iter()
        .zip(&w.bounds)
        .map(|(&x, b)| b.internal(x))
        .collect();
    let mut x = w.external(&z);
    let mut r = vec![0.0; m];
    let fail = |termination, x: Vec<f64>, w: &Wrapped<P>, rss| LmReport {
        params: x,
        termination,
        n_evaluations: w.evaluations,
        n_jacobians: 0,
        n_iterations: 0,
        rss,
        n_residuals: m,
        uncertainty: Uncertainty::Unavailable {
            reason: "no optimum".into(),
        },
    };
    if w.residuals(&x, &mut r).is_none() {
        return fail(Termination::InvalidStart, x0, &w, f64::INFINITY);
    }
    let mut f = sum_sq(&r);
    let mut n_jacobians = 0;
    let mut n_iterations = 0;
    let mut mu = options.initial_damping;
    let mut nu = 2.0;
    let mut diag = vec![0.0f64; n];
    let mut r_trial = vec![0.0; m];

    let termination = 'outer: loop {
        if f == 0.0 {
            break Termination::ConvergedZeroResidual;
        }
        // Jacobian in internal variables: J_z = J_x · diag(dx/dz).
        let Some(mut jac) = w.jacobian_x(&x, &r) else {
            break Termination::Numerical;
        };
        n_jacobians += 1;
        for j in 0..n {
            let d = w.bounds[j].d_external(z[j]);
            for k in 0..m {
                jac[(k, j)] *= d;
            }
        }
        if jac.iter().any(|v| !v.is_finite()) {
            break Termination::Numerical;
        }
        let rv = DVector::from_column_slice(&r);
        let grad = jac.transpose() * &rv; // ½∇F
        // Gradient test: cosine between r and every column of J.
        let rnorm = f.sqrt();
        let mut gmax: f64 = 0.0;
        for j in 0..n {
            let cn = jac.column(j).norm();
            diag[j] = diag[j].max(cn * cn);
            if cn > 0.0 {
                gmax = gmax.max(grad[j].abs() / (cn * rnorm));
            }
        }
        if gmax <= options.gtol {
            break Termination::ConvergedGtol;
        }
        for d in &mut diag {
            if *d == 0.0 {
                *d = 1.0;
            }
        }
        // QR of J once per Jacobian: ‖J h + r‖² = ‖R h + Qᵀr‖² + const, so each damping
        // trial only needs the small stacked system [R; √μ D] h = [−Qᵀr; 0] (MINPACK's way).
        let k_rows = m.min(n);
        let qr = jac.clone().qr();
        let r_factor = qr.r();
        let mut qtr = rv.clone();
        qr.q_tr_mul(&mut qtr);
        // Inner loop: find an acceptable damping.
        loop {
            if w.evaluations >= max_evaluations {
                break 'outer Termination::LostPatience;
            }
            let mut a = DMatrix::zeros(k_rows + n, n);
            a.view_mut((0, 0), (k_rows, n)).copy_from(&r_factor);
            for j in 0..n {
                a[(k_rows + j, j)] = (mu * diag[j]).sqrt();
            }
            let mut b = DVector::zeros(k_rows + n);
            for k in 0..k_rows {
                b[k] = -qtr[k];
            }
            let small = a.qr();
            let mut qtb = b;
            small.q_tr_mul(&mut qtb);
            let Some(h) = small
                .r()
                .solve_upper_triangular(&qtb.rows(0, n).into_owned())
            else {
                break 'outer Termination::Numerical;
            };
            if h.iter().any(|v| !v.is_finite()) {
                break 'outer Termination::Numerical;
            }
            // A two-sided bound maps z through sin: near the bound dx/dz → 0, so the step in
            // z can be huge and wrap around to the far side. Limit it to 1 rad (scaling the
            // whole step keeps it a descent direction).
            let mut h = h;
            let mut worst: f64 = 1.0;
            for (hj, b) in h.iter().zip(&w.bounds) {
                if b.lower.is_finite() && b.upper.is_finite() {
                    worst = worst.max(hj.abs());
                }
            }
            if worst > 1.0 {
                h /= worst;
            }
            // Predicted reduction of F = Σr²: ‖r‖² − ‖r + J h‖².
            let jh = &jac * &h;
            let predicted = -(2.0 * rv.dot(&jh) + jh.norm_squared());
            let z_trial: Vec<f64> = z.iter().zip(h.iter()).map(|(a, b)| a + b).collect();
            let x_trial = w.external(&z_trial);
            let f_trial = match w.residuals(&x_trial, &mut r_trial) {
                Some(()) => sum_sq(&r_trial),
                None => f64::INFINITY,
            };
            let actual = f - f_trial;
            let rho = if predicted > 0.0 {
                actual / predicted
            } else {
                -1.0
            };
            let dnorm = h
                .iter()
                .zip(&diag)
                .map(|(h, d)| h * h * d)
                .sum::<f64>()
                .sqrt();
            let znorm = z
                .iter()
                .zip(&diag)
                .map(|(z, d)| z * z * d)
                .sum::<f64>()
                .sqrt();
            if rho > 1e-4 {
                z = z_trial;
                x = x_trial;
                std::mem::swap(&mut r, &mut r_trial);
                let f_old = f;
                f = f_trial;
                n_iterations += 1;
                mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                if f == 0.0 {
                    break 'outer Termination::ConvergedZeroResidual;
                }
                if actual / f_old <= options.ftol && predicted / f_old <= options.ftol && rho <= 2.0
                {
                    break 'outer Termination::ConvergedFtol;
                }
                if dnorm <= options.xtol * (znorm + options.xtol) {
                    break 'outer Termination::ConvergedXtol;
                }
                break;
            }
            // Rejected step: the relative tests still apply (a step this small that cannot
            // reduce F means x is converged to the precision of the arithmetic).
            if predicted >= 0.0 && predicted / f <= options.ftol && actual.abs() / f <= options.ftol
            {
                break 'outer Termination::ConvergedFtol;
            }
            if dnorm <= options.xtol * (znorm + options.xtol) {
                break 'outer Termination::ConvergedXtol;
            }
            mu *= nu;
            nu *= 2.0;
            if !mu.is_finite() || mu > 1e30 {
                break 'outer Termination::NoImprovementPossible;
            }
        }
    };
    let uncertainty = if termination == Termination::Numerical {
        Uncertainty::Unavailable {
            reason: "numerical failure".into(),
        }
    } else if !options.uncertainty {
        Uncertainty::Unavailable {
            reason: "not requested".into(),
        }
    } else {
        covariance(&mut w, &x, &r, f)
    };
    LmReport {
        params: x,
        termination,
        n_evaluations: w.evaluations,
        n_jacobians,
        n_iterations,
        rss: f,
        n_residuals: m,
        uncertainty,
    }
}

/// The covariance [`minimize`] reports, computed at `x` (e.g. the winner of a multi-start run
/// with `uncertainty: false`). `bounds` only steer the finite differences inward.
pub fn uncertainty_at<P: LeastSquares>(
    problem: &P,
    x: &[f64],
    bounds: Option<&[Bound]>,
) -> Uncertainty {
    let (n, m) = (problem.n_params(), problem.n_residuals());
    let mut w = Wrapped {
        problem,
        bounds: bounds.map_or_else(|| vec![Bound::FREE; n], <[Bound]>::to_vec),
        n,
        m,
        evaluations: 0,
    };
    let mut r = vec![0.0; m];
    if w.residuals(x, &mut r).is_none() {
        return Uncertainty::Unavailable {
            reason: "the residuals are not defined at these parameters".into(),
        };
    }
    let rss = sum_sq(&r);
    covariance(&mut w, x, &r, rss)
}

/// s²(JᵀJ)⁻¹ in the external parameters from the SVD of the column-scaled Jacobian.
fn covariance<P: LeastSquares>(w: &mut Wrapped<P>, x: &[f64], r: &[f64], rss: f64) -> Uncertainty {
    let (m, n) = (w.m, w.n);
    if m <= n {
        return Uncertainty::Unavailable {
            reason: format!("{m} residuals for {n} parameters: no degrees of freedom"),
        };
    }
    let Some(mut jac) = w.jacobian_x(x, r) else {
        return Uncertainty::Unavailable {
            reason: "Jacobian not available at the optimum".into(),
        };
    };
    // Scale columns to unit norm so the rank test is about directions, not units.
    let mut scale = vec![1.0; n];
    for (j, sc) in scale.iter_mut().enumerate() {
        let c = jac.column(j).norm();
        if c == 0.0 || !c.is_finite() {
            return Uncertainty::Unavailable {
                reason: format!("the residuals do not depend on parameter {j} at the optimum"),
            };
        }
        *sc = c;
        jac.column_mut(j).scale_mut(1.0 / c);
    }
    let svd = jac.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Uncertainty::Unavailable {
            reason: "SVD failed".into(),
        };
    };
    let s = &svd.singular_values;
    let smax = s.max();
    let smin = s.min();
    // Written so that a NaN singular value also lands here.
    if smin.is_nan() || smin <= smax * 1e-10 {
        return Uncertainty::Unavailable {
            reason: format!(
                "Jacobian is rank deficient at the optimum (σ_min/σ_max = {:.1e}): a parameter combination is not identifiable",
                smin / smax
            ),
        };
    }
    let s2 = rss / (m - n) as f64;
    let mut cov = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            let mut c = 0.0;
            for k in 0..n {
                c += v_t[(k, i)] * v_t[(k, j)] / (s[k] * s[k]);
            }
            cov[i][j] = s2 * c / (scale[i] * scale[j]);
        }
    }
    let standard_errors = (0..n).map(|i| cov[i][i].max(0.0).sqrt()).collect();
    Uncertainty::Estimated {
        residual_variance: s2,
        covariance: cov,
        standard_errors,
        condition_number: smax / smin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mgh::{Mgh, MghProblem};

    /// The minimum (of the published ones) that F reached, if any, to a relative 1e-6
    /// (absolute 1e-10 for zero minima).
    fn reached(p: MghProblem, rss: f64) -> Option<f64> {
        p.known_minima().iter().copied().find(|&fmin| {
            if fmin == 0.0 {
                rss < 1e-10
            } else {
                ((rss - fmin) / fmin).abs() < 1e-6
            }
        })
    }

    #[test]
    fn solves_the_mgh_problems_from_their_standard_starts() {
        for analytic in [true, false] {
            for p in MghProblem::ALL {
                let problem = Mgh {
                    problem: p,
                    analytic,
                };
                let rep = minimize(&problem, &p.start(), &LmOptions::default());
                assert!(
                    rep.converged(),
                    "{} (analytic {analytic}): {rep:?}",
                    p.name()
                );
                let fmin = reached(p, rep.rss);
                assert!(
                    fmin.is_some(),
                    "{} (analytic {analytic}) ended at F = {}",
                    p.name(),
                    rep.rss
                );
                // From the standard start the global minimum is expected everywhere except
                // Freudenstein–Roth, whose standard start leads LM into the local minimum.
                if p == MghProblem::FreudensteinRoth {
                    assert_eq!(fmin, Some(48.984_253_679_24), "F-R: {}", rep.rss);
                    assert!((rep.params[0] - 11.4128).abs() < 1e-3, "{:?}", rep.params);
                    assert!((rep.params[1] + 0.896805).abs() < 1e-4, "{:?}", rep.params);
                } else {
                    assert_eq!(fmin, Some(p.known_minima()[0]), "{}: {}", p.name(), rep.rss);
                }
            }
        }
    }

    #[test]
    fn known_minimisers_are_found() {
        let rep = minimize(
            &Mgh {
                problem: MghProblem::Meyer,
                analytic: true,
            },
            &MghProblem::Meyer.start(),
            &LmOptions::default(),
        );
        let expect = [0.005_609_636_471, 6_181.346_346, 345.223_635_2];
        for (a, b) in rep.params.iter().zip(expect) {
            assert!(((a - b) / b).abs() < 1e-6, "{:?}", rep.params);
        }
        let rep = minimize(
            &Mgh {
                problem: MghProblem::BrownBadlyScaled,
                analytic: true,
            },
            &[1.0, 1.0],
            &LmOptions::default(),
        );
        assert!(
            (rep.params[0] - 1e6).abs() < 1e-6 && (rep.params[1] - 2e-6).abs() < 1e-18,
            "{:?}",
            rep.params
        );
    }

    #[test]
    fn running_out_of_evaluations_is_not_success() {
        let opts = LmOptions {
            max_evaluations: 5,
            ..LmOptions::default()
        };
        let rep = minimize(
            &Mgh {
                problem: MghProblem::Rosenbrock,
                analytic: true,
            },
            &[-1.2, 1.0],
            &opts,
        );
        assert_eq!(rep.termination, Termination::LostPatience);
        assert!(!rep.converged());
        assert!(
            rep.rss > 1e-3,
            "5 evaluations should not solve Rosenbrock: {}",
            rep.rss
        );
    }

    struct Invalid;
    impl LeastSquares for Invalid {
        fn n_params(&self) -> usize {
            1
        }
        fn n_residuals(&self) -> usize {
            2
        }
        fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()> {
            // log model: defined only for x > 0.
            if x[0] <= 0.0 {
                return None;
            }
            r[0] = x[0].ln() - 1.0;
            r[1] = x[0].ln() - 1.2;
            Some(())
        }
    }

    #[test]
    fn invalid_start_stops_cleanly() {
        let rep = minimize(&Invalid, &[-1.0], &LmOptions::default());
        assert_eq!(rep.termination, Termination::InvalidStart);
        assert!(!rep.converged());
        assert!(rep.rss.is_infinite());
    }

    #[test]
    fn invalid_region_during_the_fit_is_avoided() {
        // From x = 0.01 a full Gauss–Newton step overshoots to negative x; the solver must
        // reject it and still find x = e^1.1.
        let rep = minimize(&Invalid, &[0.01], &LmOptions::default());
        assert!(rep.converged(), "{rep:?}");
        assert!((rep.params[0] - 1.1f64.exp()).abs() < 1e-8);
    }

    /// Straight line y = a + b t with known noise: the covariance must match the closed form
    /// σ²(XᵀX)⁻¹ of ordinary least squares.
    struct Line {
        t: Vec<f64>,
        y: Vec<f64>,
    }
    impl LeastSquares for Line {
        fn n_params(&self) -> usize {
            2
        }
        fn n_residuals(&self) -> usize {
            self.t.len()
        }
        fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()> {
            for ((r, t), y) in r.iter_mut().zip(&self.t).zip(&self.y) {
                *r = x[0] + x[1] * t - y;
            }
            Some(())
        }
    }

    #[test]
    fn covariance_matches_ordinary_least_squares() {
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.5).collect();
        // Deterministic "noise".
        let y: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, t)| 1.0 + 2.0 * t + 0.1 * ((i * 7 % 5) as f64 - 2.0))
            .collect();
        let line = Line {
            t: t.clone(),
            y: y.clone(),
        };
        let rep = minimize(&line, &[0.0, 0.0], &LmOptions::default());
        assert!(rep.converged());
        let n = t.len() as f64;
        let (st, stt) = (t.iter().sum::<f64>(), t.iter().map(|t| t * t).sum::<f64>());
        let (sy, sty) = (
            y.iter().sum::<f64>(),
            t.iter().zip(&y).map(|(t, y)| t * y).sum::<f64>(),
        );
        let det = n * stt - st * st;
        let b = (n * sty - st * sy) / det;
        let a = (sy - b * st) / n;
        // The ftol test stops once F is flat to 1e-12, i.e. x within ~1e-6 standard errors.
        let se = rep
            .uncertainty
            .standard_errors()
            .expect("estimated")
            .to_vec();
        assert!(
            (rep.params[0] - a).abs() < 1e-5 * se[0],
            "{} vs {a}, se {}",
            rep.params[0],
            se[0]
        );
        assert!(
            (rep.params[1] - b).abs() < 1e-5 * se[1],
            "{} vs {b}, se {}",
            rep.params[1],
            se[1]
        );
        let s2 = rep.rss / (n - 2.0);
        let Uncertainty::Estimated { covariance, .. } = &rep.uncertainty else {
            panic!("expected a covariance: {:?}", rep.uncertainty);
        };
        let expect = [
            [s2 * stt / det, -s2 * st / det],
            [-s2 * st / det, s2 * n / det],
        ];
        for i in 0..2 {
            for j in 0..2 {
                // Forward-difference Jacobian: ~1e-8 relative error, squared into cov.
                assert!(
                    (covariance[i][j] - expect[i][j]).abs() < 1e-6 * expect[i][i].abs(),
                    "{covariance:?}"
                );
            }
        }
    }

    #[test]
    fn uncertainty_at_matches_the_report() {
        let p = Mgh {
            problem: MghProblem::Meyer,
            analytic: true,
        };
        let rep = minimize(&p, &MghProblem::Meyer.start(), &LmOptions::default());
        assert_eq!(uncertainty_at(&p, &rep.params, None), rep.uncertainty);
        let quiet = minimize(
            &p,
            &MghProblem::Meyer.start(),
            &LmOptions {
                uncertainty: false,
                ..LmOptions::default()
            },
        );
        assert!(matches!(quiet.uncertainty, Uncertainty::Unavailable { .. }));
        assert_eq!(quiet.params, rep.params);
    }

    #[test]
    fn rank_deficient_jacobian_reports_no_covariance() {
        // Powell singular: J is singular at the solution.
        let rep = minimize(
            &Mgh {
                problem: MghProblem::PowellSingular,
                analytic: true,
            },
            &MghProblem::PowellSingular.start(),
            &LmOptions::default(),
        );
        assert!(
            matches!(rep.uncertainty, Uncertainty::Unavailable { .. }),
            "{:?}",
            rep.uncertainty
        );
    }

    #[test]
    fn bounds_are_respected_and_active_bounds_are_reached() {
        // Rosenbrock with x0 ≤ 0.5: the constrained minimum is on the bound.
        let opts = LmOptions {
            bounds: Some(vec![Bound::between(-2.0, 0.5), Bound::FREE]),
            ..LmOptions::default()
        };
        let rep = minimize(
            &Mgh {
                problem: MghProblem::Rosenbrock,
                analytic: true,
            },
            &[-1.2, 1.0],
            &opts,
        );
        assert!(
            rep.params[0] <= 0.5 && rep.params[0] > 0.5 - 1e-6,
            "{rep:?}"
        );
        assert!((rep.params[1] - 0.25).abs() < 1e-5, "{rep:?}");
        assert!((rep.rss - 0.25).abs() < 1e-8, "{rep:?}");
    }

    #[test]
    fn bound_transforms_round_trip() {
        for b in [
            Bound::FREE,
            Bound::at_least(0.0),
            Bound::between(-1.0, 1.0),
            Bound {
                lower: f64::NEG_INFINITY,
                upper: 3.0,
            },
        ] {
            for x in [-0.9f64, -0.3, 0.0, 0.2, 0.7] {
                let x = x.clamp(b.lower, b.upper);
                let back = b.external(b.internal(x));
                assert!((back - x).abs() < 1e-12, "{b:?} {x} → {back}");
            }
        }
    }
}

//! A generic Levenberg–Marquardt least-squares solver that returns a report.
//!
//! Minimises F(x) = Σ_k r_k(x)² for any model implementing [`LeastSquares`]. The step solves
//! the damped problem min ‖J h + r‖² + μ‖D h‖² by QR of the stacked matrix [J; √μ D] (no
//! normal equations, so badly scaled problems keep their precision), with Moré's scaling
//! D² = running maximum of diag(JᵀJ) and Nielsen's damping update. Box bounds are handled in
//! the parameters themselves (projected LM with an active set): a parameter on a bound whose
//! gradient points out of the box is held there for the step, the others take the damped step
//! and the trial point is projected into the box. The gradient test is on the projected
//! gradient (the free parameters' components), so a fit whose optimum lies on a bound
//! converges there at the rate of an interior one. (A reparameterisation such as MINUIT's
//! x = l − 1 + √(z²+1) has dx/dz → 0 on the bound, which makes the Gauss–Newton model of the
//! curvature vanish there and the approach to a bound optimum only linear.)
//!
//! Termination is explicit ([`Termination`]), and success is not the stopping rule but the
//! optimality test at the end point ([`Optimality`], [`LmReport::converged`]).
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
    /// The norm of the data as the residuals weight it (‖w·y‖ for r = w·(f − y)), if the
    /// problem knows it: the scale of the residuals' rounding error, below which the data are
    /// fitted exactly and the optimality tests mean nothing.
    fn data_norm(&self) -> Option<f64> {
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

    /// `x` clamped into the interval.
    fn clamp(self, x: f64) -> f64 {
        x.max(self.lower).min(self.upper)
    }

    /// Whether `x` sits on a bound that the descent direction −`grad` points out of (the
    /// parameter is then held there for the step: its bound is active).
    fn blocks(self, x: f64, grad: f64) -> bool {
        (x <= self.lower && grad > 0.0) || (x >= self.upper && grad < 0.0)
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

/// The first-order optimality of the bounded problem at a point, whatever stopping rule fired.
///
/// The free parameters are those not held on a bound by the gradient (a parameter on its lower
/// bound whose gradient would push it lower is held, and so on). `projected_gradient` is the
/// largest component of the projected gradient P(x − ∇) − x in column-normalised variables,
/// relative to ‖r‖ (the first-order test of the bounded problem, scale-free: away from the
/// bounds it is the largest cosine between r and a Jacobian column); `predicted_reduction` is the share of the RSS that the
/// Gauss–Newton step of the bounded problem would remove, (‖r‖² − min ‖r + J h‖²)/‖r‖² over
/// the steps h that stay in the box (the step test: at an optimum the best local step gains
/// nothing, near one almost nothing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Optimality {
    pub projected_gradient: f64,
    pub predicted_reduction: f64,
    /// Parameters held on a bound.
    pub n_active_bounds: usize,
}

/// How close to an optimum a point is, by [`Optimality::predicted_reduction`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimalityStatus {
    /// A Gauss–Newton step would lower the RSS by at most [`Optimality::CONVERGED`] of itself.
    Converged,
    /// By at most [`Optimality::NEAR`]: close to an optimum, not at it.
    Near,
    /// By more: the point is not an optimum.
    NotOptimal,
}

impl Optimality {
    /// Largest predicted relative reduction of a converged point.
    pub const CONVERGED: f64 = 1e-6;
    /// Largest predicted relative reduction of a point near an optimum.
    pub const NEAR: f64 = 1e-3;

    /// Largest projected gradient (cosine) of a converged point.
    pub const CONVERGED_GRADIENT: f64 = 1e-5;
    /// Largest projected gradient of a point near an optimum.
    pub const NEAR_GRADIENT: f64 = 1e-3;

    /// Converged when both tests pass at the tight tolerances, near when both pass at the
    /// loose ones, not optimal otherwise.
    pub fn status(&self) -> OptimalityStatus {
        if self.predicted_reduction <= Self::CONVERGED
            && self.projected_gradient <= Self::CONVERGED_GRADIENT
        {
            OptimalityStatus::Converged
        } else if self.predicted_reduction <= Self::NEAR
            && self.projected_gradient <= Self::NEAR_GRADIENT
        {
            OptimalityStatus::Near
        } else {
            OptimalityStatus::NotOptimal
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
    /// Optimality at `params` (None when it could not be evaluated).
    pub optimality: Option<Optimality>,
}

impl LmReport {
    /// Whether `params` is an optimum of the bounded problem: zero residuals, or the
    /// optimality test ([`Optimality::status`]) passed, whichever stopping rule fired (a run
    /// that reached the optimum and then ran out of evaluations is converged; one that stopped
    /// on a small relative change away from it is not).
    pub fn converged(&self) -> bool {
        self.termination == Termination::ConvergedZeroResidual
            || self.optimality_status() == Some(OptimalityStatus::Converged)
    }

    /// [`Optimality::status`], when the optimality was evaluated.
    pub fn optimality_status(&self) -> Option<OptimalityStatus> {
        self.optimality.map(|o| o.status())
    }
    /// √(RSS/m).
    pub fn rmse(&self) -> f64 {
        (self.rss / self.n_residuals.max(1) as f64).sqrt()
    }
}

/// A problem with its bounds and an evaluation counter.
struct Wrapped<'a, P: LeastSquares> {
    problem: &'a P,
    bounds: Vec<Bound>,
    n: usize,
    m: usize,
    evaluations: usize,
}

impl<P: LeastSquares> Wrapped<'_, P> {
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
            if x[j] + h > b.upper && x[j] - h >= b.lower {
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
    let x0: Vec<f64> = x0.iter().zip(&w.bounds).map(|(&x, b)| b.clamp(x)).collect();
    let mut x = x0.clone();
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
        optimality: None,
    };
    if w.residuals(&x, &mut r).is_none() {
        return fail(Termination::InvalidStart, x0, &w, f64::INFINITY);
    }
    let mut f = sum_sq(&r);
    let f_start = f;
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
        let Some(jac) = w.jacobian_x(&x, &r) else {
            break Termination::Numerical;
        };
        n_jacobians += 1;
        if jac.iter().any(|v| !v.is_finite()) {
            break Termination::Numerical;
        }
        let rv = DVector::from_column_slice(&r);
        let grad = jac.transpose() * &rv; // ½∇F
        // The free parameters: all but those held on a bound by the gradient.
        let free: Vec<usize> = (0..n)
            .filter(|&j| !w.bounds[j].blocks(x[j], grad[j]))
            .collect();
        // Gradient test on the projected gradient: cosine between r and every free column.
        let rnorm = f.sqrt();
        let mut gmax: f64 = 0.0;
        for j in 0..n {
            let cn = jac.column(j).norm();
            diag[j] = diag[j].max(cn * cn);
            if cn > 0.0 && free.contains(&j) {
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
        let nf = free.len();
        let jf = jac.select_columns(&free);
        // QR of the free columns once per Jacobian: ‖J h + r‖² = ‖R h + Qᵀr‖² + const, so each
        // damping trial only needs the small stacked system [R; √μ D] h = [−Qᵀr; 0] (MINPACK's
        // way).
        let k_rows = m.min(nf);
        let qr = jf.qr();
        let r_factor = qr.r();
        let mut qtr = rv.clone();
        qr.q_tr_mul(&mut qtr);
        // Inner loop: find an acceptable damping.
        loop {
            if w.evaluations >= max_evaluations {
                break 'outer Termination::LostPatience;
            }
            let mut a = DMatrix::zeros(k_rows + nf, nf);
            a.view_mut((0, 0), (k_rows, nf))
                .copy_from(&r_factor.rows(0, k_rows));
            for (c, &j) in free.iter().enumerate() {
                a[(k_rows + c, c)] = (mu * diag[j]).sqrt();
            }
            let mut b = DVector::zeros(k_rows + nf);
            for k in 0..k_rows {
                b[k] = -qtr[k];
            }
            let small = a.qr();
            let mut qtb = b;
            small.q_tr_mul(&mut qtb);
            let Some(hf) = small
                .r()
                .solve_upper_triangular(&qtb.rows(0, nf).into_owned())
            else {
                break 'outer Termination::Numerical;
            };
            if hf.iter().any(|v| !v.is_finite()) {
                break 'outer Termination::Numerical;
            }
            // The trial point projected into the box, and the step actually taken.
            let mut x_trial = x.clone();
            for (c, &j) in free.iter().enumerate() {
                x_trial[j] = w.bounds[j].clamp(x[j] + hf[c]);
            }
            let h = DVector::from_iterator(n, x_trial.iter().zip(&x).map(|(a, b)| a - b));
            // Predicted reduction of F = Σr²: ‖r‖² − ‖r + J h‖².
            let jh = &jac * &h;
            let predicted = -(2.0 * rv.dot(&jh) + jh.norm_squared());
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
            let xnorm = x
                .iter()
                .zip(&diag)
                .map(|(x, d)| x * x * d)
                .sum::<f64>()
                .sqrt();
            if rho > 1e-4 {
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
                if dnorm <= options.xtol * (xnorm + options.xtol) {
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
            if dnorm <= options.xtol * (xnorm + options.xtol) {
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
    let optimality = if termination == Termination::Numerical {
        None
    } else {
        optimality_of(&mut w, &x, &r, Some(f_start))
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
        optimality,
    }
}

/// [`Optimality`] of `problem` at `x` under `bounds` (None: free).
pub fn optimality_at<P: LeastSquares>(
    problem: &P,
    x: &[f64],
    bounds: Option<&[Bound]>,
) -> Option<Optimality> {
    let (n, m) = (problem.n_params(), problem.n_residuals());
    let mut w = Wrapped {
        problem,
        bounds: bounds.map_or_else(|| vec![Bound::FREE; n], <[Bound]>::to_vec),
        n,
        m,
        evaluations: 0,
    };
    let mut r = vec![0.0; m];
    w.residuals(x, &mut r)?;
    optimality_of(&mut w, x, &r, None)
}

/// The reduction ‖r‖² − min ‖r + J h‖² over the steps h that keep x + h in the box: the
/// Gauss–Newton step of the bounded problem (a step along a direction the Jacobian barely
/// determines would leave the box long before it paid off, and is not a step one can take).
/// Solved on the column-normalised Gram matrix by projected coordinate descent (n is small;
/// the sweeps only ever lower the objective, so the result never overstates the reduction by
/// more than the sweeps leave unconverged).
fn bounded_gauss_newton_reduction(
    jac: &DMatrix<f64>,
    r: &DVector<f64>,
    x: &[f64],
    bounds: &[Bound],
) -> f64 {
    let n = jac.ncols();
    let norms: Vec<f64> = (0..n).map(|j| jac.column(j).norm()).collect();
    let g = jac.transpose() * jac;
    let b = jac.transpose() * r;
    // Scaled variables s_j = h_j·‖J_j‖: G_s = D⁻¹GD⁻¹, b_s = D⁻¹b.
    let mut s = vec![0.0; n];
    let (lo, hi): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|j| {
            if norms[j] == 0.0 {
                (0.0, 0.0)
            } else {
                (
                    (bounds[j].lower - x[j]) * norms[j],
                    (bounds[j].upper - x[j]) * norms[j],
                )
            }
        })
        .unzip();
    let gs = |i: usize, j: usize| {
        if norms[i] == 0.0 || norms[j] == 0.0 {
            0.0
        } else {
            g[(i, j)] / (norms[i] * norms[j])
        }
    };
    for _ in 0..2000 {
        let mut moved: f64 = 0.0;
        for j in 0..n {
            let d = gs(j, j);
            if d <= 0.0 {
                continue;
            }
            let bj = if norms[j] == 0.0 {
                0.0
            } else {
                b[j] / norms[j]
            };
            let off: f64 = (0..n).filter(|&k| k != j).map(|k| gs(j, k) * s[k]).sum();
            let next = (-(bj + off) / d).max(lo[j]).min(hi[j]);
            moved = moved.max((next - s[j]).abs());
            s[j] = next;
        }
        if moved <= 1e-15 * r.norm() {
            break;
        }
    }
    let h = DVector::from_iterator(
        n,
        (0..n).map(|j| {
            if norms[j] == 0.0 {
                0.0
            } else {
                s[j] / norms[j]
            }
        }),
    );
    let jh = jac * &h;
    (-(2.0 * r.dot(&jh) + jh.norm_squared())).max(0.0)
}

/// Residual norm, relative to the start's or to [`LeastSquares::data_norm`], below which the
/// residuals are rounding noise: the data are fitted exactly and the gradient's direction
/// means nothing.
const ROUNDING_RESIDUAL: f64 = 1e3 * f64::EPSILON;

/// [`Optimality`] at `x` (residuals `r`); `f_start` is the RSS the solver started from, if
/// known, to recognise an exact fit.
fn optimality_of<P: LeastSquares>(
    w: &mut Wrapped<P>,
    x: &[f64],
    r: &[f64],
    f_start: Option<f64>,
) -> Option<Optimality> {
    let f = sum_sq(r);
    let rounding = |scale: f64| f <= (ROUNDING_RESIDUAL * scale).powi(2);
    let exact = f_start.is_some_and(|f0| rounding(f0.sqrt()))
        || w.problem.data_norm().is_some_and(rounding);
    if f == 0.0 || exact {
        return Some(Optimality {
            projected_gradient: 0.0,
            predicted_reduction: 0.0,
            n_active_bounds: 0,
        });
    }
    let jac = w.jacobian_x(x, r)?;
    if jac.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let rv = DVector::from_column_slice(r);
    let grad = jac.transpose() * &rv;
    let free: Vec<usize> = (0..w.n)
        .filter(|&j| !w.bounds[j].blocks(x[j], grad[j]) && jac.column(j).norm() > 0.0)
        .collect();
    // The projected gradient P(s − g) − s in the variables s_j = x_j·‖J_j‖ (where the
    // Jacobian columns have unit norm), relative to ‖r‖: each component is the gradient's,
    // |g_j|/‖J_j‖, cut off at the distance to the bound it points toward, so that a point
    // just short of an optimum on a bound reads small.
    let rnorm = f.sqrt();
    let projected_gradient = free
        .iter()
        .map(|&j| {
            let norm = jac.column(j).norm();
            let b = w.bounds[j];
            let room = if grad[j] > 0.0 {
                x[j] - b.lower
            } else {
                b.upper - x[j]
            };
            (grad[j].abs() / norm).min(room * norm) / rnorm
        })
        .fold(0.0f64, f64::max);
    let predicted_reduction = if free.is_empty() {
        0.0
    } else {
        bounded_gauss_newton_reduction(&jac, &rv, x, &w.bounds) / f
    };
    Some(Optimality {
        projected_gradient,
        predicted_reduction,
        n_active_bounds: w.n - free.len(),
    })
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
    fn running_out_of_evaluations_at_the_optimum_is_converged() {
        // Bounded Rosenbrock (x0 ≤ 0.5): the optimum (0.5, 0.25) is on the bound, RSS 0.25.
        let p = Mgh {
            problem: MghProblem::Rosenbrock,
            analytic: true,
        };
        let bounded = LmOptions {
            bounds: Some(vec![Bound::between(-2.0, 0.5), Bound::FREE]),
            ..LmOptions::default()
        };
        let opt = minimize(&p, &[-1.2, 1.0], &bounded);
        assert!(opt.converged(), "{opt:?}");
        let o = opt.optimality.expect("evaluated");
        assert_eq!(o.n_active_bounds, 1, "{o:?}");
        // From the optimum with a budget of one evaluation: out of patience, yet converged.
        let again = minimize(
            &p,
            &opt.params,
            &LmOptions {
                max_evaluations: 1,
                ..bounded.clone()
            },
        );
        assert_eq!(again.termination, Termination::LostPatience);
        assert!(again.converged(), "{again:?}");
        // A starved run far from it is neither converged nor near.
        let starved = minimize(
            &p,
            &[-1.2, 1.0],
            &LmOptions {
                max_evaluations: 3,
                ..bounded
            },
        );
        assert!(!starved.converged());
        assert_eq!(
            starved.optimality_status(),
            Some(OptimalityStatus::NotOptimal)
        );
    }

    /// r = (x₀ − 1, x₁ − 2): linear, RSS minimum 0 at (1, 2).
    struct Linear;
    impl LeastSquares for Linear {
        fn n_params(&self) -> usize {
            2
        }
        fn n_residuals(&self) -> usize {
            2
        }
        fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()> {
            r[0] = x[0] - 1.0;
            r[1] = x[1] - 2.0;
            Some(())
        }
        fn jacobian(&self, _x: &[f64], jac: &mut [f64]) -> Option<()> {
            jac.copy_from_slice(&[1.0, 0.0, 0.0, 1.0]);
            Some(())
        }
    }

    #[test]
    fn optimality_of_a_linear_problem_in_a_box_has_its_closed_form() {
        // x₀ ≤ 0.5, x₁ ≤ 1.5: the bounded optimum is the corner (0.5, 1.5), RSS 0.5.
        let bounds = [Bound::between(-5.0, 0.5), Bound::between(-5.0, 1.5)];
        let at = |x: &[f64]| optimality_at(&Linear, x, Some(&bounds)).expect("evaluated");
        let o = at(&[0.5, 1.5]);
        assert_eq!(o.n_active_bounds, 2);
        assert_eq!((o.projected_gradient, o.predicted_reduction), (0.0, 0.0));
        assert_eq!(o.status(), OptimalityStatus::Converged);
        // From (0, 1.5): RSS 1 + 0.25; the bounded step to the corner leaves 0.5, removing a
        // share 0.6, where the unbounded step to (1, 2) would claim all of it.
        let o = at(&[0.0, 1.5]);
        assert_eq!(o.n_active_bounds, 1);
        assert!((o.predicted_reduction - 0.6).abs() < 1e-12, "{o:?}");
        // The gradient in x₀ is 1, the room to its bound 0.5: 0.5/‖r‖.
        assert!(
            (o.projected_gradient - 0.5 / 1.25f64.sqrt()).abs() < 1e-12,
            "{o:?}"
        );
        assert_eq!(o.status(), OptimalityStatus::NotOptimal);
        // 10⁻⁵ short of the corner in x₀: the step would remove 2·10⁻⁵ of the RSS, and the
        // projected gradient is the room, 10⁻⁵/‖r‖: near, not converged.
        let o = at(&[0.5 - 1e-5, 1.5]);
        assert!((o.predicted_reduction - 2e-5).abs() < 1e-9, "{o:?}");
        assert_eq!(o.status(), OptimalityStatus::Near, "{o:?}");
    }
}

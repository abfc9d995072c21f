//! Multiple linear regression with an intercept, by Householder QR of the column-equilibrated
//! design plus one step of iterative refinement — never the normal equations, which square the
//! condition number (on the degree-8 polynomial test fit they are off by 2e-6 relative where
//! this is at 6e-12; see tests/regression.rs).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

use crate::error::AnalysisError;

/// The name of the intercept in [`Regression::coefficients`].
pub const INTERCEPT: &str = "(intercept)";

/// One coefficient with its inference. `None` (null) where undefined (no residual df, or an
/// exact fit with zero residual variance).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coefficient {
    /// Predictor name, or [`INTERCEPT`].
    pub name: String,
    /// Estimate, in units of response per unit of predictor.
    pub estimate: f64,
    /// Standard error.
    pub se: Option<f64>,
    /// t = estimate / se.
    pub t: Option<f64>,
    /// Two-sided p of t with the residual df.
    pub p: Option<f64>,
    /// Standardised β = estimate · sd(x)/sd(y) (none for the intercept).
    pub standardized_beta: Option<f64>,
    /// Variance inflation factor 1/(1 − R²_k) of the predictor on the others (none for the
    /// intercept; infinite collinearity is an error before this point).
    pub vif: Option<f64>,
}

/// A fitted regression.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Regression {
    /// The response's name.
    pub response: String,
    /// Observations.
    pub n: usize,
    /// Intercept first, then the predictors in the order given.
    pub coefficients: Vec<Coefficient>,
    /// R² (centred); `None` when the response is constant.
    pub r_squared: Option<f64>,
    /// Adjusted R².
    pub adj_r_squared: Option<f64>,
    /// Overall F of the predictors.
    pub f: Option<f64>,
    /// p of that F.
    pub f_p: Option<f64>,
    /// Model df (number of predictors).
    pub df_model: usize,
    /// Residual df n − p − 1.
    pub df_residual: usize,
    /// Residual standard deviation √(RSS/df_residual).
    pub residual_sd: Option<f64>,
    /// Observation labels (e.g. stimulus ids), parallel to `fitted` and `residuals`.
    pub labels: Vec<String>,
    /// The observed responses.
    pub observed: Vec<f64>,
    /// Fitted values.
    pub fitted: Vec<f64>,
    /// observed − fitted.
    pub residuals: Vec<f64>,
}

impl Regression {
    /// The coefficient of a predictor (or [`INTERCEPT`]).
    pub fn coefficient(&self, name: &str) -> Option<&Coefficient> {
        self.coefficients.iter().find(|c| c.name == name)
    }

    /// Evaluates the fitted equation at named predictor values; `None` if one is missing.
    pub fn predict(&self, value_of: impl Fn(&str) -> Option<f64>) -> Option<f64> {
        let mut y = self.coefficients[0].estimate;
        for c in &self.coefficients[1..] {
            y += c.estimate * value_of(&c.name)?;
        }
        Some(y)
    }
}

/// Least-squares solution of X β ≈ y with the columns of X scaled to unit norm first (so the
/// rank test and R are about the geometry, not the units), refined once. Returns β and
/// (XᵀX)⁻¹ in the original units.
pub(crate) fn solve_qr(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    what: &str,
) -> Result<(DVector<f64>, DMatrix<f64>), AnalysisError> {
    let p = x.ncols();
    let scale: Vec<f64> = (0..p).map(|k| x.column(k).norm()).collect();
    if let Some(k) = scale.iter().position(|&s| s == 0.0) {
        return Err(AnalysisError::Fit {
            what: what.to_owned(),
            message: format!("column {k} is identically zero"),
        });
    }
    let mut xs = x.clone();
    for (k, s) in scale.iter().enumerate() {
        xs.column_mut(k).scale_mut(1.0 / s);
    }
    let qr = xs.clone().qr();
    let (q, r) = (qr.q(), qr.r());
    let max_diag = (0..p).map(|k| r[(k, k)].abs()).fold(0.0, f64::max);
    if let Some(k) = (0..p).find(|&k| r[(k, k)].abs() <= 1e-13 * max_diag) {
        return Err(AnalysisError::Fit {
            what: what.to_owned(),
            message: format!(
                "the predictors are collinear (column {k} is a combination of the earlier ones)"
            ),
        });
    }
    let solve = |rhs: &DVector<f64>| {
        r.solve_upper_triangular(&(q.transpose() * rhs))
            .expect("R checked non-singular")
    };
    let mut beta = solve(y);
    // One step of iterative refinement on the residual.
    let residual = y - &xs * &beta;
    beta += solve(&residual);
    let r_inv = r
        .solve_upper_triangular(&DMatrix::identity(p, p))
        .expect("R checked non-singular");
    let mut cov = &r_inv * r_inv.transpose();
    for i in 0..p {
        beta[i] /= scale[i];
        for j in 0..p {
            cov[(i, j)] /= scale[i] * scale[j];
        }
    }
    Ok((beta, cov))
}

pub(crate) fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

pub(crate) fn design(columns: &[&[f64]], n: usize) -> DMatrix<f64> {
    let mut x = DMatrix::<f64>::zeros(n, columns.len() + 1);
    for i in 0..n {
        x[(i, 0)] = 1.0;
        for (k, c) in columns.iter().enumerate() {
            x[(i, k + 1)] = c[i];
        }
    }
    x
}

pub(crate) fn r_squared_of(
    columns: &[&[f64]],
    y: &[f64],
    what: &str,
) -> Result<Option<f64>, AnalysisError> {
    let n = y.len();
    let x = design(columns, n);
    let yv = DVector::from_column_slice(y);
    let (beta, _) = solve_qr(&x, &yv, what)?;
    let rss = (&yv - &x * &beta).norm_squared();
    let (mean, _) = mean_sd(y);
    let tss: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    Ok((tss > 0.0).then(|| 1.0 - rss / tss))
}

/// Fits `response ~ 1 + predictors` on `n` observations. `columns[k]` holds predictor k's
/// values; `labels` name the observations. Errors on too few observations, non-finite values,
/// or collinear predictors.
pub fn fit_linear(
    response: &str,
    y: &[f64],
    predictor_names: &[String],
    columns: &[Vec<f64>],
    labels: &[String],
) -> Result<Regression, AnalysisError> {
    let n = y.len();
    let p = predictor_names.len();
    let fail = |message: String| AnalysisError::Fit {
        what: format!("regression of {response}"),
        message,
    };
    if columns.len() != p || columns.iter().any(|c| c.len() != n) || labels.len() != n {
        return Err(fail(
            "columns, names and labels do not match in length".into(),
        ));
    }
    if n < p + 1 {
        return Err(fail(format!(
            "{n} observations cannot determine {} coefficients",
            p + 1
        )));
    }
    if let Some(v) = y
        .iter()
        .chain(columns.iter().flatten())
        .find(|v| !v.is_finite())
    {
        return Err(fail(format!("non-finite value {v} in the data")));
    }
    let what = format!("regression of {response}");
    let refs: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
    let x = design(&refs, n);
    let yv = DVector::from_column_slice(y);
    let (beta, cov) = solve_qr(&x, &yv, &what)?;
    let fitted_v = &x * &beta;
    let residuals: Vec<f64> = (&yv - &fitted_v).iter().copied().collect();
    let rss: f64 = residuals.iter().map(|r| r * r).sum();
    let df_residual = n - p - 1;
    let (y_mean, y_sd) = mean_sd(y);
    let tss: f64 = y.iter().map(|v| (v - y_mean).powi(2)).sum();
    // An exact fit leaves round-off only: treat RSS below 1e-24·TSS as zero.
    let rss = if rss <= 1e-24 * tss.max(f64::MIN_POSITIVE) {
        0.0
    } else {
        rss
    };
    let sigma2 = (df_residual > 0).then(|| rss / df_residual as f64);
    let student =
        (df_residual > 0).then(|| StudentsT::new(0.0, 1.0, df_residual as f64).expect("df > 0"));
    let mut coefficients = Vec::with_capacity(p + 1);
    for k in 0..=p {
        let se = sigma2.map(|s2| (s2 * cov[(k, k)]).sqrt());
        let t = se.filter(|&s| s > 0.0).map(|s| beta[k] / s);
        let p_value = t.zip(student.as_ref()).map(|(t, d)| 2.0 * d.sf(t.abs()));
        let (standardized_beta, vif) = if k == 0 {
            (None, None)
        } else {
            let (_, x_sd) = mean_sd(&columns[k - 1]);
            let std_beta = (y_sd > 0.0).then(|| beta[k] * x_sd / y_sd);
            let others: Vec<&[f64]> = (0..p)
                .filter(|&j| j != k - 1)
                .map(|j| columns[j].as_slice())
                .collect();
            let vif = if others.is_empty() {
                Some(1.0)
            } else {
                r_squared_of(&others, &columns[k - 1], &what)?.map(|r2| 1.0 / (1.0 - r2))
            };
            (std_beta, vif)
        };
        let name = if k == 0 {
            INTERCEPT.to_owned()
        } else {
            predictor_names[k - 1].clone()
        };
        coefficients.push(Coefficient {
            name,
            estimate: beta[k],
            se,
            t,
            p: p_value,
            standardized_beta,
            vif,
        });
    }
    let r_squared = (tss > 0.0).then(|| 1.0 - rss / tss);
    let adj_r_squared = r_squared
        .filter(|_| df_residual > 0)
        .map(|r2| 1.0 - (1.0 - r2) * (n - 1) as f64 / df_residual as f64);
    let (f, f_p) = match (r_squared, df_residual > 0 && p > 0) {
        (Some(r2), true) if r2 < 1.0 => {
            let f = (r2 / p as f64) / ((1.0 - r2) / df_residual as f64);
            let d = FisherSnedecor::new(p as f64, df_residual as f64).expect("df > 0");
            (Some(f), Some(d.sf(f)))
        }
        _ => (None, None),
    };
    Ok(Regression {
        response: response.to_owned(),
        n,
        coefficients,
        r_squared,
        adj_r_squared,
        f,
        f_p,
        df_model: p,
        df_residual,
        residual_sd: sigma2.map(f64::sqrt),
        labels: labels.to_vec(),
        observed: y.to_vec(),
        fitted: fitted_v.iter().copied().collect(),
        residuals,
    })
}

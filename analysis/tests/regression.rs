//! Regression against exact rational arithmetic on ill-conditioned polynomial fits, and the
//! textbook identities of its inference.

// Matrix elimination reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use lacelab_analysis::fit_linear;
use num_bigint::BigInt;
use num_rational::BigRational;
use num_traits::{FromPrimitive, ToPrimitive, Zero};

/// Exact least squares by the normal equations in rational arithmetic (exact, so their
/// squared condition number costs nothing here).
fn exact_least_squares(columns: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let p = columns.len() + 1;
    let q = |v: f64| BigRational::from_f64(v).expect("finite");
    let x: Vec<Vec<BigRational>> = (0..n)
        .map(|i| {
            std::iter::once(BigRational::from_integer(BigInt::from(1)))
                .chain(columns.iter().map(|c| q(c[i])))
                .collect()
        })
        .collect();
    let mut a = vec![vec![BigRational::zero(); p + 1]; p];
    for row in 0..p {
        for col in 0..p {
            a[row][col] = (0..n).map(|i| &x[i][row] * &x[i][col]).sum();
        }
        a[row][p] = (0..n).map(|i| &x[i][row] * q(y[i])).sum();
    }
    for k in 0..p {
        let pivot = (k..p).find(|&r| !a[r][k].is_zero()).expect("full rank");
        a.swap(k, pivot);
        for r in 0..p {
            if r != k && !a[r][k].is_zero() {
                let factor = &a[r][k] / &a[k][k];
                for c in k..=p {
                    let delta = &factor * &a[k][c];
                    a[r][c] -= delta;
                }
            }
        }
    }
    (0..p)
        .map(|k| (&a[k][p] / &a[k][k]).to_f64().expect("finite"))
        .collect()
}

/// Naive f64 normal equations (Gaussian elimination on XᵀX), to show what the QR avoids.
fn normal_equations_f64(columns: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let p = columns.len() + 1;
    let x = |i: usize, k: usize| if k == 0 { 1.0 } else { columns[k - 1][i] };
    let mut a = vec![vec![0.0; p + 1]; p];
    for r in 0..p {
        for c in 0..p {
            a[r][c] = (0..n).map(|i| x(i, r) * x(i, c)).sum();
        }
        a[r][p] = (0..n).map(|i| x(i, r) * y[i]).sum();
    }
    for k in 0..p {
        let pivot = (k..p)
            .max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))
            .expect("rows");
        a.swap(k, pivot);
        for r in k + 1..p {
            let f = a[r][k] / a[k][k];
            for c in k..=p {
                a[r][c] -= f * a[k][c];
            }
        }
    }
    let mut b = vec![0.0; p];
    for k in (0..p).rev() {
        b[k] = (a[k][p] - (k + 1..p).map(|c| a[k][c] * b[c]).sum::<f64>()) / a[k][k];
    }
    b
}

fn max_relative_error(a: &[f64], exact: &[f64]) -> f64 {
    a.iter()
        .zip(exact)
        .map(|(a, e)| (a - e).abs() / e.abs().max(1e-300))
        .fold(0.0, f64::max)
}

fn polynomial_design(
    degree: i32,
    n_points: usize,
) -> (Vec<Vec<f64>>, Vec<f64>, Vec<String>, Vec<String>) {
    // x = i/16 on [0, 1.5]: dyadic, so x^k is exact in f64 and the rational problem is the same
    // problem. y: a fixed irregular integer pattern / 8.
    let xs: Vec<f64> = (0..n_points).map(|i| i as f64 / 16.0).collect();
    let columns = (1..=degree)
        .map(|k| xs.iter().map(|x| x.powi(k)).collect())
        .collect();
    let y = (0..n_points)
        .map(|i| ((i * 7919 + 13) % 23) as f64 / 8.0)
        .collect();
    let names = (1..=degree).map(|k| format!("x^{k}")).collect();
    let labels = (0..n_points).map(|i| format!("o{i}")).collect();
    (columns, y, names, labels)
}

#[test]
fn polynomial_fits_match_exact_rational_solutions() {
    // Measured (this test, x86-64, 25 points on [0, 1.5]): max relative coefficient error of
    // the QR fit vs exact: degree 4 1.5e-14, degree 6 2.2e-11, degree 8 5.7e-12 (the refinement
    // step helps); f64 normal equations at degree 8: 2.0e-6.
    for (degree, tolerance) in [(4, 1e-12), (6, 1e-10), (8, 1e-8)] {
        let (columns, y, names, labels) = polynomial_design(degree, 25);
        let exact = exact_least_squares(&columns, &y);
        let fit = fit_linear("y", &y, &names, &columns, &labels).expect("fits");
        let ours: Vec<f64> = fit.coefficients.iter().map(|c| c.estimate).collect();
        let error = max_relative_error(&ours, &exact);
        assert!(
            error < tolerance,
            "degree {degree}: relative error {error:e}"
        );
        if degree == 8 {
            let naive = max_relative_error(&normal_equations_f64(&columns, &y), &exact);
            assert!(
                naive > 1e3 * error,
                "normal equations {naive:e} vs QR {error:e}"
            );
        }
    }
}

#[test]
fn inference_matches_textbook_identities() {
    // y = 1 + 2a − b + noise pattern; check R², F and t against their definitions.
    let a: Vec<f64> = (0..12).map(f64::from).collect();
    let b: Vec<f64> = (0..12).map(|i| f64::from((i * 5) % 7)).collect();
    let y: Vec<f64> = (0..12)
        .map(|i| 1.0 + 2.0 * a[i] - b[i] + [0.3, -0.2, 0.1, -0.4][i % 4])
        .collect();
    let labels: Vec<String> = (0..12).map(|i| i.to_string()).collect();
    let fit = fit_linear(
        "y",
        &y,
        &["a".into(), "b".into()],
        &[a.clone(), b.clone()],
        &labels,
    )
    .expect("fits");
    let rss: f64 = fit.residuals.iter().map(|r| r * r).sum();
    let mean = y.iter().sum::<f64>() / 12.0;
    let tss: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let r2 = fit.r_squared.expect("defined");
    assert!((r2 - (1.0 - rss / tss)).abs() < 1e-12);
    let f = fit.f.expect("defined");
    assert!((f - (r2 / 2.0) / ((1.0 - r2) / 9.0)).abs() < 1e-9 * f);
    for c in &fit.coefficients {
        assert!((c.t.expect("t") - c.estimate / c.se.expect("se")).abs() < 1e-12);
    }
    // Residuals are orthogonal to every column (and sum to zero with an intercept).
    for col in [&a, &b] {
        let dot: f64 = col.iter().zip(&fit.residuals).map(|(x, r)| x * r).sum();
        assert!(dot.abs() < 1e-10);
    }
    assert!(fit.residuals.iter().sum::<f64>().abs() < 1e-12);
    // VIF with two predictors is 1/(1 − r_ab²) for both.
    let (ma, mb) = (a.iter().sum::<f64>() / 12.0, b.iter().sum::<f64>() / 12.0);
    let sab: f64 = a.iter().zip(&b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let saa: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let sbb: f64 = b.iter().map(|x| (x - mb).powi(2)).sum();
    let vif = 1.0 / (1.0 - sab * sab / (saa * sbb));
    for name in ["a", "b"] {
        assert!((fit.coefficient(name).expect("c").vif.expect("vif") - vif).abs() < 1e-10);
    }
    assert!((fit.coefficient("a").expect("a").estimate - 2.0).abs() < 0.1);
}

#[test]
fn degenerate_inputs_are_errors_or_nulls() {
    let labels: Vec<String> = (0..3).map(|i| i.to_string()).collect();
    let x = vec![1.0, 2.0, 3.0];
    // Collinear predictors.
    let err = fit_linear(
        "y",
        &[1.0, 2.0, 4.0],
        &["a".into(), "b".into()],
        &[x.clone(), x.iter().map(|v| 2.0 * v).collect()],
        &labels,
    )
    .expect_err("collinear");
    assert!(err.to_string().contains("collinear"), "{err}");
    // Too few observations.
    assert!(
        fit_linear(
            "y",
            &[1.0, 2.0],
            &["a".into(), "b".into()],
            &[vec![1.0, 2.0], vec![0.0, 1.0]],
            &labels[..2]
        )
        .is_err()
    );
    // An exact fit: residual SD 0, t undefined, no NaN.
    let fit = fit_linear("y", &[3.0, 5.0, 7.0], &["a".into()], &[x], &labels).expect("fits");
    assert_eq!(fit.residual_sd, Some(0.0));
    assert!(fit.coefficients.iter().all(|c| c.t.is_none()));
    assert!(!serde_json::to_string(&fit).expect("json").contains("NaN"));
}

//! Gauss–Legendre quadrature, the integrator behind the hemispherical fractions.
//!
//! Nodes are computed once per order by Newton iteration on the Legendre recurrence (Golub–Welsch
//! is not needed at these orders) and cached.

use std::f64::consts::PI;
use std::sync::OnceLock;

/// Order used by the hemispherical integrals of the models. Their integrands are smooth on each
/// piece (the kinks are split out), so 48 nodes give ~1e-10 relative accuracy.
pub(crate) const ORDER: usize = 48;

/// Nodes and weights on [−1, 1] of the Gauss–Legendre rule of order `n`.
pub(crate) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    for i in 0..n {
        // Tricomi's initial guess for the i-th root, then Newton on P_n.
        let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut derivative = 1.0;
        for _ in 0..100 {
            let (p, dp) = legendre_with_derivative(n, x);
            derivative = dp;
            let step = p / dp;
            x -= step;
            if step.abs() < 1e-16 {
                break;
            }
        }
        let (_, dp) = legendre_with_derivative(n, x);
        derivative = if dp.is_finite() { dp } else { derivative };
        nodes.push(x);
        weights.push(2.0 / ((1.0 - x * x) * derivative * derivative));
    }
    (nodes, weights)
}

fn legendre_with_derivative(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let n = n as f64;
    let dp = n * (x * p1 - p0) / (x * x - 1.0);
    (p1, dp)
}

/// The cached rule of order [`ORDER`].
pub(crate) fn rule() -> &'static (Vec<f64>, Vec<f64>) {
    static RULE: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    RULE.get_or_init(|| gauss_legendre(ORDER))
}

/// ∫_a^b f(x) dx with the cached rule.
pub(crate) fn integrate(a: f64, b: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
    if b == a {
        return 0.0;
    }
    let (nodes, weights) = rule();
    let half = 0.5 * (b - a);
    let mid = 0.5 * (a + b);
    nodes
        .iter()
        .zip(weights)
        .map(|(x, w)| w * f(mid + half * x))
        .sum::<f64>()
        * half
}

/// ∫_a^b f(x) dx with `pieces` equal sub-intervals of the cached rule (for integrands that are
/// smooth but too peaked for one rule).
pub(crate) fn integrate_composite(
    a: f64,
    b: f64,
    pieces: usize,
    mut f: impl FnMut(f64) -> f64,
) -> f64 {
    let h = (b - a) / pieces as f64;
    (0..pieces)
        .map(|k| integrate(a + k as f64 * h, a + (k + 1) as f64 * h, &mut f))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rule_integrates_polynomials_exactly() {
        let (x, w) = gauss_legendre(8);
        // Exact up to degree 15.
        for degree in 0..16 {
            let sum: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(degree)).sum();
            let exact = if degree % 2 == 0 {
                2.0 / (degree as f64 + 1.0)
            } else {
                0.0
            };
            assert!(
                (sum - exact).abs() < 1e-14,
                "degree {degree}: {sum} vs {exact}"
            );
        }
    }

    #[test]
    fn cached_rule_integrates_smooth_functions() {
        let got = integrate(0.0, PI, f64::sin);
        assert!((got - 2.0).abs() < 1e-13, "{got}");
        let got = integrate_composite(0.0, 1.0, 4, |x| (-x * x).exp());
        assert!((got - 0.746_824_132_812_427).abs() < 1e-13, "{got}");
    }
}

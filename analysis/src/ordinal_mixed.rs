//! The cumulative link model with a random participant location effect:
//! P(Y ≤ c | b_p) = F(θ_c − α_first + α_second − b_p), b_p = σ u_p, u_p ~ N(0, 1) independent.
//!
//! The marginal likelihood of participant p is ∫ exp(g_p(u)) du with
//! g_p(u) = Σ log P(y | σu) − u²/2 − ½ log 2π. Both approximations centre on the conditional mode
//! û_p (Newton; g_p is concave for log-concave F) and scale by s_p = (−g_p″(û_p))^−½:
//! - Laplace: log L_p ≈ g_p(û_p) + ½ log 2π + log s_p;
//! - adaptive Gauss–Hermite with N nodes x_k, weights w_k (weight function e^{−x²}):
//!   log L_p ≈ log(√2 s_p Σ_k w_k e^{x_k²} exp(g_p(û_p + √2 s_p x_k))), which is the Laplace
//!   value at N = 1.
//!
//! The outer maximisation over (θ, α, log σ) is BFGS with central-difference gradients, then
//! Newton steps on a central-difference Hessian, which also gives the standard errors (the
//! Hessian of the point the polish started from when the steps after it were below 1e-4).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::error::AnalysisError;
use crate::ordinal::{Layout, Link, NewtonFit, PairedData, cell, start_values};

/// How the integral over each participant's effect is approximated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quadrature {
    /// The Laplace approximation.
    Laplace,
    /// Adaptive Gauss–Hermite quadrature with this many nodes (1 is Laplace).
    Agq(usize),
}

impl Quadrature {
    /// The command-line spelling: `laplace` or `agq:N`.
    pub fn name(self) -> String {
        match self {
            Quadrature::Laplace => "laplace".into(),
            Quadrature::Agq(n) => format!("agq:{n}"),
        }
    }
}

impl std::str::FromStr for Quadrature {
    type Err = AnalysisError;

    fn from_str(s: &str) -> Result<Quadrature, AnalysisError> {
        let bad = || AnalysisError::Invalid {
            name: "quadrature".into(),
            message: format!("`{s}`: expected laplace or agq:N with N from 1 to 50"),
        };
        if s == "laplace" {
            return Ok(Quadrature::Laplace);
        }
        let n: usize = s
            .strip_prefix("agq:")
            .ok_or_else(bad)?
            .parse()
            .map_err(|_| bad())?;
        if !(1..=50).contains(&n) {
            return Err(bad());
        }
        Ok(if n == 1 {
            Quadrature::Laplace
        } else {
            Quadrature::Agq(n)
        })
    }
}

/// Gauss–Hermite nodes and weights for the weight function e^{−x²} (Golub–Welsch: the
/// eigenvalues of the Jacobi matrix with off-diagonal √(k/2), weights √π times the squared first
/// components of the eigenvectors).
pub fn gauss_hermite(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut j = DMatrix::zeros(n, n);
    for k in 1..n {
        let b = (k as f64 / 2.0).sqrt();
        j[(k, k - 1)] = b;
        j[(k - 1, k)] = b;
    }
    let eig = SymmetricEigen::new(j);
    let mut pairs: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let v = eig.eigenvectors[(0, k)];
            (eig.eigenvalues[k], std::f64::consts::PI.sqrt() * v * v)
        })
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    pairs.into_iter().unzip()
}

/// The data grouped by participant, with the quadrature rule.
pub(crate) struct Mixed<'a> {
    pub link: Link,
    pub layout: &'a Layout,
    pub data: &'a PairedData,
    groups: Vec<Vec<usize>>,
    rule: Option<(Vec<f64>, Vec<f64>)>,
    /// τ of the Gaussian prior on the centred scale values, when one is needed.
    prior_sd: Option<f64>,
}

impl<'a> Mixed<'a> {
    pub fn new(
        link: Link,
        layout: &'a Layout,
        data: &'a PairedData,
        q: Quadrature,
        prior_sd: Option<f64>,
    ) -> Mixed<'a> {
        let mut groups = vec![Vec::new(); data.n_groups];
        for (k, o) in data.obs.iter().enumerate() {
            groups[o.group].push(k);
        }
        let rule = match q {
            Quadrature::Laplace | Quadrature::Agq(1) => None,
            Quadrature::Agq(n) => Some(gauss_hermite(n)),
        };
        Mixed {
            link,
            layout,
            data,
            groups,
            rule,
            prior_sd,
        }
    }

    /// Σ log P(y | σu) of one participant and its first two derivatives in u.
    fn conditional(&self, params: &[f64], sigma: f64, group: usize, u: f64) -> (f64, f64, f64) {
        let theta = &params[..self.layout.n_theta];
        let (mut v, mut d1, mut d2) = (0.0, 0.0, 0.0);
        for &k in &self.groups[group] {
            let o = &self.data.obs[k];
            let c = cell(
                self.link,
                theta,
                o.cat,
                self.layout.eta(params, o) + sigma * u,
            );
            v += c.logp;
            d1 += sigma * c.grad[2];
            d2 += sigma * sigma * c.hess[2][2];
        }
        (v, d1, d2)
    }

    /// The approximate marginal log-likelihood at `x` = (θ, α, log σ); `modes` holds each
    /// participant's conditional mode (the start of the next search, updated in place).
    pub fn loglik(&self, x: &[f64], modes: &mut [f64]) -> f64 {
        let n_fixed = self.layout.n_fixed();
        let params = &x[..n_fixed];
        let sigma = x[n_fixed].exp();
        if !self.layout.feasible(params) || !sigma.is_finite() {
            return f64::NEG_INFINITY;
        }
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let mut total = 0.0;
        if let Some(tau) = self.prior_sd {
            let t = self.layout.stim_param.len();
            let alpha: Vec<f64> = (0..t)
                .map(|s| self.layout.stim_param[s].map_or(0.0, |k| params[k]))
                .collect();
            let mean = alpha.iter().sum::<f64>() / t as f64;
            total -= 0.5 * alpha.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (tau * tau);
        }
        for (group, mode) in modes.iter_mut().enumerate().take(self.groups.len()) {
            let g = |u: f64| {
                let (v, d1, d2) = self.conditional(params, sigma, group, u);
                (v - 0.5 * u * u - half_log_2pi, d1 - u, d2 - 1.0)
            };
            let mut u = if mode.is_finite() { *mode } else { 0.0 };
            let (mut gv, mut g1, mut g2) = g(u);
            for _ in 0..100 {
                let step = -g1 / g2;
                let mut t = 1.0;
                let mut moved = false;
                while t > 1e-10 {
                    let (v, d1, d2) = g(u + t * step);
                    if v.is_finite() && v >= gv - 1e-14 * gv.abs() {
                        u += t * step;
                        (gv, g1, g2) = (v, d1, d2);
                        moved = true;
                        break;
                    }
                    t *= 0.5;
                }
                if !moved || g1.abs() < 1e-11 {
                    break;
                }
            }
            *mode = u;
            if !gv.is_finite() || g2 >= 0.0 {
                return f64::NEG_INFINITY;
            }
            let s = 1.0 / (-g2).sqrt();
            total += match &self.rule {
                None => gv + half_log_2pi + s.ln(),
                Some((nodes, weights)) => {
                    let terms: Vec<f64> = nodes
                        .iter()
                        .zip(weights)
                        .map(|(&xk, &wk)| {
                            wk.ln() + xk * xk + g(u + std::f64::consts::SQRT_2 * s * xk).0
                        })
                        .collect();
                    let m = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    m + terms.iter().map(|t| (t - m).exp()).sum::<f64>().ln()
                        + (std::f64::consts::SQRT_2 * s).ln()
                }
            };
        }
        total
    }

    fn gradient(&self, x: &[f64], modes: &mut [f64]) -> DVector<f64> {
        let mut g = DVector::zeros(x.len());
        for i in 0..x.len() {
            let h = 1e-5 * x[i].abs().max(1.0);
            let mut xp = x.to_vec();
            xp[i] += h;
            let mut xm = x.to_vec();
            xm[i] -= h;
            g[i] = (self.loglik(&xp, modes) - self.loglik(&xm, modes)) / (2.0 * h);
        }
        g
    }

    fn hessian(&self, x: &[f64], modes: &mut [f64]) -> DMatrix<f64> {
        let n = x.len();
        let mut h = DMatrix::zeros(n, n);
        for i in 0..n {
            let d = 1e-4 * x[i].abs().max(1.0);
            let mut xp = x.to_vec();
            xp[i] += d;
            let mut xm = x.to_vec();
            xm[i] -= d;
            let gp = self.gradient(&xp, modes);
            let gm = self.gradient(&xm, modes);
            for j in 0..n {
                h[(i, j)] = (gp[j] - gm[j]) / (2.0 * d);
            }
        }
        (&h + h.transpose()) * 0.5
    }

    /// Maximises the approximate marginal likelihood from the fixed-effect fit `start` (θ, α).
    /// Returns the fit over (θ, α, log σ) and the conditional modes û_p.
    pub fn fit(&self, start: &[f64]) -> Result<(NewtonFit, Vec<f64>), AnalysisError> {
        let mut x: Vec<f64> = start.to_vec();
        x.push(0.5f64.ln());
        let mut modes = vec![0.0; self.groups.len()];
        let mut value = self.loglik(&x, &mut modes);
        if !value.is_finite() {
            x = start_values(self.link, self.layout, self.data);
            x.push(0.5f64.ln());
            value = self.loglik(&x, &mut modes);
        }
        if !value.is_finite() {
            return Err(AnalysisError::Fit {
                what: "random-effect model".into(),
                message: "the log-likelihood is not finite at the start".into(),
            });
        }
        let n = x.len();
        let mut grad = self.gradient(&x, &mut modes);
        let mut inv = DMatrix::<f64>::identity(n, n) * 0.1;
        let mut iterations = 0;
        for _ in 0..300 {
            iterations += 1;
            if grad.amax() < 1e-6 {
                break;
            }
            let dir = &inv * &grad;
            let slope = grad.dot(&dir);
            let dir = if slope > 0.0 { dir } else { grad.clone() };
            let slope = grad.dot(&dir);
            let mut t = 1.0;
            let mut accepted = None;
            while t > 1e-12 {
                let trial: Vec<f64> = x.iter().zip(dir.iter()).map(|(a, d)| a + t * d).collect();
                let v = self.loglik(&trial, &mut modes);
                if v.is_finite() && v >= value + 1e-4 * t * slope {
                    accepted = Some((trial, v));
                    break;
                }
                t *= 0.5;
            }
            let Some((trial, v)) = accepted else {
                break;
            };
            let g_new = self.gradient(&trial, &mut modes);
            let s = DVector::from_iterator(n, trial.iter().zip(&x).map(|(a, b)| a - b));
            // BFGS on −loglik: y = ∇(−ℓ)_new − ∇(−ℓ)_old.
            let y = -(&g_new - &grad);
            let sy = s.dot(&y);
            if sy > 1e-12 {
                let rho = 1.0 / sy;
                let i = DMatrix::<f64>::identity(n, n);
                let a = &i - &s * y.transpose() * rho;
                let b = &i - &y * s.transpose() * rho;
                inv = &a * &inv * &b + &s * s.transpose() * rho;
            }
            x = trial;
            value = v;
            grad = g_new;
        }
        // Newton polish on the numerical Hessian (also the standard errors' Hessian). The
        // Hessian costs 4n² evaluations, so it is recomputed only after a step that was not
        // already negligible.
        let mut hess = self.hessian(&x, &mut modes);
        for round in 0..2 {
            let mut moved = 0.0f64;
            for _ in 0..4 {
                let Some(ch) = (-hess.clone()).cholesky() else {
                    break;
                };
                let step = ch.solve(&grad);
                let trial: Vec<f64> = x.iter().zip(step.iter()).map(|(a, d)| a + d).collect();
                let v = self.loglik(&trial, &mut modes);
                if !(v.is_finite() && v >= value - 1e-9) {
                    break;
                }
                moved = moved.max(step.amax());
                x = trial;
                value = v;
                grad = self.gradient(&x, &mut modes);
                if step.amax() < 1e-9 {
                    break;
                }
            }
            if moved < 1e-4 || round == 1 {
                break;
            }
            hess = self.hessian(&x, &mut modes);
        }
        value = self.loglik(&x, &mut modes);
        Ok((
            NewtonFit {
                params: x,
                loglik: value,
                hessian: hess,
                iterations,
            },
            modes,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_hermite_integrates_polynomials_exactly() {
        // ∫ x^{2m} e^{−x²} dx = Γ(m + ½) = (2m − 1)!! √π / 2^m.
        for n in [2usize, 5, 10, 20] {
            let (x, w) = gauss_hermite(n);
            for m in 0..n {
                let exact = (1..=m).map(|k| (2 * k - 1) as f64).product::<f64>()
                    * std::f64::consts::PI.sqrt()
                    / 2f64.powi(m as i32);
                let sum: f64 = x
                    .iter()
                    .zip(&w)
                    .map(|(x, w)| w * x.powi(2 * m as i32))
                    .sum();
                assert!((sum - exact).abs() < 1e-10 * exact, "n {n} m {m}");
            }
        }
    }

    #[test]
    fn quadrature_spellings() {
        assert_eq!(
            "laplace".parse::<Quadrature>().ok(),
            Some(Quadrature::Laplace)
        );
        assert_eq!("agq:7".parse::<Quadrature>().ok(), Some(Quadrature::Agq(7)));
        assert!("agq:0".parse::<Quadrature>().is_err());
        assert!("gauss".parse::<Quadrature>().is_err());
    }
}

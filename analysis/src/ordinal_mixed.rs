//! The cumulative link model with random participant effects:
//! P(Y ≤ c | u_p) = F(θ_c − η − z·u_p), u_p ~ N(0, I_q) independent between participants, with
//! - a location effect: z·u_p = σ u_p (q = 1), `(1 | participant)` in R's `clmm`;
//! - per-participant scale values α_s + σ_a u_{p,s} around the scale values α (the ordinal
//!   counterpart of Scheffé's individual differences) and a location effect σ_b u_{p,0}:
//!   z·u_p = σ_b u_{p,0} + σ_a (u_{p,first} − u_{p,second}) (q = 1 + T). With per-participant
//!   thresholds the location is part of the thresholds and only σ_a is fitted (q = T).
//!
//! The marginal likelihood of participant p is ∫ exp(g_p(u)) du with
//! g_p(u) = Σ log P(y | u) − |u|²/2 − (q/2) log 2π. Both approximations centre on the conditional
//! mode û_p (Newton; g_p is concave for log-concave F) and scale by L_p, L_p L_pᵀ =
//! (−g_p″(û_p))⁻¹:
//! - Laplace: log L_p ≈ g_p(û_p) + (q/2) log 2π + log det L_p;
//! - adaptive Gauss–Hermite with N nodes x_k, weights w_k per dimension (weight function
//!   e^{−x²}), tensor product over the q dimensions:
//!   log L_p ≈ log(2^{q/2} det L_p Σ_k Π w_k e^{|x_k|²} exp(g_p(û_p + √2 L_p x_k))), which is the
//!   Laplace value at N = 1.
//!
//! The outer maximisation over (θ, α, log σ) is BFGS with central-difference gradients, then
//! Newton steps on a central-difference Hessian, which also gives the standard errors (the
//! Hessian of the point the polish started from when the steps after it were below 1e-4).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::error::AnalysisError;
use crate::ordinal::{Layout, Link, NewtonFit, PairedData, cell_eta, start_values};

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

/// Which random effects each participant p has, u_p ~ N(0, I) of dimension q.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Effects {
    /// b_p = σ u_p added to η (q = 1, one variance component).
    Location,
    /// Per-participant scale values α_s + σ_a u_{p,s} (q = T) and, when `location`, also
    /// b_p = σ_b u_{p,0} (q = 1 + T); the components are (σ_b, σ_a) or (σ_a).
    ScaleValues { location: bool },
}

impl Effects {
    /// Number of variance components.
    pub fn n_components(self) -> usize {
        match self {
            Effects::Location | Effects::ScaleValues { location: false } => 1,
            Effects::ScaleValues { location: true } => 2,
        }
    }

    /// Dimension of one participant's random effect.
    fn dim(self, n_stim: usize) -> usize {
        match self {
            Effects::Location => 1,
            Effects::ScaleValues { location } => n_stim + usize::from(location),
        }
    }
}

/// Largest number of adaptive Gauss–Hermite nodes per participant (N^q) accepted.
pub(crate) const MAX_AGQ_NODES: usize = 20_000;

/// The data grouped by participant, with the quadrature rule.
pub(crate) struct Mixed<'a> {
    pub link: Link,
    pub layout: &'a Layout,
    pub data: &'a PairedData,
    effects: Effects,
    /// Dimension q of each participant's effect.
    dim: usize,
    groups: Vec<Vec<usize>>,
    /// Tensor-product nodes (q coordinates each) and log weights, adaptive Gauss–Hermite.
    rule: Option<(Vec<Vec<f64>>, Vec<f64>)>,
    /// τ of the Gaussian prior on the centred scale values, when one is needed.
    prior_sd: Option<f64>,
}

impl<'a> Mixed<'a> {
    pub fn new(
        link: Link,
        layout: &'a Layout,
        data: &'a PairedData,
        effects: Effects,
        q: Quadrature,
        prior_sd: Option<f64>,
    ) -> Result<Mixed<'a>, AnalysisError> {
        let mut groups = vec![Vec::new(); data.n_groups];
        for (k, o) in data.obs.iter().enumerate() {
            groups[o.group].push(k);
        }
        let dim = effects.dim(data.n_stim);
        let rule = match q {
            Quadrature::Laplace | Quadrature::Agq(1) => None,
            Quadrature::Agq(n) => {
                let total = (n as f64).powi(dim as i32);
                if total > MAX_AGQ_NODES as f64 {
                    return Err(AnalysisError::Invalid {
                        name: "quadrature".into(),
                        message: format!(
                            "agq:{n} over a {dim}-dimensional participant effect needs {n}^{dim} \
                             nodes per participant, more than {MAX_AGQ_NODES}: use laplace or \
                             fewer nodes"
                        ),
                    });
                }
                let (x, w) = gauss_hermite(n);
                let mut nodes = vec![Vec::new()];
                let mut log_w = vec![0.0];
                for _ in 0..dim {
                    let mut next_nodes = Vec::with_capacity(nodes.len() * n);
                    let mut next_w = Vec::with_capacity(nodes.len() * n);
                    for (node, lw) in nodes.iter().zip(&log_w) {
                        for (xk, wk) in x.iter().zip(&w) {
                            let mut v = node.clone();
                            v.push(*xk);
                            next_nodes.push(v);
                            next_w.push(lw + wk.ln() + xk * xk);
                        }
                    }
                    nodes = next_nodes;
                    log_w = next_w;
                }
                Some((nodes, log_w))
            }
        };
        Ok(Mixed {
            link,
            layout,
            data,
            effects,
            dim,
            groups,
            rule,
            prior_sd,
        })
    }

    /// The random part of η of one observation: (index in u_p, coefficient) pairs, of which the
    /// first `len` are used (the location effect has one, the scale values two or three).
    fn design(&self, sigmas: &[f64], o: &crate::ordinal::PairedObs) -> ([(usize, f64); 3], usize) {
        match self.effects {
            Effects::Location => ([(0, sigmas[0]), (0, 0.0), (0, 0.0)], 1),
            Effects::ScaleValues { location: true } => (
                [
                    (0, sigmas[0]),
                    (1 + o.first, sigmas[1]),
                    (1 + o.second, -sigmas[1]),
                ],
                3,
            ),
            Effects::ScaleValues { location: false } => {
                ([(o.first, sigmas[0]), (o.second, -sigmas[0]), (0, 0.0)], 2)
            }
        }
    }

    /// Σ log P(y | u) of one participant, its gradient and Hessian in u.
    fn conditional(
        &self,
        params: &[f64],
        sigmas: &[f64],
        group: usize,
        u: &DVector<f64>,
    ) -> (f64, DVector<f64>, DMatrix<f64>) {
        let q = self.dim;
        let mut v = 0.0;
        let mut d1 = DVector::zeros(q);
        let mut d2 = DMatrix::zeros(q, q);
        for &k in &self.groups[group] {
            let o = &self.data.obs[k];
            let (theta, cat, _) = self.layout.thresholds(params, o);
            let (z, len) = self.design(sigmas, o);
            let z = &z[..len];
            let random: f64 = z.iter().map(|&(i, c)| c * u[i]).sum();
            let (logp, grad, hess) =
                cell_eta(self.link, theta, cat, self.layout.eta(params, o) + random);
            v += logp;
            for &(i, ci) in z {
                d1[i] += ci * grad;
                for &(j, cj) in z {
                    d2[(i, j)] += ci * cj * hess;
                }
            }
        }
        (v, d1, d2)
    }

    /// The approximate marginal log-likelihood at `x` = (θ, α, log σ of each component);
    /// `modes` holds each participant's conditional mode (q values each, the start of the next
    /// search, updated in place).
    pub fn loglik(&self, x: &[f64], modes: &mut [f64]) -> f64 {
        let n_fixed = self.layout.n_fixed();
        let params = &x[..n_fixed];
        let sigmas: Vec<f64> = x[n_fixed..].iter().map(|l| l.exp()).collect();
        if !self.layout.feasible(params) || sigmas.iter().any(|s| !s.is_finite()) {
            return f64::NEG_INFINITY;
        }
        let q = self.dim;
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
        for group in 0..self.groups.len() {
            // g_p(u) = Σ log P(y | u) − |u|²/2 − (q/2) log 2π, concave.
            let g = |u: &DVector<f64>| {
                let (v, d1, d2) = self.conditional(params, &sigmas, group, u);
                (
                    v - 0.5 * u.norm_squared() - q as f64 * half_log_2pi,
                    d1 - u,
                    d2 - DMatrix::identity(q, q),
                )
            };
            let mode = &mut modes[group * q..(group + 1) * q];
            let mut u = DVector::from_iterator(
                q,
                mode.iter().map(|m| if m.is_finite() { *m } else { 0.0 }),
            );
            let (mut gv, mut g1, mut g2) = g(&u);
            for _ in 0..100 {
                let Some(ch) = (-g2.clone()).cholesky() else {
                    return f64::NEG_INFINITY;
                };
                let step = ch.solve(&g1);
                let mut t = 1.0;
                let mut moved = false;
                while t > 1e-10 {
                    let trial = &u + &step * t;
                    let (v, d1, d2) = g(&trial);
                    if v.is_finite() && v >= gv - 1e-14 * gv.abs() {
                        u = trial;
                        (gv, g1, g2) = (v, d1, d2);
                        moved = true;
                        break;
                    }
                    t *= 0.5;
                }
                if !moved || g1.amax() < 1e-11 {
                    break;
                }
            }
            mode.copy_from_slice(u.as_slice());
            if !gv.is_finite() {
                return f64::NEG_INFINITY;
            }
            // L Lᵀ = (−g″(û))⁻¹ from the Cholesky factor C Cᵀ = −g″: L = C⁻ᵀ, log det L =
            // −Σ log C_ii.
            let Some(ch) = (-g2).cholesky() else {
                return f64::NEG_INFINITY;
            };
            let c = ch.l();
            let log_det_l: f64 = -(0..q).map(|i| c[(i, i)].ln()).sum::<f64>();
            total += match &self.rule {
                None => gv + q as f64 * half_log_2pi + log_det_l,
                Some((nodes, log_w)) => {
                    let ct = c.transpose();
                    let terms: Vec<f64> = nodes
                        .iter()
                        .zip(log_w)
                        .map(|(xk, lw)| {
                            let xv = DVector::from_column_slice(xk) * std::f64::consts::SQRT_2;
                            // L x = C⁻ᵀ x.
                            let shift = ct
                                .solve_upper_triangular(&xv)
                                .unwrap_or_else(|| DVector::from_element(q, f64::NAN));
                            lw + g(&(&u + shift)).0
                        })
                        .collect();
                    let m = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    m + terms.iter().map(|t| (t - m).exp()).sum::<f64>().ln()
                        + 0.5 * q as f64 * 2f64.ln()
                        + log_det_l
                }
            };
        }
        total
    }

    fn gradient(&self, x: &[f64], modes: &mut [f64]) -> DVector<f64> {
        gradient_of(&mut |p| self.loglik(p, modes), x)
    }

    /// The profile log-likelihood at x_i = v: the approximate marginal log-likelihood maximised
    /// over every other parameter by BFGS from the optimum `fit` (its Hessian gives the start's
    /// inverse Hessian), the modes warm-started from `modes`.
    pub fn profile(&self, fit: &NewtonFit, modes: &[f64], i: usize, v: f64) -> f64 {
        let n = fit.params.len();
        let keep: Vec<usize> = (0..n).filter(|&k| k != i).collect();
        let expand = |r: &[f64]| {
            let mut full = Vec::with_capacity(n);
            full.extend_from_slice(&r[..i]);
            full.push(v);
            full.extend_from_slice(&r[i..]);
            full
        };
        let mut modes = modes.to_vec();
        let inv = (-fit.hessian.select_rows(&keep).select_columns(&keep))
            .cholesky()
            .map_or_else(
                || DMatrix::<f64>::identity(n - 1, n - 1) * 0.1,
                |c| c.inverse(),
            );
        // The conditional maximum moves by the regression of the others on x_i.
        let start: Vec<f64> = keep.iter().map(|&k| fit.params[k]).collect();
        let mut f = |r: &[f64]| self.loglik(&expand(r), &mut modes);
        let value = f(&start);
        bfgs(&mut f, start, inv, value, 1e-6).1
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
    /// Returns the fit over (θ, α, log σ of each component) and the conditional modes û_p (q
    /// values per participant).
    pub fn fit(&self, start: &[f64]) -> Result<(NewtonFit, Vec<f64>), AnalysisError> {
        let n_components = self.effects.n_components();
        let mut x: Vec<f64> = start.to_vec();
        x.extend(std::iter::repeat_n(0.5f64.ln(), n_components));
        let mut modes = vec![0.0; self.groups.len() * self.dim];
        let mut value = self.loglik(&x, &mut modes);
        if !value.is_finite() {
            x = start_values(self.link, self.layout, self.data);
            x.extend(std::iter::repeat_n(0.5f64.ln(), n_components));
            value = self.loglik(&x, &mut modes);
        }
        if !value.is_finite() {
            return Err(AnalysisError::Fit {
                what: "random-effect model".into(),
                message: "the log-likelihood is not finite at the start".into(),
            });
        }
        let n = x.len();
        let (xb, vb, gb, iterations) = bfgs(
            &mut |p| self.loglik(p, &mut modes),
            x,
            DMatrix::<f64>::identity(n, n) * 0.1,
            value,
            1e-6,
        );
        x = xb;
        value = vb;
        let mut grad = gb;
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

/// Central-difference gradient of `f` at `x`, steps 1e-5 max(1, |x_i|).
fn gradient_of(f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64]) -> DVector<f64> {
    let mut g = DVector::zeros(x.len());
    for i in 0..x.len() {
        let h = 1e-5 * x[i].abs().max(1.0);
        let mut xp = x.to_vec();
        xp[i] += h;
        let mut xm = x.to_vec();
        xm[i] -= h;
        g[i] = (f(&xp) - f(&xm)) / (2.0 * h);
    }
    g
}

/// Maximises `f` by BFGS (on −f) with central-difference gradients and Armijo step halving,
/// from `x` (where f is `value`) with `inv` the starting inverse Hessian of −f, until the
/// largest gradient entry is below `tol` or no step ascends (300 iterations at most). Returns
/// the point, its value, its gradient and the iterations taken.
fn bfgs(
    f: &mut dyn FnMut(&[f64]) -> f64,
    mut x: Vec<f64>,
    mut inv: DMatrix<f64>,
    mut value: f64,
    tol: f64,
) -> (Vec<f64>, f64, DVector<f64>, usize) {
    let n = x.len();
    let mut grad = gradient_of(f, &x);
    let mut iterations = 0;
    for _ in 0..300 {
        iterations += 1;
        if grad.amax() < tol {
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
            let v = f(&trial);
            if v.is_finite() && v >= value + 1e-4 * t * slope {
                accepted = Some((trial, v));
                break;
            }
            t *= 0.5;
        }
        let Some((trial, v)) = accepted else {
            break;
        };
        let g_new = gradient_of(f, &trial);
        let s = DVector::from_iterator(n, trial.iter().zip(&x).map(|(a, b)| a - b));
        // BFGS on −f: y = ∇(−f)_new − ∇(−f)_old.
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
    (x, value, grad, iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ordinal::{PairedObs, cell};

    /// Ratings in 3 categories of 3 stimuli by 3 participants, 8 judgements each.
    fn small_data() -> PairedData {
        let pairs = [
            (0, 1),
            (1, 2),
            (2, 0),
            (1, 0),
            (0, 2),
            (2, 1),
            (0, 1),
            (2, 0),
        ];
        let mut obs = Vec::new();
        for group in 0..3 {
            for (k, &(first, second)) in pairs.iter().enumerate() {
                obs.push(PairedObs {
                    cat: (k * 7 + group * 5 + first) % 3,
                    first,
                    second,
                    group,
                });
            }
        }
        PairedData {
            n_cat: 3,
            n_stim: 3,
            n_groups: 3,
            obs,
        }
    }

    /// log ∫ Π P(y | u) φ_q(u) du summed over participants by a non-adaptive product
    /// Gauss–Hermite rule with `n` nodes per dimension, the random part of η written out
    /// separately from `Mixed::design`.
    fn brute_force(
        link: Link,
        layout: &Layout,
        data: &PairedData,
        params: &[f64],
        location: Option<f64>,
        sigma_a: f64,
        n: usize,
    ) -> f64 {
        let (x, w) = gauss_hermite(n);
        let q = data.n_stim + usize::from(location.is_some());
        let mut total = 0.0;
        for group in 0..data.n_groups {
            let mut sum = 0.0;
            let mut index = vec![0usize; q];
            loop {
                let u: Vec<f64> = index
                    .iter()
                    .map(|&i| std::f64::consts::SQRT_2 * x[i])
                    .collect();
                let weight: f64 = index.iter().map(|&i| w[i]).product();
                let mut log_p = 0.0;
                for o in data.obs.iter().filter(|o| o.group == group) {
                    let (theta, cat, _) = layout.thresholds(params, o);
                    let (b, a) = match location {
                        Some(sd) => (sd * u[0], &u[1..]),
                        None => (0.0, &u[..]),
                    };
                    let eta = layout.eta(params, o) + b + sigma_a * (a[o.first] - a[o.second]);
                    log_p += cell(link, theta, cat, eta).logp;
                }
                sum += weight * log_p.exp();
                let mut d = 0;
                while d < q {
                    index[d] += 1;
                    if index[d] < n {
                        break;
                    }
                    index[d] = 0;
                    d += 1;
                }
                if d == q {
                    break;
                }
            }
            total += (sum / std::f64::consts::PI.powf(q as f64 / 2.0)).ln();
        }
        total
    }

    #[test]
    fn scale_value_effects_match_a_brute_force_integral() {
        let data = small_data();
        for link in [Link::Probit, Link::Logit] {
            // Common thresholds with the location effect (q = 4).
            let layout = Layout::new(&data, 0);
            let params = [-0.5, 0.7, 0.3, -0.4];
            let (sb, sa) = (0.6, 0.8);
            let exact = brute_force(link, &layout, &data, &params, Some(sb), sa, 24);
            let effects = Effects::ScaleValues { location: true };
            let mixed =
                Mixed::new(link, &layout, &data, effects, Quadrature::Agq(9), None).expect("nodes");
            let x = [&params[..], &[sb.ln(), sa.ln()]].concat();
            let mut modes = vec![0.0; 3 * 4];
            let agq = mixed.loglik(&x, &mut modes);
            assert!(
                (agq - exact).abs() < 1e-7 * exact.abs(),
                "{link}: {agq} vs {exact}"
            );
            let laplace = Mixed::new(link, &layout, &data, effects, Quadrature::Laplace, None)
                .expect("laplace")
                .loglik(&x, &mut modes);
            assert!(
                (laplace - exact).abs() < 2e-2 * exact.abs(),
                "{laplace} vs {exact}"
            );

            // Per-participant thresholds, scale values only (q = 3).
            let layout = Layout::per_group(&data, 0);
            let mut params: Vec<f64> = Vec::new();
            for g in 0..3 {
                params.extend([-0.6 + 0.1 * g as f64, 0.5 + 0.2 * g as f64]);
            }
            params.extend([0.3, -0.4]);
            let exact = brute_force(link, &layout, &data, &params, None, sa, 30);
            let effects = Effects::ScaleValues { location: false };
            let mixed = Mixed::new(link, &layout, &data, effects, Quadrature::Agq(12), None)
                .expect("nodes");
            let x = [&params[..], &[sa.ln()]].concat();
            let mut modes = vec![0.0; 3 * 3];
            let agq = mixed.loglik(&x, &mut modes);
            assert!(
                (agq - exact).abs() < 1e-7 * exact.abs(),
                "{link}: {agq} vs {exact}"
            );
        }
    }

    #[test]
    fn two_stimuli_scale_values_are_a_location_effect_of_the_summed_variance() {
        // With two stimuli always shown in the same order, σ_b u_0 + σ_a (u_1 − u_2) is one
        // normal effect of variance σ_b² + 2σ_a², and Laplace is exact along the directions the
        // data do not see.
        let data = PairedData {
            n_stim: 2,
            obs: small_data()
                .obs
                .into_iter()
                .filter(|o| o.first == 0 && o.second == 1)
                .collect(),
            ..small_data()
        };
        let layout = Layout::new(&data, 0);
        let params = [-0.4, 0.6, 0.25];
        let (sb, sa) = (0.5f64, 0.7f64);
        let combined = (sb * sb + 2.0 * sa * sa).sqrt();
        for q in [Quadrature::Laplace, Quadrature::Agq(12)] {
            let effects = Effects::ScaleValues { location: true };
            let two = Mixed::new(Link::Probit, &layout, &data, effects, q, None)
                .expect("nodes")
                .loglik(&[&params[..], &[sb.ln(), sa.ln()]].concat(), &mut [0.0; 9]);
            let one = Mixed::new(Link::Probit, &layout, &data, Effects::Location, q, None)
                .expect("nodes")
                .loglik(&[&params[..], &[combined.ln()]].concat(), &mut [0.0; 3]);
            let tol = if q == Quadrature::Laplace {
                1e-10
            } else {
                1e-6
            };
            assert!((two - one).abs() < tol * one.abs(), "{q:?}: {two} vs {one}");
        }
    }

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

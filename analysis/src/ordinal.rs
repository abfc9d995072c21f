//! Cumulative link models of paired ratings, fitted by maximum likelihood.
//!
//! A judgement of the ordered pair (first, second) falls in category c of the K observed rating
//! categories (ordered from the most negative rating up) with
//!
//! ```text
//! P(Y ≤ c) = F(θ_c − η),   η = α_first − α_second (+ b_participant in the mixed model)
//! ```
//!
//! F the standard normal (probit) or logistic (logit) distribution function, θ_1 < … < θ_{K−1}
//! free thresholds (a presentation-order effect shows as their asymmetry about 0) and α the scale
//! values. The fit fixes α of a reference stimulus (the first shown, in analysis order) at 0;
//! the values reported are then centred to sum to zero, with the reference contrasts beside them.
//! The two-category case (forced choice, or the sign of the rating) is Thurstone's Case V
//! (probit: P(first preferred) = Φ(α_first − α_second − θ)) and Bradley–Terry (logit), the
//! threshold θ being minus the first position's advantage.
//!
//! Both links have log-concave F, so the log-likelihood is concave in (θ, α) and Newton's method
//! with step halving converges from the start used here (thresholds from the marginal category
//! proportions, α = 0).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use statrs::function::erf::erfc_inv;

use crate::error::AnalysisError;

/// The distribution function F of the latent difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Link {
    /// The standard normal (Thurstone).
    #[default]
    Probit,
    /// The standard logistic (Bradley–Terry).
    Logit,
}

impl Link {
    /// The lower-case name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Link::Probit => "probit",
            Link::Logit => "logit",
        }
    }

    /// F(x).
    pub fn cdf(self, x: f64) -> f64 {
        match self {
            // libm's erfc keeps full double precision in the tails.
            Link::Probit => 0.5 * libm::erfc(-x / std::f64::consts::SQRT_2),
            Link::Logit => {
                if x >= 0.0 {
                    1.0 / (1.0 + (-x).exp())
                } else {
                    let e = x.exp();
                    e / (1.0 + e)
                }
            }
        }
    }

    /// The density f(x) = F′(x).
    pub fn pdf(self, x: f64) -> f64 {
        match self {
            Link::Probit => (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt(),
            Link::Logit => self.cdf(x) * self.cdf(-x),
        }
    }

    /// f′(x).
    #[cfg(test)]
    fn dpdf(self, x: f64) -> f64 {
        self.pdf_and_slope(x).1
    }

    /// (f(x), f′(x)) from one evaluation of the exponential(s) they share.
    fn pdf_and_slope(self, x: f64) -> (f64, f64) {
        match self {
            Link::Probit => {
                let f = self.pdf(x);
                (f, -x * f)
            }
            Link::Logit => {
                let (up, down) = (self.cdf(x), self.cdf(-x));
                let f = up * down;
                (f, f * (down - up))
            }
        }
    }

    /// F⁻¹(p) for 0 < p < 1.
    pub fn quantile(self, p: f64) -> f64 {
        match self {
            Link::Probit => -std::f64::consts::SQRT_2 * erfc_inv(2.0 * p),
            Link::Logit => (p / (1.0 - p)).ln(),
        }
    }
}

impl std::fmt::Display for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Link {
    type Err = AnalysisError;

    fn from_str(s: &str) -> Result<Link, AnalysisError> {
        match s {
            "probit" => Ok(Link::Probit),
            "logit" => Ok(Link::Logit),
            _ => Err(AnalysisError::Invalid {
                name: "link".into(),
                message: format!("`{s}`: expected probit or logit"),
            }),
        }
    }
}

/// One judgement in model terms: local category and stimulus indices.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairedObs {
    /// Category 0..K−1 (0: the most negative rating observed).
    pub cat: usize,
    pub first: usize,
    pub second: usize,
    /// Participant (group of the random effect), 0..n_groups.
    pub group: usize,
}

/// The judgements of one word pair, ready for fitting.
#[derive(Debug, Clone)]
pub(crate) struct PairedData {
    /// Number of categories K ≥ 2.
    pub n_cat: usize,
    /// Number of stimuli that take part.
    pub n_stim: usize,
    /// Number of participants.
    pub n_groups: usize,
    pub obs: Vec<PairedObs>,
}

/// One set of ordered thresholds, shared by the groups that use it.
#[derive(Debug, Clone)]
pub(crate) struct ThresholdBlock {
    /// Parameter index of the block's first threshold.
    pub start: usize,
    /// Number of thresholds (the block's categories less one).
    pub len: usize,
    /// The block's own category of each data category: the categories its groups never used
    /// are merged with the next one used (the likelihood's supremum puts the threshold between
    /// them at the neighbour's, or at ±∞ for an unused end).
    pub local: Vec<usize>,
    /// The data category just below each of the block's thresholds and just above it.
    pub between: Vec<(usize, usize)>,
}

/// Parameter layout: the thresholds (one block shared by every group, or one block per group),
/// then α of every stimulus but the reference (fixed at 0).
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    /// Number of threshold parameters in all blocks.
    pub n_theta: usize,
    /// Parameter index of each stimulus's α (`None` for the reference).
    pub stim_param: Vec<Option<usize>>,
    pub blocks: Vec<ThresholdBlock>,
    /// The block of each group.
    pub block_of_group: Vec<usize>,
}

impl Layout {
    /// Thresholds θ_1..θ_{K−1} common to every group.
    pub fn new(data: &PairedData, reference: usize) -> Layout {
        let used = vec![true; data.n_cat];
        let block = ThresholdBlock::of_used(0, &used);
        Layout::with_blocks(data, reference, vec![block], vec![0; data.n_groups])
    }

    /// One block of thresholds per group, between the categories that group used.
    pub fn per_group(data: &PairedData, reference: usize) -> Layout {
        let mut used = vec![vec![false; data.n_cat]; data.n_groups];
        for o in &data.obs {
            used[o.group][o.cat] = true;
        }
        let mut start = 0;
        let blocks = used
            .iter()
            .map(|u| {
                let b = ThresholdBlock::of_used(start, u);
                start += b.len;
                b
            })
            .collect();
        Layout::with_blocks(data, reference, blocks, (0..data.n_groups).collect())
    }

    fn with_blocks(
        data: &PairedData,
        reference: usize,
        blocks: Vec<ThresholdBlock>,
        block_of_group: Vec<usize>,
    ) -> Layout {
        let n_theta = blocks.iter().map(|b| b.len).sum();
        let mut next = n_theta;
        let stim_param = (0..data.n_stim)
            .map(|s| {
                if s == reference {
                    None
                } else {
                    next += 1;
                    Some(next - 1)
                }
            })
            .collect();
        Layout {
            n_theta,
            stim_param,
            blocks,
            block_of_group,
        }
    }

    /// Number of fixed-effect parameters.
    pub fn n_fixed(&self) -> usize {
        self.n_theta + self.stim_param.len() - 1
    }

    /// The thresholds of an observation's block, its category within the block and the
    /// parameter index of the block's first threshold.
    pub fn thresholds<'p>(&self, params: &'p [f64], o: &PairedObs) -> (&'p [f64], usize, usize) {
        let b = &self.blocks[self.block_of_group[o.group]];
        (&params[b.start..b.start + b.len], b.local[o.cat], b.start)
    }

    /// η without random effect.
    pub fn eta(&self, params: &[f64], o: &PairedObs) -> f64 {
        let a = |s: usize| self.stim_param[s].map_or(0.0, |k| params[k]);
        a(o.first) - a(o.second)
    }

    /// True when the thresholds of every block are strictly increasing and every parameter
    /// finite.
    pub fn feasible(&self, params: &[f64]) -> bool {
        params.iter().all(|p| p.is_finite())
            && self.blocks.iter().all(|b| {
                params[b.start..b.start + b.len]
                    .windows(2)
                    .all(|w| w[0] < w[1])
            })
    }
}

impl ThresholdBlock {
    fn of_used(start: usize, used: &[bool]) -> ThresholdBlock {
        let cats: Vec<usize> = (0..used.len()).filter(|&c| used[c]).collect();
        // A data category maps to the first used category at or above it (an unused top end
        // to the last used one); only the categories the block's groups gave ever occur.
        let local = (0..used.len())
            .map(|c| {
                cats.iter()
                    .position(|&u| u >= c)
                    .unwrap_or(cats.len().saturating_sub(1))
            })
            .collect();
        ThresholdBlock {
            start,
            len: cats.len().saturating_sub(1),
            local,
            between: cats.windows(2).map(|w| (w[0], w[1])).collect(),
        }
    }
}

/// log p of one category and its derivatives with respect to (θ_upper, θ_lower, η).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cell {
    pub logp: f64,
    pub grad: [f64; 3],
    pub hess: [[f64; 3]; 3],
}

/// The category probability F(θ_c − η) − F(θ_{c−1} − η) of category `cat`, computed in the tail
/// where it keeps its digits, with the derivatives of its logarithm.
pub(crate) fn cell(link: Link, theta: &[f64], cat: usize, eta: f64) -> Cell {
    let CellParts { p, fu, gu, fl, gl } = cell_parts(link, theta, cat, eta);
    // Derivatives of p with respect to (θ_upper, θ_lower, η).
    let dp = [fu, -fl, -(fu - fl)];
    let d2p = [[gu, 0.0, -gu], [0.0, -gl, gl], [-gu, gl, gu - gl]];
    let mut grad = [0.0; 3];
    let mut hess = [[0.0; 3]; 3];
    for a in 0..3 {
        grad[a] = dp[a] / p;
        for b in 0..3 {
            hess[a][b] = d2p[a][b] / p - dp[a] * dp[b] / (p * p);
        }
    }
    Cell {
        logp: log_of(p),
        grad,
        hess,
    }
}

/// The η entries of [`cell`] alone — (log P, ∂/∂η, ∂²/∂η²) — which is all a participant's
/// random effect needs, at a fraction of the cost of the full 3 × 3 Hessian.
pub(crate) fn cell_eta(link: Link, theta: &[f64], cat: usize, eta: f64) -> (f64, f64, f64) {
    let CellParts { p, fu, gu, fl, gl } = cell_parts(link, theta, cat, eta);
    let dp = -(fu - fl);
    let grad = dp / p;
    (log_of(p), grad, (gu - gl) / p - grad * grad)
}

fn log_of(p: f64) -> f64 {
    if p > 0.0 { p.ln() } else { f64::NEG_INFINITY }
}

/// P of a category and the density and its slope at its two bounds (zero where a bound is
/// infinite).
struct CellParts {
    p: f64,
    fu: f64,
    gu: f64,
    fl: f64,
    gl: f64,
}

fn cell_parts(link: Link, theta: &[f64], cat: usize, eta: f64) -> CellParts {
    let upper = theta.get(cat).map(|t| t - eta);
    let lower = if cat == 0 {
        None
    } else {
        Some(theta[cat - 1] - eta)
    };
    let p = match (lower, upper) {
        (None, Some(u)) => link.cdf(u),
        (Some(l), None) => link.cdf(-l),
        (Some(l), Some(u)) => {
            if l > 0.0 {
                link.cdf(-l) - link.cdf(-u)
            } else {
                link.cdf(u) - link.cdf(l)
            }
        }
        (None, None) => 1.0,
    };
    let (fu, gu) = upper.map_or((0.0, 0.0), |u| link.pdf_and_slope(u));
    let (fl, gl) = lower.map_or((0.0, 0.0), |l| link.pdf_and_slope(l));
    CellParts { p, fu, gu, fl, gl }
}

/// Log-likelihood, gradient and Hessian of the fixed-effect model, with an optional location
/// offset per group and an optional Gaussian penalty −½ Σ (α_s − ᾱ)² / τ² on the centred scale
/// values (`prior_sd` τ).
pub(crate) fn loglik_fixed(
    link: Link,
    layout: &Layout,
    data: &PairedData,
    params: &[f64],
    offsets: Option<&[f64]>,
    prior_sd: Option<f64>,
) -> (f64, DVector<f64>, DMatrix<f64>) {
    let n = params.len();
    let mut ll = 0.0;
    let mut grad = DVector::zeros(n);
    let mut hess = DMatrix::zeros(n, n);
    for o in &data.obs {
        let (theta, cat, start) = layout.thresholds(params, o);
        let eta = layout.eta(params, o) + offsets.map_or(0.0, |b| b[o.group]);
        let c = cell(link, theta, cat, eta);
        ll += c.logp;
        // (parameter index, coefficient) of θ_upper, θ_lower, η.
        let mut idx: [Vec<(usize, f64)>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        if cat < theta.len() {
            idx[0].push((start + cat, 1.0));
        }
        if cat > 0 {
            idx[1].push((start + cat - 1, 1.0));
        }
        if let Some(k) = layout.stim_param[o.first] {
            idx[2].push((k, 1.0));
        }
        if let Some(k) = layout.stim_param[o.second] {
            idx[2].push((k, -1.0));
        }
        for a in 0..3 {
            for &(i, ci) in &idx[a] {
                grad[i] += ci * c.grad[a];
                for (b, list) in idx.iter().enumerate() {
                    for &(j, cj) in list {
                        hess[(i, j)] += ci * cj * c.hess[a][b];
                    }
                }
            }
        }
    }
    if let Some(tau) = prior_sd {
        let t = layout.stim_param.len();
        let alpha: Vec<f64> = (0..t)
            .map(|s| layout.stim_param[s].map_or(0.0, |k| params[k]))
            .collect();
        let mean = alpha.iter().sum::<f64>() / t as f64;
        let w = 1.0 / (tau * tau);
        ll -= 0.5 * w * alpha.iter().map(|a| (a - mean).powi(2)).sum::<f64>();
        for (s, a) in alpha.iter().enumerate() {
            let Some(i) = layout.stim_param[s] else {
                continue;
            };
            grad[i] -= w * (a - mean);
            for r in 0..t {
                let Some(j) = layout.stim_param[r] else {
                    continue;
                };
                let centring = if r == s { 1.0 } else { 0.0 } - 1.0 / t as f64;
                hess[(i, j)] -= w * centring;
            }
        }
    }
    (ll, grad, hess)
}

/// The result of a Newton fit.
#[derive(Debug, Clone)]
pub(crate) struct NewtonFit {
    pub params: Vec<f64>,
    pub loglik: f64,
    /// The Hessian of the log-likelihood at the optimum.
    pub hessian: DMatrix<f64>,
    pub iterations: usize,
}

/// Maximises a concave function by Newton's method with step halving; `f` returns value,
/// gradient and Hessian, `feasible` guards the domain. Converged when the Newton decrement
/// gᵀ(−H)⁻¹g falls below 1e-20 relative to max(1, |value|).
pub(crate) fn newton(
    what: &str,
    mut f: impl FnMut(&[f64]) -> (f64, DVector<f64>, DMatrix<f64>),
    feasible: impl Fn(&[f64]) -> bool,
    start: Vec<f64>,
) -> Result<NewtonFit, AnalysisError> {
    let mut x = start;
    let (mut value, mut grad, mut hess) = f(&x);
    if !value.is_finite() {
        return Err(AnalysisError::Fit {
            what: what.into(),
            message: "the log-likelihood is not finite at the start".into(),
        });
    }
    for iteration in 0..500 {
        let neg = -hess.clone();
        let step = match neg.clone().cholesky() {
            Some(ch) => ch.solve(&grad),
            // Not negative definite (far from the optimum, or a flat direction): a damped step.
            None => {
                let scale = neg.diagonal().abs().max().max(1.0);
                let damped = neg + DMatrix::identity(x.len(), x.len()) * scale;
                match damped.cholesky() {
                    Some(ch) => ch.solve(&grad),
                    None => &grad / scale,
                }
            }
        };
        let decrement = grad.dot(&step);
        if decrement.abs() < 1e-20 * value.abs().max(1.0) {
            return Ok(NewtonFit {
                params: x,
                loglik: value,
                hessian: hess,
                iterations: iteration,
            });
        }
        let mut t = 1.0;
        loop {
            let trial: Vec<f64> = x.iter().zip(step.iter()).map(|(a, d)| a + t * d).collect();
            if feasible(&trial) {
                let (v, g, h) = f(&trial);
                if v.is_finite() && v >= value - 1e-12 * value.abs().max(1.0) {
                    x = trial;
                    value = v;
                    grad = g;
                    hess = h;
                    break;
                }
            }
            t *= 0.5;
            if t < 1e-12 {
                // No further ascent possible along the Newton direction: at the optimum to the
                // precision of the arithmetic.
                return Ok(NewtonFit {
                    params: x,
                    loglik: value,
                    hessian: hess,
                    iterations: iteration,
                });
            }
        }
    }
    Err(AnalysisError::Fit {
        what: what.into(),
        message: "Newton's method did not converge in 500 iterations".into(),
    })
}

/// Starting values: each block's thresholds at F⁻¹ of the cumulative proportions of its
/// categories, α = 0.
pub(crate) fn start_values(link: Link, layout: &Layout, data: &PairedData) -> Vec<f64> {
    let mut counts: Vec<Vec<f64>> = layout.blocks.iter().map(|b| vec![0.0; b.len + 1]).collect();
    for o in &data.obs {
        let k = layout.block_of_group[o.group];
        counts[k][layout.blocks[k].local[o.cat]] += 1.0;
    }
    let mut x = vec![0.0; layout.n_fixed()];
    for (b, counts) in layout.blocks.iter().zip(&counts) {
        let total: f64 = counts.iter().sum();
        let mut cum = 0.0;
        for c in 0..b.len {
            cum += counts[c];
            // Keep away from 0 and 1 (a category seen once among many).
            let p = ((cum + 0.5) / (total + 1.0)).clamp(1e-6, 1.0 - 1e-6);
            x[b.start + c] = link.quantile(p);
        }
        for c in 1..b.len {
            if x[b.start + c] <= x[b.start + c - 1] {
                x[b.start + c] = x[b.start + c - 1] + 1e-3;
            }
        }
    }
    x
}

/// Fits the fixed-effect cumulative link model.
pub(crate) fn fit_fixed(
    link: Link,
    layout: &Layout,
    data: &PairedData,
    prior_sd: Option<f64>,
) -> Result<NewtonFit, AnalysisError> {
    newton(
        "cumulative link model",
        |p| loglik_fixed(link, layout, data, p, None, prior_sd),
        |p| layout.feasible(p),
        start_values(link, layout, data),
    )
}

/// Stimuli whose scale values the data bound: when the graph with an edge from i to j whenever
/// some judgement of i against j did not put i in the most favourable category is strongly
/// connected, every difference α_i − α_j is bounded above and below and the maximum-likelihood
/// estimate exists. Returns `None` when it is, else a set of stimuli that never met the rest
/// on less than the extreme category (the unanimous side).
pub(crate) fn unanimous_set(data: &PairedData) -> Option<Vec<usize>> {
    let t = data.n_stim;
    let mut adj = vec![vec![false; t]; t];
    let top = data.n_cat - 1;
    for o in &data.obs {
        // α_first − α_second bounded above unless the first got the top category.
        if o.cat < top {
            adj[o.first][o.second] = true;
        }
        // α_second − α_first bounded above unless the second was favoured to the extreme.
        if o.cat > 0 {
            adj[o.second][o.first] = true;
        }
    }
    let reach = |from: usize, forward: bool| {
        let mut seen = vec![false; t];
        let mut stack = vec![from];
        seen[from] = true;
        while let Some(a) = stack.pop() {
            for b in 0..t {
                let edge = if forward { adj[a][b] } else { adj[b][a] };
                if edge && !seen[b] {
                    seen[b] = true;
                    stack.push(b);
                }
            }
        }
        seen
    };
    let forward = reach(0, true);
    let backward = reach(0, false);
    if forward.iter().all(|&s| s) && backward.iter().all(|&s| s) {
        return None;
    }
    // The stimuli 0 cannot reach (they dominate), or else those that cannot reach 0.
    let set: Vec<usize> = if forward.iter().any(|&s| !s) {
        (0..t).filter(|&s| !forward[s]).collect()
    } else {
        (0..t).filter(|&s| !backward[s]).collect()
    };
    Some(set)
}

/// Connected components of the comparison graph (which stimuli were compared at all).
pub(crate) fn n_components(data: &PairedData) -> usize {
    let t = data.n_stim;
    let mut parent: Vec<usize> = (0..t).collect();
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    for o in &data.obs {
        let (a, b) = (find(&mut parent, o.first), find(&mut parent, o.second));
        parent[a] = b;
    }
    (0..t).filter(|&s| find(&mut parent, s) == s).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_entries_of_a_cell_are_its_derivatives_in_eta() {
        let theta = [-1.2, -0.3, 0.4, 1.5];
        for link in [Link::Probit, Link::Logit] {
            for cat in 0..=theta.len() {
                for eta in [-7.0, -1.1, 0.0, 0.35, 2.9, 8.0] {
                    let full = cell(link, &theta, cat, eta);
                    let (logp, grad, hess) = cell_eta(link, &theta, cat, eta);
                    assert_eq!(logp, full.logp);
                    assert_eq!(grad, full.grad[2]);
                    let tol = 1e-12 * (1.0 + full.hess[2][2].abs());
                    assert!((hess - full.hess[2][2]).abs() <= tol, "{link} {cat} {eta}");
                    // And against central differences of log P.
                    let h = 1e-5;
                    let at = |e: f64| cell(link, &theta, cat, e).logp;
                    let num = (at(eta + h) - at(eta - h)) / (2.0 * h);
                    assert!(
                        (num - grad).abs() < 1e-6 * (1.0 + grad.abs()),
                        "{link} {cat} {eta}"
                    );
                }
            }
        }
    }

    #[test]
    fn links_match_their_closed_forms() {
        for x in [-6.0, -1.3, 0.0, 0.4, 2.5] {
            let h = 1e-6;
            for link in [Link::Probit, Link::Logit] {
                let num = (link.cdf(x + h) - link.cdf(x - h)) / (2.0 * h);
                assert!((num - link.pdf(x)).abs() < 1e-8, "{link} pdf at {x}");
                let num = (link.pdf(x + h) - link.pdf(x - h)) / (2.0 * h);
                assert!((num - link.dpdf(x)).abs() < 1e-8, "{link} dpdf at {x}");
                let p = link.cdf(x);
                assert!((link.quantile(p) - x).abs() < 1e-8 * (1.0 + x.abs()));
            }
        }
        // Φ(1.959963984540054) = 0.975.
        let p = Link::Probit.cdf(1.959_963_984_540_054);
        assert!((p - 0.975).abs() < 1e-14, "{p}");
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let data = PairedData {
            n_cat: 4,
            n_stim: 3,
            n_groups: 1,
            obs: vec![
                PairedObs {
                    cat: 0,
                    first: 0,
                    second: 1,
                    group: 0,
                },
                PairedObs {
                    cat: 3,
                    first: 2,
                    second: 0,
                    group: 0,
                },
                PairedObs {
                    cat: 1,
                    first: 1,
                    second: 2,
                    group: 0,
                },
                PairedObs {
                    cat: 2,
                    first: 2,
                    second: 1,
                    group: 0,
                },
                PairedObs {
                    cat: 2,
                    first: 0,
                    second: 2,
                    group: 0,
                },
            ],
        };
        let layout = Layout::new(&data, 0);
        let x = vec![-0.8, 0.1, 0.9, 0.3, -0.4];
        for link in [Link::Probit, Link::Logit] {
            for prior in [None, Some(1.5)] {
                let (_, g, h) = loglik_fixed(link, &layout, &data, &x, None, prior);
                for i in 0..x.len() {
                    let d = 1e-6;
                    let mut xp = x.clone();
                    xp[i] += d;
                    let mut xm = x.clone();
                    xm[i] -= d;
                    let (fp, gp, _) = loglik_fixed(link, &layout, &data, &xp, None, prior);
                    let (fm, gm, _) = loglik_fixed(link, &layout, &data, &xm, None, prior);
                    assert!(((fp - fm) / (2.0 * d) - g[i]).abs() < 1e-7);
                    for j in 0..x.len() {
                        assert!(((gp[j] - gm[j]) / (2.0 * d) - h[(i, j)]).abs() < 1e-6);
                    }
                }
            }
        }
    }
}

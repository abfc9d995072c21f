//! Scheffé's paired comparison in its four variants (formulas and sources:
//! docs/reference-values.md).
//!
//! Per word pair: scale values α̂_i (Σα̂ = 0), the ANOVA table, yardsticks Y(0.05) and Y(0.01)
//! from the studentized range, the pairs whose difference exceeds them, and simultaneous
//! confidence intervals of the differences. Complete balanced data use the textbook closed
//! forms ([`SolvePath::ClosedForm`]); anything else fits the same linear model by least squares
//! with sequential sums of squares ([`SolvePath::LeastSquares`]). On balanced data the two
//! paths agree (tested), since the terms are then orthogonal and the order of terms is moot.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, FisherSnedecor};

use crate::error::AnalysisError;
use crate::responses::Responses;
use crate::sequential::SequentialFit;
use crate::studentized_range;

/// Which of the four Scheffé methods: the one definition, used by the analysis and by the
/// session crate's experiments and designs (the table of designs is in
/// docs/reference-values.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Scheffé (1952): each unordered pair to 2n judges, n per order; order effect per pair.
    Original,
    /// Ura (1959): every subject judges all t(t−1) ordered pairs; order and individual effects.
    Ura,
    /// Nakaya (1970): every subject judges all t(t−1)/2 pairs once; order not modelled.
    Nakaya,
    /// Haga: each unordered pair to n judges, one judgement each; order not modelled.
    Haga,
}

impl Method {
    /// All four, in the order of the CLI's help.
    pub const ALL: [Method; 4] = [Method::Original, Method::Ura, Method::Nakaya, Method::Haga];

    /// The lower-case name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::Original => "original",
            Method::Ura => "ura",
            Method::Nakaya => "nakaya",
            Method::Haga => "haga",
        }
    }

    /// True for the methods that model the presentation order (and so keep (i, j) and (j, i)
    /// apart); false for those that fold (j, i) with rating r into (i, j) with −r.
    pub fn models_order(self) -> bool {
        matches!(self, Method::Original | Method::Ura)
    }

    /// True for the methods with per-individual terms.
    pub fn models_individuals(self) -> bool {
        matches!(self, Method::Ura | Method::Nakaya)
    }

    /// Whether pairs are dealt out over judges (each judge sees only some pairs).
    pub fn distributes_pairs(self) -> bool {
        matches!(self, Method::Original | Method::Haga)
    }

    /// Whether the method needs a "no difference" midpoint (rating 0) on the scale. All four
    /// do: their models are symmetric in the rating with 0 meaning "no preference".
    pub fn needs_midpoint(self) -> bool {
        true
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = AnalysisError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| AnalysisError::Invalid {
                name: "method".into(),
                message: format!("unknown method `{s}` (expected original, ura, nakaya or haga)"),
            })
    }
}

/// How the numbers of one word pair were computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolvePath {
    /// The textbook closed forms (complete, balanced data).
    ClosedForm,
    /// Least squares on the same linear model with sequential (type I) sums of squares in the
    /// order of the ANOVA table.
    LeastSquares,
}

/// One line of the ANOVA table. `ms`, `f`, `p` are `None` (JSON null) where undefined
/// (df = 0, a zero error mean square, or the error/total lines' F).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnovaRow {
    /// `main`, `main_x_individual`, `combination`, `order`, `order_x_individual`,
    /// `order_by_pair`, `error` or `total`.
    pub term: String,
    /// Sum of squares.
    pub ss: f64,
    /// Degrees of freedom.
    pub df: usize,
    /// Mean square ss/df.
    pub ms: Option<f64>,
    /// F = ms / ms_error.
    pub f: Option<f64>,
    /// Upper-tail p of F(df, df_error).
    pub p: Option<f64>,
}

/// A value per significance level, serialised as `{"0.05": …, "0.01": …}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerLevel<T> {
    /// At α = 0.05.
    #[serde(rename = "0.05")]
    pub at_05: T,
    /// At α = 0.01.
    #[serde(rename = "0.01")]
    pub at_01: T,
}

/// The difference of two scale values with its simultaneous (Tukey) 95 % interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Difference {
    /// Stimulus i.
    pub first: String,
    /// Stimulus j.
    pub second: String,
    /// α̂_i − α̂_j.
    pub difference: f64,
    /// difference − Y_ij(0.05) (`None` when the yardstick is undefined).
    pub ci95_low: Option<f64>,
    /// difference + Y_ij(0.05).
    pub ci95_high: Option<f64>,
    /// |difference| > Y(0.05), Y(0.01) (`None` when undefined).
    pub significant: PerLevel<Option<bool>>,
}

/// The analysis of one word pair; the JSON shape of docs/formats.md.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WordPairAnalysis {
    /// The word pair id.
    pub word_pair: String,
    /// Stimulus ids, in the analysis order.
    pub stimuli: Vec<String>,
    /// α̂ per stimulus; `None` (null) for a stimulus never shown in this word pair.
    pub scale_values: BTreeMap<String, Option<f64>>,
    /// The ANOVA table, in the order of the terms in docs/reference-values.md, ending with error
    /// and total.
    pub anova: Vec<AnovaRow>,
    /// Yardsticks Y(0.05), Y(0.01): a difference of scale values larger than Y is significant.
    /// On the least-squares path with unequal pair precision this is the largest pairwise value
    /// (conservative); the per-pair values are in `differences`.
    pub yardstick: PerLevel<Option<f64>>,
    /// Closed form or least squares.
    pub path: SolvePath,
    /// Participants who judged this word pair.
    pub n_participants: usize,
    /// Judgements analysed.
    pub n_judgements: usize,
    /// The error variance σ̂² = MS_E.
    pub error_variance: Option<f64>,
    /// Every pair of shown stimuli.
    pub differences: Vec<Difference>,
    /// Pairs (higher, lower) whose difference exceeds the yardstick.
    pub significant_pairs: PerLevel<Vec<[String; 2]>>,
    /// What a reader must know (null values, dropped stimuli, the path taken).
    pub notes: Vec<String>,
    /// Per-participant consistency (methods with individuals: Ura, Nakaya; else empty).
    pub participants: Vec<crate::consistency::ParticipantConsistency>,
}

/// Judgements of one word pair in local indices.
pub(crate) struct PairData {
    pub(crate) t: usize,
    pub(crate) n_participants: usize,
    /// (participant, first, second, rating), local indices.
    pub(crate) rows: Vec<(u32, u32, u32, i32)>,
}

/// Whether the data of one word pair have the balanced complete shape a method's closed form
/// needs; returns the replication (N or n) when they do.
fn balanced_replication(method: Method, data: &PairData) -> Option<usize> {
    let t = data.t;
    if t < 2 || data.rows.is_empty() {
        return None;
    }
    match method {
        Method::Ura | Method::Nakaya => {
            // Complete ⇔ the right number of judgements and no cell judged twice (pigeonhole:
            // then every cell holds exactly one) — one pass over the rows, no scan of N·t² cells.
            let per_participant = if method == Method::Ura {
                t * (t - 1)
            } else {
                t * (t - 1) / 2
            };
            if data.rows.len() != per_participant * data.n_participants {
                return None;
            }
            let mut seen = vec![false; data.n_participants * t * t];
            for &(l, i, j, _) in &data.rows {
                let (a, b) = if method == Method::Nakaya && i > j {
                    (j, i)
                } else {
                    (i, j)
                };
                let cell = &mut seen[(l as usize * t + a as usize) * t + b as usize];
                if *cell {
                    return None;
                }
                *cell = true;
            }
            Some(data.n_participants)
        }
        Method::Original | Method::Haga => {
            let mut count = vec![0usize; t * t];
            for &(_, i, j, _) in &data.rows {
                let (a, b) = if method == Method::Haga && i > j {
                    (j, i)
                } else {
                    (i, j)
                };
                count[a as usize * t + b as usize] += 1;
            }
            let n = count[1];
            let ok = n > 0
                && (0..t).all(|i| {
                    (0..t).all(|j| {
                        let expected = if i == j || (method == Method::Haga && i > j) {
                            0
                        } else {
                            n
                        };
                        count[i * t + j] == expected
                    })
                });
            ok.then_some(n)
        }
    }
}

/// Sums of squares per term, before the F tests.
struct Decomposition {
    terms: Vec<(&'static str, f64, usize)>,
    error_ss: f64,
    error_df: usize,
    total_ss: f64,
    total_df: usize,
}

/// Scale values with what the yardstick needs: σ̂²-free variances of each difference.
struct ScaleFit {
    alpha: Vec<f64>,
    /// Var(α̂_i − α̂_j)/σ² for i < j, row-major upper triangle; `None` if not estimable.
    diff_variance: Vec<Vec<f64>>,
}

fn closed_form(method: Method, data: &PairData, r: usize) -> (Decomposition, ScaleFit) {
    let t = data.t;
    let tf = t as f64;
    let rf = r as f64;
    let total_ss: f64 = data.rows.iter().map(|&(_, _, _, x)| f64::from(x * x)).sum();
    let total_df = data.rows.len();
    let mut terms = Vec::new();
    // Integer sums: exact, whatever the order of accumulation.
    let mut pair_sum = vec![0i64; t * t]; // x_ij. (ordered, or folded into i<j)
    let fold = !method.models_order();
    let individual = method.models_individuals();
    let n_part = if individual { data.n_participants } else { 0 };
    let mut stim_part = vec![0i64; n_part * t]; // x_i.l − x_.il (or folded x_i.l)
    let mut part_sum = vec![0i64; n_part]; // x_..l
    for &(l, i, j, x) in &data.rows {
        let (i, j, x) = (i as usize, j as usize, i64::from(x));
        let (a, b, y) = if fold && i > j { (j, i, -x) } else { (i, j, x) };
        pair_sum[a * t + b] += y;
        if individual {
            let l = l as usize;
            stim_part[l * t + a] += y;
            stim_part[l * t + b] -= y;
            part_sum[l] += x;
        }
    }
    // a_i = x_i.. − x_.i. (ordered) or x_i.. (folded, x_ji = −x_ij): both Σ_j (x_ij − x_ji).
    let a: Vec<f64> = (0..t)
        .map(|i| {
            (0..t)
                .filter(|&j| j != i)
                .map(|j| pair_sum[i * t + j] - pair_sum[j * t + i])
                .sum::<i64>() as f64
        })
        .collect();
    let sq = |v: i64| (v as f64) * (v as f64);
    // Divisor of the main effect: 2tN (ordered) or tN (folded).
    let main_div = if fold { tf * rf } else { 2.0 * tf * rf };
    let s_alpha: f64 = a.iter().map(|v| v * v).sum::<f64>() / main_div;
    terms.push(("main", s_alpha, t - 1));
    if individual {
        let div = if fold { tf } else { 2.0 * tf };
        let s: f64 = stim_part.iter().map(|&v| sq(v)).sum::<f64>() / div - s_alpha;
        terms.push(("main_x_individual", s, (t - 1) * (data.n_participants - 1)));
    }
    let mut s_pairs = 0.0;
    let mut s_order_pairs = 0.0;
    for i in 0..t {
        for j in i + 1..t {
            let (xij, xji) = (pair_sum[i * t + j], pair_sum[j * t + i]);
            s_pairs += sq(xij - xji);
            s_order_pairs += sq(xij + xji);
        }
    }
    let pair_div = if fold { rf } else { 2.0 * rf };
    terms.push((
        "combination",
        s_pairs / pair_div - s_alpha,
        (t - 1) * (t - 2) / 2,
    ));
    if method.models_order() {
        let grand: i64 = pair_sum.iter().sum();
        let s_delta = sq(grand) / (tf * (tf - 1.0) * rf);
        terms.push(("order", s_delta, 1));
        if method == Method::Ura {
            let s: f64 = part_sum.iter().map(|&v| sq(v)).sum::<f64>() / (tf * (tf - 1.0)) - s_delta;
            terms.push(("order_x_individual", s, data.n_participants - 1));
        } else {
            let s = s_order_pairs / (2.0 * rf) - s_delta;
            terms.push(("order_by_pair", s, t * (t - 1) / 2 - 1));
        }
    }
    let explained: f64 = terms.iter().map(|(_, ss, _)| ss).sum();
    let used_df: usize = terms.iter().map(|(_, _, df)| df).sum();
    let decomposition = Decomposition {
        error_ss: total_ss - explained,
        error_df: total_df - used_df,
        terms,
        total_ss,
        total_df,
    };
    let alpha: Vec<f64> = a.iter().map(|v| v / main_div).collect();
    // Var(α̂_i − α̂_j) = 2σ²/(tN) folded, σ²/(tN) ordered (2tN judgements of the main contrast).
    let v = if fold {
        2.0 / (tf * rf)
    } else {
        1.0 / (tf * rf)
    };
    let diff_variance = vec![vec![v; t]; t];
    (
        decomposition,
        ScaleFit {
            alpha,
            diff_variance,
        },
    )
}

/// Cells: one row per distinct (participant, a, b) (participant ignored when the method has no
/// individual terms), weighted by √count; y = sum/√count.
struct Cells {
    keys: Vec<(u32, u32, u32)>,
    weight: Vec<f64>,
    y: Vec<f64>,
    within_ss: f64,
}

fn cells(method: Method, data: &PairData) -> Cells {
    let fold = !method.models_order();
    let individual = method.models_individuals();
    let mut map: BTreeMap<(u32, u32, u32), (i64, i64)> = BTreeMap::new();
    let mut total_sq = 0i64;
    for &(l, i, j, x) in &data.rows {
        let (a, b, y) = if fold && i > j { (j, i, -x) } else { (i, j, x) };
        let key = (if individual { l } else { 0 }, a, b);
        let entry = map.entry(key).or_insert((0, 0));
        entry.0 += 1;
        entry.1 += i64::from(y);
        total_sq += i64::from(x * x);
    }
    let mut out = Cells {
        keys: Vec::new(),
        weight: Vec::new(),
        y: Vec::new(),
        within_ss: 0.0,
    };
    let mut between = 0.0;
    for (key, (count, sum)) in map {
        let w = (count as f64).sqrt();
        out.keys.push(key);
        out.weight.push(w);
        out.y.push(sum as f64 / w);
        between += (sum as f64) * (sum as f64) / count as f64;
    }
    out.within_ss = (total_sq as f64 - between).max(0.0);
    out
}

/// Largest least-squares problem attempted, as rows × columns² (the Gram–Schmidt work).
const MAX_LS_WORK: f64 = 4e9;

fn least_squares(method: Method, data: &PairData) -> Result<(Decomposition, ScaleFit), String> {
    let t = data.t;
    let n_part = data.n_participants;
    let c = cells(method, data);
    let n_rows = c.keys.len();
    let pairs: Vec<(u32, u32)> = (0..t as u32)
        .flat_map(|i| (i + 1..t as u32).map(move |j| (i, j)))
        .collect();
    let mut n_cols = t + pairs.len();
    if method.models_individuals() {
        n_cols += t * n_part;
    }
    if method == Method::Ura {
        n_cols += 1 + n_part;
    }
    if method == Method::Original {
        n_cols += 1 + pairs.len();
    }
    let work = n_rows as f64 * (n_cols as f64).powi(2);
    if work > MAX_LS_WORK {
        return Err(format!(
            "the least-squares fit would have {n_rows} cells × {n_cols} columns, too large; \
             complete the design (the closed form has no size limit) or analyse a subset"
        ));
    }
    let column = |f: &dyn Fn(u32, u32, u32) -> f64| -> Vec<f64> {
        c.keys
            .iter()
            .zip(&c.weight)
            .map(|(&(l, a, b), w)| w * f(l, a, b))
            .collect()
    };
    let contrast = |k: u32| {
        move |_l: u32, a: u32, b: u32| f64::from(u8::from(a == k)) - f64::from(u8::from(b == k))
    };
    let mut fit = SequentialFit::new(c.y.clone());
    let mut terms = Vec::new();
    let main = fit.add_term((0..t as u32).map(|k| column(&contrast(k))));
    terms.push(("main", main.ss, main.df));
    if method.models_individuals() {
        let cols = (0..n_part as u32).flat_map(|p| {
            let column = &column;
            (0..t as u32)
                .map(move |k| column(&|l, a, b| if l == p { contrast(k)(l, a, b) } else { 0.0 }))
        });
        let term = fit.add_term(cols);
        terms.push(("main_x_individual", term.ss, term.df));
    }
    let comb = fit.add_term(pairs.iter().map(|&(u, v)| {
        column(&|_, a, b| {
            if (a, b) == (u, v) {
                1.0
            } else if (a, b) == (v, u) {
                -1.0
            } else {
                0.0
            }
        })
    }));
    terms.push(("combination", comb.ss, comb.df));
    if method.models_order() {
        let order = fit.add_term([column(&|_, _, _| 1.0)]);
        terms.push(("order", order.ss, order.df));
        if method == Method::Ura {
            let term = fit.add_term(
                (0..n_part as u32).map(|p| column(&|l, _, _| f64::from(u8::from(l == p)))),
            );
            terms.push(("order_x_individual", term.ss, term.df));
        } else {
            let term = fit.add_term(pairs.iter().map(|&(u, v)| {
                column(&|_, a, b| f64::from(u8::from((a, b) == (u, v) || (a, b) == (v, u))))
            }));
            terms.push(("order_by_pair", term.ss, term.df));
        }
    }
    let total_ss = c.y.iter().map(|v| v * v).sum::<f64>() + c.within_ss;
    let total_df = data.rows.len();
    let decomposition = Decomposition {
        error_ss: fit.residual_ss() + c.within_ss,
        error_df: total_df - fit.rank(),
        terms,
        total_ss,
        total_df,
    };
    let scale = scale_values_ls(method, t, &c)?;
    Ok((decomposition, scale))
}

/// α̂ (Σα̂ = 0) from the main-effect model (+ the mean order effect for the ordered methods),
/// by Householder QR of the weighted cell rows, with Var(α̂_i − α̂_j)/σ² from (RᵀR)⁻¹.
fn scale_values_ls(method: Method, t: usize, c: &Cells) -> Result<ScaleFit, String> {
    use nalgebra::{DMatrix, DVector};
    let n_alpha = t - 1;
    let n_params = n_alpha + usize::from(method.models_order());
    let n_rows = c.keys.len();
    if n_rows < n_params {
        return Err(format!(
            "{n_rows} distinct cells cannot determine {n_params} parameters"
        ));
    }
    // Sum-to-zero coding: α_{t−1} = −Σ_{k<t−1} α_k.
    let coding = |k: usize, a: usize, b: usize| {
        let last = t - 1;
        f64::from(u8::from(a == k)) - f64::from(u8::from(b == k)) - f64::from(u8::from(a == last))
            + f64::from(u8::from(b == last))
    };
    let mut x = DMatrix::<f64>::zeros(n_rows, n_params);
    for (row, (&(_, a, b), w)) in c.keys.iter().zip(&c.weight).enumerate() {
        for k in 0..n_alpha {
            x[(row, k)] = w * coding(k, a as usize, b as usize);
        }
        if method.models_order() {
            x[(row, n_alpha)] = *w;
        }
    }
    let y = DVector::from_column_slice(&c.y);
    let qr = x.clone().qr();
    let r = qr.r();
    let max_diag = (0..n_params).map(|k| r[(k, k)].abs()).fold(0.0, f64::max);
    if (0..n_params).any(|k| r[(k, k)].abs() <= 1e-10 * max_diag.max(1e-300)) {
        return Err(
            "the comparison graph is disconnected (some stimuli are never compared, \
                    directly or through others, with the rest): scale values are not estimable"
                .to_owned(),
        );
    }
    let qty = qr.q().transpose() * &y;
    let beta = r
        .solve_upper_triangular(&qty.rows(0, n_params).into_owned())
        .ok_or_else(|| "singular R in the scale-value fit".to_owned())?;
    let mut alpha: Vec<f64> = beta.iter().take(n_alpha).copied().collect();
    alpha.push(-alpha.iter().sum::<f64>());
    let r_inv = r
        .solve_upper_triangular(&DMatrix::identity(n_params, n_params))
        .ok_or_else(|| "singular R in the scale-value fit".to_owned())?;
    let cov = &r_inv * r_inv.transpose(); // (XᵀX)⁻¹
    // α_i = e_i·β for i < t−1, α_{t−1} = −Σ β_k: the contrast vector of α_i − α_j.
    let contrast = |i: usize, j: usize| {
        let mut v = DVector::<f64>::zeros(n_params);
        for (index, sign) in [(i, 1.0), (j, -1.0)] {
            if index < n_alpha {
                v[index] += sign;
            } else {
                (0..n_alpha).for_each(|k| v[k] -= sign);
            }
        }
        v
    };
    let diff_variance: Vec<Vec<f64>> = (0..t)
        .map(|i| {
            (0..t)
                .map(|j| {
                    if i == j {
                        0.0
                    } else {
                        let v = contrast(i, j);
                        (v.transpose() * &cov * &v)[(0, 0)]
                    }
                })
                .collect()
        })
        .collect();
    Ok(ScaleFit {
        alpha,
        diff_variance,
    })
}

/// Infers the method from the shape of the design, with the reason.
pub fn infer_method(responses: &Responses) -> (Method, String) {
    use std::collections::{HashMap, HashSet};
    let mut per_participant: HashMap<(u32, u32), usize> = HashMap::new();
    let mut ordered: HashSet<(u32, u32, u32, u32)> = HashSet::new();
    let mut both_orders_same_participant = false;
    let mut order_counts: HashMap<(u32, u32, u32), usize> = HashMap::new();
    for j in &responses.judgements {
        *per_participant
            .entry((j.participant, j.word_pair))
            .or_default() += 1;
        if ordered.contains(&(j.participant, j.word_pair, j.second, j.first)) {
            both_orders_same_participant = true;
        }
        ordered.insert((j.participant, j.word_pair, j.first, j.second));
        *order_counts
            .entry((j.word_pair, j.first, j.second))
            .or_default() += 1;
    }
    let one_each = per_participant.values().all(|&n| n == 1);
    if one_each {
        let balanced_orders = order_counts
            .iter()
            .all(|(&(w, a, b), &n)| order_counts.get(&(w, b, a)).copied() == Some(n));
        if balanced_orders {
            (
                Method::Original,
                "each participant made one judgement per word pair and every pair was shown \
                 equally often in both orders: Scheffé's original method"
                    .to_owned(),
            )
        } else {
            (
                Method::Haga,
                "each participant made one judgement per word pair, orders not balanced: Haga's \
                 variant (order not modelled)"
                    .to_owned(),
            )
        }
    } else if both_orders_same_participant {
        (
            Method::Ura,
            "participants judged many pairs, including both orders of the same pair: Ura's \
             variant"
                .to_owned(),
        )
    } else {
        (
            Method::Nakaya,
            "participants judged many pairs, each pair in one order only: Nakaya's variant"
                .to_owned(),
        )
    }
}

pub(crate) fn analyse_pair_data(
    method: Method,
    word_pair: &str,
    stimuli: &[String],
    shown: &[bool],
    data: &PairData,
    participant_names: &[String],
    force_least_squares: bool,
) -> Result<WordPairAnalysis, AnalysisError> {
    let mut notes = Vec::new();
    let shown_names: Vec<&String> = stimuli
        .iter()
        .zip(shown)
        .filter(|(_, s)| **s)
        .map(|(n, _)| n)
        .collect();
    for (name, _) in stimuli.iter().zip(shown).filter(|(_, s)| !**s) {
        notes.push(format!(
            "stimulus `{name}` was never shown on this word pair: scale value null"
        ));
    }
    let t = data.t;
    if t < 2 {
        return Err(AnalysisError::Design {
            word_pair: word_pair.to_owned(),
            message: format!("{t} stimulus shown; a paired comparison needs at least 2"),
        });
    }
    let balanced = balanced_replication(method, data).filter(|_| !force_least_squares);
    let (path, (dec, scale)) = match balanced {
        Some(r) => (SolvePath::ClosedForm, closed_form(method, data, r)),
        None => {
            notes.push(if force_least_squares {
                "fitted by least squares on request (sequential sums of squares in table order)"
                    .to_owned()
            } else {
                format!(
                    "the data are not the complete balanced design of {method}'s method: fitted \
                     by least squares (sequential sums of squares in table order)"
                )
            });
            let fit = least_squares(method, data).map_err(|message| AnalysisError::Design {
                word_pair: word_pair.to_owned(),
                message,
            })?;
            (SolvePath::LeastSquares, fit)
        }
    };
    // Round-off: an error SS within 1e-10 of the total's scale is zero (all ratings agree with
    // the model), not a tiny negative number.
    let error_ss = if dec.error_ss.abs() <= 1e-10 * dec.total_ss.max(1.0) {
        0.0
    } else {
        dec.error_ss
    };
    let ms_error = (dec.error_df > 0).then(|| error_ss / dec.error_df as f64);
    let usable_error = ms_error.filter(|&ms| ms > 0.0);
    if dec.error_df == 0 {
        notes.push(
            "the error term has 0 degrees of freedom (too few participants or judgements \
                    for this method): F tests and yardsticks are undefined (null)"
                .to_owned(),
        );
    } else if usable_error.is_none() {
        notes.push(
            "the error sum of squares is zero (every rating is explained exactly, e.g. all \
                    ratings equal): F tests and yardsticks are undefined (null)"
                .to_owned(),
        );
    }
    let mut anova = Vec::new();
    for (term, ss, df) in dec.terms {
        let ss = if df == 0 { 0.0 } else { ss.max(0.0) };
        let ms = (df > 0).then(|| ss / df as f64);
        let (f, p) = match (ms, usable_error) {
            (Some(ms), Some(mse)) => {
                let f = ms / mse;
                let dist = FisherSnedecor::new(df as f64, dec.error_df as f64)
                    .expect("positive degrees of freedom");
                (Some(f), Some(dist.sf(f)))
            }
            _ => (None, None),
        };
        if df == 0 {
            notes.push(format!("term `{term}` has 0 degrees of freedom here"));
        }
        anova.push(AnovaRow {
            term: term.to_owned(),
            ss,
            df,
            ms,
            f,
            p,
        });
    }
    anova.push(AnovaRow {
        term: "error".into(),
        ss: error_ss,
        df: dec.error_df,
        ms: ms_error,
        f: None,
        p: None,
    });
    anova.push(AnovaRow {
        term: "total".into(),
        ss: dec.total_ss,
        df: dec.total_df,
        ms: Some(dec.total_ss / dec.total_df as f64),
        f: None,
        p: None,
    });

    let q = |level: f64| {
        usable_error
            .map(|_| studentized_range::quantile(level, t, dec.error_df as f64))
            .transpose()
    };
    let (q05, q01) = (q(0.05)?, q(0.01)?);
    // Tukey(–Kramer): Y_ij = q · √(σ̂² Var(α̂_i − α̂_j)/σ² / 2).
    let pair_yardstick = |qv: Option<f64>, i: usize, j: usize| {
        qv.zip(usable_error)
            .map(|(qv, mse)| qv * (mse * scale.diff_variance[i][j] / 2.0).sqrt())
    };
    let mut differences = Vec::new();
    let mut significant_pairs = PerLevel {
        at_05: Vec::new(),
        at_01: Vec::new(),
    };
    let mut largest = PerLevel {
        at_05: None::<f64>,
        at_01: None::<f64>,
    };
    for i in 0..t {
        for j in i + 1..t {
            let d = scale.alpha[i] - scale.alpha[j];
            let (y05, y01) = (pair_yardstick(q05, i, j), pair_yardstick(q01, i, j));
            largest.at_05 = y05.map(|y| largest.at_05.map_or(y, |l| l.max(y)));
            largest.at_01 = y01.map(|y| largest.at_01.map_or(y, |l| l.max(y)));
            let (hi, lo) = if d >= 0.0 { (i, j) } else { (j, i) };
            let pair = [shown_names[hi].clone(), shown_names[lo].clone()];
            if y05.is_some_and(|y| d.abs() > y) {
                significant_pairs.at_05.push(pair.clone());
            }
            if y01.is_some_and(|y| d.abs() > y) {
                significant_pairs.at_01.push(pair);
            }
            differences.push(Difference {
                first: shown_names[i].clone(),
                second: shown_names[j].clone(),
                difference: d,
                ci95_low: y05.map(|y| d - y),
                ci95_high: y05.map(|y| d + y),
                significant: PerLevel {
                    at_05: y05.map(|y| d.abs() > y),
                    at_01: y01.map(|y| d.abs() > y),
                },
            });
        }
    }
    let mut scale_values: BTreeMap<String, Option<f64>> =
        stimuli.iter().map(|s| (s.clone(), None)).collect();
    for (name, value) in shown_names.iter().zip(&scale.alpha) {
        scale_values.insert((*name).clone(), Some(*value));
    }
    Ok(WordPairAnalysis {
        word_pair: word_pair.to_owned(),
        stimuli: stimuli.to_vec(),
        scale_values,
        anova,
        yardstick: largest,
        path,
        n_participants: data.n_participants,
        n_judgements: data.rows.len(),
        error_variance: ms_error,
        differences,
        significant_pairs,
        notes,
        participants: if method.models_individuals() {
            crate::consistency::participant_consistency(
                participant_names,
                t,
                &data.rows,
                &scale.alpha,
            )
        } else {
            Vec::new()
        },
    })
}

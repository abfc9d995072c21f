//! The global search of the BTDF fit: variable projection over the two lobe asymmetries.
//!
//! For fixed nonlinear parameters (g_diff, g_spec and, in the extensions, the gap aspect and τ)
//! the woven BTDF is linear in its amplitudes (I_D, k_d, k_s):
//! f = I_D·O(θi) + k_d·A(θi)·p(g_diff; θ) + k_s·A(θi)·p(g_spec; θ), O the gap factor, A = ρ·e^{−τ·path}.
//! So the best amplitudes at a point (g_diff, g_spec) are a 3-variable non-negative least-squares
//! problem, solved exactly ([`nnls3`]: every subset of the amplitudes is solved unconstrained
//! and the best feasible one kept — the non-negative optimum is the unconstrained optimum on
//! its own passive set), and what remains is a 2-D function, the projected RSS, that a dense
//! scan can map out. Nothing here depends on how the samples are laid out: every observation
//! enters the same way.
//!
//! # Grid
//!
//! g is scanned uniformly in atanh(g) over [[`G_SCAN_MIN`], [`G_SCAN_MAX`]]: the width of an HG
//! lobe goes as 1 − g near the forward peak, and atanh spaces the grid so that 1 − g changes
//! by the same factor from one point to the next there (about 0.79 per step for 48 points),
//! while it is nearly uniform in g around 0. The two lobes are interchangeable, so only
//! g_diff ≤ g_spec is scanned.
//!
//! # Cost
//!
//! # The direct term
//!
//! With a direct (unscattered) transmission term ([`crate::DirectModel`]) its openness is a
//! fourth amplitude, linear for a fixed hole aspect: the scan then solves a 4-variable NNLS per
//! point, at each of a few hole aspects.
//!
//! Per grid value of g one pass over the probes (one HG evaluation each) gives the weighted
//! basis column and its inner products with the gap column and the data; per pair of grid
//! values one inner product of two columns and the 3×3 NNLS. For n grid values and m
//! observations: n·(probes) HG evaluations + n²/2·m multiply–adds.

use crate::hg::HenyeyGreenstein;

/// Lower end of the scan in g (a backward lobe).
pub const G_SCAN_MIN: f64 = -0.95;
/// Upper end of the scan in g (a near-delta forward peak).
pub const G_SCAN_MAX: f64 = 0.999;

/// The scan grid: `n` values uniform in atanh(g) over [G_SCAN_MIN, G_SCAN_MAX] (n ≥ 2).
pub fn g_grid(n: usize) -> Vec<f64> {
    let n = n.max(2);
    let (a, b) = (G_SCAN_MIN.atanh(), G_SCAN_MAX.atanh());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).tanh())
        .collect()
}

/// What the scan needs of one probe (a direction pair an observation averages over).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ScanProbe {
    /// Index of the observation it belongs to.
    pub obs: usize,
    /// weight (within its observation) × observation residual weight.
    pub weight: f64,
    /// 1 − cosθ from straight through.
    pub one_minus_cos: f64,
    /// O(θi) for the gap column.
    pub gap: f64,
    /// ρ·e^{−τ·path(θi)} for the lobe columns.
    pub attenuation: f64,
}

/// A local minimum of the projected RSS on the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Basin {
    pub g_diff: f64,
    pub g_spec: f64,
    /// (I_D, k_d, k_s, direct openness), non-negative (the last 0 without a direct column).
    pub amplitudes: [f64; 4],
    pub rss: f64,
}

/// Exact non-negative least squares for N ≤ 4 amplitudes: minimise cᵀGc − 2cᵀr + yy over c ≥ 0
/// given the Gram matrix `gram`, `rhs` = Aᵀy and `yy` = yᵀy. Returns (c, RSS). Amplitudes whose
/// column is identically zero (G_jj = 0) stay 0.
pub(crate) fn nnls<const N: usize>(
    gram: &[[f64; N]; N],
    rhs: &[f64; N],
    yy: f64,
) -> ([f64; N], f64) {
    let full = (1u32 << N) - 1;
    let explained = |c: &[f64; N]| c.iter().zip(rhs).map(|(a, b)| a * b).sum::<f64>();
    // The unconstrained optimum, when it is feasible, is the answer (the common case).
    if let Some(c) = solve_subset(gram, rhs, full)
        && c.iter().all(|&v| v >= 0.0)
    {
        return (c, (yy - explained(&c)).max(0.0));
    }
    // Otherwise the optimum is the unconstrained optimum on some smaller passive set. A
    // feasible subset solution whose excluded amplitudes all have a non-negative gradient
    // (G·c − r)_j ≥ 0 satisfies the KKT conditions of this convex problem, so it is the
    // optimum: try the subsets from the largest down and stop at the first such one. Should
    // rounding leave none, the feasible subset of lowest RSS is kept.
    let mut best = ([0.0; N], yy);
    let mut masks: [u32; 16] = [0; 16];
    let mut n_masks = 0;
    for size in (1..N as u32).rev() {
        for mask in 1..full {
            if mask.count_ones() == size {
                masks[n_masks] = mask;
                n_masks += 1;
            }
        }
    }
    for &mask in &masks[..n_masks] {
        let Some(c) = solve_subset(gram, rhs, mask) else {
            continue;
        };
        // Written so that a NaN also fails.
        if !c.iter().all(|&v| v >= 0.0) {
            continue;
        }
        // At an unconstrained optimum on the subset, RSS = yy − cᵀr (clamped: rounding).
        let rss = (yy - explained(&c)).max(0.0);
        let kkt = (0..N).filter(|j| mask & (1 << j) == 0).all(|j| {
            let grad: f64 = (0..N).map(|k| gram[j][k] * c[k]).sum::<f64>() - rhs[j];
            grad >= -1e-12 * (gram[j][j] * yy).sqrt()
        });
        if kkt {
            return (c, rss);
        }
        if rss < best.1 {
            best = (c, rss);
        }
    }
    // All amplitudes 0 (every gradient would have to be ≥ 0 for that to be the optimum).
    best
}

/// [`nnls`] for three amplitudes (the BTDF without a direct term).
pub(crate) fn nnls3(gram: &[[f64; 3]; 3], rhs: &[f64; 3], yy: f64) -> ([f64; 3], f64) {
    nnls(gram, rhs, yy)
}

/// Solve G_SS c_S = r_S for the subset of amplitudes in the bit `mask` (others 0) by Cholesky;
/// None when it is (numerically) singular.
fn solve_subset<const N: usize>(g: &[[f64; N]; N], r: &[f64; N], mask: u32) -> Option<[f64; N]> {
    // Relative pivot threshold: collinear columns (e.g. a lobe at g = 0 beside the gap
    // column, or two lobes at the same g) make the subset singular; skip it.
    const REL: f64 = 1e-12;
    let mut idx = [0usize; N];
    let mut k = 0;
    for j in 0..N {
        if mask & (1 << j) != 0 {
            idx[k] = j;
            k += 1;
        }
    }
    let mut c = [0.0; N];
    // One and two amplitudes in closed form (most subsets, and the cheap ones).
    if k == 1 {
        let a = idx[0];
        if g[a][a].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        c[a] = r[a] / g[a][a];
        return Some(c);
    }
    if k == 2 {
        let (a, b) = (idx[0], idx[1]);
        let det = g[a][a] * g[b][b] - g[a][b] * g[b][a];
        if det.partial_cmp(&(REL * g[a][a] * g[b][b])) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        c[a] = (r[a] * g[b][b] - g[a][b] * r[b]) / det;
        c[b] = (g[a][a] * r[b] - g[b][a] * r[a]) / det;
        return Some(c);
    }
    let mut l = [[0.0f64; N]; N];
    for i in 0..k {
        for j in 0..=i {
            let s: f64 = (0..j).map(|m| l[i][m] * l[j][m]).sum();
            let gij = g[idx[i]][idx[j]];
            if i == j {
                let d = gij - s;
                // Written so that a NaN also fails.
                if d.partial_cmp(&(REL * gij)) != Some(std::cmp::Ordering::Greater) {
                    return None;
                }
                l[i][i] = d.sqrt();
            } else {
                l[i][j] = (gij - s) / l[j][j];
            }
        }
    }
    let mut z = [0.0; N];
    for i in 0..k {
        z[i] = (r[idx[i]] - (0..i).map(|m| l[i][m] * z[m]).sum::<f64>()) / l[i][i];
    }
    let mut cs = [0.0; N];
    for i in (0..k).rev() {
        cs[i] = (z[i] - (i + 1..k).map(|m| l[m][i] * cs[m]).sum::<f64>()) / l[i][i];
    }
    for i in 0..k {
        c[idx[i]] = cs[i];
    }
    Some(c)
}

/// Inner product with four partial sums (lets the compiler use vector registers; the order of
/// additions is fixed, so results do not depend on the machine).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Scan the projected RSS over `grid` × `grid` (g_diff ≤ g_spec) for `m` observations with
/// weighted data `wy` (observation weight × value) and the given probes, with a fourth
/// amplitude for the weighted `direct` column (the direct term at openness 1) when given;
/// return the grid's local minima, best first.
pub(crate) fn scan(
    probes: &[ScanProbe],
    wy: &[f64],
    grid: &[f64],
    direct: Option<&[f64]>,
) -> Vec<Basin> {
    let m = wy.len();
    let n = grid.len();
    // Gap column (independent of g).
    let mut gap_col = vec![0.0; m];
    for p in probes {
        gap_col[p.obs] += p.weight * p.gap;
    }
    let g00 = dot(&gap_col, &gap_col);
    let r0 = dot(&gap_col, wy);
    let yy = dot(wy, wy);
    // Lobe columns per grid value.
    let mut cols: Vec<Vec<f64>> = Vec::with_capacity(n);
    let mut g0a = Vec::with_capacity(n);
    let mut gaa = Vec::with_capacity(n);
    let mut ra = Vec::with_capacity(n);
    let mut gda = Vec::with_capacity(if direct.is_some() { n } else { 0 });
    let direct_gram = direct.map(|d| (dot(&gap_col, d), dot(d, d), dot(d, wy)));
    for &g in grid {
        let hg = HenyeyGreenstein::new(g);
        let mut col = vec![0.0; m];
        for p in probes {
            col[p.obs] += p.weight * p.attenuation * hg.eval_one_minus_cos(p.one_minus_cos);
        }
        if let Some(d) = direct {
            gda.push(dot(d, &col));
        }
        g0a.push(dot(&gap_col, &col));
        gaa.push(dot(&col, &col));
        ra.push(dot(&col, wy));
        cols.push(col);
    }
    // Projected RSS on the triangle a ≤ b, stored densely (NaN below the diagonal).
    let mut rss = vec![f64::NAN; n * n];
    let mut amps = vec![[0.0; 4]; n * n];
    for a in 0..n {
        for b in a..n {
            let gab = dot(&cols[a], &cols[b]);
            let (c, r) = match direct_gram {
                None => {
                    let gram = [
                        [g00, g0a[a], g0a[b]],
                        [g0a[a], gaa[a], gab],
                        [g0a[b], gab, gaa[b]],
                    ];
                    let (c, r) = nnls3(&gram, &[r0, ra[a], ra[b]], yy);
                    ([c[0], c[1], c[2], 0.0], r)
                }
                Some((g0d, gdd, rd)) => {
                    let gram = [
                        [g00, g0a[a], g0a[b], g0d],
                        [g0a[a], gaa[a], gab, gda[a]],
                        [g0a[b], gab, gaa[b], gda[b]],
                        [g0d, gda[a], gda[b], gdd],
                    ];
                    nnls(&gram, &[r0, ra[a], ra[b], rd], yy)
                }
            };
            rss[a * n + b] = r;
            amps[a * n + b] = c;
        }
    }
    let mut basins = Vec::new();
    for a in 0..n {
        for b in a..n {
            let here = rss[a * n + b];
            let mut is_min = true;
            'nb: for da in -1i64..=1 {
                for db in -1i64..=1 {
                    let (na, nb) = (a as i64 + da, b as i64 + db);
                    if (da, db) == (0, 0) || na < 0 || nb < 0 || na >= n as i64 || nb >= n as i64 {
                        continue;
                    }
                    let (na, nb) = (na as usize, nb as usize);
                    if na > nb {
                        continue;
                    }
                    // A plateau (e.g. a lobe with zero amplitude, whose g does not matter)
                    // counts once: a tie with a neighbour earlier in scan order is not a new
                    // minimum.
                    let other = rss[na * n + nb];
                    let earlier = (na, nb) < (a, b);
                    if other < here || (earlier && other == here) {
                        is_min = false;
                        break 'nb;
                    }
                }
            }
            if is_min {
                basins.push(Basin {
                    g_diff: grid[a],
                    g_spec: grid[b],
                    amplitudes: amps[a * n + b],
                    rss: here,
                });
            }
        }
    }
    basins.sort_by(|x, y| x.rss.total_cmp(&y.rss));
    basins
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Projected coordinate descent to convergence: an independent NNLS.
    fn nnls_by_descent(g: &[[f64; 3]; 3], r: &[f64; 3], yy: f64) -> ([f64; 3], f64) {
        let mut c = [0.0f64; 3];
        for _ in 0..200_000 {
            for j in 0..3 {
                if g[j][j] <= 0.0 {
                    continue;
                }
                let s: f64 = (0..3).filter(|&k| k != j).map(|k| g[j][k] * c[k]).sum();
                c[j] = ((r[j] - s) / g[j][j]).max(0.0);
            }
        }
        let mut f = yy;
        for i in 0..3 {
            f -= 2.0 * c[i] * r[i];
            for j in 0..3 {
                f += c[i] * g[i][j] * c[j];
            }
        }
        (c, f)
    }

    fn gram_of(cols: &[[f64; 6]; 3], y: &[f64; 6]) -> ([[f64; 3]; 3], [f64; 3], f64) {
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let mut g = [[0.0; 3]; 3];
        let mut r = [0.0; 3];
        for i in 0..3 {
            r[i] = dot(&cols[i], y);
            for j in 0..3 {
                g[i][j] = dot(&cols[i], &cols[j]);
            }
        }
        (g, r, dot(y, y))
    }

    #[test]
    fn subset_nnls_matches_coordinate_descent() {
        // Positive columns (like BTDF basis functions) with data that push some amplitudes
        // negative in the unconstrained solution.
        let cases: [([[f64; 6]; 3], [f64; 6]); 4] = [
            (
                [
                    [1.0; 6],
                    [5.0, 3.0, 1.0, 0.5, 0.2, 0.1],
                    [0.1, 0.2, 0.4, 1.0, 2.0, 4.0],
                ],
                [2.0, 1.5, 1.0, 0.8, 0.6, 0.5],
            ),
            (
                [
                    [1.0; 6],
                    [5.0, 3.0, 1.0, 0.5, 0.2, 0.1],
                    [0.1, 0.2, 0.4, 1.0, 2.0, 4.0],
                ],
                [5.0, 2.0, 0.3, 0.1, 0.05, 0.02],
            ),
            (
                [
                    [1.0; 6],
                    [1.1, 1.0, 0.9, 1.0, 1.1, 1.0],
                    [9.0, 4.0, 1.0, 0.3, 0.1, 0.0],
                ],
                [-1.0, -0.5, 0.2, 0.1, 0.0, 0.3],
            ),
            (
                [
                    [1.0; 6],
                    [2.0, 1.0, 0.5, 0.3, 0.2, 0.1],
                    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ],
                [3.0, 2.0, 1.5, 1.2, 1.1, 1.05],
            ),
        ];
        for (cols, y) in &cases {
            let (g, r, yy) = gram_of(cols, y);
            let (c, f) = nnls3(&g, &r, yy);
            let (c_ref, f_ref) = nnls_by_descent(&g, &r, yy);
            assert!(c.iter().all(|&v| v >= 0.0));
            assert!((f - f_ref).abs() <= 1e-9 * yy, "{f} vs {f_ref}");
            for (a, b) in c.iter().zip(&c_ref) {
                assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "{c:?} vs {c_ref:?}");
            }
        }
    }

    #[test]
    fn four_amplitude_nnls_matches_coordinate_descent() {
        // Gap, two lobes and a direct column that is nonzero on two samples only (like the
        // diagonal patches of a Klems matrix); data that make some amplitudes want to go negative.
        let cols: [[f64; 6]; 4] = [
            [1.0; 6],
            [5.0, 3.0, 1.0, 0.5, 0.2, 0.1],
            [0.1, 0.2, 0.4, 1.0, 2.0, 4.0],
            [0.0, 3.0, 0.0, 0.0, 2.0, 0.0],
        ];
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        for y in [
            [2.0, 4.5, 1.0, 0.8, 2.6, 0.5],
            [5.0, 2.0, 0.3, 0.1, 0.05, 0.02],
            [0.1, 0.2, 0.4, 1.0, 2.0, 4.0],
        ] {
            let mut g = [[0.0; 4]; 4];
            let mut r = [0.0; 4];
            for i in 0..4 {
                r[i] = dot(&cols[i], &y);
                for j in 0..4 {
                    g[i][j] = dot(&cols[i], &cols[j]);
                }
            }
            let yy = dot(&y, &y);
            let (c, f) = nnls(&g, &r, yy);
            // Projected coordinate descent on the same quadratic.
            let mut d = [0.0f64; 4];
            for _ in 0..200_000 {
                for j in 0..4 {
                    let s: f64 = (0..4).filter(|&k| k != j).map(|k| g[j][k] * d[k]).sum();
                    d[j] = ((r[j] - s) / g[j][j]).max(0.0);
                }
            }
            let mut f_ref = yy;
            for i in 0..4 {
                f_ref -= 2.0 * d[i] * r[i];
                for j in 0..4 {
                    f_ref += d[i] * g[i][j] * d[j];
                }
            }
            assert!(c.iter().all(|&v| v >= 0.0));
            assert!((f - f_ref).abs() <= 1e-9 * yy, "{f} vs {f_ref}");
            for (a, b) in c.iter().zip(&d) {
                assert!((a - b).abs() < 1e-6 * (1.0 + b.abs()), "{c:?} vs {d:?}");
            }
        }
    }

    #[test]
    fn grid_is_atanh_uniform_and_spans_the_range() {
        let g = g_grid(48);
        assert_eq!(g.len(), 48);
        assert!((g[0] - G_SCAN_MIN).abs() < 1e-12);
        assert!((g[47] - G_SCAN_MAX).abs() < 1e-12);
        let steps: Vec<f64> = g.windows(2).map(|w| w[1].atanh() - w[0].atanh()).collect();
        for s in &steps {
            assert!((s - steps[0]).abs() < 1e-9);
        }
        // Near the peak 1 − g shrinks by a constant factor per step.
        let f1 = (1.0 - g[47]) / (1.0 - g[46]);
        let f2 = (1.0 - g[46]) / (1.0 - g[45]);
        assert!((f1 - f2).abs() < 0.01, "{f1} {f2}");
    }
}

//! The studentized range distribution Q = (max − min of t standard normals) / (χ_ν/√ν).
//!
//! No Rust crate provides it, and R's `qtukey` is only good to ~1e-4, so it is computed here
//! as in Copenhaver & Holland (1988): the CDF is the double integral
//! P(Q ≤ q) = ∫₀^∞ f_ν(s) W(qs) ds, with f_ν the density of χ_ν/√ν and W the CDF of the range
//! of t standard normals,
//! W(w) = (2Φ(w/2) − 1)^t + 2t ∫_{w/2}^∞ φ(z) [Φ(z) − Φ(z − w)]^{t−1} dz,
//! both integrals by composite Gauss–Legendre on panels placed where the integrands live. The
//! quantile is a bracketed root solve (Brent) to ~1e-12 in q.
//!
//! [`reference_cdf`] is a second, independent and much slower computation (the unsymmetrised
//! range integral, the outer integral in log s, adaptive Gauss–Kronrod at 1e-14) used by the
//! tests and the accuracy sweep (`examples/studentized_range_sweep.rs`).

use std::sync::OnceLock;

// fdlibm's erf/erfc/lgamma (via `libm`), accurate to about 1 ulp. statrs 0.19's erf is off by
// up to ~5e-11 around x = 0.5 (measured against CPython's math.erf), which alone would cap the
// CDF at ~1e-10.
use libm::{erf, erfc, lgamma as ln_gamma};

use crate::error::AnalysisError;

const SQRT_2: f64 = std::f64::consts::SQRT_2;
/// 1/√(2π)
const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;
/// Beyond |z| = 9.5 the normal density is below 1.3e-20: the integrands are zero there.
const Z_MAX: f64 = 9.5;

/// Upper tail of the standard normal, Φc(x) = 1 − Φ(x), accurate in both tails.
fn norm_sf(x: f64) -> f64 {
    0.5 * erfc(x / SQRT_2)
}

fn norm_pdf(x: f64) -> f64 {
    FRAC_1_SQRT_2PI * (-0.5 * x * x).exp()
}

/// Φ(z) − Φ(z − w) for w ≥ 0, without cancellation when both are near 1.
fn normal_mass_between(z: f64, w: f64) -> f64 {
    if z - w >= 0.0 {
        norm_sf(z - w) - norm_sf(z)
    } else if z <= 0.0 {
        // Both near 0 for very negative z: Φ(z) − Φ(z−w) = Φc(−z) − Φc(w−z).
        norm_sf(-z) - norm_sf(w - z)
    } else {
        1.0 - norm_sf(z) - norm_sf(w - z)
    }
}

struct GaussLegendre {
    nodes: Vec<f64>,
    weights: Vec<f64>,
}

/// Nodes and weights of n-point Gauss–Legendre on [−1, 1] by Newton on P_n.
fn gauss_legendre(n: usize) -> GaussLegendre {
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    for i in 0..n.div_ceil(2) {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut derivative = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            derivative = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / derivative;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        nodes[i] = -x;
        nodes[n - 1 - i] = x;
        let w = 2.0 / ((1.0 - x * x) * derivative * derivative);
        weights[i] = w;
        weights[n - 1 - i] = w;
    }
    GaussLegendre { nodes, weights }
}

fn rule() -> &'static GaussLegendre {
    static RULE: OnceLock<GaussLegendre> = OnceLock::new();
    RULE.get_or_init(|| gauss_legendre(16))
}

/// Composite Gauss–Legendre of `f` over [a, b] with `n_panels` equal panels.
fn composite(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64, n_panels: usize) -> f64 {
    let rule = rule();
    let h = (b - a) / n_panels as f64;
    let mut total = 0.0;
    for panel in 0..n_panels {
        let mid = a + (panel as f64 + 0.5) * h;
        let mut sum = 0.0;
        for (x, w) in rule.nodes.iter().zip(&rule.weights) {
            sum += w * f(mid + 0.5 * h * x);
        }
        total += 0.5 * h * sum;
    }
    total
}

/// CDF of the range of `n_means` independent standard normals, W(w).
pub fn range_cdf(w: f64, n_means: usize) -> f64 {
    if w <= 0.0 {
        return 0.0;
    }
    let t = n_means as f64;
    let half = 0.5 * w;
    // (2Φ(w/2) − 1)^t = (1 − 2Φc(w/2))^t; erf is accurate for small arguments too.
    let central = erf(half / SQRT_2).powf(t);
    if half >= Z_MAX {
        return central;
    }
    let n_panels = (((Z_MAX - half) / 0.5).ceil() as usize).max(1);
    let exponent = (n_means - 1) as i32;
    let tail = composite(
        &mut |z| norm_pdf(z) * normal_mass_between(z, w).powi(exponent),
        half,
        Z_MAX,
        n_panels,
    );
    (central + 2.0 * t * tail).min(1.0)
}

/// Log density of s = χ_ν/√ν: ln 2 + (ν/2)ln(ν/2) − lnΓ(ν/2) + (ν−1)ln s − νs²/2.
fn ln_chi_density(s: f64, df: f64) -> f64 {
    let half = 0.5 * df;
    std::f64::consts::LN_2 + half * half.ln() - ln_gamma(half) + (df - 1.0) * s.ln() - half * s * s
}

/// The interval of s outside which f_ν(s) is below e^{−46} (≈ 1e-20) of its peak.
fn chi_support(df: f64) -> (f64, f64) {
    let mode = if df > 1.0 {
        ((df - 1.0) / df).sqrt()
    } else {
        0.0
    };
    let peak = if mode > 0.0 {
        ln_chi_density(mode, df)
    } else {
        ln_chi_density(1e-300, df)
    };
    let below = |s: f64| ln_chi_density(s, df) < peak - 46.0;
    let spread = 1.0 / (2.0 * df).sqrt();
    let mut hi = mode + spread;
    while !below(hi) {
        hi += spread;
    }
    let (mut a, mut b) = (mode, hi);
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if below(m) { b = m } else { a = m }
    }
    let hi = b;
    let lo = if mode == 0.0 || !below(f64::MIN_POSITIVE) {
        0.0
    } else {
        let (mut a, mut b) = (f64::MIN_POSITIVE, mode);
        for _ in 0..80 {
            let m = 0.5 * (a + b);
            if below(m) { a = m } else { b = m }
        }
        a
    };
    (lo, hi)
}

fn check(n_means: usize, df: f64) -> Result<(), AnalysisError> {
    if n_means < 2 {
        return Err(AnalysisError::Invalid {
            name: "n_means".into(),
            message: format!("the studentized range needs at least 2 means, got {n_means}"),
        });
    }
    if df.is_nan() || df < 1.0 {
        return Err(AnalysisError::Invalid {
            name: "df".into(),
            message: format!("degrees of freedom must be ≥ 1 (or ∞), got {df}"),
        });
    }
    Ok(())
}

/// P(Q ≤ q) for `n_means` means and `df` error degrees of freedom (`f64::INFINITY` allowed).
pub fn cdf(q: f64, n_means: usize, df: f64) -> Result<f64, AnalysisError> {
    check(n_means, df)?;
    if q.is_nan() {
        return Err(AnalysisError::Invalid {
            name: "q".into(),
            message: "NaN".into(),
        });
    }
    if q <= 0.0 {
        return Ok(0.0);
    }
    if df.is_infinite() {
        return Ok(range_cdf(q, n_means));
    }
    let (lo, hi) = chi_support(df);
    // Two grids of panels, merged: one over the support of f_ν, one over the s where W(qs)
    // rises from 0 to 1 (qs below ~12 for any t ≤ 50; beyond, W = 1 to 1e-16). For heavy tails
    // (small ν) and large q the rise is a narrow feature deep in the density's lower tail, and a
    // grid on the density alone steps over it.
    let mut breaks: Vec<f64> = (0..=32).map(|k| lo + (hi - lo) * k as f64 / 32.0).collect();
    let rise_hi = (12.0 / q).min(hi);
    if rise_hi > lo {
        breaks.extend((1..24).map(|k| lo + (rise_hi - lo) * k as f64 / 24.0));
    }
    breaks.sort_by(f64::total_cmp);
    breaks.dedup();
    let mut integrand = |s: f64| {
        if s <= 0.0 {
            0.0
        } else {
            ln_chi_density(s, df).exp() * range_cdf(q * s, n_means)
        }
    };
    let value: f64 = breaks
        .windows(2)
        .map(|ab| composite(&mut integrand, ab[0], ab[1], 1))
        .sum();
    Ok(value.clamp(0.0, 1.0))
}

/// The upper-`alpha` point q_α(t, ν): P(Q > q) = α. Accurate to ≤ 1e-6 in q for
/// t = 2…50, ν = 2…∞, α ∈ [0.001, 0.2] (see the tests and the sweep example).
///
/// A solve takes a few dozen CDF evaluations, each a double integral; results are memoised per
/// (α, t, ν), since simulation studies and multi-word-pair analyses ask for the same few points
/// again and again.
pub fn quantile(alpha: f64, n_means: usize, df: f64) -> Result<f64, AnalysisError> {
    use std::collections::HashMap;
    use std::sync::Mutex;
    /// (α bits, t, ν bits) → q.
    type Memo = Mutex<HashMap<(u64, usize, u64), f64>>;
    static MEMO: OnceLock<Memo> = OnceLock::new();
    let key = (alpha.to_bits(), n_means, df.to_bits());
    let memo = MEMO.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(&q) = memo.lock().ok().and_then(|m| m.get(&key).copied()).as_ref() {
        return Ok(q);
    }
    let q = solve_quantile(alpha, n_means, df)?;
    if let Ok(mut m) = memo.lock() {
        m.insert(key, q);
    }
    Ok(q)
}

fn solve_quantile(alpha: f64, n_means: usize, df: f64) -> Result<f64, AnalysisError> {
    check(n_means, df)?;
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(AnalysisError::Invalid {
            name: "alpha".into(),
            message: format!("must lie in (0, 1), got {alpha}"),
        });
    }
    let target = 1.0 - alpha;
    let f = |q: f64| cdf(q, n_means, df).map(|p| p - target);
    let mut hi = 2.0;
    let mut f_hi = f(hi)?;
    let mut lo = 0.0;
    let mut f_lo = -target;
    while f_hi < 0.0 {
        lo = hi;
        f_lo = f_hi;
        hi *= 2.0;
        f_hi = f(hi)?;
        if hi > 1e6 {
            return Err(AnalysisError::Invalid {
                name: "alpha".into(),
                message: format!("no quantile below 1e6 for α = {alpha}, t = {n_means}, ν = {df}"),
            });
        }
    }
    brent(f, lo, hi, f_lo, f_hi, 1e-12)
}

/// Brent's method on a bracket [a, b] with f(a) ≤ 0 ≤ f(b).
fn brent(
    f: impl Fn(f64) -> Result<f64, AnalysisError>,
    a: f64,
    b: f64,
    fa: f64,
    fb: f64,
    tol: f64,
) -> Result<f64, AnalysisError> {
    let (mut a, mut b, mut fa, mut fb) = (a, b, fa, fb);
    if fa == 0.0 {
        return Ok(a);
    }
    let (mut c, mut fc) = (a, fa);
    let mut d = b - a;
    let mut e = d;
    for _ in 0..200 {
        if fb.signum() == fc.signum() {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol1 = 2.0 * f64::EPSILON * b.abs() + 0.5 * tol;
        let m = 0.5 * (c - b);
        if m.abs() <= tol1 || fb == 0.0 {
            return Ok(b);
        }
        if e.abs() >= tol1 && fa.abs() > fb.abs() {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * m * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * m * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            } else {
                p = -p;
            }
            if 2.0 * p < (3.0 * m * q - (tol1 * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = m;
                e = m;
            }
        } else {
            d = m;
            e = m;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol1 { d } else { tol1.copysign(m) };
        fb = f(b)?;
    }
    Ok(b)
}

/// Adaptive Gauss–Kronrod (7/15) to an absolute tolerance, for the reference computation.
fn adaptive_gk15(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64, tol: f64, depth: u32) -> f64 {
    const XGK: [f64; 8] = [
        0.991_455_371_120_812_6,
        0.949_107_912_342_758_5,
        0.864_864_423_359_769_1,
        0.741_531_185_599_394_4,
        0.586_087_235_467_691_1,
        0.405_845_151_377_397_2,
        0.207_784_955_007_898_5,
        0.0,
    ];
    const WGK: [f64; 8] = [
        0.022_935_322_010_529_22,
        0.063_092_092_629_978_55,
        0.104_790_010_322_250_2,
        0.140_653_259_715_525_9,
        0.169_004_726_639_267_9,
        0.190_350_578_064_785_4,
        0.204_432_940_075_298_9,
        0.209_482_141_084_727_8,
    ];
    const WG: [f64; 4] = [
        0.129_484_966_168_869_7,
        0.279_705_391_489_276_7,
        0.381_830_050_505_118_9,
        0.417_959_183_673_469_4,
    ];
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let mut kronrod = WGK[7] * fc;
    let mut gauss = WG[3] * fc;
    for k in 0..7 {
        let fp = f(c + h * XGK[k]);
        let fm = f(c - h * XGK[k]);
        kronrod += WGK[k] * (fp + fm);
        if k % 2 == 1 {
            gauss += WG[k / 2] * (fp + fm);
        }
    }
    let (kronrod, gauss) = (kronrod * h, gauss * h);
    // Stop at the tolerance, at round-off level (a tighter tol cannot be met and would recurse
    // to the depth limit), or at the depth limit.
    let error = (kronrod - gauss).abs();
    if error <= tol || error <= 1e-15 * kronrod.abs().max(1e-300) || depth == 0 {
        kronrod
    } else {
        adaptive_gk15(f, a, c, 0.5 * tol, depth - 1) + adaptive_gk15(f, c, b, 0.5 * tol, depth - 1)
    }
}

/// Range CDF by the unsymmetrised form W(w) = t ∫ φ(z)[Φ(z) − Φ(z−w)]^{t−1} dz, adaptive.
fn reference_range_cdf(w: f64, n_means: usize, tol: f64) -> f64 {
    if w <= 0.0 {
        return 0.0;
    }
    let exponent = (n_means - 1) as i32;
    let mut integrand = |z: f64| norm_pdf(z) * normal_mass_between(z, w).powi(exponent);
    let n_pieces = 19;
    let h = 2.0 * Z_MAX / n_pieces as f64;
    let mut total = 0.0;
    for k in 0..n_pieces {
        let a = -Z_MAX + k as f64 * h;
        total += adaptive_gk15(&mut integrand, a, a + h, tol / n_pieces as f64, 12);
    }
    (n_means as f64 * total).min(1.0)
}

/// A slow, independent computation of P(Q ≤ q) (different range formula, the outer integral in
/// u = ln s, adaptive Gauss–Kronrod to ~`tol` absolute). For checking [`cdf`], not for use.
pub fn reference_cdf(q: f64, n_means: usize, df: f64, tol: f64) -> Result<f64, AnalysisError> {
    check(n_means, df)?;
    if q <= 0.0 {
        return Ok(0.0);
    }
    if df.is_infinite() {
        return Ok(reference_range_cdf(q, n_means, tol));
    }
    let (lo, hi) = chi_support(df);
    let u_lo = lo.max(1e-12).ln();
    let u_hi = hi.ln();
    let mut integrand = |u: f64| {
        let s = u.exp();
        (ln_chi_density(s, df) + u).exp() * reference_range_cdf(q * s, n_means, tol * 0.1)
    };
    let n_pieces = 16;
    let h = (u_hi - u_lo) / n_pieces as f64;
    let mut total = 0.0;
    for k in 0..n_pieces {
        let a = u_lo + k as f64 * h;
        total += adaptive_gk15(&mut integrand, a, a + h, tol / n_pieces as f64, 12);
    }
    Ok(total.clamp(0.0, 1.0))
}

/// The upper-`alpha` point by secant iteration on [`reference_cdf`], started at `start`.
pub fn reference_quantile(
    alpha: f64,
    n_means: usize,
    df: f64,
    start: f64,
) -> Result<f64, AnalysisError> {
    let target = 1.0 - alpha;
    let tol = 1e-13;
    let f = |q: f64| reference_cdf(q, n_means, df, tol).map(|p| p - target);
    let (mut q0, mut q1) = (start, start * (1.0 + 1e-5));
    let (mut f0, mut f1) = (f(q0)?, f(q1)?);
    for _ in 0..20 {
        if f1 == f0 {
            break;
        }
        let q2 = q1 - f1 * (q1 - q0) / (f1 - f0);
        q0 = q1;
        f0 = f1;
        q1 = q2;
        if (q1 - q0).abs() < 1e-13 * q1 {
            break;
        }
        f1 = f(q1)?;
    }
    Ok(q1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_published_check_values() {
        // Published check values (4 decimals; docs/reference-values.md).
        for (alpha, t, df, expected) in [
            (0.05, 3, 10.0, 3.8768),
            (0.05, 5, 20.0, 4.2319),
            (0.01, 8, 60.0, 5.2525),
            (0.05, 10, f64::INFINITY, 4.4741),
        ] {
            let q = quantile(alpha, t, df).expect("valid arguments");
            assert!(
                (q - expected).abs() < 5e-5,
                "q({alpha}; {t}, {df}) = {q}, expected {expected}"
            );
        }
    }

    #[test]
    fn two_means_reduce_to_the_t_distribution() {
        // With t = 2, Q = √2 |T_ν|: P(Q ≤ q) = 2 F_t(q/√2) − 1. An exact, independent check.
        use statrs::distribution::{ContinuousCDF, StudentsT};
        for df in [2.0, 5.0, 17.0, 200.0] {
            let student = StudentsT::new(0.0, 1.0, df).expect("valid df");
            for q in [0.3, 1.0, 2.5, 4.0, 8.0, 20.0] {
                let exact = 2.0 * student.cdf(q / SQRT_2) - 1.0;
                let ours = cdf(q, 2, df).expect("valid");
                assert!(
                    (ours - exact).abs() < 1e-11,
                    "df {df} q {q}: {ours} vs {exact}"
                );
            }
        }
        // erf itself against CPython's math.erf (correctly rounded here).
        assert_eq!(erf(0.5), 0.520_499_877_813_046_5);
        assert_eq!(erfc(3.0), 2.209_049_699_858_543_8e-5);
        let normal = 1.0 - 2.0 * norm_sf(3.0 / SQRT_2);
        assert!((cdf(3.0, 2, f64::INFINITY).expect("valid") - normal).abs() < 1e-14);
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        let rule = gauss_legendre(16);
        for degree in 0..32 {
            let sum: f64 = rule
                .nodes
                .iter()
                .zip(&rule.weights)
                .map(|(x, w)| w * x.powi(degree))
                .sum();
            let exact = if degree % 2 == 0 {
                2.0 / (degree as f64 + 1.0)
            } else {
                0.0
            };
            assert!((sum - exact).abs() < 1e-14, "degree {degree}: {sum}");
        }
    }

    #[test]
    fn quantile_agrees_with_the_independent_reference_on_a_sampled_grid() {
        // The full sweep (t = 2…50, ν = 2…∞, α ∈ [0.001, 0.2]) is examples/studentized_range_sweep.rs.
        let grid = [
            (0.001, 2, 2.0),
            (0.2, 50, 2.0),
            (0.001, 50, 3.0),
            (0.01, 20, 12.0),
            (0.001, 12, 1000.0),
            (0.2, 3, f64::INFINITY),
        ];
        for (alpha, t, df) in grid {
            let fast = quantile(alpha, t, df).expect("valid");
            let reference = reference_quantile(alpha, t, df, fast).expect("valid");
            assert!(
                (fast - reference).abs() < 1e-6,
                "α {alpha} t {t} ν {df}: {fast} vs reference {reference}"
            );
        }
    }

    #[test]
    fn cdf_is_monotone_and_bounded() {
        for df in [2.0, 10.0, f64::INFINITY] {
            let mut previous = 0.0;
            for k in 0..80 {
                let q = k as f64 * 0.25;
                let p = cdf(q, 6, df).expect("valid");
                assert!(
                    (0.0..=1.0).contains(&p) && p + 1e-15 >= previous,
                    "q {q}: {p}"
                );
                previous = p;
            }
            // P(Q ≤ 19.75) for t = 6: ≈ 0.99 at ν = 2 (heavy tail), 1 − 1e-6 at ν = 10.
            assert!(
                previous > if df == 2.0 { 0.98 } else { 1.0 - 1e-6 },
                "ν {df}: {previous}"
            );
        }
    }

    #[test]
    fn invalid_arguments_are_errors() {
        assert!(quantile(0.05, 1, 10.0).is_err());
        assert!(quantile(0.0, 3, 10.0).is_err());
        assert!(quantile(0.05, 3, 0.5).is_err());
        assert!(cdf(f64::NAN, 3, 10.0).is_err());
    }
}

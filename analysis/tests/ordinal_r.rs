//! The ordinal scalings against R: `ordinal::clm` (estimates and log-likelihood within 1e-5
//! relative, profile intervals within 1e-3), `ordinal::clmm` (Laplace and adaptive Gauss–Hermite
//! with the same number of nodes, within 1e-3) and `BradleyTerry2::BTm` (probit and logit with
//! an order effect, within 1e-5; standard errors against the observed information, which `BTm`
//! reports only for the logit link, so for probit against `clm` of the same binary data), on simulated paired ratings of an incomplete design with
//! participant effects. One Rscript call fits everything.
//!
//! Without Rscript (and the packages) the test prints that it skipped; with
//! `LACELAB_REQUIRE_R=1` it fails instead.

use std::collections::HashMap;
use std::io::Write as _;
use std::process::Command;

use lacelab_analysis::{
    Link, Participants, Quadrature, ReadOptions, Responses, Scale, Scaling, ScalingFit,
    ScalingOptions, Thresholds, fit_scaling,
};
use rand::{Rng as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, Normal};

const R_SCRIPT: &str = r#"
suppressMessages({library(ordinal); library(BradleyTerry2)})
args <- commandArgs(TRUE)
d <- read.csv(args[1], stringsAsFactors = FALSE)
lv <- strsplit(args[2], ",")[[1]]
agq <- as.integer(args[3])
out <- function(tag, v) cat(tag, format(unname(v), digits = 17), "\n")
X <- sapply(lv[-1], function(s) (d$first == s) - (d$second == s))
colnames(X) <- paste0("a", seq_along(lv[-1]))
dd <- data.frame(y = factor(d$rating, ordered = TRUE), X, participant = factor(d$participant))
fixed <- paste("y ~", paste(colnames(X), collapse = " + "))
for (link in c("probit", "logit")) {
  m <- clm(as.formula(fixed), data = dd, link = link, control = clm.control(gradTol = 1e-10))
  out(paste0("clm_", link, "_coef"), coef(m))
  out(paste0("clm_", link, "_se"), sqrt(diag(vcov(m))))
  out(paste0("clm_", link, "_ll"), as.numeric(logLik(m)))
  ci <- suppressMessages(confint(m, type = "profile"))
  out(paste0("clm_", link, "_low"), ci[, 1])
  out(paste0("clm_", link, "_high"), ci[, 2])
  for (q in c(1L, agq)) {
    mm <- clmm(as.formula(paste(fixed, "+ (1 | participant)")), data = dd, link = link,
               nAGQ = q)
    tag <- paste0("clmm_", link, "_", q)
    out(paste0(tag, "_coef"), c(mm$alpha, mm$beta))
    out(paste0(tag, "_sd"), mm$ST[[1]][1, 1])
    out(paste0(tag, "_ll"), as.numeric(logLik(mm)))
  }
}
b <- d[d$rating != 0, ]
p1 <- data.frame(stim = factor(b$first, levels = lv), at.home = 1)
p2 <- data.frame(stim = factor(b$second, levels = lv), at.home = 0)
w1 <- as.integer(b$rating > 0)
w2 <- 1L - w1
for (link in c("probit", "logit")) {
  m <- BTm(cbind(w1, w2), p1, p2, formula = ~ stim + at.home, id = "stim",
           family = binomial(link = link), data = list(p1 = p1, p2 = p2))
  out(paste0("btm_", link, "_coef"), coef(m))
  out(paste0("btm_", link, "_se"), sqrt(diag(vcov(m))))
  out(paste0("btm_", link, "_ll"), as.numeric(logLik(m)))
  # glm's standard errors come from the expected information, equal to the observed one only
  # for the canonical logit; clm of the same binary data gives the observed-information ones.
  bx <- sapply(lv[-1], function(s) (b$first == s) - (b$second == s))
  cb <- clm(factor(w1) ~ bx, link = link, control = clm.control(gradTol = 1e-10))
  # clm lists the threshold first; the coefficients then the threshold, as BTm's order.
  se <- sqrt(diag(vcov(cb)))
  out(paste0("btm_", link, "_observed_se"), se[c(seq_along(se)[-1], 1)])
}
"#;

/// Paired ratings on −2..+2 of `t` stimuli by `n` participants, every ordered pair once per
/// participant with a fifth left out at random (an incomplete design), from a latent model with
/// participant location effects and asymmetric thresholds.
/// (participant, first, second, rating).
type Row = (String, String, String, i32);

fn simulated(t: usize, n: usize, seed: u64) -> (Vec<Row>, Vec<String>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let alpha: Vec<f64> = (0..t).map(|i| 0.35 * i as f64 - 0.5).collect();
    let cut = [-1.3, -0.4, 0.5, 1.2];
    let noise = Normal::new(0.0, 1.0).expect("valid");
    let person = Normal::new(0.0, 0.5).expect("valid");
    let stimuli: Vec<String> = (0..t).map(|i| format!("S{i}")).collect();
    let mut rows = Vec::new();
    for p in 0..n {
        let b: f64 = person.sample(&mut rng);
        for i in 0..t {
            for j in 0..t {
                if i == j || rng.random::<f64>() < 0.2 {
                    continue;
                }
                let z = alpha[i] - alpha[j] + b + noise.sample(&mut rng);
                let rating = cut.iter().filter(|&&c| z > c).count() as i32 - 2;
                rows.push((
                    format!("P{p:02}"),
                    stimuli[i].clone(),
                    stimuli[j].clone(),
                    rating,
                ));
            }
        }
    }
    (rows, stimuli)
}

#[allow(clippy::print_stderr)] // a skipped test says why
fn run_r(script: &str, args: &[String]) -> Option<HashMap<String, Vec<f64>>> {
    let required = std::env::var("LACELAB_REQUIRE_R").is_ok_and(|v| v == "1");
    let output = Command::new("Rscript")
        .arg("-e")
        .arg(script)
        .args(args)
        .output();
    let output = match output {
        Ok(o) if o.status.success() => o,
        // R runs but the reference script fails: a missing package may skip (it is a part
        // this machine lacks), anything else is a broken check and fails.
        Ok(o) => {
            let stderr = String::from_utf8_lossy(&o.stderr);
            let message = format!("Rscript failed: {stderr}");
            let missing_package = stderr.contains("there is no package called");
            assert!(!required && missing_package, "{message}");
            eprintln!(
                "skipped: {message} (install r-cran-ordinal and r-cran-bradleyterry2; set \
                 LACELAB_REQUIRE_R=1 to fail instead)"
            );
            return None;
        }
        Err(e) => {
            assert!(!required, "LACELAB_REQUIRE_R=1 but Rscript cannot run: {e}");
            eprintln!("skipped: Rscript cannot run ({e}); set LACELAB_REQUIRE_R=1 to fail instead");
            return None;
        }
    };
    let text = String::from_utf8(output.stdout).expect("R prints ASCII");
    Some(
        text.lines()
            .filter_map(|line| {
                let mut fields = line.split_whitespace();
                let tag = fields.next()?.to_owned();
                let values = fields
                    .map(|v| v.parse().expect("R prints numbers"))
                    .collect();
                Some((tag, values))
            })
            .collect(),
    )
}

fn assert_close(what: &str, ours: f64, r: f64, tol: f64) {
    let scale = r.abs().max(1e-2);
    assert!(
        (ours - r).abs() <= tol * scale,
        "{what}: lacelab {ours} vs R {r} (relative {:.2e}, allowed {tol:.0e})",
        (ours - r).abs() / scale
    );
}

/// Thresholds then non-reference contrasts: the order of R's coefficients.
fn coefficients(fit: &ScalingFit) -> Vec<f64> {
    fit.thresholds
        .iter()
        .map(|t| t.value)
        .chain(fit.stimuli[1..].iter().map(|s| s.contrast.expect("shown")))
        .collect()
}

fn coefficient_ses(fit: &ScalingFit) -> Vec<f64> {
    fit.thresholds
        .iter()
        .map(|t| t.se.expect("se"))
        .chain(fit.stimuli[1..].iter().map(|s| s.contrast_se.expect("se")))
        .collect()
}

#[test]
fn ordinal_scalings_match_r() {
    const AGQ: usize = 7;
    let (rows, stimuli) = simulated(5, 12, 7);
    let dir = tempfile::tempdir().expect("temp dir");
    let csv = dir.path().join("ratings.csv");
    let mut file = std::fs::File::create(&csv).expect("create");
    writeln!(file, "participant,first,second,rating").expect("write");
    for (p, a, b, r) in &rows {
        writeln!(file, "{p},{a},{b},{r}").expect("write");
    }
    drop(file);
    let args = [
        csv.display().to_string(),
        stimuli.join(","),
        AGQ.to_string(),
    ];
    let Some(r) = run_r(R_SCRIPT, &args) else {
        return;
    };
    let responses = Responses::from_records(
        "simulated",
        rows.iter()
            .map(|(p, a, b, r)| (p.as_str(), a.as_str(), b.as_str(), "wp", *r)),
        &ReadOptions {
            scale: Some(Scale::FIVE_POINT),
            ..ReadOptions::default()
        },
    )
    .expect("valid responses");
    let get =
        |tag: &str| -> &Vec<f64> { r.get(tag).unwrap_or_else(|| panic!("R printed no {tag}")) };

    for link in [Link::Probit, Link::Logit] {
        let options = ScalingOptions {
            link,
            ..ScalingOptions::default()
        };
        let fit = &fit_scaling(&responses, &stimuli, Scaling::Ordinal, &options)
            .expect("fits")
            .0[0];
        let tag = format!("clm_{link}");
        for (k, (ours, theirs)) in coefficients(fit)
            .iter()
            .zip(get(&format!("{tag}_coef")))
            .enumerate()
        {
            assert_close(&format!("{tag} coefficient {k}"), *ours, *theirs, 1e-5);
        }
        for (k, (ours, theirs)) in coefficient_ses(fit)
            .iter()
            .zip(get(&format!("{tag}_se")))
            .enumerate()
        {
            assert_close(&format!("{tag} se {k}"), *ours, *theirs, 1e-5);
        }
        assert_close(
            &format!("{tag} logLik"),
            fit.log_likelihood,
            get(&format!("{tag}_ll"))[0],
            1e-5,
        );
        // R's profile intervals interpolate a spline through a grid: agreement to 1e-3.
        for (k, s) in fit.stimuli[1..].iter().enumerate() {
            assert_close(
                &format!("{tag} profile low {k}"),
                s.profile_low.expect("low"),
                get(&format!("{tag}_low"))[k],
                1e-3,
            );
            assert_close(
                &format!("{tag} profile high {k}"),
                s.profile_high.expect("high"),
                get(&format!("{tag}_high"))[k],
                1e-3,
            );
        }
        // The centred values sum to zero and differ by the contrasts.
        let values: Vec<f64> = fit
            .stimuli
            .iter()
            .map(|s| s.value.expect("shown"))
            .collect();
        assert!(values.iter().sum::<f64>().abs() < 1e-12);
        for s in &fit.stimuli {
            let d = s.value.expect("v") - values[0];
            assert!((d - s.contrast.expect("c")).abs() < 1e-12);
        }

        for q in [1, AGQ] {
            let options = ScalingOptions {
                link,
                participants: Participants::Location,
                quadrature: if q == 1 {
                    Quadrature::Laplace
                } else {
                    Quadrature::Agq(q)
                },
                profile: false,
                profile_random: q == 1,
                ..ScalingOptions::default()
            };
            let fit = &fit_scaling(&responses, &stimuli, Scaling::Ordinal, &options)
                .expect("fits")
                .0[0];
            let tag = format!("clmm_{link}_{q}");
            for (k, (ours, theirs)) in coefficients(fit)
                .iter()
                .zip(get(&format!("{tag}_coef")))
                .enumerate()
            {
                assert_close(&format!("{tag} coefficient {k}"), *ours, *theirs, 1e-3);
            }
            // R profiles only the variance of a clmm; the profile intervals of the contrasts
            // under the random effect lie near the Wald ones (the likelihood is close to
            // quadratic with this much data) and contain the estimate.
            if q == 1 {
                for s in &fit.stimuli[1..] {
                    let (c, se) = (s.contrast.expect("c"), s.contrast_se.expect("se"));
                    let (low, high) = (s.profile_low.expect("low"), s.profile_high.expect("high"));
                    assert!(low < c && c < high, "{low} {c} {high}");
                    assert!(
                        (low - (c - 1.96 * se)).abs() < 0.1 * se,
                        "{low} vs {c} ± {se}"
                    );
                    assert!(
                        (high - (c + 1.96 * se)).abs() < 0.1 * se,
                        "{high} vs {c} ± {se}"
                    );
                }
            }
            let effect = fit.participants.as_ref().expect("random effect");
            assert_close(
                &format!("{tag} sd"),
                effect.sd.expect("location"),
                get(&format!("{tag}_sd"))[0],
                1e-3,
            );
            assert_close(
                &format!("{tag} logLik"),
                fit.log_likelihood,
                get(&format!("{tag}_ll"))[0],
                1e-3,
            );
        }
    }

    for (scaling, link) in [
        (Scaling::Thurstone, "probit"),
        (Scaling::BradleyTerry, "logit"),
    ] {
        let fit = &fit_scaling(&responses, &stimuli, scaling, &ScalingOptions::default())
            .expect("fits")
            .0[0];
        let tag = format!("btm_{link}");
        let ours: Vec<f64> = fit.stimuli[1..]
            .iter()
            .map(|s| s.contrast.expect("shown"))
            .chain([fit.order_effect.expect("order").value])
            .collect();
        let ses: Vec<f64> = fit.stimuli[1..]
            .iter()
            .map(|s| s.contrast_se.expect("se"))
            .chain([fit.order_effect.expect("order").se.expect("se")])
            .collect();
        for (k, (a, b)) in ours.iter().zip(get(&format!("{tag}_coef"))).enumerate() {
            assert_close(&format!("{tag} coefficient {k}"), *a, *b, 1e-5);
        }
        for (k, (a, b)) in ses
            .iter()
            .zip(get(&format!("{tag}_observed_se")))
            .enumerate()
        {
            assert_close(&format!("{tag} se {k}"), *a, *b, 1e-5);
        }
        assert_close(
            &format!("{tag} logLik"),
            fit.log_likelihood,
            get(&format!("{tag}_ll"))[0],
            1e-5,
        );
    }
}

/// Per-participant thresholds against `clm(y ~ contrasts, nominal = ~ participant)`: each
/// participant's thresholds (R's `Theta`), the contrasts, their standard errors and the
/// log-likelihood within 1e-5 relative, with the bias correction off (R reports the ML values);
/// with it on the log-likelihood is the same and the values move by less than their SEs.
const R_NOMINAL: &str = r#"
suppressMessages(library(ordinal))
args <- commandArgs(TRUE)
d <- read.csv(args[1], stringsAsFactors = FALSE)
lv <- strsplit(args[2], ",")[[1]]
out <- function(tag, v) cat(tag, format(unname(v), digits = 17), "\n")
X <- sapply(lv[-1], function(s) (d$first == s) - (d$second == s))
colnames(X) <- paste0("a", seq_along(lv[-1]))
dd <- data.frame(y = factor(d$rating, ordered = TRUE), X, participant = factor(d$participant))
fixed <- paste("y ~", paste(colnames(X), collapse = " + "))
for (link in c("probit", "logit")) {
  m <- clm(as.formula(fixed), nominal = ~ participant, data = dd, link = link,
           control = clm.control(gradTol = 1e-10))
  out(paste0(link, "_beta"), m$beta)
  out(paste0(link, "_se"), sqrt(diag(vcov(m)))[names(m$beta)])
  out(paste0(link, "_ll"), as.numeric(logLik(m)))
  th <- as.matrix(m$Theta[, -1, drop = FALSE])
  for (i in seq_len(nrow(th))) out(paste0(link, "_theta_", m$Theta[i, 1]), th[i, ])
}
"#;

#[test]
fn per_participant_thresholds_match_r_clm_nominal() {
    // Seven stimuli, each ordered pair judged by six participants who use the scale differently
    // (their own cuts), every participant using all five ratings.
    let cuts = [
        [-1.5, -0.5, 0.5, 1.5],
        [-2.2, -1.2, 1.0, 2.4],
        [-0.6, -0.2, 0.2, 0.7],
        [-0.9, 0.1, 1.1, 2.0],
        [-1.8, -0.3, 0.4, 1.0],
        [-1.0, -0.6, 0.9, 1.9],
    ];
    let stimuli: Vec<String> = (0..7).map(|i| format!("S{i}")).collect();
    let alpha = [-0.8, -0.5, -0.3, 0.0, 0.4, 0.6, 0.9];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let noise = Normal::new(0.0, 1.0).expect("valid");
    let mut rows: Vec<Row> = Vec::new();
    for (p, cut) in cuts.iter().enumerate() {
        loop {
            let mut mine = Vec::new();
            for i in 0..7 {
                for j in 0..7 {
                    if i != j {
                        let z = alpha[i] - alpha[j] + noise.sample(&mut rng);
                        let rating = cut.iter().filter(|&&c| z > c).count() as i32 - 2;
                        mine.push((
                            format!("P{p}"),
                            stimuli[i].clone(),
                            stimuli[j].clone(),
                            rating,
                        ));
                    }
                }
            }
            if (-2..=2).all(|r| mine.iter().any(|m| m.3 == r)) {
                rows.extend(mine);
                break;
            }
        }
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let csv = dir.path().join("ratings.csv");
    let mut file = std::fs::File::create(&csv).expect("create");
    writeln!(file, "participant,first,second,rating").expect("write");
    for (p, a, b, r) in &rows {
        writeln!(file, "{p},{a},{b},{r}").expect("write");
    }
    drop(file);
    let Some(r) = run_r(R_NOMINAL, &[csv.display().to_string(), stimuli.join(",")]) else {
        return;
    };
    let get =
        |tag: &str| -> &Vec<f64> { r.get(tag).unwrap_or_else(|| panic!("R printed no {tag}")) };
    let responses = Responses::from_records(
        "simulated",
        rows.iter()
            .map(|(p, a, b, r)| (p.as_str(), a.as_str(), b.as_str(), "wp", *r)),
        &ReadOptions {
            scale: Some(Scale::FIVE_POINT),
            ..ReadOptions::default()
        },
    )
    .expect("valid responses");
    for link in [Link::Probit, Link::Logit] {
        let fit_with = |bias_correction: bool| {
            let options = ScalingOptions {
                link,
                thresholds: Thresholds::Participant,
                bias_correction,
                ..ScalingOptions::default()
            };
            fit_scaling(&responses, &stimuli, Scaling::Ordinal, &options)
                .expect("fits")
                .0
                .remove(0)
        };
        let fit = fit_with(false);
        assert!(fit.thresholds.is_empty());
        for (k, s) in fit.stimuli[1..].iter().enumerate() {
            assert_close(
                &format!("{link} contrast {k}"),
                s.contrast.expect("shown"),
                get(&format!("{link}_beta"))[k],
                1e-5,
            );
            assert_close(
                &format!("{link} se {k}"),
                s.contrast_se.expect("se"),
                get(&format!("{link}_se"))[k],
                1e-5,
            );
        }
        assert_close(
            &format!("{link} logLik"),
            fit.log_likelihood,
            get(&format!("{link}_ll"))[0],
            1e-5,
        );
        assert_eq!(fit.participant_thresholds.len(), cuts.len());
        for (p, thresholds) in &fit.participant_thresholds {
            let theirs = get(&format!("{link}_theta_{p}"));
            assert_eq!(thresholds.len(), theirs.len(), "{p}");
            for (k, (t, r)) in thresholds.iter().zip(theirs).enumerate() {
                assert_close(&format!("{link} {p} threshold {k}"), t.value, *r, 1e-5);
            }
        }
        let corrected = fit_with(true);
        assert_eq!(corrected.log_likelihood, fit.log_likelihood);
        assert!(corrected.notes.iter().any(|n| n.contains("jackknife")));
        for (a, b) in corrected.stimuli.iter().zip(&fit.stimuli) {
            let shift = (a.value.expect("v") - b.value.expect("v")).abs();
            assert!(shift > 0.0 && shift < b.se.expect("se"), "{shift}");
        }
    }
}

/// A stimulus that wins every comparison has no maximum-likelihood value: the fit says so and
/// uses the stated prior, giving finite values that keep the order.
#[test]
fn unanimous_pairs_get_the_stated_prior() {
    let mut rows = Vec::new();
    let ids = ["A", "B", "C"];
    for p in ["P1", "P2", "P3"] {
        for (i, a) in ids.iter().enumerate() {
            for (j, b) in ids.iter().enumerate() {
                if i == j {
                    continue;
                }
                // A beats everything; B and C split.
                let r = if i == 0 {
                    1
                } else if j == 0 {
                    -1
                } else if p == "P1" {
                    1
                } else {
                    -1
                };
                rows.push((p, *a, *b, "wp", r));
            }
        }
    }
    let responses =
        Responses::from_records("unanimous", rows, &ReadOptions::default()).expect("valid");
    let stimuli: Vec<String> = ids.iter().map(|s| (*s).to_owned()).collect();
    for scaling in [Scaling::Thurstone, Scaling::BradleyTerry, Scaling::Ordinal] {
        let fit = &fit_scaling(&responses, &stimuli, scaling, &ScalingOptions::default())
            .expect("fits")
            .0[0];
        assert_eq!(fit.prior_sd, Some(lacelab_analysis::UNANIMOUS_PRIOR_SD));
        assert!(
            fit.notes.iter().any(|n| n.contains("unanimous")),
            "{:?}",
            fit.notes
        );
        let v: Vec<f64> = fit
            .stimuli
            .iter()
            .map(|s| s.value.expect("shown"))
            .collect();
        assert!(v.iter().all(|x| x.is_finite()));
        assert!(v[0] > v[1] && v[0] > v[2], "{v:?}");
    }
}

//! End-to-end tests of `lacelab session` and `lacelab observers simulate` through the binary.

use statrs::distribution::{ContinuousCDF as _, Normal};
use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_lacelab");
const N_TRIALS: usize = 56; // bundled experiment: Ura, 8 stimuli
const N_WORDS: usize = 10;

fn lacelab(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run lacelab")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Ratings of trial `k` (0-based) in the answers files of these tests.
fn ratings(k: usize) -> Vec<i32> {
    (0..N_WORDS)
        .map(|w| ((k * 3 + w * 5) % 5) as i32 - 2)
        .collect()
}

fn write_answers(path: &Path, n_lines: usize) {
    let text: String = (0..n_lines)
        .map(|k| {
            let r: Vec<String> = ratings(k).iter().map(ToString::to_string).collect();
            format!("{}\n", r.join(" "))
        })
        .collect();
    std::fs::write(path, text).expect("answers file");
}

/// Data rows of a responses CSV as field vectors; a torn last line is left out.
fn rows(csv: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(csv).expect("responses csv");
    let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    complete
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

/// The CSV holds every trial exactly once, in order, with the answers file's ratings.
fn assert_complete(csv: &Path) {
    let rows = rows(csv);
    assert_eq!(rows.len(), N_TRIALS * N_WORDS, "{}", csv.display());
    for (k, row) in rows.iter().enumerate() {
        let (trial, word) = (k / N_WORDS, k % N_WORDS);
        assert_eq!(row[1], (trial + 1).to_string(), "row {k}");
        assert_eq!(row[5], ratings(trial)[word].to_string(), "row {k}");
        assert_eq!(row.len(), 9);
    }
}

#[test]
fn a_headless_session_records_the_answers_file() {
    let tmp = tempfile::tempdir().expect("tmp");
    write_answers(&tmp.path().join("answers.txt"), N_TRIALS);
    let out = lacelab(
        tmp.path(),
        &[
            "session",
            "--participant",
            "P001",
            "--answers",
            "answers.txt",
            "--data",
            "out",
            "--age-band",
            "20-29",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let acks = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.starts_with("saved trial"))
        .count();
    assert_eq!(acks, N_TRIALS);
    let csv = tmp.path().join("out/P001.csv");
    let text = std::fs::read_to_string(&csv).expect("csv");
    assert_eq!(
        text.lines().next(),
        Some("participant,trial,first,second,word_pair,rating,session,response_ms,timestamp")
    );
    assert_complete(&csv);
    let first_row = &rows(&csv)[0];
    assert_eq!(
        first_row[4], "pliable_stiff",
        "word pairs in the experiment file's order"
    );
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("out/P001.json")).expect("json"),
    )
    .expect("json");
    assert_eq!(meta["age_band"], "20-29");
    assert!(meta["completed_at"].is_string());
}

#[test]
fn data_goes_to_data_in_the_working_folder_by_default() {
    let tmp = tempfile::tempdir().expect("tmp");
    write_answers(&tmp.path().join("a.txt"), 3);
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P002", "--answers", "a.txt"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(rows(&tmp.path().join("data/P002.csv")).len(), 3 * N_WORDS);
}

#[test]
fn a_short_answers_file_stops_and_a_longer_one_resumes() {
    let tmp = tempfile::tempdir().expect("tmp");
    write_answers(&tmp.path().join("a.txt"), 10);
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P003", "--answers", "a.txt"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("10 of 56"), "{}", stderr(&out));
    write_answers(&tmp.path().join("a.txt"), N_TRIALS);
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P003", "--answers", "a.txt"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("resuming P003 at trial 11"),
        "{}",
        stderr(&out)
    );
    assert_complete(&tmp.path().join("data/P003.csv"));
}

/// How many trials, from the first, are on disk with all their word pairs.
fn complete_trials(rows: &[Vec<String>]) -> usize {
    (1..)
        .take_while(|trial: &usize| {
            rows.iter().filter(|r| r[1] == trial.to_string()).count() == N_WORDS
        })
        .count()
}

/// One run of `lacelab session` for `id`, killed with SIGKILL at a chosen moment: `after_acks`
/// acknowledgements and then `then` later (`after_acks` = 0: `then` after the start). Returns
/// the trials it acknowledged and whether the kill landed before the run exited on its own.
fn killed_run(dir: &Path, id: &str, after_acks: usize, then: Duration) -> (Vec<usize>, bool) {
    let mut child = Command::new(BIN)
        .args(["session", "--participant", id, "--answers", "a.txt"])
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    let ack = |line: std::io::Result<String>| {
        line.ok()?
            .strip_prefix("saved trial ")?
            .split('/')
            .next()?
            .parse::<usize>()
            .ok()
    };
    let mut acks = Vec::new();
    while acks.len() < after_acks {
        match lines.next() {
            Some(line) => acks.extend(ack(line)),
            None => break,
        }
    }
    std::thread::sleep(then);
    child.kill().expect("SIGKILL");
    let status = child.wait().expect("reap");
    acks.extend(lines.filter_map(ack));
    (acks, status.signal() == Some(9))
}

#[test]
fn killed_sessions_resume_without_losing_or_repeating_a_trial() {
    let tmp = tempfile::tempdir().expect("tmp");
    write_answers(&tmp.path().join("a.txt"), N_TRIALS);
    // Kill moments adapt to this machine: time one whole session (start-up to the first
    // acknowledgement, then the time per trial) and place the kills inside those spans.
    let start = std::time::Instant::now();
    let mut whole = Command::new(BIN)
        .args(["session", "--participant", "P900", "--answers", "a.txt"])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let mut lines = BufReader::new(whole.stdout.take().expect("stdout")).lines();
    let first = lines
        .next()
        .map(|_| start.elapsed())
        .expect("an acknowledgement");
    assert_eq!(lines.count(), N_TRIALS - 1, "the timed session completes");
    assert!(whole.wait().expect("reap").success());
    let startup = first.max(Duration::from_micros(200));
    let per_trial =
        ((start.elapsed() - first) / (N_TRIALS as u32 - 1)).max(Duration::from_micros(20));

    // Seeded kill plans (a small LCG keeps the test free of extra dependencies): a third land
    // during start-up (open, lock take-over, repair), the rest after 1–8 acknowledgements and
    // up to one trial's time later, i.e. mid-session.
    let mut state: u64 = 20_260_613;
    let mut draw = |n: u64| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 33) % n
    };
    let n_rounds = 12;
    let mut participant = 4;
    let mut used = vec![participant];
    let mut acked: Vec<usize> = Vec::new();
    let mut mid_session = 0;
    for _ in 0..n_rounds {
        let id = format!("P{participant:03}");
        let (after_acks, then) = if draw(3) == 0 {
            (0, startup.mul_f64(draw(1000) as f64 / 1000.0))
        } else {
            (
                1 + draw(8) as usize,
                per_trial.mul_f64(draw(1000) as f64 / 1000.0),
            )
        };
        // (A kill during the first start-up may come before the log exists.)
        let csv = tmp.path().join(format!("data/{id}.csv"));
        let on_disk = |csv: &Path| if csv.exists() { rows(csv) } else { Vec::new() };
        let done_before = complete_trials(&on_disk(&csv));
        let (acks, killed) = killed_run(tmp.path(), &id, after_acks, then);
        // The run went on where the disk left off: no trial asked twice, none skipped.
        let expected: Vec<usize> = (done_before + 1..=done_before + acks.len()).collect();
        assert_eq!(acks, expected, "{id}: acknowledged trials of this run");
        acked.extend(&acks);
        // Every acknowledged trial of this participant is on disk with all its word pairs, once.
        let on_disk = on_disk(&csv);
        for &trial in &acked {
            let n = on_disk.iter().filter(|r| r[1] == trial.to_string()).count();
            assert_eq!(
                n, N_WORDS,
                "{id}: acknowledged trial {trial} has {n} rows on disk"
            );
        }
        let complete = on_disk.len() == N_TRIALS * N_WORDS;
        if killed && !acks.is_empty() && !complete {
            mid_session += 1;
        }
        if complete {
            participant += 1;
            used.push(participant);
            acked.clear();
        }
    }
    assert!(
        mid_session >= n_rounds / 2,
        "only {mid_session} of {n_rounds} kills landed mid-session (start-up {startup:?}, \
         {per_trial:?} per trial)"
    );
    for p in used {
        let id = format!("P{p:03}");
        let out = lacelab(
            tmp.path(),
            &["session", "--participant", &id, "--answers", "a.txt"],
        );
        assert!(out.status.success(), "{}", stderr(&out));
        assert_complete(&tmp.path().join(format!("data/{id}.csv")));
    }
}

#[test]
fn without_answers_and_without_a_display_the_error_says_what_to_do() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .current_dir(tmp.path())
        .args(["session", "--participant", "P005"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run lacelab");
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("no display") && err.contains("--answers"),
        "{err}"
    );
    assert!(!tmp.path().join("data").exists(), "nothing written");
}

#[test]
fn a_bad_answers_line_is_named_before_anything_is_written() {
    let tmp = tempfile::tempdir().expect("tmp");
    std::fs::write(
        tmp.path().join("a.txt"),
        "0 0 0 0 0 0 0 0 0 0\n1 1 1 1 1 1 1 1 1\n",
    )
    .expect("write");
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P006", "--answers", "a.txt"],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("a.txt:2: 9 ratings"),
        "{}",
        stderr(&out)
    );
    std::fs::write(tmp.path().join("a.txt"), "0 0 0 0 0 3 0 0 0 0\n").expect("write");
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P006", "--answers", "a.txt"],
    );
    assert!(
        stderr(&out).contains("a.txt:1: `3` is not a rating"),
        "{}",
        stderr(&out)
    );
    assert!(!tmp.path().join("data/P006.csv").exists());
}

fn copy_bundled(to: &Path, edit: impl Fn(&str) -> String) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lace-curtain");
    for sub in ["fabrics", "scenes"] {
        std::fs::create_dir_all(to.join(sub)).expect("mkdir");
        for entry in std::fs::read_dir(src.join(sub)).expect("folder") {
            let entry = entry.expect("entry");
            std::fs::copy(entry.path(), to.join(sub).join(entry.file_name())).expect("copy");
        }
    }
    let text = std::fs::read_to_string(src.join("experiment.toml")).expect("toml");
    std::fs::write(to.join("experiment.toml"), edit(&text)).expect("write");
    to.to_owned()
}

#[test]
fn a_log_from_another_experiment_is_refused_and_left_alone() {
    let tmp = tempfile::tempdir().expect("tmp");
    write_answers(&tmp.path().join("a.txt"), 4);
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P007", "--answers", "a.txt"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let before = std::fs::read(tmp.path().join("data/P007.csv")).expect("csv");
    let other = copy_bundled(&tmp.path().join("other"), |s| {
        s.replace("replays = 2", "replays = 1")
    });
    let out = lacelab(
        tmp.path(),
        &[
            "session",
            other.to_str().expect("utf-8"),
            "--participant",
            "P007",
            "--answers",
            "a.txt",
        ],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("belongs to another experiment"),
        "{}",
        stderr(&out)
    );
    assert_eq!(
        std::fs::read(tmp.path().join("data/P007.csv")).expect("csv"),
        before
    );
}

#[test]
fn an_experiment_folder_error_names_file_line_and_field() {
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = copy_bundled(&tmp.path().join("e"), |s| {
        s.replace("points = 5", "points = 6")
    });
    let out = lacelab(
        tmp.path(),
        &[
            "observers",
            "simulate",
            dir.to_str().expect("utf-8"),
            "-n",
            "2",
            "-o",
            "r.csv",
        ],
    );
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("experiment.toml:")
            && err.contains("scale.points")
            && err.contains("midpoint"),
        "{err}"
    );
}

#[test]
fn observers_with_the_same_seed_write_identical_files() {
    let tmp = tempfile::tempdir().expect("tmp");
    for name in ["a", "b"] {
        let out = lacelab(
            tmp.path(),
            &[
                "observers",
                "simulate",
                "-n",
                "4",
                "--seed",
                "42",
                "-o",
                &format!("{name}/responses.csv"),
            ],
        );
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let read = |p: &str| std::fs::read(tmp.path().join(p)).expect(p);
    assert_eq!(read("a/responses.csv"), read("b/responses.csv"));
    assert_eq!(
        read("a/responses.truth.json"),
        read("b/responses.truth.json")
    );
    let out = lacelab(
        tmp.path(),
        &[
            "observers",
            "simulate",
            "-n",
            "4",
            "--seed",
            "43",
            "-o",
            "c.csv",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_ne!(read("a/responses.csv"), read("c.csv"));
    let truth: serde_json::Value =
        serde_json::from_slice(&read("a/responses.truth.json")).expect("json");
    assert_eq!(truth["observers"].as_array().map(Vec::len), Some(4));
    assert_eq!(truth["design_balanced"], true);
    assert_eq!(
        rows(&tmp.path().join("a/responses.csv")).len(),
        4 * N_TRIALS * N_WORDS
    );
}

#[test]
fn simulated_observers_write_what_a_session_writes() {
    let tmp = tempfile::tempdir().expect("tmp");
    write_answers(&tmp.path().join("a.txt"), N_TRIALS);
    let out = lacelab(
        tmp.path(),
        &["session", "--participant", "P001", "--answers", "a.txt"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = lacelab(
        tmp.path(),
        &["observers", "simulate", "-n", "1", "-o", "sim.csv"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let header = |p: &str| {
        std::fs::read_to_string(tmp.path().join(p))
            .expect(p)
            .lines()
            .next()
            .map(str::to_owned)
    };
    assert_eq!(header("sim.csv"), header("data/P001.csv"));
    let design = |p: &str| -> Vec<Vec<String>> {
        rows(&tmp.path().join(p))
            .into_iter()
            .map(|r| r[..5].to_vec())
            .collect()
    };
    assert_eq!(
        design("sim.csv"),
        design("data/P001.csv"),
        "same schedule, same rows"
    );
}

/// Pearson r of `a` and `b`, the least-squares slope of `a` on `b`, and the RMS of a − b.
fn agreement(a: &[f64], b: &[f64]) -> (f64, f64, f64) {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    let rms = (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n).sqrt();
    (cov / (va * vb).sqrt(), cov / vb, rms)
}

/// E[clamp(round(μ + ε), −h, h)], ε ~ N(0, σ²): Σ_{k=1..h} P(μ + ε > k − ½) − P(μ + ε < ½ − k).
fn expected_rating(mu: f64, sd: f64, h: i32) -> f64 {
    let phi = |x: f64| Normal::standard().cdf(x);
    (1..=h)
        .map(|k| {
            let c = f64::from(k) - 0.5;
            phi((mu - c) / sd) - phi((-c - mu) / sd)
        })
        .sum()
}

/// What Ura's α̂_i = (x_i.. − x_.i.)/(2tN) converges to for these observers, from everything
/// the truth file records: observer l rates (first i, second j) as
/// round(s_l·(μ_i + a_il − μ_j − a_jl + δ + δ_l) + ε), clamped to the scale.
fn ura_limit(truth: &serde_json::Value, word_pair: &serde_json::Value, ids: &[&str]) -> Vec<f64> {
    let f = |v: &serde_json::Value| v.as_f64().expect("a number");
    let sd = f(&truth["config"]["noise_sd"]);
    let observers = truth["observers"].as_array().expect("observers");
    let wp = word_pair["id"].as_str().expect("id");
    let t = ids.len() as f64;
    ids.iter()
        .map(|i| {
            let mut sum = 0.0;
            for o in observers {
                let v = |s: &str| f(&word_pair["scale_values"][s]) + f(&o["deviations"][wp][s]);
                let bias = f(&word_pair["order_bias"]) + f(&o["order_bias"][wp]);
                let usage = f(&o["scale_usage"]);
                for j in ids.iter().filter(|j| *j != i) {
                    sum += expected_rating(usage * (v(i) - v(j) + bias), sd, 2)
                        - expected_rating(usage * (v(j) - v(i) + bias), sd, 2);
                }
            }
            sum / (2.0 * t * observers.len() as f64)
        })
        .collect()
}

#[test]
fn lacelab_analyze_recovers_the_simulated_truth() {
    let tmp = tempfile::tempdir().expect("tmp");
    let out = lacelab(
        tmp.path(),
        &[
            "observers",
            "simulate",
            "-n",
            "10",
            "--seed",
            "1",
            "-o",
            "r.csv",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = lacelab(tmp.path(), &["analyze", "r.csv", "--json", "a.json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let read = |p: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join(p)).expect(p)).expect("json")
    };
    let (analysis, truth) = (read("a.json"), read("r.truth.json"));
    assert_eq!(
        analysis["method"], "ura",
        "the design is recognised as Ura's"
    );
    let scales = analysis["scales"].as_array().expect("scales");
    assert_eq!(scales.len(), N_WORDS);
    for scale in scales {
        let wp = scale["word_pair"].as_str().expect("word_pair");
        let word_pair = truth["word_pairs"]
            .as_array()
            .expect("word pairs")
            .iter()
            .find(|w| w["id"] == wp)
            .expect("word pair in truth");
        let ids: Vec<&str> = scale["stimuli"]
            .as_array()
            .expect("stimuli")
            .iter()
            .filter_map(|s| s.as_str())
            .collect();
        let estimated: Vec<f64> = ids
            .iter()
            .map(|i| scale["scale_values"][i].as_f64().expect("value"))
            .collect();
        let latent: Vec<f64> = ids
            .iter()
            .map(|i| word_pair["scale_values"][i].as_f64().expect("value"))
            .collect();
        // The order of the latent impressions is recovered...
        let (r, _, _) = agreement(&estimated, &latent);
        assert!(r > 0.95, "{wp}: r = {r}");
        // ...but r is blind to scale (2·truth correlates perfectly), and the five-point scale
        // really shrinks large differences (slopes 0.77–1.03 on the latent values here). So the
        // estimates must match, in slope and absolute error, what the observer model makes them
        // converge to; the noise left is ≈ 0.04 per value for 10 observers.
        let limit = ura_limit(&truth, word_pair, &ids);
        let (_, slope, rms) = agreement(&estimated, &limit);
        assert!(
            (slope - 1.0).abs() < 0.1,
            "{wp}: slope {slope} on the limit {limit:?}"
        );
        assert!(rms < 0.08, "{wp}: rms error {rms} from the limit {limit:?}");
    }
}

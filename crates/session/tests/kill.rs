//! SIGKILL the writer at random moments: every acknowledged judgement must be on disk exactly
//! once, and resuming must continue the schedule exactly.
//!
//! The test binary runs itself as the child: with `LACELAB_KILL_CHILD_DIR` set, the test
//! `kill_child_writer` is the writer (it prints `ack <trial>` after each fsynced trial); in a
//! normal test run it returns at once and only the parent test does something.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use lacelab_session::{Experiment, ParticipantId, ParticipantInfo, ResponseLog, Schedule, bundled};
use rand::{Rng, SeedableRng};

const CHILD_DIR: &str = "LACELAB_KILL_CHILD_DIR";
const CHILD_PARTICIPANT: &str = "LACELAB_KILL_CHILD_PARTICIPANT";

fn ratings(trial: usize, n_words: usize) -> Vec<i32> {
    (0..n_words)
        .map(|w| ((trial * 7 + w * 3) % 5) as i32 - 2)
        .collect()
}

/// The child half: answer every remaining trial, acknowledging each after `append` returns.
#[test]
fn kill_child_writer() {
    let (Ok(dir), Ok(id)) = (std::env::var(CHILD_DIR), std::env::var(CHILD_PARTICIPANT)) else {
        return; // not a child: nothing to do
    };
    let e = bundled::lace_curtain();
    let id = ParticipantId::new(&id).expect("participant id");
    let schedule = Schedule::new(&e, &id).expect("schedule");
    let (mut log, _) =
        ResponseLog::open(Path::new(&dir), &e, &schedule, &ParticipantInfo::default())
            .expect("child opens the log");
    let mut out = std::io::stdout().lock();
    while let Some(i) = log.next_trial() {
        log.append(&ratings(i, e.word_pairs().len()), None)
            .expect("append");
        writeln!(out, "ack {i}")
            .and_then(|()| out.flush())
            .expect("ack");
    }
    log.finish().expect("finish");
}

/// When to kill a child: after it has acknowledged `after_acks` trials, `then` later.
#[derive(Clone, Copy)]
struct KillPlan {
    after_acks: usize,
    then: Duration,
}

/// Run the child on `id`; kill it as planned (or let it finish). Returns its acks.
fn run_child(dir: &Path, id: &ParticipantId, kill: Option<KillPlan>) -> Vec<usize> {
    let exe = std::env::current_exe().expect("test binary");
    let mut child = Command::new(exe)
        .args([
            "--exact",
            "kill_child_writer",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_DIR, dir)
        .env(CHILD_PARTICIPANT, id.as_str())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    let mut lines = BufReader::new(child.stdout.take().expect("piped stdout")).lines();
    let mut acks = Vec::new();
    let mut read_ack = |acks: &mut Vec<usize>| -> bool {
        for line in lines.by_ref().map_while(Result::ok) {
            if let Some(n) = line.strip_prefix("ack ").and_then(|n| n.parse().ok()) {
                acks.push(n);
                return true;
            }
        }
        false // end of output
    };
    if let Some(plan) = kill {
        while acks.len() < plan.after_acks && read_ack(&mut acks) {}
        std::thread::sleep(plan.then);
        child.kill().expect("SIGKILL"); // Child::kill sends SIGKILL on Unix
    }
    // Acks written before the child died (or all of them) are still in the pipe.
    while read_ack(&mut acks) {}
    let status = child.wait().expect("reap the child");
    if kill.is_none() {
        assert!(status.success(), "child failed");
    }
    acks
}

/// Trials (1-based) of the complete rows on disk, in file order; a torn last line is ignored.
fn trials_on_disk(csv: &Path) -> Vec<usize> {
    let Ok(text) = std::fs::read_to_string(csv) else {
        return Vec::new();
    };
    let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    complete
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .nth(1)
                .and_then(|t| t.parse().ok())
                .expect("trial number")
        })
        .collect()
}

fn check_complete_log(dir: &Path, e: &Experiment, id: &ParticipantId) {
    let schedule = Schedule::new(e, id).expect("schedule");
    let w = e.word_pairs().len();
    let text = std::fs::read_to_string(dir.join(format!("{id}.csv"))).expect("csv");
    let rows: Vec<Vec<String>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    assert_eq!(
        rows.len(),
        schedule.len() * w,
        "{id}: every judgement exactly once"
    );
    for (k, row) in rows.iter().enumerate() {
        let (i, word) = (k / w, k % w);
        let t = schedule.trials()[i];
        assert_eq!(row[1], (i + 1).to_string(), "{id} row {k}: trial order");
        assert_eq!(row[2], e.stimuli()[t.first].id, "{id} row {k}: first");
        assert_eq!(row[3], e.stimuli()[t.second].id, "{id} row {k}: second");
        assert_eq!(row[4], e.word_pairs()[word].id, "{id} row {k}: word pair");
        assert_eq!(
            row[5],
            ratings(i, w)[word].to_string(),
            "{id} row {k}: rating"
        );
    }
}

#[test]
fn kill_mid_trial_loses_nothing() {
    if std::env::var(CHILD_DIR).is_ok() {
        return; // we are the child
    }
    let tmp = tempfile::tempdir().expect("tmp");
    let dir = tmp.path();
    let e = bundled::lace_curtain();
    let w = e.word_pairs().len();
    let n_trials = Schedule::new(&e, &ParticipantId::numbered(1))
        .expect("schedule")
        .len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20_260_613);
    let mut participant = 1;
    let mut used = Vec::new();
    let mut acked: BTreeSet<(u64, usize)> = BTreeSet::new();
    let mut kills_with_writes = 0;
    let n_kills = 60;
    for _ in 0..n_kills {
        let id = ParticipantId::numbered(participant);
        if used.last() != Some(&id) {
            used.push(id.clone());
        }
        // A third of the kills land while the child starts and opens (and repairs) the log;
        // the rest at a random moment after a random number of acknowledged trials.
        let plan = if rng.random_bool(1.0 / 3.0) {
            KillPlan {
                after_acks: 0,
                then: Duration::from_micros(rng.random_range(0..30_000)),
            }
        } else {
            KillPlan {
                after_acks: rng.random_range(1..12),
                then: Duration::from_micros(rng.random_range(0..4_000)),
            }
        };
        let acks = run_child(dir, &id, Some(plan));
        if !acks.is_empty() {
            kills_with_writes += 1;
        }
        acked.extend(acks.iter().map(|&i| (participant, i)));
        // Every acknowledged trial of this participant is on disk, with all its rows, once.
        let on_disk = trials_on_disk(&dir.join(format!("{id}.csv")));
        for &(_, i) in acked.iter().filter(|(p, _)| *p == participant) {
            let n = on_disk.iter().filter(|&&t| t == i + 1).count();
            assert_eq!(
                n,
                w,
                "{id}: acknowledged trial {} has {n} rows on disk",
                i + 1
            );
        }
        // Complete on disk (the last ack may have died with the child): next participant.
        if on_disk.len() == n_trials * w {
            participant += 1;
        }
    }
    // Resume every participant to the end without killing, then check each log in full.
    for id in &used {
        run_child(dir, id, None);
        check_complete_log(dir, &e, id);
    }
    assert!(
        kills_with_writes >= n_kills / 2,
        "only {kills_with_writes} kills landed mid-session"
    );
}

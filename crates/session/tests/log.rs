//! The response log: resume, locking, repair of torn writes, refusal of foreign logs.

use std::path::{Path, PathBuf};

use lacelab_session::{
    Experiment, LogError, ParticipantId, ParticipantInfo, RESPONSES_HEADER, ResponseLog, Schedule,
    bundled,
};

fn experiment() -> Experiment {
    bundled::lace_curtain()
}

fn p(n: u64) -> ParticipantId {
    ParticipantId::numbered(n)
}

fn ratings(trial: usize, n_words: usize) -> Vec<i32> {
    (0..n_words)
        .map(|w| ((trial * 7 + w * 3) % 5) as i32 - 2)
        .collect()
}

fn open(
    dir: &Path,
    e: &Experiment,
    id: &ParticipantId,
) -> Result<(ResponseLog, lacelab_session::OpenReport), LogError> {
    let schedule = Schedule::new(e, id).expect("schedule");
    ResponseLog::open(dir, e, &schedule, &ParticipantInfo::default())
}

fn answer(log: &mut ResponseLog, n: usize, n_words: usize) {
    for _ in 0..n {
        let i = log.next_trial().expect("trials left");
        assert_eq!(
            log.append(&ratings(i, n_words), Some(1234))
                .expect("append"),
            i
        );
    }
}

fn data_lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .expect("csv")
        .lines()
        .skip(1)
        .map(str::to_owned)
        .collect()
}

/// (trial, first, second, word_pair, rating) of each data line.
fn parsed(path: &Path) -> Vec<(usize, String, String, String, i32)> {
    data_lines(path)
        .iter()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[1].parse().expect("trial"),
                f[2].into(),
                f[3].into(),
                f[4].into(),
                f[5].parse().expect("rating"),
            )
        })
        .collect()
}

/// The rows a complete, correct log of `id` must hold.
fn expected_rows(e: &Experiment, id: &ParticipantId) -> Vec<(usize, String, String, String, i32)> {
    let s = Schedule::new(e, id).expect("schedule");
    let w = e.word_pairs().len();
    let mut rows = Vec::new();
    for (i, t) in s.trials().iter().enumerate() {
        for (k, wp) in e.word_pairs().iter().enumerate() {
            rows.push((
                i + 1,
                e.stimuli()[t.first].id.clone(),
                e.stimuli()[t.second].id.clone(),
                wp.id.clone(),
                ratings(i, w)[k],
            ));
        }
    }
    rows
}

#[test]
fn a_full_session_writes_every_judgement_once() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let w = e.word_pairs().len();
    let (mut log, report) = open(tmp.path(), &e, &p(1)).expect("open");
    assert_eq!(
        (report.resumed_at, report.session, report.existed),
        (0, 1, false)
    );
    answer(&mut log, report.n_trials, w);
    assert!(log.is_complete());
    assert!(matches!(
        log.append(&ratings(0, w), None),
        Err(LogError::Complete { .. })
    ));
    let csv = log.paths().csv.clone();
    let meta = log.paths().metadata.clone();
    log.finish().expect("finish");
    let text = std::fs::read_to_string(&csv).expect("csv");
    assert_eq!(text.lines().next(), Some(RESPONSES_HEADER));
    assert_eq!(parsed(&csv), expected_rows(&e, &p(1)));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(meta).expect("json")).expect("json");
    assert_eq!(meta["experiment_hash"], e.hash());
    assert!(meta["completed_at"].is_string());
    assert!(meta["sessions"][0]["ended_at"].is_string());
}

#[test]
fn reopening_resumes_at_the_first_unanswered_trial() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let w = e.word_pairs().len();
    let (mut log, _) = open(tmp.path(), &e, &p(2)).expect("open");
    answer(&mut log, 9, w);
    drop(log); // no finish: as if the window were closed
    let (mut log, report) = open(tmp.path(), &e, &p(2)).expect("reopen");
    assert_eq!(
        (report.resumed_at, report.session, report.existed),
        (9, 2, true)
    );
    assert_eq!(report.repair, None);
    answer(&mut log, report.n_trials - 9, w);
    let csv = log.paths().csv.clone();
    log.finish().expect("finish");
    assert_eq!(parsed(&csv), expected_rows(&e, &p(2)));
    // The session column says which sitting each judgement came from.
    let sessions: Vec<String> = data_lines(&csv)
        .iter()
        .map(|l| l.split(',').nth(6).expect("session").to_owned())
        .collect();
    assert!(
        sessions[..9 * w].iter().all(|s| s == "1") && sessions[9 * w..].iter().all(|s| s == "2")
    );
}

#[test]
fn a_second_writer_on_one_participant_is_refused() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let (_log, _) = open(tmp.path(), &e, &p(3)).expect("first writer");
    match open(tmp.path(), &e, &p(3)) {
        Err(LogError::Locked { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
        other => panic!("expected Locked, got {other:?}"),
    }
    // Another participant is not affected.
    assert!(open(tmp.path(), &e, &p(4)).is_ok());
}

#[test]
fn a_stale_lock_of_a_dead_process_is_taken_over() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let mut child = std::process::Command::new("true")
        .spawn()
        .expect("spawn true");
    let dead_pid = child.id();
    child.wait().expect("wait");
    std::fs::write(tmp.path().join("P005.lock"), format!("{dead_pid}\n")).expect("stale lock");
    let (_log, report) = open(tmp.path(), &e, &p(5)).expect("takes over");
    assert_eq!(report.took_over_lock_from, Some(dead_pid));
    let lock = std::fs::read_to_string(tmp.path().join("P005.lock")).expect("lock");
    assert_eq!(lock.trim(), std::process::id().to_string());
}

fn log_with_trials(dir: &Path, e: &Experiment, id: &ParticipantId, n: usize) -> PathBuf {
    let (mut log, _) = open(dir, e, id).expect("open");
    answer(&mut log, n, e.word_pairs().len());
    let csv = log.paths().csv.clone();
    drop(log);
    csv
}

fn append_bytes(path: &Path, bytes: &[u8]) {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .expect("open for append");
    f.write_all(bytes).expect("append");
}

#[test]
fn a_torn_last_line_is_repaired_and_kept_aside() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let w = e.word_pairs().len();
    let csv = log_with_trials(tmp.path(), &e, &p(6), 3);
    let good = std::fs::read(&csv).expect("csv");
    let torn = b"P006,4,S1,S";
    append_bytes(&csv, torn);
    let (mut log, report) = open(tmp.path(), &e, &p(6)).expect("repairs");
    assert_eq!(report.resumed_at, 3);
    let repair = report.repair.expect("a repair");
    assert_eq!(
        (repair.bytes_removed, repair.rows_removed, repair.torn_line),
        (torn.len(), 0, true)
    );
    assert_eq!(
        std::fs::read(&csv).expect("csv"),
        good,
        "cut back to the last whole trial"
    );
    let kept = std::fs::read_to_string(&repair.saved_to).expect("torn file");
    assert!(kept.contains("P006,4,S1,S"), "{kept}");
    answer(&mut log, report.n_trials - 3, w);
    drop(log);
    assert_eq!(parsed(&csv), expected_rows(&e, &p(6)));
}

#[test]
fn rows_of_an_unfinished_trial_are_removed_and_the_trial_asked_again() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let w = e.word_pairs().len();
    let csv = log_with_trials(tmp.path(), &e, &p(7), 5);
    let good = std::fs::read(&csv).expect("csv");
    // The first two rows of trial 6 as a session would write them, plus half a third row.
    let full = expected_rows(&e, &p(7));
    let extra: String = full[5 * w..5 * w + 2]
        .iter()
        .map(|(t, a, b, wp, r)| {
            format!("P007,{t},{a},{b},{wp},{r},1,1234,2026-01-01T00:00:00.000Z\n")
        })
        .collect();
    append_bytes(&csv, format!("{extra}P007,6,").as_bytes());
    let (mut log, report) = open(tmp.path(), &e, &p(7)).expect("repairs");
    let repair = report.repair.expect("a repair");
    assert_eq!(
        (repair.rows_removed, repair.torn_line, repair.trial),
        (2, true, Some(6))
    );
    assert_eq!(report.resumed_at, 5);
    assert_eq!(std::fs::read(&csv).expect("csv"), good);
    answer(&mut log, report.n_trials - 5, w);
    drop(log);
    assert_eq!(
        parsed(&csv),
        expected_rows(&e, &p(7)),
        "trial 6 once, not twice"
    );
}

#[test]
fn a_torn_header_is_rewritten() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let (log, _) = open(tmp.path(), &e, &p(8)).expect("open");
    let csv = log.paths().csv.clone();
    drop(log);
    std::fs::write(&csv, &RESPONSES_HEADER.as_bytes()[..20]).expect("torn header");
    let (_log, report) = open(tmp.path(), &e, &p(8)).expect("repairs");
    assert_eq!(report.repair.map(|r| r.bytes_removed), Some(20));
    assert_eq!(
        std::fs::read_to_string(&csv).expect("csv"),
        format!("{RESPONSES_HEADER}\n")
    );
}

fn copy_experiment(to: &Path, edit: impl Fn(&str) -> String) -> Experiment {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
    for sub in ["fabrics", "scenes"] {
        std::fs::create_dir_all(to.join(sub)).expect("mkdir");
        for entry in std::fs::read_dir(src.join(sub)).expect("folder") {
            let entry = entry.expect("entry");
            std::fs::copy(entry.path(), to.join(sub).join(entry.file_name())).expect("copy");
        }
    }
    let text = std::fs::read_to_string(src.join("experiment.toml")).expect("toml");
    std::fs::write(to.join("experiment.toml"), edit(&text)).expect("write");
    Experiment::load_dir(to).expect("edited experiment loads")
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x != "lock"))
        .map(|p| {
            let bytes = std::fs::read(&p).expect("read");
            (p, bytes)
        })
        .collect();
    files.sort();
    files
}

#[test]
fn a_log_of_another_experiment_is_refused_and_left_alone() {
    let tmp = tempfile::tempdir().expect("tmp");
    let data = tmp.path().join("data");
    let e = experiment();
    log_with_trials(&data, &e, &p(9), 4);
    let before = snapshot(&data);
    let other = copy_experiment(&tmp.path().join("other"), |s| {
        s.replace("loop_s = 6.0", "loop_s = 5.0")
    });
    match open(&data, &other, &p(9)) {
        Err(err @ LogError::ExperimentMismatch { .. }) => {
            let msg = err.to_string();
            assert!(
                msg.contains(e.hash()) && msg.contains(other.hash()),
                "{msg}"
            );
        }
        other => panic!("expected ExperimentMismatch, got {other:?}"),
    }
    assert_eq!(snapshot(&data), before, "nothing changed");
}

#[test]
fn a_line_that_does_not_fit_the_schedule_is_refused_with_its_line() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let csv = log_with_trials(tmp.path(), &e, &p(10), 2);
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut fields: Vec<String> = lines[4].split(',').map(str::to_owned).collect();
    fields[5] = "7".into();
    lines[4] = fields.join(",");
    let edited = format!("{}\n", lines.join("\n"));
    std::fs::write(&csv, &edited).expect("write");
    match open(tmp.path(), &e, &p(10)) {
        Err(LogError::Diverged { line, field, .. }) => {
            assert_eq!((line, field.as_str()), (5, "rating"))
        }
        other => panic!("expected Diverged, got {other:?}"),
    }
    assert_eq!(std::fs::read_to_string(&csv).expect("csv"), edited);
}

#[test]
fn responses_without_metadata_are_refused() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    log_with_trials(tmp.path(), &e, &p(11), 1);
    std::fs::remove_file(tmp.path().join("P011.json")).expect("rm");
    assert!(matches!(
        open(tmp.path(), &e, &p(11)),
        Err(LogError::MissingMetadata { .. })
    ));
}

#[test]
fn ratings_off_the_scale_or_miscounted_are_refused_before_writing() {
    let tmp = tempfile::tempdir().expect("tmp");
    let e = experiment();
    let (mut log, _) = open(tmp.path(), &e, &p(12)).expect("open");
    assert!(matches!(
        log.append(&[0; 3], None),
        Err(LogError::BadRatings { trial: 1, .. })
    ));
    let mut r = vec![0; e.word_pairs().len()];
    r[4] = 3;
    assert!(matches!(
        log.append(&r, None),
        Err(LogError::BadRatings { trial: 1, .. })
    ));
    assert_eq!(log.next_trial(), Some(0));
    let csv = log.paths().csv.clone();
    drop(log);
    assert!(data_lines(&csv).is_empty());
}

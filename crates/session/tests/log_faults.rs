//! The response log under disk faults (injected by `FaultyFs`): for each fault, a clear error,
//! no acknowledged judgement lost or duplicated, a log that still opens (every line is checked
//! against the schedule on open), and a resume that continues exactly.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use lacelab_session::{
    Experiment, FaultyFs, LogError, OpenReport, ParticipantId, ParticipantInfo, ReadOnly,
    ResponseLog, Schedule, WriteFault, bundled,
};

fn experiment() -> Experiment {
    bundled::lace_curtain()
}

fn ratings(trial: usize, n_words: usize) -> Vec<i32> {
    (0..n_words)
        .map(|w| ((trial * 7 + w * 3) % 5) as i32 - 2)
        .collect()
}

fn open(
    fs: &FaultyFs,
    dir: &Path,
    e: &Experiment,
    id: &ParticipantId,
) -> Result<(ResponseLog, OpenReport), LogError> {
    let schedule = Schedule::new(e, id).expect("schedule");
    ResponseLog::open_with(
        Arc::new(fs.clone()),
        dir,
        e,
        &schedule,
        &ParticipantInfo::default(),
    )
}

fn answer(log: &mut ResponseLog, n: usize, n_words: usize) {
    for _ in 0..n {
        let i = log.next_trial().expect("trials left");
        assert_eq!(log.append(&ratings(i, n_words), None).expect("append"), i);
    }
}

/// (trial, first, second, word_pair, rating) of every data line.
fn rows_on_disk(csv: &Path) -> Vec<(usize, String, String, String, i32)> {
    std::fs::read_to_string(csv)
        .expect("csv")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 9, "line `{l}`");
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

/// The rows of the first `n` trials of `id`'s schedule, answered with `ratings`.
fn expected_rows(
    e: &Experiment,
    id: &ParticipantId,
    n: usize,
) -> Vec<(usize, String, String, String, i32)> {
    let s = Schedule::new(e, id).expect("schedule");
    let w = e.word_pairs().len();
    let mut rows = Vec::new();
    for (i, t) in s.trials().iter().enumerate().take(n) {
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

/// Reopen on a healthy disk, answer the rest, and check the whole log: every trial once, in
/// schedule order.
fn resume_and_complete(fs: &FaultyFs, dir: &Path, e: &Experiment, id: &ParticipantId, at: usize) {
    let (mut log, report) = open(fs, dir, e, id).expect("reopen after the fault");
    assert_eq!(report.resumed_at, at, "resume point");
    let n = report.n_trials;
    answer(&mut log, n - at, e.word_pairs().len());
    let csv = log.paths().csv.clone();
    log.finish().expect("finish");
    assert_eq!(rows_on_disk(&csv), expected_rows(e, id, n));
    let (log, report) = open(fs, dir, e, id).expect("open the complete log");
    assert!(log.is_complete() && report.resumed_at == n);
}

/// A fault on the write of trial 4: the error says the trial was not recorded and why, the disk
/// holds exactly trials 1–3, and answering trial 4 again (same log) continues exactly.
fn write_fault_is_rolled_back(fault: WriteFault, cause: &str) {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(1));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 3, w);
    fs.fail_next(".csv", fault);
    let err = log.append(&ratings(3, w), None).expect_err("the fault");
    assert!(fs.injected() >= 1, "{fault:?} was not hit");
    match &err {
        LogError::NotRecorded {
            trial: 4,
            rolled_back: true,
            ..
        } => {}
        other => panic!("{fault:?}: expected NotRecorded for trial 4, got {other:?}"),
    }
    let message = err.to_string();
    assert!(
        message.contains("P001.csv") && message.contains(cause) && message.contains("again"),
        "{message}"
    );
    let csv = log.paths().csv.clone();
    assert_eq!(rows_on_disk(&csv), expected_rows(&e, &id, 3));
    fs.free_space();
    assert_eq!(log.next_trial(), Some(3));
    assert_eq!(log.append(&ratings(3, w), None).expect("retry"), 3);
    answer(&mut log, 2, w);
    log.finish().expect("finish");
    resume_and_complete(&fs, tmp.path(), &e, &id, 6);
}

#[test]
fn a_full_disk_on_a_trial_write_keeps_nothing_of_the_trial_and_the_retry_continues() {
    write_fault_is_rolled_back(WriteFault::NoSpace, "No space left on device");
}

#[test]
fn an_io_error_on_a_trial_write_keeps_nothing_of_the_trial_and_the_retry_continues() {
    write_fault_is_rolled_back(WriteFault::Eio, "Input/output error");
}

#[test]
fn a_short_write_then_full_disk_is_taken_back() {
    write_fault_is_rolled_back(WriteFault::ShortThenNoSpace(17), "No space left on device");
}

#[test]
fn a_failed_fsync_is_not_an_acknowledgement() {
    write_fault_is_rolled_back(WriteFault::SyncFails, "Input/output error");
}

#[test]
fn a_short_write_that_goes_on_is_completed_transparently() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(2));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 2, w);
    fs.fail_next(".csv", WriteFault::Short(5));
    answer(&mut log, 1, w);
    assert_eq!(fs.injected(), 1);
    let csv = log.paths().csv.clone();
    assert_eq!(rows_on_disk(&csv), expected_rows(&e, &id, 3));
    drop(log);
    resume_and_complete(&fs, tmp.path(), &e, &id, 3);
}

#[test]
fn a_remount_read_only_mid_session_stops_writing_and_the_reopen_resumes() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(3));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 3, w);
    fs.set_read_only(Some(ReadOnly::Remount));
    let err = log.append(&ratings(3, w), None).expect_err("read-only");
    let message = err.to_string();
    assert!(
        matches!(err, LogError::NotRecorded { trial: 4, .. })
            && message.contains("Read-only file system"),
        "{message}"
    );
    // Whether or not the rollback could run, nothing more is written until the disk is back.
    let again = log
        .append(&ratings(3, w), None)
        .expect_err("still read-only");
    assert!(matches!(
        again,
        LogError::NotRecorded { trial: 4, .. } | LogError::NeedsReopen { trial: 4, .. }
    ));
    let finish = log.finish().expect_err("metadata cannot be replaced");
    assert!(
        finish.to_string().contains("Read-only file system"),
        "{finish}"
    );
    // While read-only, opening fails with the file named and changes nothing.
    let refused = open(&fs, tmp.path(), &e, &id).expect_err("read-only open");
    assert!(refused.to_string().contains("P003.lock"), "{refused}");
    fs.set_read_only(None);
    let csv = tmp.path().join("P003.csv");
    assert_eq!(rows_on_disk(&csv), expected_rows(&e, &id, 3));
    resume_and_complete(&fs, tmp.path(), &e, &id, 3);
}

#[test]
fn a_write_that_cannot_be_taken_back_blocks_the_log_until_reopened() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(4));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 3, w);
    // 30 bytes of trial 4 land, then the file system goes read-only: the rollback fails too.
    fs.fail_next(".csv", WriteFault::ShortThenReadOnly(30));
    let err = log.append(&ratings(3, w), None).expect_err("fault");
    let message = err.to_string();
    assert!(
        matches!(
            err,
            LogError::NotRecorded {
                trial: 4,
                rolled_back: false,
                ..
            }
        ) && message.contains("reopen"),
        "{message}"
    );
    fs.set_read_only(None);
    // Even with the disk back, this log writes nothing more: the file may end in half a trial.
    let blocked = log.append(&ratings(3, w), None).expect_err("blocked");
    assert!(
        matches!(blocked, LogError::NeedsReopen { trial: 4, .. })
            && blocked.to_string().contains("reopen"),
        "{blocked}"
    );
    drop(log);
    // The reopen cuts the 30 unacknowledged bytes (kept in the .torn file) and asks trial 4
    // again.
    let (log, report) = open(&fs, tmp.path(), &e, &id).expect("reopen repairs");
    let repair = report.repair.expect("a repair");
    assert_eq!((repair.bytes_removed, repair.trial), (30, Some(4)));
    assert!(tmp.path().join("P004.torn").exists());
    drop(log);
    resume_and_complete(&fs, tmp.path(), &e, &id, 3);
}

#[test]
fn a_folder_losing_write_permission_keeps_recording_and_says_the_metadata_failed() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(5));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 2, w);
    fs.set_read_only(Some(ReadOnly::Permissions));
    // The open CSV is still writable: judgements keep being recorded.
    answer(&mut log, 2, w);
    let err = log.finish().expect_err("metadata needs a new file");
    let message = err.to_string();
    assert!(
        message.contains("P005.json.tmp") && message.contains("Permission denied"),
        "{message}"
    );
    fs.set_read_only(None);
    resume_and_complete(&fs, tmp.path(), &e, &id, 4);
}

#[test]
fn a_failed_metadata_write_at_open_leaves_the_old_metadata() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(6));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 2, w);
    log.finish().expect("finish");
    let meta = tmp.path().join("P006.json");
    let before = std::fs::read(&meta).expect("metadata");
    for fault in [WriteFault::NoSpace, WriteFault::SyncFails, WriteFault::Eio] {
        fs.fail_next(".json.tmp", fault);
        let err = open(&fs, tmp.path(), &e, &id).expect_err("metadata write fails");
        assert!(
            matches!(&err, LogError::Io { path, .. } if path.ends_with("P006.json.tmp")),
            "{err}"
        );
        assert_eq!(std::fs::read(&meta).expect("metadata"), before);
        assert!(!tmp.path().join("P006.json.tmp").exists());
        // The refused open left no pid behind: the next open is not a takeover.
        let lock = std::fs::read_to_string(tmp.path().join("P006.lock")).expect("lock");
        assert!(lock.is_empty(), "{lock:?}");
    }
    resume_and_complete(&fs, tmp.path(), &e, &id, 2);
}

#[test]
fn a_lock_file_deleted_by_hand_still_refuses_a_second_writer_and_stops_the_first() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(7));
    let w = e.word_pairs().len();
    let (mut first, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut first, 2, w);
    std::fs::remove_file(tmp.path().join("P007.lock")).expect("delete the lock by hand");
    // A second writer (another process, or a second open: flock is per open file) gets the
    // new lock file but not the CSV.
    let err = open(&fs, tmp.path(), &e, &id).expect_err("second writer");
    assert!(
        matches!(&err, LogError::Locked { path, .. } if path.ends_with("P007.csv")),
        "{err}"
    );
    // The first writer notices its lock is gone and writes nothing more.
    let err = first.append(&ratings(2, w), None).expect_err("lock lost");
    let message = err.to_string();
    assert!(
        matches!(err, LogError::LockLost { .. }) && message.contains("deleted or replaced"),
        "{message}"
    );
    let csv = first.paths().csv.clone();
    drop(first);
    assert_eq!(rows_on_disk(&csv), expected_rows(&e, &id, 2));
    resume_and_complete(&fs, tmp.path(), &e, &id, 2);
}

#[test]
fn two_writers_for_one_participant_cannot_both_write() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(8));
    let w = e.word_pairs().len();
    let (mut first, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut first, 1, w);
    for _ in 0..3 {
        let err = open(&fs, tmp.path(), &e, &id).expect_err("second writer");
        assert!(matches!(err, LogError::Locked { .. }), "{err}");
        assert!(err.to_string().contains("another process"), "{err}");
    }
    answer(&mut first, 1, w);
    first.finish().expect("finish");
    resume_and_complete(&fs, tmp.path(), &e, &id, 2);
}

#[test]
fn the_clock_jumping_back_changes_no_count_and_resume_is_by_trial() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (fs, e, id) = (FaultyFs::new(), experiment(), ParticipantId::numbered(9));
    let w = e.word_pairs().len();
    let (mut log, _) = open(&fs, tmp.path(), &e, &id).expect("open");
    answer(&mut log, 2, w);
    fs.set_clock_back(Duration::from_secs(3 * 86_400));
    answer(&mut log, 2, w);
    log.finish().expect("finish");
    let csv = tmp.path().join("P009.csv");
    let stamps: Vec<String> = std::fs::read_to_string(&csv)
        .expect("csv")
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().expect("timestamp").to_owned())
        .collect();
    // The timestamps record the clock as it was (the later trials are stamped earlier).
    assert!(stamps[2 * w] < stamps[2 * w - 1], "{stamps:?}");
    // A clock before 1970 is stamped as 1970, not a panic.
    fs.set_clock_back(Duration::from_secs(100 * 365 * 86_400));
    let (mut log, report) = open(&fs, tmp.path(), &e, &id).expect("reopen");
    assert_eq!(report.resumed_at, 4);
    answer(&mut log, 1, w);
    drop(log);
    let last = std::fs::read_to_string(&csv).expect("csv");
    assert!(
        last.trim_end().ends_with("1970-01-01T00:00:00.000Z"),
        "{last}"
    );
    fs.set_clock_back(Duration::ZERO);
    resume_and_complete(&fs, tmp.path(), &e, &id, 5);
}

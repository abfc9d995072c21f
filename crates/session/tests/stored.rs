//! The files written from stored judgements are byte for byte those the response log writes
//! for the same judgements, and the log reopens them.

use lacelab_session::stored::{
    RatingError, StoredTrial, metadata_text, new_metadata, ordered_ratings, write_log_files,
};
use lacelab_session::{ParticipantId, ParticipantInfo, ResponseLog, Schedule, bundled};

#[test]
fn files_from_stored_trials_are_the_logs_bytes() {
    let experiment = bundled::lace_curtain();
    let id = ParticipantId::numbered(4);
    let schedule = Schedule::new(&experiment, &id).expect("schedule");
    let info = ParticipantInfo {
        age_band: Some("30-39".into()),
        gender: None,
    };
    let n_words = experiment.word_pairs().len();
    let log_dir = tempfile::tempdir().expect("tempdir");
    // Two sittings: 3 trials, then all the rest, as the window writes them.
    for (sitting, n) in [(1u32, 3usize), (2, schedule.len() - 3)] {
        let (mut log, _) =
            ResponseLog::open(log_dir.path(), &experiment, &schedule, &info).expect("open");
        assert_eq!(log.session(), sitting);
        for _ in 0..n {
            let k = log.next_trial().expect("left");
            let ratings: Vec<i32> = (0..n_words).map(|w| ((k * 5 + w) % 5) as i32 - 2).collect();
            log.append(&ratings, Some(700 + k as u32)).expect("append");
        }
        log.finish().expect("finish");
    }
    let csv = std::fs::read_to_string(log_dir.path().join("P004.csv")).expect("csv");
    let json = std::fs::read_to_string(log_dir.path().join("P004.json")).expect("json");
    let written: lacelab_session::SessionMetadata = serde_json::from_str(&json).expect("parse");

    // The same judgements as a store keeps them: ratings by word-pair id, sitting, time.
    let mut trials = Vec::new();
    for (k, chunk) in csv
        .lines()
        .skip(1)
        .collect::<Vec<_>>()
        .chunks(n_words)
        .enumerate()
    {
        let fields: Vec<Vec<&str>> = chunk.iter().map(|l| l.split(',').collect()).collect();
        let by_id = fields
            .iter()
            .map(|f| (f[4], f[5].parse::<i64>().expect("rating")));
        trials.push(StoredTrial {
            index: k,
            ratings: ordered_ratings(&experiment, by_id).expect("valid"),
            session: fields[0][6].parse().expect("session"),
            response_ms: Some(fields[0][7].parse().expect("ms")),
            timestamp: fields[0][8].to_owned(),
        });
    }
    let mut metadata = new_metadata(&experiment, &schedule, Some("30-39".into()), None);
    metadata.sessions = written.sessions.clone();
    metadata.completed_at = written.completed_at.clone();
    assert_eq!(metadata_text(&metadata), json, "metadata bytes");

    let out = tempfile::tempdir().expect("tempdir");
    let paths =
        write_log_files(out.path(), &experiment, &schedule, &trials, &metadata).expect("write");
    assert_eq!(
        std::fs::read_to_string(&paths.csv).expect("csv"),
        csv,
        "CSV bytes"
    );
    assert_eq!(
        std::fs::read_to_string(&paths.metadata).expect("json"),
        json
    );

    // The log accepts them as its own: complete, nothing to repair.
    let (log, report) =
        ResponseLog::open(out.path(), &experiment, &schedule, &info).expect("reopen");
    assert!(log.is_complete() && report.repair.is_none());

    // Out-of-order or foreign trials are refused, nothing written.
    let mut shuffled = trials.clone();
    shuffled.swap(0, 1);
    let refused = tempfile::tempdir().expect("tempdir");
    assert!(write_log_files(refused.path(), &experiment, &schedule, &shuffled, &metadata).is_err());
    assert!(!refused.path().join("P004.csv").exists());
}

#[test]
fn ratings_are_checked_as_the_log_checks_them() {
    let experiment = bundled::lace_curtain();
    let ids: Vec<&str> = experiment
        .word_pairs()
        .iter()
        .map(|w| w.id.as_str())
        .collect();
    let all = |r: i64| ids.iter().map(move |&id| (id, r));
    assert!(ordered_ratings(&experiment, all(2)).is_ok());
    assert!(matches!(
        ordered_ratings(&experiment, all(3)),
        Err(RatingError::OffScale { rating: 3, .. })
    ));
    assert!(matches!(
        ordered_ratings(&experiment, all(i64::MIN)),
        Err(RatingError::OffScale { .. })
    ));
    assert!(matches!(
        ordered_ratings(&experiment, all(0).skip(1)),
        Err(RatingError::MissingWordPair(_))
    ));
    assert!(matches!(
        ordered_ratings(&experiment, all(0).chain([("nope", 0)])),
        Err(RatingError::UnknownWordPair(_))
    ));
}

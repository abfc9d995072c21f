//! `lacelab analyze` and the presentation records in the participants' metadata: it counts the
//! trials flagged for dropped frames and, with --drop-flagged, leaves them out.

use std::path::Path;
use std::process::Command;

use lacelab_session::{SessionMetadata, SessionRun, TrialPresentation};

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

/// A complete Nakaya design: 4 stimuli, 6 participants, one word pair, D > C > B > A.
fn write_responses(path: &Path) {
    let stimuli = ["A", "B", "C", "D"];
    let mut text = String::from("participant,trial,first,second,word_pair,rating\n");
    for p in 0..6 {
        let mut trial = 0;
        for (i, a) in stimuli.iter().enumerate() {
            for (j, b) in stimuli.iter().enumerate().skip(i + 1) {
                let d = (j - i) as i32;
                let noise = [0, 1, -1][(p + i + j) % 3];
                let r = (d + noise).clamp(-2, 2);
                let (first, second, rating) = if (p + i) % 2 == 0 {
                    (b, a, r)
                } else {
                    (a, b, -r)
                };
                trial += 1;
                text.push_str(&format!("P{p},{trial},{first},{second},stiff,{rating}\n"));
            }
        }
    }
    std::fs::write(path, text).expect("write csv");
}

/// P0's metadata with trials `flagged` flagged (and trial 6 recorded, not flagged).
fn write_metadata(dir: &Path, flagged: &[usize]) {
    let mut presentation: Vec<TrialPresentation> = flagged
        .iter()
        .map(|&trial| TrialPresentation {
            trial,
            frames_due: 100,
            frames_shown: 50,
            frames_dropped: 50,
            flagged: true,
            ..TrialPresentation::default()
        })
        .collect();
    presentation.push(TrialPresentation {
        trial: 6,
        ..TrialPresentation::default()
    });
    let meta = SessionMetadata {
        format: "lacelab-session-v1".into(),
        participant: "P0".into(),
        age_band: None,
        gender: None,
        experiment_id: "x".into(),
        experiment_hash: "sha256:0".into(),
        method: "nakaya".into(),
        schedule_seed: 1,
        judge: None,
        n_trials: 6,
        lacelab_version: "0".into(),
        sessions: vec![SessionRun {
            session: 1,
            started_at: "2026-01-01T00:00:00Z".into(),
            ended_at: None,
            first_trial: 1,
            repair: None,
            stimuli: Default::default(),
            presentation,
        }],
        completed_at: None,
    };
    std::fs::write(
        dir.join("P0.json"),
        serde_json::to_string_pretty(&meta).expect("json"),
    )
    .expect("write json");
}

fn analyze(csv: &Path, extra: &[&str]) -> (String, serde_json::Value) {
    let json = csv.with_file_name(format!("analysis{}.json", extra.len()));
    let out = lacelab()
        .arg("analyze")
        .arg(csv)
        .arg("--json")
        .arg(&json)
        .args(extra)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parse");
    (stdout, value)
}

#[test]
fn flagged_trials_are_counted_and_left_out_on_request() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("responses.csv");
    write_responses(&csv);
    // No metadata: nothing flagged.
    let (stdout, _) = analyze(&csv, &[]);
    assert!(
        stdout.contains("presentation: 0 trial(s) flagged"),
        "{stdout}"
    );

    write_metadata(dir.path(), &[1, 2]);
    let (stdout, all) = analyze(&csv, &[]);
    assert!(
        stdout.contains("presentation: 2 trial(s) flagged"),
        "{stdout}"
    );
    assert!(!stdout.contains("left out"), "{stdout}");
    let (stdout, kept) = analyze(&csv, &["--drop-flagged"]);
    assert!(
        stdout.contains("presentation: 2 trial(s) flagged") && stdout.contains("(left out)"),
        "{stdout}"
    );
    // Two of P0's judgements fewer: the analysis differs, and the CSV itself is untouched.
    assert_ne!(all["scales"], kept["scales"]);
    let rows = std::fs::read_to_string(&csv).expect("csv").lines().count();
    assert_eq!(rows, 1 + 6 * 6);
}

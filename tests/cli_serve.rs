//! `lacelab export` and `lacelab analyze --db` on an online session store: the export is the
//! window's files, and analysing the store directly gives exactly what analysing the exported
//! CSVs gives.

use std::path::Path;
use std::process::Command;

use lacelab_server::Store;
use lacelab_server::store::NewTrial;
use lacelab_session::{Experiment, ParticipantId, Schedule, bundled};

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

/// The bundled experiment dealt out two pairs per judge (28 judges make one replicate).
fn experiment(dir: &Path) -> Experiment {
    bundled::write_to(dir).expect("write");
    let path = dir.join("experiment.toml");
    let text = std::fs::read_to_string(&path).expect("read");
    let start = text.find("method = ").expect("method");
    let end = start + text[start..].find('\n').expect("line") + 1;
    let edited = format!(
        "{}method = \"original\"\npairs_per_judge = 2\n{}",
        &text[..start],
        &text[end..]
    );
    std::fs::write(&path, edited).expect("write");
    Experiment::load_dir(dir).expect("load")
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().expect("run lacelab");
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

#[test]
fn export_and_analyze_db_read_the_store() {
    let dir = tempfile::tempdir().expect("tempdir");
    let exp_dir = dir.path().join("exp");
    let experiment = experiment(&exp_dir);
    let url = format!("sqlite://{}", dir.path().join("responses.db").display());
    let n_words = experiment.word_pairs().len();
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    runtime.block_on(async {
        let store = Store::open(&url).await.expect("open");
        store.bind_experiment(&experiment).await.expect("bind");
        for n in 1..=56u64 {
            let id = ParticipantId::numbered(n);
            let schedule = Schedule::new(&experiment, &id).expect("schedule");
            let row = store
                .enrol(
                    &experiment,
                    &id,
                    lacelab_session::JudgeNumbers::default(),
                    "tab",
                    None,
                    None,
                    "{}",
                )
                .await
                .expect("enrol");
            for k in 0..schedule.len() {
                let ratings: Vec<i32> = (0..n_words)
                    .map(|w| ((n as usize * 7 + k * 3 + w) % 5) as i32 - 2)
                    .collect();
                let trial = NewTrial {
                    index: k,
                    ratings: &ratings,
                    response_ms: Some(900),
                    presentation: "null",
                };
                store
                    .store_trial(&experiment, &schedule, &row.sitting_token, &trial)
                    .await
                    .expect("store");
            }
        }
        store.close().await;
    });

    let out = dir.path().join("out");
    let said = run(lacelab()
        .arg("export")
        .arg(&exp_dir)
        .args(["--db", &url, "-o"])
        .arg(&out));
    assert!(
        said.contains("exported 56 participants (56 complete"),
        "{said}"
    );
    let mut combined = String::new();
    for n in 1..=56u64 {
        let csv = std::fs::read_to_string(out.join(format!("P{n:03}.csv"))).expect("csv");
        assert_eq!(csv.lines().count(), 1 + 2 * n_words, "P{n:03}");
        let skip = usize::from(n > 1);
        for line in csv.lines().skip(skip) {
            combined.push_str(line);
            combined.push('\n');
        }
    }
    let all = dir.path().join("all.csv");
    std::fs::write(&all, combined).expect("write");
    let from_csv = run(lacelab()
        .arg("analyze")
        .arg(&all)
        .arg("--experiment")
        .arg(&exp_dir));
    let from_db = run(lacelab()
        .arg("analyze")
        .args(["--db", &url, "--experiment"])
        .arg(&exp_dir));
    assert_eq!(from_db, from_csv);
    assert!(from_db.contains("pliable_stiff:"), "{from_db}");

    // A store of another experiment is refused by both.
    let other = dir.path().join("other");
    bundled::write_to(&other).expect("write");
    let refused = lacelab()
        .arg("export")
        .arg(&other)
        .args(["--db", &url, "-o"])
        .arg(dir.path().join("x"))
        .output()
        .expect("run");
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("another version"));
}

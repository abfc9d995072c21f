//! Throughput and latency of the server at 200 concurrent participants, per store:
//! `cargo run --release -p lacelab-server --example load [-- [--chaos] [--think-ms MS]]`.
//! SQLite always; PostgreSQL when LACELAB_TEST_POSTGRES_URL names a throw-away server. Each
//! participant runs a whole session of the bundled experiment (Ura: 56 trials of 10 word pairs)
//! over loopback; `--chaos` adds the test's duplicates, reloads and dropped connections;
//! `--think-ms` gives each participant that mean time per trial (0, the default, posts the
//! next trial as soon as the last is acknowledged: the most the server can take).
//! Every commit waits for an fsync, so the disk under the SQLite file sets the floor of the
//! latency: the run first prints that folder's fsync latency (the folder is the system's
//! temporary one; `TMPDIR=/dev/shm` puts the file on tmpfs, where fsync costs nothing, to see
//! the server's own share).
#![allow(clippy::unwrap_used, clippy::print_stdout, clippy::print_stderr)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::{Arc, Mutex};
use std::time::Instant;

use common::load::{LoadReport, check_exactly_once, percentile_ms, run};
use common::*;
use lacelab_server::OnlineSettings;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let chaos = args.iter().any(|a| a == "--chaos");
    // Mean time a participant takes per trial (0: post the next trial at once, the most the
    // server can take).
    let think_ms: u64 = args
        .iter()
        .position(|a| a == "--think-ms")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let participants: usize = std::env::var("LOAD_PARTICIPANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    fsync_probe(&std::env::temp_dir());
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), None);
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        let ids: Vec<String> = (1..=participants).map(|n| format!("P{n:03}")).collect();
        let report = Arc::new(Mutex::new(LoadReport::default()));
        let experiment = Arc::new(experiment);
        let t0 = Instant::now();
        run(
            server.addr,
            experiment.clone(),
            &ids,
            chaos,
            think_ms,
            report.clone(),
        )
        .await;
        let wall = t0.elapsed().as_secs_f64();
        let judgements = check_exactly_once(&server.state.store, &experiment, &ids).await;
        let mut r = std::mem::take(&mut *report.lock().unwrap());
        let trials = r.latencies.len();
        let p50 = percentile_ms(&mut r.latencies, 50.0);
        let p99 = percentile_ms(&mut r.latencies, 99.0);
        println!(
            "{:8} {participants} participants, {trials} trials, {judgements} judgements in {wall:.1} s: \
             {:.0} judgements/s ({:.0} trials/s); trial POST p50 {p50:.1} ms, p99 {p99:.1} ms (think {think_ms} ms{})",
            store.label,
            judgements as f64 / wall,
            trials as f64 / wall,
            if chaos { ", with chaos" } else { "" }
        );
        server.stop().await;
    }
}

/// Prints the fsync latency of a 4 KiB append in `dir` (200 appends).
fn fsync_probe(dir: &std::path::Path) {
    use std::io::Write;
    let path = dir.join(format!("lacelab-fsync-probe-{}", std::process::id()));
    let Ok(mut file) = std::fs::File::create(&path) else {
        return;
    };
    let mut ms = Vec::new();
    for _ in 0..200 {
        let t = Instant::now();
        if file.write_all(&[0u8; 4096]).is_err() || file.sync_data().is_err() {
            break;
        }
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let _ = std::fs::remove_file(&path);
    if ms.is_empty() {
        return;
    }
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q) as usize];
    println!(
        "fsync in {}: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        dir.display(),
        at(0.5),
        at(0.99),
        at(1.0)
    );
}

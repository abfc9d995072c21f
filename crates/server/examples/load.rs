//! Throughput and latency of the server at 200 concurrent participants, per store:
//! `cargo run --release -p lacelab-server --example load [-- --chaos] [-- --trials-method ura]`.
//! SQLite always; PostgreSQL when LACELAB_TEST_POSTGRES_URL names a throw-away server. Each
//! participant runs a whole session of the bundled experiment (Ura: 56 trials of 10 word pairs)
//! over loopback; `--chaos` adds the test's duplicates, reloads and dropped connections.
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
    let chaos = std::env::args().any(|a| a == "--chaos");
    let participants: usize = std::env::var("LOAD_PARTICIPANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), None);
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        let ids: Vec<String> = (1..=participants).map(|n| format!("P{n:03}")).collect();
        let report = Arc::new(Mutex::new(LoadReport::default()));
        let experiment = Arc::new(experiment);
        let t0 = Instant::now();
        run(server.addr, experiment.clone(), &ids, chaos, report.clone()).await;
        let wall = t0.elapsed().as_secs_f64();
        let judgements = check_exactly_once(&server.state.store, &experiment, &ids).await;
        let mut r = std::mem::take(&mut *report.lock().unwrap());
        let trials = r.latencies.len();
        let p50 = percentile_ms(&mut r.latencies, 50.0);
        let p99 = percentile_ms(&mut r.latencies, 99.0);
        println!(
            "{:8} {participants} participants, {trials} trials, {judgements} judgements in {wall:.1} s: \
             {:.0} judgements/s ({:.0} trials/s); trial POST p50 {p50:.1} ms, p99 {p99:.1} ms{}",
            store.label,
            judgements as f64 / wall,
            trials as f64 / wall,
            if chaos { " (with chaos)" } else { "" }
        );
        server.stop().await;
    }
}

//! The server SIGKILLed in the middle of 200 concurrent sessions and started again on the same
//! port and store: no acknowledged trial is lost, none is stored twice, and every session
//! completes. The server runs in a child process (this test binary, re-run as the child).
#![allow(clippy::unwrap_used, clippy::print_stderr)]

mod common;

use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::load::{LoadReport, check_exactly_once, run, total_trials};
use common::*;
use lacelab_server::{AppState, OnlineSettings, Store};

const CHILD: &str = "LACELAB_KILL_TEST_CHILD";

/// In the child: serve the experiment in $DIR on $ADDR with store $URL until killed.
#[test]
fn serve_as_child() {
    let Ok(spec) = std::env::var(CHILD) else {
        return;
    };
    let mut parts = spec.splitn(3, '|');
    let (dir, addr, url) = (
        parts.next().unwrap().to_owned(),
        parts.next().unwrap().to_owned(),
        parts.next().unwrap().to_owned(),
    );
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async move {
        let experiment = lacelab_session::Experiment::load_dir(Path::new(&dir)).unwrap();
        let store = Store::open(&url).await.unwrap();
        store.bind_experiment(&experiment).await.unwrap();
        let state = Arc::new(AppState::new(
            experiment,
            OnlineSettings::default(),
            store,
            None,
            TOKEN.to_owned(),
        ));
        let listener = tokio::net::TcpListener::bind(&addr).await.unwrap();
        lacelab_server::serve(listener, state, std::future::pending())
            .await
            .unwrap();
    });
}

fn spawn_child(dir: &Path, addr: SocketAddr, url: &str) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "serve_as_child",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, format!("{}|{addr}|{url}", dir.display()))
        .spawn()
        .unwrap()
}

async fn wait_up(addr: SocketAddr) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while request(addr, "GET", "/api/config", None, &[])
        .await
        .is_err()
    {
        assert!(
            Instant::now() < deadline,
            "the child server did not come up"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_mid_run_loses_no_acknowledged_trial() {
    if std::env::var(CHILD).is_ok() {
        return;
    }
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(4))));
        let addr = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap()
        };
        let mut child = spawn_child(dir.path(), addr, &store.url);
        wait_up(addr).await;

        let ids: Vec<String> = (1..=200).map(|n| format!("P{n:03}")).collect();
        let report = Arc::new(Mutex::new(LoadReport::default()));
        let experiment = Arc::new(experiment);
        let clients = {
            let (experiment, ids, report) = (experiment.clone(), ids.clone(), report.clone());
            tokio::spawn(async move { run(addr, experiment, &ids, true, 0, report).await })
        };
        // Kill once a good part of the trials is in, with requests in flight.
        let store_view = Store::open(&store.url).await.unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while store_view.count_ratings().await.unwrap() < 200 * 4 * 10 / 3 {
            assert!(Instant::now() < deadline, "{}: no progress", store.label);
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let at_kill = store_view.count_ratings().await.unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut child = spawn_child(dir.path(), addr, &store.url);
        tokio::time::timeout(Duration::from_secs(120), clients)
            .await
            .unwrap_or_else(|_| {
                panic!("{}: sessions did not finish after the restart", store.label)
            })
            .unwrap();
        let judgements = check_exactly_once(&store_view, &experiment, &ids).await;
        let r = std::mem::take(&mut *report.lock().unwrap());
        assert_eq!(r.acknowledged.len(), total_trials(&experiment, &ids));
        eprintln!(
            "{}: killed at {at_kill} stored judgements; after the restart {judgements} exactly \
             once, {} client retries",
            store.label, r.retries
        );
        child.kill().unwrap();
        child.wait().unwrap();
        store_view.close().await;
    }
}

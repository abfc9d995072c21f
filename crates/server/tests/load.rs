//! 200 concurrent participants over loopback with duplicates, reloads and dropped connections:
//! every judgement is stored exactly once, on every store. Small sessions keep it quick; the
//! figures come from `cargo run --release -p lacelab-server --example load`.
#![allow(clippy::unwrap_used, clippy::print_stderr)]

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::load::{LoadReport, check_exactly_once, run, total_trials};
use common::*;
use lacelab_server::OnlineSettings;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_hundred_participants_every_judgement_exactly_once() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(3))));
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        let ids: Vec<String> = (1..=200).map(|n| format!("P{n:03}")).collect();
        let report = Arc::new(Mutex::new(LoadReport::default()));
        let experiment = Arc::new(experiment);
        tokio::time::timeout(
            Duration::from_secs(120),
            run(
                server.addr,
                experiment.clone(),
                &ids,
                true,
                0,
                report.clone(),
            ),
        )
        .await
        .unwrap_or_else(|_| panic!("{}: the sessions did not finish in 120 s", store.label));
        let judgements = check_exactly_once(&server.state.store, &experiment, &ids).await;
        let r = std::mem::take(&mut *report.lock().unwrap());
        assert_eq!(r.acknowledged.len(), total_trials(&experiment, &ids));
        assert!(
            r.duplicates_sent > 0 && r.drops_sent > 0 && r.reloads > 0,
            "{r:?}"
        );
        eprintln!(
            "{}: {judgements} judgements exactly once; {} duplicates, {} dropped, {} reloads",
            store.label, r.duplicates_sent, r.drops_sent, r.reloads
        );
        server.stop().await;
    }
}

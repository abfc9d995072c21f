//! Simulated participants for the load test and benchmark: each completes its session over
//! loopback with random duplicate POSTs, reloads, dropped and half-sent requests, retrying
//! through refused connections (a restarting server) until every trial is acknowledged.
#![allow(dead_code, clippy::unwrap_used)]

use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lacelab_session::Experiment;
use rand::{Rng, SeedableRng};
use serde_json::json;

use super::{intended, request, send_and_drop, send_half};

/// What the clients saw.
#[derive(Debug, Default)]
pub struct LoadReport {
    /// Latency of every acknowledged first POST of a trial.
    pub latencies: Vec<Duration>,
    /// Every (participant, trial) acknowledged with a 200.
    pub acknowledged: BTreeSet<(String, usize)>,
    pub duplicates_sent: usize,
    pub drops_sent: usize,
    pub reloads: usize,
    pub retries: usize,
}

/// POST until a status arrives (connection errors: the server is down or restarting).
async fn post_retrying(
    addr: SocketAddr,
    path: &str,
    body: &[u8],
    retries: &mut usize,
) -> super::Reply {
    let mut wait = Duration::from_millis(5);
    loop {
        match request(addr, "POST", path, Some(body), &[]).await {
            Ok(r) if r.status == 429 || r.status >= 500 => {}
            Ok(r) => return r,
            Err(_) => {}
        }
        *retries += 1;
        tokio::time::sleep(wait).await;
        wait = (wait * 2).min(Duration::from_millis(200));
    }
}

/// One participant's whole session.
pub async fn participant(
    addr: SocketAddr,
    experiment: Arc<Experiment>,
    id: String,
    seed: u64,
    chaos: bool,
    think_ms: u64,
    report: Arc<Mutex<LoadReport>>,
) {
    let chaos = if chaos { 1.0 } else { 0.0 };
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut local = LoadReport::default();
    let start_body = |token: Option<&str>| {
        serde_json::to_vec(&json!({"participant": id, "token": token})).unwrap()
    };
    let s = post_retrying(addr, "/api/start", &start_body(None), &mut local.retries).await;
    assert_eq!(s.status, 200, "{id}: {}", s.body);
    let s = s.json();
    let token = s["token"].as_str().unwrap().to_owned();
    let n = s["n_trials"].as_u64().unwrap() as usize;
    let mut k = s["next_trial"].as_u64().unwrap() as usize;
    while k < n {
        if think_ms > 0 {
            // Time to look and answer: uniform in [think/2, 3 think/2], so the participants
            // drift apart instead of posting in step.
            let ms = rng.random_range(think_ms / 2..=think_ms * 3 / 2);
            tokio::time::sleep(Duration::from_millis(ms)).await;
        }
        let body = serde_json::to_vec(&json!({
            "participant": id, "token": token, "trial": k,
            "ratings": intended(&experiment, &id, k), "response_ms": 900 + k,
        }))
        .unwrap();
        let roll: f64 = rng.random::<f64>() / chaos;
        if roll < 0.05 {
            // Sent whole, answer never read: it may or may not have been stored.
            let _ = send_and_drop(addr, "/api/trial", &body).await;
            local.drops_sent += 1;
        } else if roll < 0.10 {
            let _ = send_half(addr, "/api/trial", &body).await;
            local.drops_sent += 1;
        } else if roll < 0.15 {
            // A reload of the tab: the server says where to go on.
            let r = post_retrying(
                addr,
                "/api/start",
                &start_body(Some(&token)),
                &mut local.retries,
            )
            .await;
            assert_eq!(r.status, 200, "{id}: {}", r.body);
            assert_eq!(r.json()["next_trial"], k, "{id}: resumed elsewhere");
            local.reloads += 1;
        }
        let t0 = Instant::now();
        let r = post_retrying(addr, "/api/trial", &body, &mut local.retries).await;
        let latency = t0.elapsed();
        assert_eq!(r.status, 200, "{id} trial {k}: {}", r.body);
        assert_eq!(r.json()["stored"], k);
        local.latencies.push(latency);
        local.acknowledged.insert((id.clone(), k));
        if rng.random::<f64>() < 0.10 * chaos {
            let again = post_retrying(addr, "/api/trial", &body, &mut local.retries).await;
            assert_eq!(
                (again.status, &again.body),
                (200, &r.body),
                "{id}: duplicate"
            );
            local.duplicates_sent += 1;
        }
        k += 1;
    }
    let mut shared = report.lock().unwrap();
    shared.latencies.extend(local.latencies);
    shared.acknowledged.extend(local.acknowledged);
    shared.duplicates_sent += local.duplicates_sent;
    shared.drops_sent += local.drops_sent;
    shared.reloads += local.reloads;
    shared.retries += local.retries;
}

/// Runs `ids` concurrently, each to the end.
pub async fn run(
    addr: SocketAddr,
    experiment: Arc<Experiment>,
    ids: &[String],
    chaos: bool,
    think_ms: u64,
    report: Arc<Mutex<LoadReport>>,
) {
    let tasks: Vec<_> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| {
            tokio::spawn(participant(
                addr,
                experiment.clone(),
                id.clone(),
                i as u64 * 7919 + 1,
                chaos,
                think_ms,
                report.clone(),
            ))
        })
        .collect();
    for t in tasks {
        t.await.unwrap();
    }
}

/// Every participant's stored trials are exactly its schedule's, each once, with the ratings
/// it meant; returns the number of judgements checked.
pub async fn check_exactly_once(
    store: &lacelab_server::Store,
    experiment: &Experiment,
    ids: &[String],
) -> usize {
    let pairs = experiment.word_pairs();
    let mut judgements = 0;
    for id in ids {
        let n_trials = schedule_len(experiment, id);
        let trials = store.trials_of(id).await.unwrap();
        assert_eq!(trials.len(), n_trials, "{id}");
        for (k, t) in trials.iter().enumerate() {
            assert_eq!(t.index, k, "{id}");
            let want = intended(experiment, id, k);
            let want: Vec<i32> = pairs
                .iter()
                .map(|w| want[&w.id].as_i64().unwrap() as i32)
                .collect();
            assert_eq!(t.ratings, want, "{id} trial {k}");
            judgements += t.ratings.len();
        }
    }
    let stored = store.count_ratings().await.unwrap() as usize;
    assert_eq!(
        stored, judgements,
        "no rating row outside the checked trials"
    );
    judgements
}

pub fn schedule_len(experiment: &Experiment, id: &str) -> usize {
    let id = lacelab_session::ParticipantId::new(id).unwrap();
    lacelab_session::Schedule::new(experiment, &id)
        .unwrap()
        .len()
}

/// Trials of all of `ids` together.
pub fn total_trials(experiment: &Experiment, ids: &[String]) -> usize {
    ids.iter().map(|id| schedule_len(experiment, id)).sum()
}

/// p-th percentile (0..=100) of `xs`, ms.
pub fn percentile_ms(xs: &mut [Duration], p: f64) -> f64 {
    xs.sort();
    if xs.is_empty() {
        return f64::NAN;
    }
    let i = ((p / 100.0) * (xs.len() - 1) as f64).round() as usize;
    xs[i].as_secs_f64() * 1000.0
}

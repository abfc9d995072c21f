//! The participant API on every store: the exactly-once rules, resume, each rejection (a 4xx
//! with a message, nothing changed), security headers, the experimenter token, and the export
//! read back by the response log.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use lacelab_server::OnlineSettings;
use lacelab_server::settings::Returning;
use serde_json::json;

/// The whole store's content, to show that a refusal changed nothing.
async fn snapshot(server: &TestServer) -> String {
    let store = &server.state.store;
    let mut out = String::new();
    for p in store.participants().await.unwrap() {
        out.push_str(&format!(
            "{} next={} sitting={} done={:?}\n",
            p.id, p.next_trial, p.sitting, p.completed_at
        ));
        for t in store.trials_of(&p.id).await.unwrap() {
            out.push_str(&format!("  {} {:?} {}\n", t.index, t.ratings, t.session));
        }
    }
    out.push_str(&format!(
        "ratings={}\n",
        store.count_ratings().await.unwrap()
    ));
    out
}

async fn start(server: &TestServer, id: &str, token: Option<&str>) -> Reply {
    post_json(
        server.addr,
        "/api/start",
        &json!({"participant": id, "token": token}),
    )
    .await
}

fn trial_body(
    experiment: &lacelab_session::Experiment,
    id: &str,
    token: &str,
    k: usize,
) -> serde_json::Value {
    json!({"participant": id, "token": token, "trial": k,
           "ratings": intended(experiment, id, k), "response_ms": 1200 + k})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn exactly_once_resume_and_every_rejection() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(3))));
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        let label = store.label;
        let addr = server.addr;

        let s = start(&server, "P07", None).await;
        assert_eq!(s.status, 200, "{label}: {}", s.body);
        let s = s.json();
        let token = s["token"].as_str().unwrap().to_owned();
        assert_eq!(s["next_trial"], 0);
        assert_eq!(s["n_trials"], 3);
        // The page's choices are the scale's stored ratings, one per label.
        assert_eq!(
            s["experiment"]["ratings"],
            json!(experiment.scale().ratings()),
            "{label}"
        );
        assert_eq!(
            s["experiment"]["ratings"].as_array().map(Vec::len),
            s["experiment"]["labels"].as_array().map(Vec::len),
            "{label}"
        );
        assert!(
            s["completion"].is_null(),
            "{label}: no completion before the end"
        );

        let ok = post_json(
            addr,
            "/api/trial",
            &trial_body(&experiment, "P07", &token, 0),
        )
        .await;
        assert_eq!(ok.status, 200, "{label}: {}", ok.body);
        assert_eq!(ok.json()["next_trial"], 1);
        let before = snapshot(&server).await;

        // A retry of the same trial: the same answer, nothing stored twice.
        let again = post_json(
            addr,
            "/api/trial",
            &trial_body(&experiment, "P07", &token, 0),
        )
        .await;
        assert_eq!(
            (again.status, again.body.clone()),
            (200, ok.body.clone()),
            "{label}"
        );
        assert_eq!(snapshot(&server).await, before, "{label}");

        let wp = experiment.word_pairs()[0].id.clone();
        let mut bad_rating = trial_body(&experiment, "P07", &token, 1);
        bad_rating["ratings"][&wp] = json!(3);
        let mut unknown_pair = trial_body(&experiment, "P07", &token, 1);
        unknown_pair["ratings"]["not-a-pair"] = json!(0);
        let mut missing_pair = trial_body(&experiment, "P07", &token, 1);
        missing_pair["ratings"].as_object_mut().unwrap().remove(&wp);
        let mut other_ratings = trial_body(&experiment, "P07", &token, 0);
        let r0 = other_ratings["ratings"][&wp].as_i64().unwrap();
        other_ratings["ratings"][&wp] = json!(if r0 == 0 { 1 } else { 0 });
        let missing_message = format!("no rating for word pair `{wp}`");
        let cases: Vec<(&str, serde_json::Value, u16, &str)> = vec![
            ("off the scale", bad_rating, 400, "off the scale"),
            (
                "unknown word pair",
                unknown_pair,
                400,
                "unknown word pair `not-a-pair`",
            ),
            ("missing word pair", missing_pair, 400, &missing_message),
            (
                "a skipped trial",
                trial_body(&experiment, "P07", &token, 2),
                409,
                "the next trial is 2",
            ),
            (
                "past the schedule",
                trial_body(&experiment, "P07", &token, 3),
                400,
                "outside the schedule",
            ),
            (
                "other ratings for a stored trial",
                other_ratings,
                409,
                "already answered with other ratings",
            ),
            (
                "an unknown participant",
                trial_body(&experiment, "P99", &token, 0),
                404,
                "unknown participant `P99`",
            ),
            (
                "a bad participant id",
                trial_body(&experiment, "P/../1", &token, 0),
                400,
                "participant id",
            ),
            (
                "a stale token",
                trial_body(&experiment, "P07", "nope", 1),
                409,
                "another window",
            ),
        ];
        for (what, body, status, message) in cases {
            let r = post_json(addr, "/api/trial", &body).await;
            assert_eq!(r.status, status, "{label}: {what}: {}", r.body);
            let error = r.json()["error"].as_str().unwrap().to_owned();
            assert!(error.contains(message), "{label}: {what}: {error}");
            assert_eq!(
                snapshot(&server).await,
                before,
                "{label}: {what} changed the store"
            );
        }
        // Malformed JSON, unknown fields, an oversized body.
        for (what, body, status, message) in [
            (
                "malformed JSON",
                b"{\"participant\": ".to_vec(),
                400,
                "malformed JSON",
            ),
            (
                "an unknown field",
                br#"{"participant":"P07","token":"t","trial":1,"ratings":{},"admin":true}"#
                    .to_vec(),
                400,
                "unknown field `admin`",
            ),
            (
                "an oversized body",
                vec![b' '; 20_000],
                413,
                "over the limit",
            ),
        ] {
            let r = request(addr, "POST", "/api/trial", Some(&body), &[])
                .await
                .unwrap();
            assert_eq!(r.status, status, "{label}: {what}: {}", r.body);
            assert!(r.body.contains(message), "{label}: {what}: {}", r.body);
            assert_eq!(
                snapshot(&server).await,
                before,
                "{label}: {what} changed the store"
            );
        }

        // A reload of the same tab continues its sitting; another browser starts a new one.
        let same = start(&server, "P07", Some(&token)).await.json();
        assert_eq!(
            (same["next_trial"].clone(), same["sitting"].clone()),
            (json!(1), json!(1))
        );
        let other = start(&server, "P07", None).await.json();
        assert_eq!(
            (other["next_trial"].clone(), other["sitting"].clone()),
            (json!(1), json!(2))
        );
        let token2 = other["token"].as_str().unwrap().to_owned();
        let stale = post_json(
            addr,
            "/api/trial",
            &trial_body(&experiment, "P07", &token, 1),
        )
        .await;
        assert_eq!(
            stale.status, 409,
            "{label}: the first tab's sitting is over"
        );

        for k in 1..3 {
            let r = post_json(
                addr,
                "/api/trial",
                &trial_body(&experiment, "P07", &token2, k),
            )
            .await;
            assert_eq!(r.status, 200, "{label}: {}", r.body);
            assert_eq!(r.json()["done"], k == 2);
        }
        let done = start(&server, "P07", None).await.json();
        assert_eq!(done["done"], true, "{label}");

        // The experimenter endpoint needs the token.
        let r = request(addr, "GET", "/api/progress", None, &[])
            .await
            .unwrap();
        assert_eq!(r.status, 401, "{label}");
        let bearer = format!("Bearer {TOKEN}");
        let r = request(
            addr,
            "GET",
            "/api/progress",
            None,
            &[("Authorization", &bearer)],
        )
        .await
        .unwrap();
        assert_eq!(r.status, 200, "{label}: {}", r.body);
        assert_eq!(r.json()["participants"][0]["answered"], 3);

        // Export and read back with the response log: every line checks against the schedule.
        let out = tempfile::tempdir().unwrap();
        let exported = lacelab_server::export::export(&server.state.store, &experiment, out.path())
            .await
            .unwrap();
        assert_eq!(exported.len(), 1);
        let csv = std::fs::read_to_string(&exported[0].csv).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], lacelab_session::RESPONSES_HEADER);
        assert_eq!(
            lines.len(),
            1 + 3 * experiment.word_pairs().len(),
            "{label}"
        );
        for k in 0..3 {
            let want = intended(&experiment, "P07", k);
            for (w, wp) in experiment.word_pairs().iter().enumerate() {
                let fields: Vec<&str> = lines[1 + k * experiment.word_pairs().len() + w]
                    .split(',')
                    .collect();
                assert_eq!(fields[0], "P07");
                assert_eq!(fields[1], (k + 1).to_string());
                assert_eq!(fields[4], wp.id);
                assert_eq!(
                    fields[5],
                    want[&wp.id].to_string(),
                    "{label}: trial {k} {}",
                    wp.id
                );
                assert_eq!(
                    fields[6],
                    if k == 0 { "1" } else { "2" },
                    "{label}: sitting"
                );
                assert_eq!(fields[7], (1200 + k).to_string());
            }
        }
        // `lacelab analyze` reads it: every judgement, no duplicates, nothing noted as odd.
        let read = lacelab_analysis::read_responses_csv(&exported[0].csv, &Default::default())
            .unwrap_or_else(|e| panic!("{label}: analyze refuses the export: {e}"));
        assert_eq!(
            read.judgements.len(),
            3 * experiment.word_pairs().len(),
            "{label}"
        );
        let id = lacelab_session::ParticipantId::new("P07").unwrap();
        let schedule = lacelab_session::Schedule::new(&experiment, &id).unwrap();
        let (log, report) = lacelab_session::ResponseLog::open(
            out.path(),
            &experiment,
            &schedule,
            &lacelab_session::ParticipantInfo::default(),
        )
        .unwrap();
        assert_eq!((report.resumed_at, report.n_trials), (3, 3), "{label}");
        assert!(report.repair.is_none(), "{label}");
        assert!(log.is_complete());
        assert_eq!(
            log.metadata().sessions.len(),
            3,
            "{label}: two online sittings + this open"
        );
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ids_policy_headers_and_static_files() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(3))));
        let mut settings = OnlineSettings::default();
        settings.resume.returning = Returning::Refuse;
        settings.completion.code = Some("CODE42".into());
        let server = server(experiment.clone(), settings, &store.url).await;
        let label = store.label;
        let addr = server.addr;

        let r = start(&server, "", None).await;
        assert_eq!(r.status, 400, "{label}");

        let s = start(&server, "P02", None).await.json();
        let token = s["token"].as_str().unwrap().to_owned();
        // Nothing answered yet: a second browser may still start.
        let s2 = start(&server, "P02", None).await.json();
        let token = if s2["token"].is_string() {
            s2["token"].as_str().unwrap().to_owned()
        } else {
            token
        };
        let r = post_json(
            addr,
            "/api/trial",
            &trial_body(&experiment, "P02", &token, 0),
        )
        .await;
        assert_eq!(r.status, 200, "{label}: {}", r.body);
        assert!(r.json()["completion"].is_null(), "{label}");
        // Refuse: a returning participant with answers is refused; the tab itself continues.
        let r = start(&server, "P02", None).await;
        assert_eq!(r.status, 409, "{label}: {}", r.body);
        assert!(r.body.contains("may not start again"));
        assert_eq!(start(&server, "P02", Some(&token)).await.status, 200);
        for k in 1..3 {
            let r = post_json(
                addr,
                "/api/trial",
                &trial_body(&experiment, "P02", &token, k),
            )
            .await;
            assert_eq!(r.status, 200, "{label}: {}", r.body);
            if k == 2 {
                assert_eq!(r.json()["completion"]["code"], "CODE42", "{label}");
            } else {
                assert!(r.json()["completion"].is_null());
            }
        }

        // The page and its files, with the security headers; nothing else.
        let page = request(addr, "GET", "/", None, &[]).await.unwrap();
        assert_eq!(page.status, 200);
        assert!(page.body.contains("/static/app.js"));
        assert!(!page.body.contains("<script>"), "no inline script");
        let csp = page.header("content-security-policy").unwrap();
        assert!(csp.contains("script-src 'self'") && csp.contains("frame-ancestors 'none'"));
        assert!(!csp.contains("unsafe-inline"));
        assert_eq!(page.header("x-content-type-options"), Some("nosniff"));
        for path in ["/static/app.js", "/static/style.css", "/experimenter"] {
            assert_eq!(
                request(addr, "GET", path, None, &[]).await.unwrap().status,
                200,
                "{path}"
            );
        }
        for path in [
            "/static/../Cargo.toml",
            "/static/%2e%2e%2fCargo.toml",
            "/static/Cargo.toml",
            "/stimuli/S1/frame-0000.png",
            "/stimuli/..%2f..%2fetc/passwd",
            "/etc/passwd",
        ] {
            let r = request(addr, "GET", path, None, &[]).await.unwrap();
            assert_eq!(r.status, 404, "{path}: {}", r.body);
            assert!(!r.body.contains("[package]") && !r.body.contains("root:"));
        }
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_store_of_another_experiment_is_refused() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let a = experiment(&dir.path().join("a"), Some(("original", Some(3))));
        let b = experiment(&dir.path().join("b"), Some(("original", Some(4))));
        let s = lacelab_server::Store::open(&store.url).await.unwrap();
        s.bind_experiment(&a).await.unwrap();
        let e = s.bind_experiment(&b).await.unwrap_err().to_string();
        assert!(e.contains("Nothing was changed"), "{}: {e}", store.label);
        assert_eq!(s.schema_version().await.unwrap(), 3);
        s.close().await;
        // Reopening migrates nothing twice.
        let s = lacelab_server::Store::open(&store.url).await.unwrap();
        assert_eq!(s.schema_version().await.unwrap(), 3);
        s.close().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rate_limit_and_resume_window() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(3))));
        let mut settings = OnlineSettings::default();
        // 0.36 s: long enough for the first trial, short enough to wait out.
        settings.resume.within_hours = 0.0001;
        let server = server(experiment.clone(), settings, &store.url).await;
        let label = store.label;
        let addr = server.addr;

        let s = start(&server, "P11", None).await.json();
        let token = s["token"].as_str().unwrap().to_owned();
        let r = post_json(
            addr,
            "/api/trial",
            &trial_body(&experiment, "P11", &token, 0),
        )
        .await;
        assert_eq!(r.status, 200, "{label}: {}", r.body);
        // The tab itself may always continue; another browser only within the window.
        tokio::time::sleep(std::time::Duration::from_millis(600)).await;
        let before = snapshot(&server).await;
        let late = start(&server, "P11", None).await;
        assert_eq!(late.status, 410, "{label}: {}", late.body);
        assert!(
            late.body.contains("may be resumed within"),
            "{label}: {}",
            late.body
        );
        assert_eq!(
            snapshot(&server).await,
            before,
            "{label}: a late return changed the store"
        );
        assert_eq!(
            start(&server, "P11", Some(&token)).await.status,
            200,
            "{label}"
        );

        // A burst far over the per-participant rate (10 requests/s, bursts of 40) is refused
        // (429) and changes nothing; another participant is not affected. The requests are
        // ones the server answers without the store (an over-long age band, 400 once past the
        // limit), so the burst is fast whatever the machine's load; what is checked is the
        // bucket's bound over the time the burst really took.
        let before = snapshot(&server).await;
        let (mut limited, mut let_through) = (0, 0);
        let t0 = std::time::Instant::now();
        for _ in 0..60 {
            let r = post_json(
                addr,
                "/api/start",
                &json!({"participant": "P12", "age_band": "x".repeat(33)}),
            )
            .await;
            if r.status == 429 {
                assert!(r.body.contains("too many requests"), "{}", r.body);
                limited += 1;
            } else {
                assert_eq!(r.status, 400, "{label}: {}", r.body);
                let_through += 1;
            }
        }
        let took = t0.elapsed().as_secs_f64();
        let bound = 40.0 + 10.0 * took;
        assert!(
            f64::from(let_through) <= bound + 1.0,
            "{label}: {let_through} of 60 let through in {took:.2} s (bucket allows {bound:.0})"
        );
        if bound < 59.0 {
            assert!(
                limited > 0,
                "{label}: 60 starts in {took:.2} s were all let through"
            );
        }
        assert_eq!(snapshot(&server).await, before, "{label}");
        assert_eq!(start(&server, "P13", None).await.status, 200, "{label}");
        server.stop().await;
    }
}

/// `returning = "restart"`: a participant back in a new browser starts at trial 1; the earlier
/// run's judgements stay in the store (set aside) but the position, the export and so the
/// analysis follow the new start, as if the participant had started there.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restart_starts_over_and_the_export_follows_the_new_start() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(3))));
        let mut settings = OnlineSettings::default();
        settings.resume.returning = Returning::Restart;
        let server = server(experiment.clone(), settings, &store.url).await;
        let label = store.label;
        let addr = server.addr;
        let n_wp = experiment.word_pairs().len();
        let with = |token: &str, k: usize, ratings: serde_json::Value| json!({"participant": "P05", "token": token, "trial": k, "ratings": ratings});

        let old = start(&server, "P05", None).await.json()["token"]
            .as_str()
            .unwrap()
            .to_owned();
        for k in 0..2 {
            let r = post_json(
                addr,
                "/api/trial",
                &with(&old, k, intended(&experiment, "P05", k)),
            )
            .await;
            assert_eq!(r.status, 200, "{label}: {}", r.body);
        }
        // The same tab reloading continues its run.
        let s = start(&server, "P05", Some(&old)).await.json();
        assert_eq!(
            (s["next_trial"].as_u64(), s["sitting"].as_u64()),
            (Some(2), Some(1)),
            "{label}"
        );

        // A new browser: back to the first trial, in sitting 2.
        let s = start(&server, "P05", None).await.json();
        assert_eq!(
            (s["next_trial"].as_u64(), s["sitting"].as_u64()),
            (Some(0), Some(2)),
            "{label}"
        );
        let new = s["token"].as_str().unwrap().to_owned();
        // The old tab can store nothing more.
        let r = post_json(
            addr,
            "/api/trial",
            &with(&old, 2, intended(&experiment, "P05", 2)),
        )
        .await;
        assert_eq!(r.status, 409, "{label}: {}", r.body);
        let r = post_json(
            addr,
            "/api/trial",
            &with(&new, 2, intended(&experiment, "P05", 2)),
        )
        .await;
        assert_eq!(r.status, 409, "{label}: trial 3 is not next: {}", r.body);
        let again = |k: usize| intended(&experiment, "again", k);
        for k in 0..3 {
            let r = post_json(addr, "/api/trial", &with(&new, k, again(k))).await;
            assert_eq!(r.status, 200, "{label}: {}", r.body);
            assert_eq!(r.json()["done"], k == 2, "{label}");
        }
        assert!(
            (0..2).any(|k| again(k) != intended(&experiment, "P05", k)),
            "the two runs' ratings differ, so the export shows which run it holds"
        );
        let store_ = &server.state.store;
        assert_eq!(
            store_.count_ratings().await.unwrap(),
            (3 * n_wp) as i64,
            "{label}"
        );
        assert_eq!(
            store_.count_set_aside_ratings("P05").await.unwrap(),
            (2 * n_wp) as i64,
            "{label}: the first run is kept"
        );
        // Completed: a further start shows the done screen, it does not restart.
        let s = start(&server, "P05", None).await.json();
        assert_eq!(s["done"], true, "{label}");
        assert_eq!(
            store_.count_ratings().await.unwrap(),
            (3 * n_wp) as i64,
            "{label}"
        );

        let out = tempfile::tempdir().unwrap();
        let exported = lacelab_server::export::export(store_, &experiment, out.path())
            .await
            .unwrap();
        let csv = std::fs::read_to_string(&exported[0].csv).unwrap();
        let lines: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(lines.len(), 3 * n_wp, "{label}");
        for k in 0..3 {
            for (w, wp) in experiment.word_pairs().iter().enumerate() {
                let f: Vec<&str> = lines[k * n_wp + w].split(',').collect();
                assert_eq!(f[1], (k + 1).to_string());
                assert_eq!(f[5], again(k)[&wp.id].to_string(), "{label}: trial {k}");
                assert_eq!(
                    f[6], "1",
                    "{label}: the new run is the file's first sitting"
                );
            }
        }
        let id = lacelab_session::ParticipantId::new("P05").unwrap();
        let schedule = lacelab_session::Schedule::new(&experiment, &id).unwrap();
        let (log, report) = lacelab_session::ResponseLog::open(
            out.path(),
            &experiment,
            &schedule,
            &lacelab_session::ParticipantInfo::default(),
        )
        .unwrap();
        assert_eq!((report.resumed_at, report.n_trials), (3, 3), "{label}");
        assert!(report.repair.is_none(), "{label}");
        assert!(log.is_complete());
        assert_eq!(
            log.metadata().sessions.len(),
            2,
            "{label}: one sitting + this open"
        );
        server.stop().await;
    }
}

/// The experimenter's live scale values: `GET /api/scales` gives what `lacelab analyze` gives
/// for the exported files (the same Scheffé analysis run on the export's CSV rows), behind the
/// token.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_scale_values_equal_the_analysis_of_the_export() {
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("nakaya", None)));
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        let label = store.label;
        let addr = server.addr;
        let bearer = format!("Bearer {TOKEN}");
        let get = |auth: Option<String>| async move {
            let headers: Vec<(&str, &str)> = match &auth {
                Some(b) => vec![("Authorization", b.as_str())],
                None => Vec::new(),
            };
            request(addr, "GET", "/api/scales", None, &headers)
                .await
                .unwrap()
        };
        let r = get(Some(bearer.clone())).await;
        assert_eq!(r.status, 200, "{label}: {}", r.body);
        assert_eq!(r.json()["judgements"], 0);
        assert!(r.json()["scales"].as_array().unwrap().is_empty());

        let n = 28; // 8 stimuli, each unordered pair once
        let mut stored = 0;
        for (id, answered) in [("P01", n), ("P02", n), ("P03", n), ("P04", n), ("P05", 9)] {
            let token = start(&server, id, None).await.json()["token"]
                .as_str()
                .unwrap()
                .to_owned();
            for k in 0..answered {
                let r =
                    post_json(addr, "/api/trial", &trial_body(&experiment, id, &token, k)).await;
                assert_eq!(r.status, 200, "{label}: {}", r.body);
                stored += experiment.word_pairs().len();
            }
        }
        assert_eq!(get(None).await.status, 401, "{label}");
        assert_eq!(
            get(Some("Bearer wrong".into())).await.status,
            401,
            "{label}"
        );
        let live = get(Some(bearer.clone())).await;
        assert_eq!(live.status, 200, "{label}: {}", live.body);
        let live = live.json();
        assert_eq!(live["judgements"], stored, "{label}");
        assert_eq!(live["method"], "nakaya");

        // The reference: the exported files, combined as `analyze --db` combines them.
        let out = tempfile::tempdir().unwrap();
        let exported = lacelab_server::export::export(&server.state.store, &experiment, out.path())
            .await
            .unwrap();
        let mut text = String::new();
        for (k, e) in exported.iter().enumerate() {
            let csv = std::fs::read_to_string(&e.csv).unwrap();
            for line in csv.lines().skip(usize::from(k > 0)) {
                text.push_str(line);
                text.push('\n');
            }
        }
        let path = out.path().join("responses.csv");
        std::fs::write(&path, text).unwrap();
        let read = lacelab_analysis::ReadOptions {
            scale: Some(lacelab_analysis::Scale {
                half_width: experiment.scale().max(),
            }),
            ..Default::default()
        };
        let responses = lacelab_analysis::read_responses_csv(&path, &read).unwrap();
        assert_eq!(responses.judgements.len(), stored, "{label}");
        let reference = lacelab_analysis::analyse(
            &responses,
            &lacelab_analysis::AnalysisOptions {
                method: Some(lacelab_analysis::Method::Nakaya),
                stimuli: Some(experiment.stimuli().iter().map(|s| s.id.clone()).collect()),
                force_least_squares: false,
            },
        )
        .unwrap();
        let scales = live["scales"].as_array().unwrap();
        assert_eq!(scales.len(), experiment.word_pairs().len(), "{label}");
        for (w, want) in scales.iter().zip(&reference.scales) {
            assert_eq!(w["word_pair"], want.word_pair.as_str());
            assert_eq!(w["n_judgements"], want.n_judgements);
            assert_eq!(w["n_participants"], 5);
            for s in experiment.stimuli() {
                let got = w["scale_values"][&s.id].as_f64().unwrap();
                let exp = want.scale_values[&s.id].unwrap();
                assert!(
                    (got - exp).abs() <= 1e-12,
                    "{label}: {} {}: {got} vs {exp}",
                    want.word_pair,
                    s.id
                );
            }
            for (key, exp) in [
                ("yardstick_05", want.yardstick.at_05),
                ("yardstick_01", want.yardstick.at_01),
            ] {
                let exp = exp.unwrap();
                let got = w[key].as_f64().unwrap();
                assert!(
                    exp > 0.0 && (got - exp).abs() <= 1e-12,
                    "{label}: {key}: {got} vs {exp}"
                );
            }
        }
        server.stop().await;
    }
}

/// The pairs of `schedule` as the start reply lists them.
fn listed_pairs(
    experiment: &lacelab_session::Experiment,
    schedule: &lacelab_session::Schedule,
) -> serde_json::Value {
    let stimuli = experiment.stimuli();
    schedule
        .trials()
        .iter()
        .map(|t| json!({"first": stimuli[t.first].id, "second": stimuli[t.second].id}))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ids_without_digits_are_numbered_in_order_of_enrolment() {
    use lacelab_session::{JudgeNumbers, ParticipantId, Schedule};
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("original", Some(3))));
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        let (label, addr) = (store.label, server.addr);
        let judge = |id: &'static str| {
            let store = server.state.store.clone();
            async move { store.participant(id).await.unwrap().unwrap().judge }
        };

        // Trailing digits are the number, as in the lab; an id without them gets the next
        // number after the largest in use.
        assert_eq!(start(&server, "P02", None).await.status, 200, "{label}");
        assert_eq!(judge("P02").await, None, "{label}");
        let anna = start(&server, "anna", None).await;
        assert_eq!(anna.status, 200, "{label}: {}", anna.body);
        assert_eq!(judge("anna").await, Some(3), "{label}");
        let anna_id = ParticipantId::new("anna").unwrap();
        let schedule = Schedule::for_judge(&experiment, &anna_id, 3);
        assert_eq!(
            anna.json()["trials"],
            listed_pairs(&experiment, &schedule),
            "{label}"
        );

        // Enrolments at the same moment take different numbers.
        let ids = ["ba", "bb", "bc", "bd", "be", "bf", "bg", "bh"];
        let mut starts = tokio::task::JoinSet::new();
        for id in ids {
            starts.spawn(async move {
                post_json(addr, "/api/start", &json!({"participant": id})).await
            });
        }
        while let Some(r) = starts.join_next().await {
            let r = r.unwrap();
            assert_eq!(r.status, 200, "{label}: {}", r.body);
        }
        let mut numbers = Vec::new();
        for id in ids {
            numbers.push(judge(id).await.unwrap());
        }
        numbers.sort_unstable();
        assert_eq!(numbers, (4..12).collect::<Vec<u64>>(), "{label}");

        // Trials are checked against the assigned number's schedule; an unknown id without
        // digits is not enrolled by a trial.
        let token = anna.json()["token"].as_str().unwrap().to_owned();
        for k in 0..3 {
            let r = post_json(
                addr,
                "/api/trial",
                &trial_body(&experiment, "anna", &token, k),
            )
            .await;
            assert_eq!(r.status, 200, "{label}: {}", r.body);
        }
        let before = snapshot(&server).await;
        let r = post_json(addr, "/api/trial", &trial_body(&experiment, "zed", "x", 0)).await;
        assert_eq!(r.status, 404, "{label}: {}", r.body);
        assert_eq!(snapshot(&server).await, before, "{label}");
        // A return keeps the number (and so the schedule).
        let again = start(&server, "anna", Some(&token)).await.json();
        assert_eq!(
            again["trials"],
            listed_pairs(&experiment, &schedule),
            "{label}"
        );

        // The export records the assigned number, and its rows are that schedule's pairs.
        let out = tempfile::tempdir().unwrap();
        lacelab_server::export::export(&server.state.store, &experiment, out.path())
            .await
            .unwrap();
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.path().join("anna.json")).unwrap())
                .unwrap();
        assert_eq!(meta["judge"], 3, "{label}");
        let p02: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.path().join("P02.json")).unwrap())
                .unwrap();
        assert!(p02.get("judge").is_none(), "{label}: digits need no record");
        let csv = std::fs::read_to_string(out.path().join("anna.csv")).unwrap();
        for (k, t) in schedule.trials().iter().enumerate() {
            let first = &experiment.stimuli()[t.first].id;
            let second = &experiment.stimuli()[t.second].id;
            assert!(
                csv.lines()
                    .any(|l| l.contains(&format!(",{},{first},{second},", k + 1))),
                "{label}: trial {} {first}-{second} in\n{csv}",
                k + 1
            );
        }
        server.stop().await;
    }

    // `judge_numbers = "enrolment"`: every id is numbered in order, digits or not; Ura deals
    // no pairs by number, so nobody is numbered.
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), Some(("nakaya", None)));
        let mut settings = OnlineSettings::default();
        settings.participants.judge_numbers = JudgeNumbers::Enrolment;
        let server = server(experiment.clone(), settings, &store.url).await;
        for (id, n) in [("X7", 1), ("5f3a09", 2), ("anna", 3)] {
            assert_eq!(start(&server, id, None).await.status, 200);
            let row = server.state.store.participant(id).await.unwrap().unwrap();
            assert_eq!(row.judge, Some(n), "{}: {id}", store.label);
        }
        server.stop().await;
    }
    for store in stores().await {
        let dir = tempfile::tempdir().unwrap();
        let experiment = experiment(dir.path(), None);
        let server = server(experiment.clone(), OnlineSettings::default(), &store.url).await;
        assert_eq!(start(&server, "anna", None).await.status, 200);
        let row = server
            .state
            .store
            .participant("anna")
            .await
            .unwrap()
            .unwrap();
        assert_eq!(row.judge, None, "{}", store.label);
        server.stop().await;
    }
}

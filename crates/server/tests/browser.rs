//! A real headless Chromium (Debian's) drives the participant page through a short session
//! by keyboard only — consent, instructions, practice, trials, done — over the DevTools
//! protocol (`tests/browser/drive.py`, on a pipe: no port besides the server's loopback one).
//! The export then holds exactly what was typed, and the page raised no error (a CSP
//! violation is one). Skips without Chromium unless `LACELAB_REQUIRE_BROWSER=1`.
#![allow(clippy::unwrap_used, clippy::print_stderr)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use common::*;
use lacelab_server::{AppState, FrameSet, OnlineSettings, StimulusSet, Store};

fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("LACELAB_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    if path.is_file() && Path::new("/usr/bin/python3").is_file() {
        return Some(path);
    }
    if std::env::var("LACELAB_REQUIRE_BROWSER").as_deref() == Ok("1") {
        panic!(
            "LACELAB_REQUIRE_BROWSER=1 but {} or /usr/bin/python3 is missing",
            path.display()
        );
    }
    eprintln!(
        "skipped: no Chromium at {} (set LACELAB_CHROMIUM)",
        path.display()
    );
    None
}

/// Small frames for every stimulus (a moving bar), written as a baked set would have them.
fn frames(dir: &Path, experiment: &lacelab_session::Experiment) -> StimulusSet {
    let (w, h, n) = (64u32, 48u32, 6usize);
    let mut stimuli = Vec::new();
    for (s, stimulus) in experiment.stimuli().iter().enumerate() {
        let folder = dir.join(&stimulus.id);
        std::fs::create_dir_all(&folder).unwrap();
        for k in 0..n {
            let mut rgb = vec![40u8; (w * h * 3) as usize];
            for y in 0..h {
                for x in (k as u32 * 10)..(k as u32 * 10 + 8).min(w) {
                    let i = ((y * w + x) * 3) as usize;
                    rgb[i] = 200;
                    rgb[i + 1] = (s * 30) as u8;
                    rgb[i + 2] = 120;
                }
            }
            let file = std::fs::File::create(folder.join(format!("frame-{k:04}.png"))).unwrap();
            let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.write_header().unwrap().write_image_data(&rgb).unwrap();
        }
        stimuli.push(FrameSet {
            id: stimulus.id.clone(),
            frames: n,
            frame_rate_hz: 12.0,
            width: w,
            height: h,
            content_key: format!("test-key-{s}"),
        });
    }
    StimulusSet {
        dir: dir.to_owned(),
        stimuli,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chromium_completes_a_session_by_keyboard() {
    let Some(chromium) = chromium() else { return };
    session_by_keyboard(&chromium, "original", None, "P05").await;
}

/// A two-alternative forced choice (`[scale] points = 2`): key 1 is the second stimulus (−1),
/// key 2 the first (+1), and the export holds no 0. The id has no trailing digits, so the
/// server numbers it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chromium_completes_a_forced_choice_session_by_keyboard() {
    let Some(chromium) = chromium() else { return };
    let forced = "[scale]\npoints = 2\nlabels = [\"right more\", \"left more\"]\n\n";
    session_by_keyboard(&chromium, "haga", Some(forced), "prolificAbc").await;
}

/// Drives a whole session of the bundled experiment under `method` (its `[scale]` table
/// replaced by `scale` when given) for participant `id`, and checks the export against what
/// was typed.
async fn session_by_keyboard(chromium: &Path, method: &str, scale: Option<&str>, id: &str) {
    let dir = tempfile::tempdir().unwrap();
    let experiment = experiment(&dir.path().join("exp"), Some((method, Some(3))));
    let experiment = match scale {
        None => experiment,
        Some(scale) => {
            let path = dir.path().join("exp/experiment.toml");
            let text = std::fs::read_to_string(&path).unwrap();
            let start = text.find("[scale]").unwrap();
            let end = start + text[start..].find("[presentation]").unwrap();
            std::fs::write(&path, format!("{}{scale}{}", &text[..start], &text[end..])).unwrap();
            lacelab_session::Experiment::load_dir(&dir.path().join("exp")).unwrap()
        }
    };
    let set = frames(&dir.path().join("baked"), &experiment);
    let mut settings = OnlineSettings::default();
    settings.completion.code = Some("BROWSER1".into());
    let url = format!("sqlite://{}", dir.path().join("r.db").display());
    let store = Store::open(&url).await.unwrap();
    store.bind_experiment(&experiment).await.unwrap();
    let state = Arc::new(AppState::new(
        experiment.clone(),
        settings,
        store,
        Some(set),
        TOKEN.into(),
    ));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let s = state.clone();
    let server =
        tokio::spawn(
            async move { lacelab_server::serve(listener, s, std::future::pending()).await },
        );

    // What is typed: digit keys per row (1 = most negative … the last = most positive). The
    // schedule is read back once the page has enrolled the participant (the server may have
    // numbered the id).
    let choices = experiment.scale().ratings();
    let n_rows = experiment.word_pairs().len();
    let digits = |k: usize| -> Vec<u32> {
        (0..n_rows)
            .map(|r| ((k * 3 + r * 2) % choices.len()) as u32 + 1)
            .collect()
    };
    let n_trials = lacelab_session::Schedule::for_judge(
        &experiment,
        &lacelab_session::ParticipantId::new(id).unwrap(),
        1,
    )
    .len();
    let plan = serde_json::json!({
        "practice": (0..experiment.practice().len()).map(|k| digits(100 + k)).collect::<Vec<_>>(),
        "trials": (0..n_trials).map(digits).collect::<Vec<_>>(),
    });
    let out = dir.path().join("browser");
    std::fs::create_dir_all(&out).unwrap();
    let plan_path = dir.path().join("plan.json");
    std::fs::write(&plan_path, plan.to_string()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/drive.py");
    let page = format!("http://{addr}/?PROLIFIC_PID={id}");
    let status = tokio::task::spawn_blocking({
        let (chromium, out, plan_path) = (chromium.to_owned(), out.clone(), plan_path.clone());
        move || {
            std::process::Command::new("/usr/bin/python3")
                .arg(script)
                .arg(chromium)
                .arg(page)
                .arg(plan_path)
                .arg(out)
                .status()
        }
    })
    .await
    .unwrap()
    .unwrap();
    if let Ok(keep) = std::env::var("LACELAB_BROWSER_SHOTS") {
        for f in ["consent.png", "trial.png", "done.png", "failure.png"] {
            let _ = std::fs::copy(out.join(f), Path::new(&keep).join(f));
        }
    }
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap_or_default())
            .unwrap_or(serde_json::Value::Null);
    assert!(status.success(), "the browser session failed: {result}");
    assert_eq!(
        result["errors"],
        serde_json::json!([]),
        "the page raised errors"
    );
    assert_eq!(
        result["code"], "BROWSER1",
        "completion code shown at the end"
    );

    // The export holds exactly what was typed, trial by trial (the practice is not recorded).
    let export = dir.path().join("export");
    let exported = lacelab_server::export::export(&state.store, &experiment, &export)
        .await
        .unwrap();
    assert_eq!(exported.len(), 1);
    assert!(exported[0].complete);
    let csv = std::fs::read_to_string(&exported[0].csv).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    let row = state.store.participant(id).await.unwrap().unwrap();
    let schedule = lacelab_server::store::schedule_of(&experiment, &row).unwrap();
    assert_eq!(rows.len(), schedule.len() * n_rows);
    for (k, trial) in rows.chunks(n_rows).enumerate() {
        let pair = schedule.trials()[k];
        assert_eq!(trial[0][2], experiment.stimuli()[pair.first].id);
        assert_eq!(trial[0][3], experiment.stimuli()[pair.second].id);
        for (r, row) in trial.iter().enumerate() {
            assert_eq!(row[0], id);
            assert_eq!(row[1], (k + 1).to_string());
            assert_eq!(row[4], experiment.word_pairs()[r].id);
            let typed = choices[digits(k)[r] as usize - 1];
            assert_eq!(row[5], typed.to_string(), "trial {} row {r}", k + 1);
            assert!(row[7].parse::<u32>().is_ok(), "response_ms measured");
        }
    }
    // Each trial came with the page's presentation record: frames drawn from the baked set.
    for (k, json) in state.store.presentations_of(id).await.unwrap() {
        let p: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(p["frames_shown"].as_u64().unwrap() > 0, "trial {k}: {p}");
        assert_eq!(
            p["max_skew_frames"], 0,
            "trial {k}: one clock for both views"
        );
        assert!(p["refresh_hz"].as_f64().unwrap() > 0.0, "trial {k}: {p}");
    }
    server.abort();
}

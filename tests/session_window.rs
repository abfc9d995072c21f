//! The rating window driven as a participant's keyboard drives it: `lacelab session` on a bare
//! Xvfb server, keys sent through X11 by `xdotool` (XTEST, as a real keyboard), through a short
//! experiment (four trials, a break after two): setup by keyboard, one trial typed at a human
//! pace, the others in bursts 15 ms apart (faster than the window draws on the software
//! adapter), Enter on the break and on the done screen. The CSV must hold exactly what was
//! typed, each trial once, and the window must close by itself.
//!
//! Needs `Xvfb` (Debian xvfb), `xdotool` and `xwininfo` (x11-utils); without them the test says
//! it was skipped, unless LACELAB_REQUIRE_XDOTOOL=1 (set by .ci/run) makes that a failure.
//! LACELAB_KEEP_SESSION_SCREENSHOT=FILE keeps a screenshot of the trial screen (ImageMagick's
//! `import`, when installed).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn lacelab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lacelab"))
}

fn have(tool: &str, arg: &str) -> bool {
    Command::new(tool)
        .arg(arg)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok()
}

/// Kills the child on drop (a failing assertion must not leave an X server or window behind).
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts Xvfb on a free display; returns it and the display name.
fn start_xvfb() -> (Reaped, String) {
    let mut child = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "1400x1000x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("Xvfb");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("display number");
    let display = format!(":{}", line.trim());
    (Reaped(child), display)
}

/// The id of the rating window, once it is mapped (no window manager: found in the tree).
fn find_window(display: &str, timeout: Duration) -> Option<String> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        let out = Command::new("xwininfo")
            .args(["-root", "-tree"])
            .env("DISPLAY", display)
            .output()
            .ok()?;
        let text = String::from_utf8_lossy(&out.stdout);
        if let Some(line) = text.lines().find(|l| l.contains("rating session")) {
            return line.split_whitespace().next().map(str::to_owned);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    None
}

fn xdotool(display: &str, args: &[&str]) {
    let status = Command::new("xdotool")
        .args(args)
        .env("DISPLAY", display)
        .status()
        .expect("xdotool");
    assert!(status.success(), "xdotool {args:?} failed");
}

/// What the (ended) process wrote to stderr.
fn stderr_of(child: &mut Child) -> String {
    let mut text = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut text);
    }
    text
}

/// Gives `window` the keyboard focus (no window manager does; it fails with BadMatch until the
/// window is viewable, so it is retried).
fn focus(display: &str, window: &str) {
    let t0 = Instant::now();
    while !Command::new("xdotool")
        .args(["windowfocus", window])
        .env("DISPLAY", display)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
    {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "cannot focus window {window}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Sends `keys` (xdotool key names) `delay_ms` apart to `window`, focused first.
fn type_keys(display: &str, window: &str, delay_ms: u32, keys: &[String]) {
    focus(display, window);
    let delay = delay_ms.to_string();
    let mut args = vec!["key", "--delay", delay.as_str()];
    args.extend(keys.iter().map(String::as_str));
    xdotool(display, &args);
}

/// One trial: a digit per row with ↓ between, then Enter.
fn trial_keys(digits: &[u8]) -> Vec<String> {
    let mut keys = Vec::new();
    for (k, d) in digits.iter().enumerate() {
        if k > 0 {
            keys.push("Down".to_owned());
        }
        keys.push(d.to_string());
    }
    keys.push("Return".to_owned());
    keys
}

/// Waits until the screen stops changing for a second: the stimulus check (a spinner) is over
/// and the setup screen waits for its keys; keys sent earlier would be lost. Screens are taken
/// with ImageMagick's `import` (.ci/run installs it); without it, a fixed 5 s.
fn wait_until_still(display: &str, timeout: Duration) {
    let grab = || {
        Command::new("import")
            .args(["-window", "root", "rgb:-"])
            .env("DISPLAY", display)
            .stderr(Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| o.stdout)
    };
    let Some(mut last) = grab() else {
        std::thread::sleep(Duration::from_secs(5));
        return;
    };
    let t0 = Instant::now();
    let mut still_since = Instant::now();
    while t0.elapsed() < timeout {
        std::thread::sleep(Duration::from_millis(250));
        let Some(now) = grab() else { return };
        if now != last {
            still_since = Instant::now();
            last = now;
        } else if still_since.elapsed() >= Duration::from_secs(1) {
            return;
        }
    }
}

/// With LACELAB_KEEP_SESSION_SCREENSHOT=FILE: the screen as FILE with `-what` before its
/// extension (ImageMagick's `import`, when installed).
fn screenshot(display: &str, what: &str) {
    let Ok(keep) = std::env::var("LACELAB_KEEP_SESSION_SCREENSHOT") else {
        return;
    };
    let path = Path::new(&keep);
    let name = format!(
        "{}-{what}.png",
        path.file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("session")
    );
    let _ = Command::new("import")
        .args(["-window", "root"])
        .arg(path.with_file_name(name))
        .env("DISPLAY", display)
        .status();
}

fn ratings(csv: &Path) -> Vec<Vec<i32>> {
    let text = std::fs::read_to_string(csv).unwrap_or_default();
    let rows: Vec<i32> = text
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .nth(5)
                .and_then(|r| r.parse().ok())
                .expect("rating")
        })
        .collect();
    rows.chunks(10).map(<[i32]>::to_vec).collect()
}

/// Waits until the CSV holds `n` trials (or the time is up), returns what it holds.
fn wait_for_trials(csv: &Path, n: usize, timeout: Duration) -> Vec<Vec<i32>> {
    let t0 = Instant::now();
    loop {
        let got = ratings(csv);
        if got.len() >= n || t0.elapsed() > timeout {
            return got;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
#[allow(clippy::print_stderr)] // a skipped test says why
fn typed_keys_reach_the_csv_exactly_once_through_a_real_window() {
    let missing: Vec<&str> = [
        ("Xvfb", "-help"),
        ("xdotool", "version"),
        ("xwininfo", "-version"),
    ]
    .into_iter()
    .filter(|(tool, arg)| !have(tool, arg))
    .map(|(tool, _)| tool)
    .collect();
    if !missing.is_empty() {
        assert!(
            std::env::var("LACELAB_REQUIRE_XDOTOOL").as_deref() != Ok("1"),
            "{missing:?} missing although .ci/run installs xvfb, xdotool and x11-utils"
        );
        eprintln!("skipped: {missing:?} not installed (Debian packages xvfb, xdotool, x11-utils)");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let exp = dir.path().join("experiment");
    let data = dir.path().join("data");
    lacelab_session::bundled::write_to(&exp).expect("bundled");
    // Four trials (the original method deals four pairs to this judge), a break after two,
    // no practice.
    let toml = exp.join("experiment.toml");
    let text = std::fs::read_to_string(&toml).expect("read");
    let text = text
        .replace(
            "method = \"ura\"",
            "method = \"original\"\npairs_per_judge = 4",
        )
        .replace("break_every = 14", "break_every = 2")
        .replace(
            "practice = [[\"S1\", \"S8\"], [\"S3\", \"S6\"]]",
            "practice = []",
        );
    std::fs::write(&toml, text).expect("write");
    let bake = lacelab()
        .arg("bake")
        .arg(&exp)
        .args([
            "--quick", "--path", "accurate", "--size", "64x48", "--loop-s", "0.6",
        ])
        .output()
        .expect("bake");
    assert!(
        bake.status.success(),
        "{}",
        String::from_utf8_lossy(&bake.stderr)
    );

    let (_xvfb, display) = start_xvfb();
    let window = lacelab()
        .arg("session")
        .arg(&exp)
        .arg("--data")
        .arg(&data)
        .args(["--participant", "P21"])
        .env("DISPLAY", &display)
        .env("XDG_RUNTIME_DIR", dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("lacelab session");
    let mut window = Reaped(window);
    let Some(id) = find_window(&display, Duration::from_secs(90)) else {
        let _ = window.0.kill();
        panic!("no rating window appeared: {}", stderr_of(&mut window.0));
    };
    focus(&display, &id);
    wait_until_still(&display, Duration::from_secs(60));

    // Setup by keyboard: the id is pre-filled; Tab through id, age band and gender to the
    // consent box, Space ticks it, Enter starts; Enter again begins the trials. (egui moves the
    // widget focus once per pass, so these go at a human pace.)
    type_keys(
        &display,
        &id,
        300,
        &["Tab", "Tab", "Tab", "Tab", "space", "Return"].map(String::from),
    );
    let csv = data.join("P21.csv");
    let t0 = Instant::now();
    while !csv.exists() {
        if t0.elapsed() > Duration::from_secs(19) {
            screenshot(&display, "setup");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "setup by keyboard did not start"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    type_keys(&display, &id, 100, &["Return".to_owned()]);
    std::thread::sleep(Duration::from_secs(1));
    screenshot(&display, "trial");

    let typed: [[u8; 10]; 4] = [
        [4, 2, 5, 1, 3, 5, 5, 1, 2, 4],
        [1, 1, 2, 3, 4, 5, 4, 3, 2, 1],
        [3, 4, 5, 1, 2, 3, 4, 5, 1, 2],
        [5, 4, 3, 2, 1, 1, 2, 3, 4, 5],
    ];
    let want: Vec<Vec<i32>> = typed
        .iter()
        .map(|t| t.iter().map(|&d| i32::from(d) - 3).collect())
        .collect();
    // Trial 1 at a human pace, trial 2 as a burst.
    type_keys(&display, &id, 150, &trial_keys(&typed[0]));
    assert_eq!(wait_for_trials(&csv, 1, Duration::from_secs(10)), want[..1]);
    type_keys(&display, &id, 15, &trial_keys(&typed[1]));
    assert_eq!(wait_for_trials(&csv, 2, Duration::from_secs(10)), want[..2]);
    // The break: Enter continues. Then trials 3 and 4 in one burst (typed ahead).
    std::thread::sleep(Duration::from_millis(500));
    type_keys(&display, &id, 100, &["Return".to_owned()]);
    std::thread::sleep(Duration::from_millis(500));
    let mut keys = trial_keys(&typed[2]);
    keys.extend(trial_keys(&typed[3]));
    type_keys(&display, &id, 15, &keys);
    assert_eq!(wait_for_trials(&csv, 4, Duration::from_secs(10)), want);
    // Enter on the done screen closes the window.
    std::thread::sleep(Duration::from_millis(500));
    type_keys(&display, &id, 100, &["Return".to_owned()]);
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = window.0.try_wait().expect("wait") {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the done screen did not close on Enter"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let stderr = stderr_of(&mut window.0);
    assert!(
        status.success(),
        "the window exited with {status}: {stderr}"
    );
    assert_eq!(
        ratings(&csv),
        want,
        "the CSV holds exactly what was typed, once"
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("P21.json")).expect("json"))
            .expect("parse");
    let records = meta["sessions"][0]["presentation"]
        .as_array()
        .expect("records");
    assert_eq!(records.len(), 4, "{meta}");
    assert!(records.iter().all(|r| r["adapter"].is_string()), "{meta}");
}

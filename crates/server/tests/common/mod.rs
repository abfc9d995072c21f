//! Shared test helpers: an experiment in a temporary folder, the stores to run on (SQLite
//! always; PostgreSQL when `LACELAB_TEST_POSTGRES_URL` names a server, required under
//! `LACELAB_REQUIRE_POSTGRES=1`), a server on loopback, and a minimal HTTP/1.1 client that can
//! also drop a connection half way.
#![allow(dead_code, clippy::print_stderr, clippy::unwrap_used)]

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use lacelab_server::{AppState, OnlineSettings, Store};
use lacelab_session::{Experiment, bundled};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The bundled experiment with `method`/`pairs_per_judge` replaced (`None`: unchanged).
pub fn experiment(dir: &Path, method: Option<(&str, Option<u32>)>) -> Experiment {
    bundled::write_to(dir).unwrap();
    if let Some((method, k)) = method {
        let path = dir.join("experiment.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut replacement = format!("method = \"{method}\"\n");
        if let Some(k) = k {
            replacement.push_str(&format!("pairs_per_judge = {k}\n"));
        }
        let start = text.find("method = ").unwrap();
        let end = start + text[start..].find('\n').unwrap() + 1;
        let edited = format!("{}{replacement}{}", &text[..start], &text[end..]);
        std::fs::write(&path, edited).unwrap();
    }
    Experiment::load_dir(dir).unwrap()
}

/// A store under test, with what to drop afterwards.
pub struct TestStore {
    pub label: &'static str,
    pub url: String,
    _dir: Option<tempfile::TempDir>,
}

/// The stores every store test runs on: SQLite, and PostgreSQL when configured (a fresh
/// database each call).
pub async fn stores() -> Vec<TestStore> {
    let dir = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}", dir.path().join("responses.db").display());
    let mut out = vec![TestStore {
        label: "sqlite",
        url,
        _dir: Some(dir),
    }];
    if let Some(url) = postgres_database().await {
        out.push(TestStore {
            label: "postgres",
            url,
            _dir: None,
        });
    }
    out
}

/// A new, empty database on the test PostgreSQL server; `None` (with a note) when there is
/// none and it is not required.
pub async fn postgres_database() -> Option<String> {
    let Ok(admin) = std::env::var("LACELAB_TEST_POSTGRES_URL") else {
        if std::env::var("LACELAB_REQUIRE_POSTGRES").as_deref() == Ok("1") {
            panic!(
                "LACELAB_REQUIRE_POSTGRES=1 but LACELAB_TEST_POSTGRES_URL is not set \
                 (postgres://USER@127.0.0.1:PORT/postgres)"
            );
        }
        eprintln!(
            "skipped the PostgreSQL store: set LACELAB_TEST_POSTGRES_URL to a throw-away server"
        );
        return None;
    };
    sqlx::any::install_default_drivers();
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let name = format!(
        "lacelab_test_{}_{}_{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .subsec_nanos()
    );
    let pool = sqlx::AnyPool::connect(&admin)
        .await
        .unwrap_or_else(|e| panic!("LACELAB_TEST_POSTGRES_URL={admin}: {e}"));
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&pool)
        .await
        .unwrap();
    pool.close().await;
    let base = admin.rsplit_once('/').map_or(admin.as_str(), |(b, _)| b);
    Some(format!("{base}/{name}"))
}

/// A server on an ephemeral loopback port.
pub struct TestServer {
    pub addr: SocketAddr,
    pub state: Arc<AppState>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

pub const TOKEN: &str = "experimenter-token-for-tests";

pub async fn server(experiment: Experiment, settings: OnlineSettings, url: &str) -> TestServer {
    let store = Store::open(url).await.unwrap();
    store.bind_experiment(&experiment).await.unwrap();
    let state = Arc::new(AppState::new(
        experiment,
        settings,
        store,
        None,
        TOKEN.to_owned(),
    ));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let s = state.clone();
    let task = tokio::spawn(async move {
        lacelab_server::serve(listener, s, async move {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    TestServer {
        addr,
        state,
        stop: Some(tx),
        task,
    }
}

impl TestServer {
    pub async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        let _ = self.task.await;
        self.state.store.close().await;
    }
}

/// A response: status, headers (lower-case names), body.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: String,
}

impl Reply {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| panic!("{e}: {}", self.body))
    }
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// One request on a new connection (`Connection: close`).
pub async fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    body: Option<&[u8]>,
    extra: &[(&str, &str)],
) -> std::io::Result<Reply> {
    let mut stream = TcpStream::connect(addr).await?;
    stream.write_all(&head(method, path, body, extra)).await?;
    if let Some(body) = body {
        stream.write_all(body).await?;
    }
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).await?;
    parse_reply(&raw)
}

/// Sends the whole request and closes the connection without reading the answer.
pub async fn send_and_drop(addr: SocketAddr, path: &str, body: &[u8]) -> std::io::Result<()> {
    let mut stream = TcpStream::connect(addr).await?;
    stream
        .write_all(&head("POST", path, Some(body), &[]))
        .await?;
    stream.write_all(body).await?;
    drop(stream);
    Ok(())
}

/// Sends the head and half the body, then closes.
pub async fn send_half(addr: SocketAddr, path: &str, body: &[u8]) -> std::io::Result<()> {
    let mut stream = TcpStream::connect(addr).await?;
    stream
        .write_all(&head("POST", path, Some(body), &[]))
        .await?;
    stream.write_all(&body[..body.len() / 2]).await?;
    drop(stream);
    Ok(())
}

fn head(method: &str, path: &str, body: Option<&[u8]>, extra: &[(&str, &str)]) -> Vec<u8> {
    let mut h = format!("{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n");
    if let Some(body) = body {
        h.push_str(&format!(
            "Content-Type: application/json\r\nContent-Length: {}\r\n",
            body.len()
        ));
    }
    for (k, v) in extra {
        h.push_str(&format!("{k}: {v}\r\n"));
    }
    h.push_str("\r\n");
    h.into_bytes()
}

fn parse_reply(raw: &[u8]) -> std::io::Result<Reply> {
    let bad = |m: &str| std::io::Error::new(std::io::ErrorKind::InvalidData, m.to_owned());
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| bad("no end of headers"))?;
    let head = std::str::from_utf8(&raw[..split]).map_err(|_| bad("head not UTF-8"))?;
    let mut lines = head.split("\r\n");
    let status: u16 = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("no status"))?;
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_owned()))
        .collect();
    let mut body = raw[split + 4..].to_vec();
    if headers
        .iter()
        .any(|(k, v)| k == "transfer-encoding" && v.contains("chunked"))
    {
        body = dechunk(&body).ok_or_else(|| bad("bad chunked body"))?;
    }
    Ok(Reply {
        status,
        headers,
        body: String::from_utf8_lossy(&body).into_owned(),
    })
}

fn dechunk(mut b: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    loop {
        let line_end = b.windows(2).position(|w| w == b"\r\n")?;
        let size =
            usize::from_str_radix(std::str::from_utf8(&b[..line_end]).ok()?.trim(), 16).ok()?;
        b = &b[line_end + 2..];
        if size == 0 {
            return Some(out);
        }
        out.extend_from_slice(b.get(..size)?);
        b = b.get(size + 2..)?;
    }
}

pub mod load;

pub async fn post_json(addr: SocketAddr, path: &str, body: &serde_json::Value) -> Reply {
    let bytes = serde_json::to_vec(body).unwrap();
    request(addr, "POST", path, Some(&bytes), &[])
        .await
        .unwrap()
}

/// The ratings a participant "means" for trial `k`: a fixed function of (id, k, word pair),
/// so a check can recompute them.
pub fn intended(experiment: &Experiment, participant: &str, k: usize) -> serde_json::Value {
    let max = experiment.scale().max() as i64;
    let mut map = serde_json::Map::new();
    for (w, wp) in experiment.word_pairs().iter().enumerate() {
        let h = participant
            .bytes()
            .fold(k as i64 * 31 + w as i64 * 7, |a, b| a * 131 + b as i64)
            .rem_euclid(2 * max + 1);
        map.insert(wp.id.clone(), serde_json::json!(h - max));
    }
    serde_json::Value::Object(map)
}

//! The HTTP side: the embedded participant page, the baked frames, the participant API and
//! the experimenter's progress view. Handlers only translate: every rule lives in the session
//! crate (schedules, ids, ratings) or the store (position, exactly once).

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use lacelab_session::stored::{RatingError, ordered_ratings};
use lacelab_session::{Experiment, JudgeNumbers, Method, ParticipantId, Schedule};
use serde::Serialize;

use crate::body::{MAX_BODY, parse_start, parse_trial};
use crate::settings::{OnlineSettings, Returning};
use crate::store::{NewTrial, ParticipantRow, Store, StoreError, Stored, now_ms, schedule_of};

/// One baked stimulus the page may load: frames `DIR/<id>/frame-NNNN.png`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameSet {
    pub id: String,
    pub frames: usize,
    pub frame_rate_hz: f64,
    pub width: u32,
    pub height: u32,
    pub content_key: String,
}

/// The baked stimulus set the server shows.
#[derive(Debug, Clone, PartialEq)]
pub struct StimulusSet {
    pub dir: PathBuf,
    pub stimuli: Vec<FrameSet>,
}

/// Requests per participant per second allowed on average, and the burst above it.
const RATE_PER_S: f64 = 10.0;
const RATE_BURST: f64 = 40.0;

/// Everything a handler needs.
pub struct AppState {
    pub experiment: Experiment,
    pub settings: OnlineSettings,
    pub store: Store,
    pub stimuli: Option<StimulusSet>,
    /// Bearer token of the experimenter endpoints.
    pub experimenter_token: String,
    rate: Mutex<HashMap<String, (f64, Instant)>>,
}

impl AppState {
    pub fn new(
        experiment: Experiment,
        settings: OnlineSettings,
        store: Store,
        stimuli: Option<StimulusSet>,
        experimenter_token: String,
    ) -> AppState {
        AppState {
            experiment,
            settings,
            store,
            stimuli,
            experimenter_token,
            rate: Mutex::new(HashMap::new()),
        }
    }

    /// The shown stimuli's content keys as a JSON object (stimulus id → key).
    fn stimulus_keys(&self) -> String {
        let keys: std::collections::BTreeMap<&str, &str> = self
            .stimuli
            .iter()
            .flat_map(|s| &s.stimuli)
            .map(|f| (f.id.as_str(), f.content_key.as_str()))
            .collect();
        serde_json::to_string(&keys).unwrap_or_else(|_| "{}".into())
    }

    /// Token bucket per participant id: `false` when the participant is over the limit.
    fn allow(&self, participant: &str) -> bool {
        let Ok(mut map) = self.rate.lock() else {
            return true;
        };
        let now = Instant::now();
        if map.len() > 100_000 {
            map.retain(|_, (_, t)| now.duration_since(*t).as_secs() < 60);
        }
        let (tokens, last) = map
            .entry(participant.to_owned())
            .or_insert((RATE_BURST, now));
        *tokens = (*tokens + now.duration_since(*last).as_secs_f64() * RATE_PER_S).min(RATE_BURST);
        *last = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// A refusal or failure, as the client sees it: a status and a message that names the
/// problem in the client's terms. Internal failures are logged and answered without detail.
#[derive(Debug)]
pub enum ApiError {
    BadRequest(String),
    Unauthorized,
    NotFound(String),
    Conflict(String),
    Gone(String),
    TooLarge,
    TooMany,
    Internal(String),
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        ApiError::Internal(e.to_string())
    }
}

#[derive(Serialize)]
struct ErrorBody<'a> {
    error: &'a str,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, message) = match &self {
            ApiError::BadRequest(m) => (StatusCode::BAD_REQUEST, m.as_str()),
            ApiError::Unauthorized => (
                StatusCode::UNAUTHORIZED,
                "this needs the experimenter token (Authorization: Bearer …)",
            ),
            ApiError::NotFound(m) => (StatusCode::NOT_FOUND, m.as_str()),
            ApiError::Conflict(m) => (StatusCode::CONFLICT, m.as_str()),
            ApiError::Gone(m) => (StatusCode::GONE, m.as_str()),
            ApiError::TooLarge => (
                StatusCode::PAYLOAD_TOO_LARGE,
                "request body over the limit of 16384 bytes",
            ),
            ApiError::TooMany => (
                StatusCode::TOO_MANY_REQUESTS,
                "too many requests for this participant; wait a moment",
            ),
            ApiError::Internal(detail) => {
                log_internal(detail);
                (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "the server could not complete this request; nothing was stored, try again",
                )
            }
        };
        (status, axum::Json(ErrorBody { error: message })).into_response()
    }
}

#[allow(clippy::print_stderr)]
fn log_internal(detail: &str) {
    eprintln!("lacelab serve: internal error: {detail}");
}

/// The embedded participant page: (path, content type, bytes). Nothing else is served as a
/// file, and no path from a request reaches the file system.
const STATIC: &[(&str, &str, &[u8])] = &[
    (
        "index.html",
        "text/html; charset=utf-8",
        include_bytes!("../static/index.html"),
    ),
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../static/app.js"),
    ),
    (
        "style.css",
        "text/css; charset=utf-8",
        include_bytes!("../static/style.css"),
    ),
    (
        "experimenter.html",
        "text/html; charset=utf-8",
        include_bytes!("../static/experimenter.html"),
    ),
    (
        "experimenter.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../static/experimenter.js"),
    ),
];

/// Content-Security-Policy of every response: scripts and styles only from the server's own
/// files (no inline script), nothing from elsewhere, never framed.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; \
                       connect-src 'self'; base-uri 'none'; form-action 'none'; \
                       frame-ancestors 'none'";

async fn security_headers(
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let mut response = next.run(request).await;
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(
        "cross-origin-opener-policy",
        HeaderValue::from_static("same-origin"),
    );
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

/// The whole application.
pub fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/static/{name}", get(static_file))
        .route("/stimuli/{id}/{frame}", get(frame))
        .route("/api/config", get(config))
        .route("/api/start", post(start))
        .route("/api/trial", post(trial))
        .route("/api/progress", get(progress))
        .route("/api/scales", get(scales))
        .route("/experimenter", get(experimenter_page))
        // Browsers ask for it on their own; there is none.
        .route("/favicon.ico", get(|| async { StatusCode::NO_CONTENT }))
        .fallback(|| async { ApiError::NotFound("no such page".into()) })
        .layer(axum::middleware::from_fn(security_headers))
        // The handlers read the body themselves and refuse more than MAX_BODY with a 413;
        // axum's own limit stops a client streaming far more than that first.
        .layer(DefaultBodyLimit::max(MAX_BODY + 1))
        .with_state(state)
}

fn embedded(name: &str) -> Option<Response> {
    STATIC
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, ty, bytes)| {
            (
                [
                    (header::CONTENT_TYPE, HeaderValue::from_static(ty)),
                    (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
                ],
                Body::from(*bytes),
            )
                .into_response()
        })
}

async fn index() -> Response {
    embedded("index.html").unwrap_or_else(|| ApiError::NotFound("no page".into()).into_response())
}

async fn experimenter_page() -> Response {
    embedded("experimenter.html")
        .unwrap_or_else(|| ApiError::NotFound("no page".into()).into_response())
}

async fn static_file(Path(name): Path<String>) -> Response {
    embedded(&name)
        .unwrap_or_else(|| ApiError::NotFound(format!("no file `{name}`")).into_response())
}

/// `GET /stimuli/<id>/frame-NNNN.png`: the id must be one of the set's stimuli and the number
/// one of its frames; the path read is built from the set's own values only.
async fn frame(
    State(state): State<Arc<AppState>>,
    Path((id, frame)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let not_found = || ApiError::NotFound("no such frame".into());
    let set = state.stimuli.as_ref().ok_or_else(not_found)?;
    let entry = set
        .stimuli
        .iter()
        .find(|s| s.id == id)
        .ok_or_else(not_found)?;
    let k: usize = frame
        .strip_prefix("frame-")
        .and_then(|f| f.strip_suffix(".png"))
        .filter(|n| n.len() == 4 && n.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|n| n.parse().ok())
        .ok_or_else(not_found)?;
    if k >= entry.frames {
        return Err(not_found());
    }
    let path = set.dir.join(&entry.id).join(format!("frame-{k:04}.png"));
    let bytes = tokio::fs::read(&path)
        .await
        .map_err(|e| ApiError::Internal(format!("{}: {e}", path.display())))?;
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static("image/png")),
            // Content-addressed by the set: a rebake changes the manifest, not these URLs, so
            // the browser revalidates within an hour.
            (
                header::CACHE_CONTROL,
                HeaderValue::from_static("private, max-age=3600"),
            ),
        ],
        bytes,
    )
        .into_response())
}

/// The body, or why it cannot be read (over the limit, cut off) in the API's own terms.
fn read_body(body: Result<Bytes, BytesRejection>) -> Result<Bytes, ApiError> {
    match body {
        Ok(b) if b.len() > MAX_BODY => Err(ApiError::TooLarge),
        Ok(b) => Ok(b),
        Err(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(ApiError::TooLarge),
        Err(_) => Err(ApiError::BadRequest(
            "the request body could not be read".into(),
        )),
    }
}

fn participant_id(id: &str) -> Result<ParticipantId, ApiError> {
    ParticipantId::new(id).map_err(|e| ApiError::BadRequest(e.to_string()))
}

/// The schedule `id`'s trials are checked against. Computed from the id alone where its
/// trailing digits are the judge number (or the method deals none), so storing a trial needs
/// no extra read; from the stored row where the server assigned the number. `None`: an
/// unknown participant whose schedule depends on a number not yet assigned.
async fn trial_schedule(
    state: &AppState,
    id: &ParticipantId,
) -> Result<Option<Schedule>, ApiError> {
    let experiment = &state.experiment;
    let assigned = experiment.method() != Method::Ura
        && (state.settings.participants.judge_numbers == JudgeNumbers::Enrolment
            || id.judge_number().is_none());
    if !assigned {
        return Ok(Some(
            Schedule::new(experiment, id).map_err(|e| ApiError::BadRequest(e.to_string()))?,
        ));
    }
    match state.store.participant(id.as_str()).await? {
        Some(row) => Ok(Some(schedule_of(experiment, &row)?)),
        None => Ok(None),
    }
}

fn new_token() -> String {
    use rand::Rng;
    let bytes: [u8; 16] = rand::rng().random();
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A random experimenter token (printed at start).
pub fn new_experimenter_token() -> String {
    new_token()
}

#[derive(Serialize)]
struct ConfigOut<'a> {
    title: &'a str,
    consent: &'a str,
    id_parameters: &'a [String],
}

/// `GET /api/config`: what the page needs before a participant is known.
async fn config(State(state): State<Arc<AppState>>) -> Response {
    axum::Json(ConfigOut {
        title: state.experiment.title(),
        consent: state.experiment.consent(),
        id_parameters: &state.settings.participants.id_parameters,
    })
    .into_response()
}

#[derive(Serialize)]
struct PairOut<'a> {
    first: &'a str,
    second: &'a str,
}

#[derive(Serialize)]
struct WordPairOut<'a> {
    id: &'a str,
    positive: &'a str,
    negative: &'a str,
}

#[derive(Serialize)]
struct ExperimentOut<'a> {
    title: &'a str,
    consent: &'a str,
    instructions: &'a str,
    scale_max: i32,
    /// The stored rating of each label, in the labels' order (a forced choice has no 0).
    ratings: Vec<i32>,
    labels: &'a [String],
    word_pairs: Vec<WordPairOut<'a>>,
    break_every: Option<u32>,
    loop_s: f64,
    replays: u32,
    practice: Vec<PairOut<'a>>,
    stimuli: Vec<&'a FrameSet>,
}

#[derive(Serialize)]
struct StartOut<'a> {
    participant: &'a str,
    token: &'a str,
    sitting: u32,
    n_trials: usize,
    next_trial: usize,
    done: bool,
    completion: Option<&'a crate::settings::Completion>,
    trials: Vec<PairOut<'a>>,
    experiment: ExperimentOut<'a>,
}

/// `POST /api/start`: enrol or resume. A start carrying the tab's current token continues
/// its sitting; any other start by a known participant is a return, handled by the policy.
async fn start(
    State(state): State<Arc<AppState>>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = read_body(body)?;
    let body = parse_start(&body).map_err(|e| ApiError::BadRequest(e.0))?;
    let id = participant_id(&body.participant)?;
    if !state.allow(id.as_str()) {
        return Err(ApiError::TooMany);
    }
    for (name, value) in [("age_band", &body.age_band), ("gender", &body.gender)] {
        if let Some(v) = value
            && (v.len() > 32 || v.chars().any(char::is_control))
        {
            return Err(ApiError::BadRequest(format!(
                "{name}: at most 32 characters, no control characters"
            )));
        }
    }
    let experiment = &state.experiment;
    let row = match state.store.participant(id.as_str()).await? {
        None => {
            let token = new_token();
            state
                .store
                .enrol(
                    experiment,
                    &id,
                    state.settings.participants.judge_numbers,
                    &token,
                    body.age_band.as_deref(),
                    body.gender.as_deref(),
                    &state.stimulus_keys(),
                )
                .await?
        }
        Some(row) => returning(&state, row, body.token.as_deref()).await?,
    };
    if row.experiment_hash != experiment.hash() {
        return Err(ApiError::Conflict(
            "this participant took part in another version of the experiment".into(),
        ));
    }
    let schedule = schedule_of(experiment, &row)?;
    let done = row.next_trial >= row.n_trials;
    let stimuli = experiment.stimuli();
    let pair = |first: usize, second: usize| PairOut {
        first: &stimuli[first].id,
        second: &stimuli[second].id,
    };
    let empty = Vec::new();
    let out = StartOut {
        participant: &row.id,
        token: &row.sitting_token,
        sitting: row.sitting,
        n_trials: row.n_trials,
        next_trial: row.next_trial,
        done,
        // Only once every trial is committed.
        completion: done.then_some(&state.settings.completion),
        trials: schedule
            .trials()
            .iter()
            .map(|t| pair(t.first, t.second))
            .collect(),
        experiment: ExperimentOut {
            title: experiment.title(),
            consent: experiment.consent(),
            instructions: experiment.instructions(),
            scale_max: experiment.scale().max(),
            ratings: experiment.scale().ratings(),
            labels: experiment.scale().labels(),
            word_pairs: experiment
                .word_pairs()
                .iter()
                .map(|w| WordPairOut {
                    id: &w.id,
                    positive: &w.positive,
                    negative: &w.negative,
                })
                .collect(),
            break_every: experiment.break_every(),
            loop_s: experiment.presentation().loop_s,
            replays: experiment.presentation().replays,
            practice: experiment
                .practice()
                .iter()
                .map(|&(a, b)| pair(a, b))
                .collect(),
            stimuli: state
                .stimuli
                .as_ref()
                .map_or(&empty, |s| &s.stimuli)
                .iter()
                .collect(),
        },
    };
    Ok(axum::Json(out).into_response())
}

/// A known participant starting again: the same tab continues; otherwise the resume policy.
async fn returning(
    state: &AppState,
    row: ParticipantRow,
    token: Option<&str>,
) -> Result<ParticipantRow, ApiError> {
    let done = row.next_trial >= row.n_trials;
    if done || token == Some(row.sitting_token.as_str()) {
        return Ok(row);
    }
    let policy = &state.settings.resume;
    if row.next_trial > 0 {
        match policy.returning {
            Returning::Refuse => {
                return Err(ApiError::Conflict(format!(
                    "participant {} has already started this experiment and may not start again",
                    row.id
                )));
            }
            // Starting over needs no resume window: nothing of the earlier run continues.
            Returning::Restart => {
                return Ok(state
                    .store
                    .restart(&row.id, &new_token(), &state.stimulus_keys())
                    .await?);
            }
            Returning::Resume => {}
        }
        let idle_h = (now_ms() - row.last_seen_ms) as f64 / 3_600_000.0;
        if idle_h > policy.within_hours {
            return Err(ApiError::Gone(format!(
                "participant {}'s session was left {idle_h:.1} hours ago; it may be resumed \
                 within {} hours only",
                row.id, policy.within_hours
            )));
        }
    }
    Ok(state
        .store
        .new_sitting(&row.id, &new_token(), &state.stimulus_keys())
        .await?)
}

#[derive(Serialize)]
struct TrialOut {
    /// 0-based index of the trial stored.
    stored: usize,
    next_trial: usize,
    done: bool,
    completion: Option<crate::settings::Completion>,
}

/// `POST /api/trial`: store one trial exactly once; the answer comes after the commit.
async fn trial(
    State(state): State<Arc<AppState>>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let body = read_body(body)?;
    let body = parse_trial(&body).map_err(|e| ApiError::BadRequest(e.0))?;
    let id = participant_id(&body.participant)?;
    if !state.allow(id.as_str()) {
        return Err(ApiError::TooMany);
    }
    let Some(schedule) = trial_schedule(&state, &id).await? else {
        return Err(unknown_participant(&id));
    };
    let n_trials = schedule.len();
    let index = usize::try_from(body.trial)
        .ok()
        .filter(|&i| i < n_trials)
        .ok_or_else(|| {
            ApiError::BadRequest(
                RatingError::NoSuchTrial {
                    index: body.trial.min(usize::MAX as u64) as usize,
                    n_trials,
                }
                .to_string(),
            )
        })?;
    let ratings = ordered_ratings(
        &state.experiment,
        body.ratings.iter().map(|(k, &v)| (k.as_str(), v)),
    )
    .map_err(|e| ApiError::BadRequest(format!("trial {}: {e}", index + 1)))?;
    let presentation = match &body.presentation {
        Some(p) => serde_json::to_string(p).map_err(|e| ApiError::Internal(e.to_string()))?,
        None => "null".to_owned(),
    };
    let new = NewTrial {
        index,
        ratings: &ratings,
        response_ms: body.response_ms,
        presentation: &presentation,
    };
    let outcome = state
        .store
        .store_trial(&state.experiment, &schedule, &body.token, &new)
        .await?;
    match outcome {
        Stored::Accepted | Stored::Duplicate => {
            let done = index + 1 == n_trials;
            Ok(axum::Json(TrialOut {
                stored: index,
                next_trial: index + 1,
                done,
                completion: done.then(|| state.settings.completion.clone()),
            })
            .into_response())
        }
        Stored::ConflictingDuplicate => Err(ApiError::Conflict(format!(
            "trial {} was already answered with other ratings; nothing was changed",
            index + 1
        ))),
        Stored::WrongTrial { expected } => Err(ApiError::Conflict(format!(
            "trial {} is not the next one: the next trial is {}; nothing was changed",
            index + 1,
            expected + 1
        ))),
        Stored::StaleSitting => Err(ApiError::Conflict(
            "this session was continued in another window; reload the page".into(),
        )),
        Stored::UnknownParticipant => Err(unknown_participant(&id)),
    }
}

fn unknown_participant(id: &ParticipantId) -> ApiError {
    ApiError::NotFound(format!(
        "unknown participant `{id}`: open the start page first"
    ))
}

#[derive(Serialize)]
struct ProgressRow {
    participant: String,
    answered: usize,
    n_trials: usize,
    sittings: u32,
    completed_at: Option<String>,
    /// Trials whose presentation record shows dropped frames or views out of step.
    flagged_trials: Vec<usize>,
}

#[derive(Serialize)]
struct ProgressOut {
    experiment: String,
    participants: Vec<ProgressRow>,
    /// Mean rating per (word pair, stimulus): +r for the first, −r for the second stimulus
    /// of each judgement (a quick look, not the analysis).
    mean_scores: Vec<(String, Vec<(String, f64)>)>,
}

fn authorised(state: &AppState, headers: &HeaderMap) -> bool {
    let expected = format!("Bearer {}", state.experimenter_token);
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| constant_time_eq(v.as_bytes(), expected.as_bytes()))
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// `GET /api/progress` (experimenter token): progress per participant, flagged trials, and
/// mean scores so far.
async fn progress(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    if !authorised(&state, &headers) {
        return Err(ApiError::Unauthorized);
    }
    let experiment = &state.experiment;
    let n_pairs = experiment.word_pairs().len();
    let n_stimuli = experiment.stimuli().len();
    let mut sums = vec![vec![(0.0f64, 0u32); n_stimuli]; n_pairs];
    let mut rows = Vec::new();
    for p in state.store.participants().await? {
        let flagged = state
            .store
            .presentations_of(&p.id)
            .await?
            .into_iter()
            .filter(|(_, json)| {
                serde_json::from_str::<crate::body::Presentation>(json)
                    .is_ok_and(|r| r.frames_dropped > 0 || r.max_skew_frames > 1)
            })
            .map(|(k, _)| k + 1)
            .collect();
        if let Ok(schedule) = schedule_of(experiment, &p) {
            for t in state.store.trials_of(&p.id).await? {
                let Some(pair) = schedule.trials().get(t.index) else {
                    continue;
                };
                for (w, &r) in t.ratings.iter().enumerate().take(n_pairs) {
                    sums[w][pair.first].0 += f64::from(r);
                    sums[w][pair.first].1 += 1;
                    sums[w][pair.second].0 -= f64::from(r);
                    sums[w][pair.second].1 += 1;
                }
            }
        }
        rows.push(ProgressRow {
            participant: p.id,
            answered: p.next_trial,
            n_trials: p.n_trials,
            sittings: p.sitting,
            completed_at: p.completed_at,
            flagged_trials: flagged,
        });
    }
    let mean_scores = experiment
        .word_pairs()
        .iter()
        .zip(&sums)
        .map(|(w, per)| {
            let scores = experiment
                .stimuli()
                .iter()
                .zip(per)
                .filter(|(_, (_, n))| *n > 0)
                .map(|(s, (sum, n))| (s.id.clone(), sum / f64::from(*n)))
                .collect();
            (w.id.clone(), scores)
        })
        .collect();
    Ok(axum::Json(ProgressOut {
        experiment: experiment.id().to_owned(),
        participants: rows,
        mean_scores,
    })
    .into_response())
}

#[derive(Serialize)]
struct WordPairScaleOut {
    word_pair: String,
    /// Scheffé scale value per stimulus (null for a stimulus without judgements).
    scale_values: std::collections::BTreeMap<String, Option<f64>>,
    /// The yardstick: the least difference of two scale values significant at 5 % and 1 %.
    yardstick_05: Option<f64>,
    yardstick_01: Option<f64>,
    n_participants: usize,
    n_judgements: usize,
}

#[derive(Serialize)]
struct ScalesOut {
    method: String,
    judgements: usize,
    scales: Vec<WordPairScaleOut>,
    /// Why there are no scale values yet (no judgements, or the analysis refused the data).
    note: Option<String>,
}

/// Every stored judgement as the rows of one responses CSV: the export's rows, participant
/// after participant, under one header.
async fn responses_csv(state: &AppState) -> Result<(String, usize), ApiError> {
    let experiment = &state.experiment;
    let mut rows = Vec::new();
    for p in state.store.participants().await? {
        if p.experiment_hash != experiment.hash() {
            continue;
        }
        let Ok(schedule) = schedule_of(experiment, &p) else {
            continue;
        };
        for t in state.store.trials_of(&p.id).await? {
            rows.extend(
                lacelab_session::stored::trial_rows(experiment, &schedule, &t)
                    .map_err(|e| ApiError::Internal(e.to_string()))?,
            );
        }
    }
    let mut text = Vec::new();
    lacelab_session::write_responses_csv(&rows, &mut text)
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let text = String::from_utf8(text).map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((text, rows.len()))
}

/// `GET /api/scales` (experimenter token): Scheffé scale values and yardsticks per word pair
/// from every judgement stored so far, by the same analysis as `lacelab analyze` (the
/// experiment's method and stimulus order, its declared scale).
async fn scales(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    if !authorised(&state, &headers) {
        return Err(ApiError::Unauthorized);
    }
    let (csv, judgements) = responses_csv(&state).await?;
    let experiment = state.experiment.clone();
    let analysed = tokio::task::spawn_blocking(move || analyse_csv(&experiment, &csv))
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let method = state.experiment.method().name().to_owned();
    let out = match (judgements, analysed) {
        (0, _) => ScalesOut {
            method,
            judgements,
            scales: Vec::new(),
            note: Some("no judgements stored yet".into()),
        },
        (_, Err(note)) => ScalesOut {
            method,
            judgements,
            scales: Vec::new(),
            note: Some(note),
        },
        (_, Ok(analysis)) => ScalesOut {
            method: analysis.method.to_string(),
            judgements,
            scales: analysis
                .scales
                .into_iter()
                .map(|w| WordPairScaleOut {
                    word_pair: w.word_pair,
                    scale_values: w.scale_values,
                    yardstick_05: w.yardstick.at_05,
                    yardstick_01: w.yardstick.at_01,
                    n_participants: w.n_participants,
                    n_judgements: w.n_judgements,
                })
                .collect(),
            note: None,
        },
    };
    Ok(axum::Json(out).into_response())
}

/// The Scheffé analysis of a responses CSV under the experiment's method, stimuli and scale.
pub fn analyse_csv(
    experiment: &Experiment,
    csv: &str,
) -> Result<lacelab_analysis::Analysis, String> {
    let read = lacelab_analysis::ReadOptions {
        scale: Some(lacelab_analysis::Scale {
            half_width: experiment.scale().max(),
        }),
        duplicates: Default::default(),
    };
    let responses = lacelab_analysis::parse_responses_csv(csv.as_bytes(), "store", &read)
        .map_err(|e| e.to_string())?;
    let options = lacelab_analysis::AnalysisOptions {
        method: Some(experiment.method()),
        stimuli: Some(experiment.stimuli().iter().map(|s| s.id.clone()).collect()),
        force_least_squares: false,
    };
    lacelab_analysis::analyse(&responses, &options).map_err(|e| e.to_string())
}

/// Serves `app` on `listener` until `shutdown` resolves.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: Arc<AppState>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(
        listener,
        router(state).into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(shutdown)
    .await
}

//! The response store: one schema, one code path for SQLite and PostgreSQL (sqlx's `Any`
//! driver; every statement is plain SQL both accept, parameters written `$n`).
//!
//! Exactly once: a trial is stored by one transaction that inserts its row *only if* it is the
//! participant's next expected trial (`INSERT … SELECT … WHERE next_trial = $n`), inserts its
//! ratings and advances the position. The primary key (participant, trial) refuses a second
//! copy even when two requests race; the loser finds the trial stored and answers as the
//! winner did. The caller answers only after the commit returned. Trials waiting at the same
//! time are committed together (group commit, see [`writer`]), each in its own savepoint.

use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use lacelab_session::stored::{StoredTrial, rfc3339};
use lacelab_session::{Experiment, JudgeNumbers, Method, ParticipantId, Schedule};
use sqlx::any::{AnyPoolOptions, install_default_drivers};
use sqlx::{AnyPool, Row};

/// The migrations, in order: (version, SQL). Applied in one transaction each and recorded in
/// `lacelab_schema`; a store newer than this build is refused.
const MIGRATIONS: &[(i64, &str)] = &[
    (1, include_str!("../migrations/0001_responses.sql")),
    (2, include_str!("../migrations/0002_restarts.sql")),
    (3, include_str!("../migrations/0003_judges.sql")),
];

/// What went wrong in the store (internal: never shown to participants).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Db(#[from] sqlx::Error),
    #[error("{0}")]
    Invalid(String),
}

/// Which database the URL named.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

/// The stored state of one participant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParticipantRow {
    pub id: String,
    pub experiment_hash: String,
    pub schedule_seed: u64,
    pub n_trials: usize,
    pub next_trial: usize,
    pub sitting: u32,
    pub sitting_token: String,
    pub age_band: Option<String>,
    pub gender: Option<String>,
    pub created_at: String,
    pub last_seen_ms: i64,
    pub completed_at: Option<String>,
    /// First sitting of the current run (1, or the sitting of the last restart).
    pub first_sitting: u32,
    /// The judge number the server assigned (an id without trailing digits under a method
    /// that deals pairs out by number); `None` when the id's digits are the number.
    pub judge: Option<u64>,
}

/// One sitting as stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SittingRow {
    pub sitting: u32,
    pub started_at: String,
    pub first_trial: usize,
    /// JSON object: stimulus id → content key.
    pub stimuli: String,
}

/// A trial to store: its index, ratings in word-pair order, what the browser measured.
#[derive(Debug, Clone, PartialEq)]
pub struct NewTrial<'a> {
    pub index: usize,
    pub ratings: &'a [i32],
    pub response_ms: Option<u32>,
    pub presentation: &'a str,
}

/// What storing a trial did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Stored {
    /// Committed now.
    Accepted,
    /// The same ratings were stored before (a retry or duplicate): nothing changed.
    Duplicate,
    /// The trial was answered before with other ratings: nothing changed.
    ConflictingDuplicate,
    /// Not the next expected trial: nothing changed.
    WrongTrial { expected: usize },
    /// The token is not that of the participant's current sitting: nothing changed.
    StaleSitting,
    /// No such participant: nothing changed.
    UnknownParticipant,
}

pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// The open store.
#[derive(Debug, Clone)]
pub struct Store {
    /// Reads.
    pool: AnyPool,
    /// Every write: on SQLite one connection, so writers queue in the pool (in order, without
    /// SQLite's sleeping busy handler between them) and never wait on each other's file lock;
    /// on PostgreSQL the same pool as the reads.
    writes: AnyPool,
    backend: Backend,
    /// Trials go to the group-commit writers (see [`writer`]).
    writer: tokio::sync::mpsc::Sender<(TrialJob, Reply)>,
}

impl Store {
    /// Connects to `url` (`sqlite://FILE` — created when missing — or `postgres://…`) and
    /// brings the schema up to date.
    pub async fn open(url: &str) -> Result<Store, StoreError> {
        install_default_drivers();
        let backend = if url.starts_with("sqlite:") {
            Backend::Sqlite
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            Backend::Postgres
        } else {
            return Err(StoreError::Invalid(format!(
                "database URL `{url}`: expected sqlite://FILE or postgres://…"
            )));
        };
        let url = match backend {
            // Create the file when missing; WAL and full fsync are sqlx's SQLite defaults.
            Backend::Sqlite if !url.contains("mode=") => {
                format!("{url}{}mode=rwc", if url.contains('?') { '&' } else { '?' })
            }
            _ => url.to_owned(),
        };
        let connections = match backend {
            // SQLite has one writer at a time; a few connections serve the reads beside it.
            Backend::Sqlite => 4,
            Backend::Postgres => 16,
        };
        let pool = AnyPoolOptions::new()
            .max_connections(connections)
            .acquire_timeout(std::time::Duration::from_secs(10))
            .connect(&url)
            .await?;
        let writes = match backend {
            Backend::Sqlite => {
                AnyPoolOptions::new()
                    .max_connections(1)
                    .acquire_timeout(std::time::Duration::from_secs(30))
                    .connect(&url)
                    .await?
            }
            Backend::Postgres => pool.clone(),
        };
        let (tx, rx) = tokio::sync::mpsc::channel(4 * MAX_BATCH);
        let jobs: Jobs = Arc::new(tokio::sync::Mutex::new(rx));
        // SQLite has one writer at a time anyway; PostgreSQL commits batches side by side.
        // SQLite's batch takes the write lock at BEGIN (waiting up to the busy timeout there)
        // rather than failing to upgrade a read later.
        let (writers, begin) = match backend {
            Backend::Sqlite => (1, "BEGIN IMMEDIATE"),
            Backend::Postgres => (4, "BEGIN"),
        };
        for _ in 0..writers {
            tokio::spawn(writer(writes.clone(), begin, jobs.clone()));
        }
        let store = Store {
            pool,
            writes,
            backend,
            writer: tx,
        };
        store.migrate().await?;
        Ok(store)
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The schema version this store is at.
    pub async fn schema_version(&self) -> Result<i64, StoreError> {
        let row = sqlx::query("SELECT COALESCE(MAX(version), 0) FROM lacelab_schema")
            .fetch_one(&self.pool)
            .await?;
        Ok(row.try_get::<i64, _>(0)?)
    }

    async fn migrate(&self) -> Result<(), StoreError> {
        sqlx::query(
            "CREATE TABLE IF NOT EXISTS lacelab_schema (version BIGINT PRIMARY KEY, applied_at TEXT NOT NULL)",
        )
        .execute(&self.writes)
        .await?;
        let current = self.schema_version().await?;
        let newest = MIGRATIONS.last().map_or(0, |m| m.0);
        if current > newest {
            return Err(StoreError::Invalid(format!(
                "the store is at schema version {current}, this lacelab knows up to {newest}: \
                 use a newer lacelab"
            )));
        }
        for &(version, sql) in MIGRATIONS.iter().filter(|m| m.0 > current) {
            let mut tx = self.writes.begin().await?;
            sqlx::raw_sql(sql).execute(&mut *tx).await?;
            sqlx::query("INSERT INTO lacelab_schema (version, applied_at) VALUES ($1, $2)")
                .bind(version)
                .bind(rfc3339(SystemTime::now()))
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
        }
        Ok(())
    }

    /// Ties the store to `experiment` on first use; refuses a store of another experiment (or
    /// of another version of it: the schedules would differ).
    pub async fn bind_experiment(&self, experiment: &Experiment) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO store_experiment (singleton, experiment_id, experiment_hash) \
             VALUES (1, $1, $2) ON CONFLICT (singleton) DO NOTHING",
        )
        .bind(experiment.id())
        .bind(experiment.hash())
        .execute(&self.writes)
        .await?;
        let row = sqlx::query(
            "SELECT experiment_id, experiment_hash FROM store_experiment WHERE singleton = 1",
        )
        .fetch_one(&self.pool)
        .await?;
        let (id, hash): (String, String) = (row.try_get(0)?, row.try_get(1)?);
        if hash != experiment.hash() {
            return Err(StoreError::Invalid(format!(
                "the store holds responses to experiment `{id}` (hash {hash}); this is `{}` \
                 (hash {}). Nothing was changed: use another --db",
                experiment.id(),
                experiment.hash()
            )));
        }
        Ok(())
    }

    /// The experiment (id, hash) the store holds, if it was bound.
    pub async fn experiment(&self) -> Result<Option<(String, String)>, StoreError> {
        let row = sqlx::query(
            "SELECT experiment_id, experiment_hash FROM store_experiment WHERE singleton = 1",
        )
        .fetch_optional(&self.pool)
        .await?;
        Ok(match row {
            Some(row) => Some((row.try_get(0)?, row.try_get(1)?)),
            None => None,
        })
    }

    pub async fn participant(&self, id: &str) -> Result<Option<ParticipantRow>, StoreError> {
        let row = sqlx::query(
            "SELECT id, experiment_hash, schedule_seed, n_trials, next_trial, sitting, \
             sitting_token, age_band, gender, created_at, last_seen_ms, completed_at, \
             first_sitting, judge FROM participants WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|row| participant_row(&row)).transpose()
    }

    pub async fn participants(&self) -> Result<Vec<ParticipantRow>, StoreError> {
        let rows = sqlx::query(
            "SELECT id, experiment_hash, schedule_seed, n_trials, next_trial, sitting, \
             sitting_token, age_band, gender, created_at, last_seen_ms, completed_at, \
             first_sitting, judge FROM participants ORDER BY id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(participant_row).collect()
    }

    /// Enrols `id` (nothing happens when already enrolled) and returns the stored row. Under
    /// a method that deals pairs out by judge number, an id that brings no number (or every
    /// id, under [`JudgeNumbers::Enrolment`]) is assigned the next one: one more than the
    /// largest in use, assigned or read from an id. The unique index on assigned numbers
    /// makes two enrolments at once take different ones (the loser tries again).
    #[allow(clippy::too_many_arguments)]
    pub async fn enrol(
        &self,
        experiment: &Experiment,
        id: &ParticipantId,
        numbers: JudgeNumbers,
        token: &str,
        age_band: Option<&str>,
        gender: Option<&str>,
        stimuli: &str,
    ) -> Result<ParticipantRow, StoreError> {
        let assign = experiment.method() != Method::Ura
            && (numbers == JudgeNumbers::Enrolment || id.judge_number().is_none());
        let mut attempt = 0;
        loop {
            attempt += 1;
            match self
                .try_enrol(experiment, id, assign, token, age_band, gender, stimuli)
                .await
            {
                // Another enrolment took the same number first: count again.
                Err(StoreError::Db(sqlx::Error::Database(_))) if assign && attempt < 8 => {}
                other => return other,
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    async fn try_enrol(
        &self,
        experiment: &Experiment,
        id: &ParticipantId,
        assign: bool,
        token: &str,
        age_band: Option<&str>,
        gender: Option<&str>,
        stimuli: &str,
    ) -> Result<ParticipantRow, StoreError> {
        let now = SystemTime::now();
        let mut tx = self.writes.begin().await?;
        let judge = if assign {
            let rows = sqlx::query("SELECT id, judge FROM participants")
                .fetch_all(&mut *tx)
                .await?;
            let mut largest = 0u64;
            for row in &rows {
                let number = match row.try_get::<Option<i64>, _>(1)? {
                    Some(j) => Some(j as u64),
                    None => ParticipantId::new(&row.try_get::<String, _>(0)?)
                        .ok()
                        .and_then(|p| p.judge_number()),
                };
                largest = largest.max(number.unwrap_or(0));
            }
            Some(largest.saturating_add(1).min(i64::MAX as u64))
        } else {
            None
        };
        let schedule = match judge {
            Some(j) => Schedule::for_judge(experiment, id, j),
            None => {
                Schedule::new(experiment, id).map_err(|e| StoreError::Invalid(e.to_string()))?
            }
        };
        let inserted = sqlx::query(
            "INSERT INTO participants (id, experiment_hash, schedule_seed, n_trials, next_trial, \
             sitting, sitting_token, age_band, gender, created_at, last_seen_ms, completed_at, \
             judge) \
             VALUES ($1, $2, $3, $4, 0, 1, $5, $6, $7, $8, $9, NULL, $10) \
             ON CONFLICT (id) DO NOTHING",
        )
        .bind(id.as_str())
        .bind(experiment.hash())
        .bind(schedule.seed().to_string())
        .bind(schedule.len() as i64)
        .bind(token)
        .bind(age_band.map(str::to_owned))
        .bind(gender.map(str::to_owned))
        .bind(rfc3339(now))
        .bind(now_ms())
        .bind(judge.map(|j| j as i64))
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if inserted == 1 {
            insert_sitting(&mut tx, id.as_str(), 1, 1, now, stimuli).await?;
        }
        self.commit_and_reload(tx, id.as_str()).await
    }

    /// Starts a new sitting of `id` held by `token`, at its next unanswered trial.
    pub async fn new_sitting(
        &self,
        id: &str,
        token: &str,
        stimuli: &str,
    ) -> Result<ParticipantRow, StoreError> {
        let now = SystemTime::now();
        let mut tx = self.writes.begin().await?;
        let row = sqlx::query(
            "UPDATE participants SET sitting = sitting + 1, sitting_token = $2, last_seen_ms = $3 \
             WHERE id = $1 RETURNING sitting, next_trial",
        )
        .bind(id)
        .bind(token)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await?;
        let (sitting, next): (i64, i64) = (row.try_get(0)?, row.try_get(1)?);
        insert_sitting(&mut tx, id, sitting, next + 1, now, stimuli).await?;
        self.commit_and_reload(tx, id).await
    }

    /// Starts `id` over: a new sitting held by `token` at the first trial. The trials answered
    /// so far move to `set_aside_trials`/`set_aside_ratings` (kept, not exported) in the same
    /// transaction, so the exactly-once key of the new run starts empty.
    pub async fn restart(
        &self,
        id: &str,
        token: &str,
        stimuli: &str,
    ) -> Result<ParticipantRow, StoreError> {
        let now = SystemTime::now();
        let mut tx = self.writes.begin().await?;
        // First, so that the row is locked (PostgreSQL) and the old tab's token is dead before
        // its trials move.
        let row = sqlx::query(
            "UPDATE participants SET sitting = sitting + 1, first_sitting = sitting + 1, \
             sitting_token = $2, last_seen_ms = $3, next_trial = 0, completed_at = NULL \
             WHERE id = $1 RETURNING sitting",
        )
        .bind(id)
        .bind(token)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await?;
        let sitting: i64 = row.try_get(0)?;
        sqlx::query(
            "INSERT INTO set_aside_trials (participant, trial, sitting, first_stimulus, \
             second_stimulus, response_ms, answered_at, presentation, set_aside_by) \
             SELECT participant, trial, sitting, first_stimulus, second_stimulus, response_ms, \
             answered_at, presentation, $2 FROM trials WHERE participant = $1",
        )
        .bind(id)
        .bind(sitting)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO set_aside_ratings (participant, sitting, trial, word_pair, \
             word_pair_id, rating) \
             SELECT r.participant, t.sitting, r.trial, r.word_pair, r.word_pair_id, r.rating \
             FROM ratings r JOIN trials t ON t.participant = r.participant AND t.trial = r.trial \
             WHERE r.participant = $1",
        )
        .bind(id)
        .execute(&mut *tx)
        .await?;
        sqlx::query("DELETE FROM ratings WHERE participant = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM trials WHERE participant = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        insert_sitting(&mut tx, id, sitting, 1, now, stimuli).await?;
        self.commit_and_reload(tx, id).await
    }

    /// Commits `tx` and reads `id`'s row back as it now stands.
    async fn commit_and_reload(
        &self,
        tx: sqlx::Transaction<'_, sqlx::Any>,
        id: &str,
    ) -> Result<ParticipantRow, StoreError> {
        tx.commit().await?;
        self.participant(id)
            .await?
            .ok_or_else(|| StoreError::Invalid(format!("participant {id} vanished")))
    }

    /// Judgements set aside by restarts, for `id`.
    pub async fn count_set_aside_ratings(&self, id: &str) -> Result<i64, StoreError> {
        let row = sqlx::query("SELECT COUNT(*) FROM set_aside_ratings WHERE participant = $1")
            .bind(id)
            .fetch_one(&self.pool)
            .await?;
        Ok(row.try_get::<i64, _>(0)?)
    }

    /// Stores trial `trial.index` of `schedule`'s participant exactly once (see the module
    /// docs). Returns only after the commit (or after finding that nothing may change).
    pub async fn store_trial(
        &self,
        experiment: &Experiment,
        schedule: &Schedule,
        token: &str,
        trial: &NewTrial<'_>,
    ) -> Result<Stored, StoreError> {
        let id = schedule.participant().as_str();
        let Some(pair) = schedule.trials().get(trial.index).copied() else {
            return Err(StoreError::Invalid(format!(
                "trial index {} outside the schedule",
                trial.index
            )));
        };
        let stimuli = experiment.stimuli();
        let answered_at = rfc3339(SystemTime::now());
        let job = TrialJob {
            participant: id.to_owned(),
            token: token.to_owned(),
            index: trial.index as i64,
            first: stimuli[pair.first].id.clone(),
            second: stimuli[pair.second].id.clone(),
            word_pairs: experiment
                .word_pairs()
                .iter()
                .map(|w| w.id.clone())
                .collect(),
            ratings: trial.ratings.to_vec(),
            response_ms: trial.response_ms.map(i64::from),
            presentation: trial.presentation.to_owned(),
            completed_at: (trial.index + 1 == schedule.len()).then(|| answered_at.clone()),
            answered_at,
        };
        let (reply, answer) = tokio::sync::oneshot::channel();
        self.writer
            .send((job, reply))
            .await
            .map_err(|_| StoreError::Invalid("the store's writer has stopped".into()))?;
        let inserted = answer
            .await
            .map_err(|_| StoreError::Invalid("the store's writer has stopped".into()))??;
        if inserted {
            return Ok(Stored::Accepted);
        }
        self.classify(id, token, trial).await
    }

    /// Why a trial was not inserted (read after the transaction ended).
    async fn classify(
        &self,
        id: &str,
        token: &str,
        trial: &NewTrial<'_>,
    ) -> Result<Stored, StoreError> {
        let Some(participant) = self.participant(id).await? else {
            return Ok(Stored::UnknownParticipant);
        };
        if trial.index < participant.next_trial {
            let stored = self.ratings_of(id, trial.index).await?;
            return Ok(if stored == trial.ratings {
                Stored::Duplicate
            } else {
                Stored::ConflictingDuplicate
            });
        }
        if participant.sitting_token != token {
            return Ok(Stored::StaleSitting);
        }
        Ok(Stored::WrongTrial {
            expected: participant.next_trial,
        })
    }

    async fn ratings_of(&self, id: &str, index: usize) -> Result<Vec<i32>, StoreError> {
        let rows = sqlx::query(
            "SELECT rating FROM ratings WHERE participant = $1 AND trial = $2 ORDER BY word_pair",
        )
        .bind(id)
        .bind(index as i64)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok(r.try_get::<i64, _>(0)? as i32))
            .collect()
    }

    /// Every stored trial of `id`, in order, with its ratings in word-pair order.
    pub async fn trials_of(&self, id: &str) -> Result<Vec<StoredTrial>, StoreError> {
        let trials = sqlx::query(
            "SELECT trial, sitting, response_ms, answered_at FROM trials WHERE participant = $1 \
             ORDER BY trial",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        let ratings = sqlx::query(
            "SELECT trial, rating FROM ratings WHERE participant = $1 ORDER BY trial, word_pair",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        let mut out: Vec<StoredTrial> = Vec::with_capacity(trials.len());
        for row in &trials {
            out.push(StoredTrial {
                index: row.try_get::<i64, _>(0)? as usize,
                ratings: Vec::new(),
                session: row.try_get::<i64, _>(1)? as u32,
                response_ms: row.try_get::<Option<i64>, _>(2)?.map(|v| v as u32),
                timestamp: row.try_get(3)?,
            });
        }
        let mut k = 0;
        for row in &ratings {
            let trial = row.try_get::<i64, _>(0)? as usize;
            while k < out.len() && out[k].index < trial {
                k += 1;
            }
            match out.get_mut(k) {
                Some(t) if t.index == trial => t.ratings.push(row.try_get::<i64, _>(1)? as i32),
                _ => {
                    return Err(StoreError::Invalid(format!(
                        "participant {id}: ratings of trial {} without its trial row",
                        trial + 1
                    )));
                }
            }
        }
        Ok(out)
    }

    /// The presentation records of `id`'s trials, in order.
    pub async fn presentations_of(&self, id: &str) -> Result<Vec<(usize, String)>, StoreError> {
        let rows = sqlx::query(
            "SELECT trial, presentation FROM trials WHERE participant = $1 ORDER BY trial",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok((r.try_get::<i64, _>(0)? as usize, r.try_get(1)?)))
            .collect()
    }

    pub async fn sittings_of(&self, id: &str) -> Result<Vec<SittingRow>, StoreError> {
        let rows = sqlx::query(
            "SELECT sitting, started_at, first_trial, stimuli FROM sittings WHERE participant = $1 \
             ORDER BY sitting",
        )
        .bind(id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(SittingRow {
                    sitting: r.try_get::<i64, _>(0)? as u32,
                    started_at: r.try_get(1)?,
                    first_trial: r.try_get::<i64, _>(2)? as usize,
                    stimuli: r.try_get(3)?,
                })
            })
            .collect()
    }

    /// Total judgements (rating rows) stored.
    pub async fn count_ratings(&self) -> Result<i64, StoreError> {
        let row = sqlx::query("SELECT COUNT(*) FROM ratings")
            .fetch_one(&self.pool)
            .await?;
        Ok(row.try_get::<i64, _>(0)?)
    }

    pub async fn close(&self) {
        self.pool.close().await;
        self.writes.close().await;
    }
}

/// A trial for the writer, owned.
#[derive(Debug)]
struct TrialJob {
    participant: String,
    token: String,
    index: i64,
    first: String,
    second: String,
    word_pairs: Vec<String>,
    ratings: Vec<i32>,
    response_ms: Option<i64>,
    presentation: String,
    answered_at: String,
    completed_at: Option<String>,
}

type Reply = tokio::sync::oneshot::Sender<Result<bool, StoreError>>;
type Jobs = Arc<tokio::sync::Mutex<tokio::sync::mpsc::Receiver<(TrialJob, Reply)>>>;

/// Most trials committed together.
const MAX_BATCH: usize = 128;

/// Records sitting `sitting` of `id`, started `now` at 1-based trial `first_trial`, with the
/// stimuli's content keys (JSON).
async fn insert_sitting(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    id: &str,
    sitting: i64,
    first_trial: i64,
    now: SystemTime,
    stimuli: &str,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO sittings (participant, sitting, started_at, first_trial, stimuli) \
         VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(id)
    .bind(sitting)
    .bind(rfc3339(now))
    .bind(first_trial)
    .bind(stimuli)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// Group commit: a writer takes every trial waiting (up to [`MAX_BATCH`]), stores them in one
/// transaction of three statements (see [`commit_together`]), commits once, and only then
/// answers each. One fsync and a constant number of statements then cover many participants'
/// trials, which is what lets a single SQLite file keep up; PostgreSQL runs several writers.
/// Should that transaction fail, the batch is stored again trial by trial, each in its own
/// savepoint ([`commit_one_by_one`]), so one bad trial cannot fail the others.
async fn writer(pool: AnyPool, begin: &'static str, jobs: Jobs) {
    loop {
        let mut batch = Vec::new();
        {
            let mut rx = jobs.lock().await;
            match rx.recv().await {
                Some(job) => batch.push(job),
                None => return,
            }
            while batch.len() < MAX_BATCH {
                match rx.try_recv() {
                    Ok(job) => batch.push(job),
                    Err(_) => break,
                }
            }
        }
        let outcomes = commit_batch(&pool, begin, &batch).await;
        for ((_, reply), outcome) in batch.into_iter().zip(outcomes) {
            let _ = reply.send(outcome);
        }
    }
}

/// The outcome of each job: inserted or not, or why the store failed (then nothing of the
/// job is stored).
async fn commit_batch(
    pool: &AnyPool,
    begin: &'static str,
    batch: &[(TrialJob, Reply)],
) -> Vec<Result<bool, StoreError>> {
    match commit_together(pool, begin, batch).await {
        Ok(outcomes) => outcomes,
        Err(_) => commit_one_by_one(pool, begin, batch).await,
    }
}

/// The whole batch in three statements: advance every participant whose job is its next trial
/// of the current sitting (one `UPDATE … FROM` over the batch, `RETURNING` who advanced and in
/// which sitting), then insert those jobs' trial rows and their ratings (one multi-row
/// `INSERT` each). Exactly once as in the module docs: the `UPDATE`'s condition is the
/// position, and a second copy of a trial (in this batch, another writer's, or a retry) finds
/// the position moved on. A participant's first job in the batch is the one considered; a
/// copy later in the same batch is answered as not inserted, and classified by the caller.
/// Any error rolls the whole batch back (nothing of it is stored).
async fn commit_together(
    pool: &AnyPool,
    begin: &'static str,
    batch: &[(TrialJob, Reply)],
) -> Result<Vec<Result<bool, StoreError>>, sqlx::Error> {
    // Integers (trial index, sitting, response time, word-pair position, rating) are written
    // into the statement as literals; only text is bound, and text shared by the batch (the
    // word-pair ids) once: SQLite looks parameters up by name in a list, so a statement with
    // n parameters costs O(n²) to bind, which with one parameter per field of 128 trials × 10
    // ratings took half the server's time. Each statement's text is particular to its batch,
    // so none is kept in the prepared-statement cache.
    let mut seen = std::collections::HashSet::new();
    let candidates: Vec<usize> = (0..batch.len())
        .filter(|&k| seen.insert(batch[k].0.participant.as_str()))
        .collect();
    let mut tx = pool.begin_with(begin).await?;

    let mut sql = String::from(
        "UPDATE participants SET next_trial = next_trial + 1, last_seen_ms = $1, \
         completed_at = COALESCE(participants.completed_at, v.done_at) FROM (",
    );
    for (n, &k) in candidates.iter().enumerate() {
        let b = 2 + 3 * n;
        if n > 0 {
            sql.push_str(" UNION ALL ");
        }
        sql.push_str(&format!(
            "SELECT CAST(${b} AS TEXT) AS pid, {} AS trial, CAST(${} AS TEXT) AS token, \
             CAST(${} AS TEXT) AS done_at",
            batch[k].0.index,
            b + 1,
            b + 2
        ));
    }
    sql.push_str(
        ") AS v WHERE participants.id = v.pid AND participants.next_trial = v.trial \
         AND participants.sitting_token = v.token RETURNING participants.id, participants.sitting",
    );
    let mut query = sqlx::query(&sql).persistent(false).bind(now_ms());
    for &k in &candidates {
        let job = &batch[k].0;
        query = query
            .bind(job.participant.as_str())
            .bind(job.token.as_str())
            .bind(job.completed_at.as_deref());
    }
    let mut sitting_of = std::collections::HashMap::new();
    for row in query.fetch_all(&mut *tx).await? {
        sitting_of.insert(row.try_get::<String, _>(0)?, row.try_get::<i64, _>(1)?);
    }
    let advanced: Vec<(usize, i64)> = candidates
        .iter()
        .filter_map(|&k| {
            sitting_of
                .get(batch[k].0.participant.as_str())
                .map(|&sitting| (k, sitting))
        })
        .collect();

    if !advanced.is_empty() {
        let mut sql = String::from(
            "INSERT INTO trials (participant, trial, sitting, first_stimulus, second_stimulus, \
             response_ms, answered_at, presentation) VALUES ",
        );
        for (n, &(k, sitting)) in advanced.iter().enumerate() {
            let job = &batch[k].0;
            let b = 1 + 5 * n;
            if n > 0 {
                sql.push_str(", ");
            }
            let response_ms = job
                .response_ms
                .map_or_else(|| "NULL".to_owned(), |ms| ms.to_string());
            sql.push_str(&format!(
                "(${b}, {}, {sitting}, ${}, ${}, {response_ms}, ${}, ${})",
                job.index,
                b + 1,
                b + 2,
                b + 3,
                b + 4
            ));
        }
        let mut query = sqlx::query(&sql).persistent(false);
        for &(k, _) in &advanced {
            let job = &batch[k].0;
            query = query
                .bind(job.participant.as_str())
                .bind(job.first.as_str())
                .bind(job.second.as_str())
                .bind(job.answered_at.as_str())
                .bind(job.presentation.as_str());
        }
        query.execute(&mut *tx).await?;

        // The word-pair ids are the experiment's, the same for every job: $1…$W.
        let word_pairs = &batch[advanced[0].0].0.word_pairs;
        if advanced.iter().any(|&(k, _)| {
            let job = &batch[k].0;
            job.word_pairs != *word_pairs || job.ratings.len() != word_pairs.len()
        }) {
            // Not one experiment's jobs: rolled back here and stored trial by trial instead.
            return Err(sqlx::Error::Protocol(
                "a batch's trials name different word pairs".into(),
            ));
        }
        if !word_pairs.is_empty() {
            let mut sql = String::from(
                "INSERT INTO ratings (participant, trial, word_pair, word_pair_id, rating) VALUES ",
            );
            let mut first = true;
            for (n, &(k, _)) in advanced.iter().enumerate() {
                let job = &batch[k].0;
                let p = word_pairs.len() + 1 + n;
                for (w, &r) in job.ratings.iter().enumerate() {
                    if !first {
                        sql.push_str(", ");
                    }
                    first = false;
                    sql.push_str(&format!("(${p}, {}, {w}, ${}, {r})", job.index, w + 1));
                }
            }
            let mut query = sqlx::query(&sql).persistent(false);
            for w in word_pairs {
                query = query.bind(w.as_str());
            }
            for &(k, _) in &advanced {
                query = query.bind(batch[k].0.participant.as_str());
            }
            query.execute(&mut *tx).await?;
        }
    }
    tx.commit().await?;
    let inserted: std::collections::HashSet<usize> = advanced.iter().map(|&(k, _)| k).collect();
    Ok((0..batch.len())
        .map(|k| Ok(inserted.contains(&k)))
        .collect())
}

/// The batch trial by trial, each in its own savepoint of one transaction (a refused or
/// failed trial is rolled back alone), committed once.
async fn commit_one_by_one(
    pool: &AnyPool,
    begin: &'static str,
    batch: &[(TrialJob, Reply)],
) -> Vec<Result<bool, StoreError>> {
    let failed = |e: &sqlx::Error| -> Vec<Result<bool, StoreError>> {
        batch
            .iter()
            .map(|_| Err(StoreError::Invalid(format!("batch not committed: {e}"))))
            .collect()
    };
    let mut tx = match pool.begin_with(begin).await {
        Ok(tx) => tx,
        Err(e) => return failed(&e),
    };
    let mut outcomes = Vec::with_capacity(batch.len());
    for (job, _) in batch {
        if let Err(e) = sqlx::query("SAVEPOINT trial").execute(&mut *tx).await {
            return failed(&e);
        }
        let outcome = match insert_trial(&mut tx, job).await {
            Ok(true) => Ok(true),
            Ok(false) => Ok(false),
            // A concurrent copy of the same trial holds the primary key.
            Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Ok(false),
            Err(e) => Err(StoreError::Db(e)),
        };
        let end = if outcome.as_ref().is_ok_and(|&inserted| inserted) {
            "RELEASE SAVEPOINT trial"
        } else {
            "ROLLBACK TO SAVEPOINT trial"
        };
        if let Err(e) = sqlx::query(end).execute(&mut *tx).await {
            return failed(&e);
        }
        if end.starts_with("ROLLBACK")
            && let Err(e) = sqlx::query("RELEASE SAVEPOINT trial")
                .execute(&mut *tx)
                .await
        {
            return failed(&e);
        }
        outcomes.push(outcome);
    }
    match tx.commit().await {
        Ok(()) => outcomes,
        Err(e) => failed(&e),
    }
}

/// One trial inside the batch's transaction: its row goes in only when it is the next trial of
/// the tab's current sitting; `false` when it did not.
async fn insert_trial(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    job: &TrialJob,
) -> Result<bool, sqlx::Error> {
    let inserted = sqlx::query(
        "INSERT INTO trials (participant, trial, sitting, first_stimulus, second_stimulus, \
         response_ms, answered_at, presentation) \
         SELECT id, $2, sitting, $3, $4, $5, $6, $7 FROM participants \
         WHERE id = $1 AND next_trial = $2 AND sitting_token = $8",
    )
    .bind(job.participant.as_str())
    .bind(job.index)
    .bind(job.first.as_str())
    .bind(job.second.as_str())
    .bind(job.response_ms)
    .bind(job.answered_at.as_str())
    .bind(job.presentation.as_str())
    .bind(job.token.as_str())
    .execute(&mut **tx)
    .await?
    .rows_affected();
    if inserted == 0 {
        return Ok(false);
    }
    let mut sql = String::from(
        "INSERT INTO ratings (participant, trial, word_pair, word_pair_id, rating) VALUES ",
    );
    for k in 0..job.word_pairs.len() {
        let b = 3 * k;
        if k > 0 {
            sql.push_str(", ");
        }
        sql.push_str(&format!("($1, $2, ${}, ${}, ${})", b + 3, b + 4, b + 5));
    }
    let mut query = sqlx::query(&sql)
        .bind(job.participant.as_str())
        .bind(job.index);
    for (k, (w, &r)) in job.word_pairs.iter().zip(&job.ratings).enumerate() {
        query = query.bind(k as i64).bind(w.as_str()).bind(i64::from(r));
    }
    query.execute(&mut **tx).await?;
    let advanced = sqlx::query(
        "UPDATE participants SET next_trial = next_trial + 1, last_seen_ms = $3, \
         completed_at = COALESCE(completed_at, $4) \
         WHERE id = $1 AND next_trial = $2 AND sitting_token = $5",
    )
    .bind(job.participant.as_str())
    .bind(job.index)
    .bind(now_ms())
    .bind(job.completed_at.as_deref())
    .bind(job.token.as_str())
    .execute(&mut **tx)
    .await?
    .rows_affected();
    // A restart that committed after this trial's row was read took the sitting away: the
    // savepoint is rolled back and the trial is not stored.
    Ok(advanced == 1)
}

fn participant_row(row: &sqlx::any::AnyRow) -> Result<ParticipantRow, StoreError> {
    let seed: String = row.try_get(2)?;
    Ok(ParticipantRow {
        id: row.try_get(0)?,
        experiment_hash: row.try_get(1)?,
        schedule_seed: seed
            .parse()
            .map_err(|_| StoreError::Invalid(format!("schedule seed `{seed}` is not a number")))?,
        n_trials: row.try_get::<i64, _>(3)? as usize,
        next_trial: row.try_get::<i64, _>(4)? as usize,
        sitting: row.try_get::<i64, _>(5)? as u32,
        sitting_token: row.try_get(6)?,
        age_band: row.try_get(7)?,
        gender: row.try_get(8)?,
        created_at: row.try_get(9)?,
        last_seen_ms: row.try_get(10)?,
        completed_at: row.try_get(11)?,
        first_sitting: row.try_get::<i64, _>(12)? as u32,
        judge: row.try_get::<Option<i64>, _>(13)?.map(|j| j as u64),
    })
}

/// The participant's schedule as the session deals it: by the judge number the server
/// assigned, else by the id's trailing digits (or none, under Ura).
pub fn schedule_of(experiment: &Experiment, row: &ParticipantRow) -> Result<Schedule, StoreError> {
    let id = ParticipantId::new(&row.id).map_err(|e| StoreError::Invalid(e.to_string()))?;
    match row.judge {
        Some(judge) => Ok(Schedule::for_judge(experiment, &id, judge)),
        None => Schedule::new(experiment, &id).map_err(|e| StoreError::Invalid(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn job(experiment: &Experiment, row: &ParticipantRow, index: i64, rating: i32) -> TrialJob {
        TrialJob {
            participant: row.id.clone(),
            token: row.sitting_token.clone(),
            index,
            first: experiment.stimuli()[0].id.clone(),
            second: experiment.stimuli()[1].id.clone(),
            word_pairs: experiment
                .word_pairs()
                .iter()
                .map(|w| w.id.clone())
                .collect(),
            ratings: vec![rating; experiment.word_pairs().len()],
            response_ms: Some(900),
            presentation: "null".into(),
            answered_at: "2026-01-01T00:00:00.000Z".into(),
            completed_at: None,
        }
    }

    fn batch(jobs: Vec<TrialJob>) -> Vec<(TrialJob, Reply)> {
        jobs.into_iter()
            .map(|j| (j, tokio::sync::oneshot::channel().0))
            .collect()
    }

    async fn store_with(
        ids: &[&str],
    ) -> (tempfile::TempDir, Store, Experiment, Vec<ParticipantRow>) {
        let dir = tempfile::tempdir().unwrap();
        let url = format!("sqlite://{}", dir.path().join("r.db").display());
        let store = Store::open(&url).await.unwrap();
        let experiment = lacelab_session::bundled::lace_curtain();
        store.bind_experiment(&experiment).await.unwrap();
        let mut rows = Vec::new();
        for id in ids {
            let id = ParticipantId::new(id).unwrap();
            let row = store
                .enrol(
                    &experiment,
                    &id,
                    JudgeNumbers::default(),
                    id.as_str(),
                    None,
                    None,
                    "{}",
                )
                .await
                .unwrap();
            rows.push(row);
        }
        (dir, store, experiment, rows)
    }

    /// A batch with a participant's next trial twice (a retry that arrived beside the
    /// original) and another participant's: each trial once, the copy answered as not
    /// inserted, in the three-statement path.
    #[tokio::test]
    async fn a_copy_in_the_same_batch_is_stored_once() {
        let (_dir, store, e, rows) = store_with(&["P01", "P02"]).await;
        let jobs = batch(vec![
            job(&e, &rows[0], 0, 1),
            job(&e, &rows[0], 0, 1),
            job(&e, &rows[1], 0, -2),
        ]);
        let outcomes = commit_together(&store.writes, "BEGIN IMMEDIATE", &jobs)
            .await
            .unwrap();
        let inserted: Vec<bool> = outcomes.into_iter().map(Result::unwrap).collect();
        assert_eq!(inserted, [true, false, true]);
        let n = e.word_pairs().len();
        assert_eq!(store.count_ratings().await.unwrap(), 2 * n as i64);
        assert_eq!(
            store.participant("P01").await.unwrap().unwrap().next_trial,
            1
        );
        assert_eq!(store.ratings_of("P02", 0).await.unwrap(), vec![-2; n]);
        // Not the next trial any more, or another sitting's token: nothing changes.
        let mut stale = job(&e, &rows[1], 1, 1);
        stale.token = "other-tab".into();
        let jobs = batch(vec![job(&e, &rows[0], 0, 1), stale]);
        let outcomes = commit_together(&store.writes, "BEGIN IMMEDIATE", &jobs)
            .await
            .unwrap();
        assert!(outcomes.into_iter().all(|o| !o.unwrap()));
        assert_eq!(store.count_ratings().await.unwrap(), 2 * n as i64);
    }

    /// A trial the three statements cannot store (its row is already there although the
    /// position says otherwise: a store edited by hand) fails that path as a whole; the batch
    /// is then stored trial by trial, and the other participant's trial is not lost.
    #[tokio::test]
    async fn one_bad_trial_does_not_fail_the_batch() {
        let (_dir, store, e, rows) = store_with(&["P01", "P02"]).await;
        sqlx::query(
            "INSERT INTO trials (participant, trial, sitting, first_stimulus, second_stimulus, \
             response_ms, answered_at, presentation) VALUES ('P01', 0, 1, 'a', 'b', NULL, 'x', 'null')",
        )
        .execute(&store.writes)
        .await
        .unwrap();
        let jobs = batch(vec![job(&e, &rows[0], 0, 1), job(&e, &rows[1], 0, 2)]);
        assert!(
            commit_together(&store.writes, "BEGIN IMMEDIATE", &jobs)
                .await
                .is_err()
        );
        assert_eq!(
            store.count_ratings().await.unwrap(),
            0,
            "rolled back as a whole"
        );
        let outcomes = commit_batch(&store.writes, "BEGIN IMMEDIATE", &jobs).await;
        assert!(
            !outcomes[0].as_ref().unwrap(),
            "the bad trial is not stored"
        );
        assert!(*outcomes[1].as_ref().unwrap(), "the other is");
        let n = e.word_pairs().len();
        assert_eq!(store.ratings_of("P02", 0).await.unwrap(), vec![2; n]);
        assert_eq!(
            store.participant("P01").await.unwrap().unwrap().next_trial,
            0
        );
    }
}

-- One row per participant: who, for which experiment, where they are.
CREATE TABLE participants (
    id TEXT PRIMARY KEY,
    experiment_hash TEXT NOT NULL,
    schedule_seed TEXT NOT NULL,
    n_trials BIGINT NOT NULL,
    -- 0-based index of the next trial the server accepts (= trials answered).
    next_trial BIGINT NOT NULL,
    -- Number of the current sitting (1-based) and the secret of the browser tab holding it.
    sitting BIGINT NOT NULL,
    sitting_token TEXT NOT NULL,
    age_band TEXT,
    gender TEXT,
    created_at TEXT NOT NULL,
    -- Unix milliseconds of the last start or accepted trial (the resume window counts from it).
    last_seen_ms BIGINT NOT NULL,
    completed_at TEXT
);

-- One row per sitting (a start of the page that did not continue the tab's sitting).
CREATE TABLE sittings (
    participant TEXT NOT NULL REFERENCES participants (id),
    sitting BIGINT NOT NULL,
    started_at TEXT NOT NULL,
    -- 1-based trial the sitting started at.
    first_trial BIGINT NOT NULL,
    -- The stimuli the sitting showed: JSON object, stimulus id -> content key of its frames.
    stimuli TEXT NOT NULL,
    PRIMARY KEY (participant, sitting)
);

-- One row per answered trial: the unique key is what makes a judgement exactly-once.
CREATE TABLE trials (
    participant TEXT NOT NULL REFERENCES participants (id),
    trial BIGINT NOT NULL,
    sitting BIGINT NOT NULL,
    first_stimulus TEXT NOT NULL,
    second_stimulus TEXT NOT NULL,
    response_ms BIGINT,
    answered_at TEXT NOT NULL,
    -- The browser's presentation record of the trial (JSON, as sent).
    presentation TEXT NOT NULL,
    PRIMARY KEY (participant, trial)
);

-- One row per judgement (word pair of a trial).
CREATE TABLE ratings (
    participant TEXT NOT NULL,
    trial BIGINT NOT NULL,
    word_pair BIGINT NOT NULL,
    word_pair_id TEXT NOT NULL,
    rating BIGINT NOT NULL,
    PRIMARY KEY (participant, trial, word_pair),
    FOREIGN KEY (participant, trial) REFERENCES trials (participant, trial)
);

-- The experiment the store belongs to (a store never mixes two).
CREATE TABLE store_experiment (
    singleton BIGINT PRIMARY KEY,
    experiment_id TEXT NOT NULL,
    experiment_hash TEXT NOT NULL
);

-- The first sitting of the participant's current run: 1, or the sitting of their last
-- restart. Export and analysis see only the trials and sittings from it on.
ALTER TABLE participants ADD COLUMN first_sitting BIGINT NOT NULL DEFAULT 1;

-- Trials of runs a participant restarted from the first trial: kept, never exported.
CREATE TABLE set_aside_trials (
    participant TEXT NOT NULL REFERENCES participants (id),
    trial BIGINT NOT NULL,
    sitting BIGINT NOT NULL,
    first_stimulus TEXT NOT NULL,
    second_stimulus TEXT NOT NULL,
    response_ms BIGINT,
    answered_at TEXT NOT NULL,
    presentation TEXT NOT NULL,
    -- The sitting whose start set the trial aside.
    set_aside_by BIGINT NOT NULL,
    PRIMARY KEY (participant, sitting, trial)
);

CREATE TABLE set_aside_ratings (
    participant TEXT NOT NULL,
    sitting BIGINT NOT NULL,
    trial BIGINT NOT NULL,
    word_pair BIGINT NOT NULL,
    word_pair_id TEXT NOT NULL,
    rating BIGINT NOT NULL,
    PRIMARY KEY (participant, sitting, trial, word_pair)
);

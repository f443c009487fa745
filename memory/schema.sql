-- LabEvolver experience bank, schema version 1.
-- Every row that came out of a trial keeps its trial_id (and step / step range) so a query can
-- point back into the exact stretch of that trial's MCAP recording.
-- Applied by memory/schema.py; every statement is idempotent (IF NOT EXISTS).

-- Key/value facts about the bank itself: schema_version, trial_clock (maintained trials).
CREATE TABLE IF NOT EXISTS bank_meta (
    key   VARCHAR PRIMARY KEY,
    value VARCHAR NOT NULL
);

-- One row per trial (written at trial.start, completed at trial.end).
CREATE TABLE IF NOT EXISTS trials (
    trial_id      VARCHAR PRIMARY KEY,
    task          VARCHAR NOT NULL,
    method        VARCHAR,            -- act | react | inner-only | labevolver
    policy        VARCHAR,            -- scripted | llm:... (whatever the trial loop names)
    seed          BIGINT,
    lab_id        VARCHAR,            -- hidden lab profile id
    goal          JSON,
    recording     VARCHAR,            -- path of the trial's MCAP file, if recorded
    started_lab_s DOUBLE,
    started_at    TIMESTAMP,
    ended_lab_s   DOUBLE,
    ended_at      TIMESTAMP,
    success       BOOLEAN,
    metrics       JSON,
    tick          INTEGER             -- bank trial clock after this trial was maintained
);

-- One row per Operator step: the action, the gate verdict and the dispatch result.
-- blocked / gate_layer / gate_code are lifted out of the verdict so intercept queries stay simple.
CREATE TABLE IF NOT EXISTS steps (
    trial_id    VARCHAR NOT NULL,
    step        INTEGER NOT NULL,
    action_type VARCHAR,
    action      JSON,
    verdict     JSON,
    result      JSON,
    blocked     BOOLEAN,
    gate_layer  VARCHAR,              -- interface | procedural | physical
    gate_code   VARCHAR,
    t_lab       DOUBLE,
    recorded_at TIMESTAMP
);

-- The experience itself. condition/payload are JSON objects; embedding is the hashed n-gram
-- vector of goal_text + text (memory/embedding.py), unit length.
CREATE TABLE IF NOT EXISTS experiences (
    id               VARCHAR PRIMARY KEY,
    kind             VARCHAR NOT NULL,   -- skill | strategy | safety
    task             VARCHAR NOT NULL,
    condition        JSON NOT NULL,
    payload          JSON NOT NULL,
    text             VARCHAR NOT NULL,
    goal_text        VARCHAR NOT NULL,
    trial_id         VARCHAR,            -- trial it was first extracted from
    step_first       INTEGER,
    step_last        INTEGER,
    score            DOUBLE NOT NULL,
    reinforcements   INTEGER NOT NULL,
    merges           INTEGER NOT NULL,
    uses             INTEGER NOT NULL,
    successes        INTEGER NOT NULL,
    failures         INTEGER NOT NULL,
    created_tick     INTEGER NOT NULL,
    last_useful_tick INTEGER NOT NULL,
    created_at       TIMESTAMP NOT NULL,
    updated_at       TIMESTAMP NOT NULL,
    embedding        FLOAT[256] NOT NULL
);

-- Append-only log of every change to an experience. before/after are full JSON snapshots
-- (Experience.to_dict()); DECAY rows keep only score_after and delta (rollback adds delta back).
CREATE TABLE IF NOT EXISTS experience_events (
    event_id      BIGINT PRIMARY KEY,
    experience_id VARCHAR NOT NULL,
    op            VARCHAR NOT NULL,      -- ADD UPDATE UPVOTE DOWNVOTE DECAY DELETE ROLLBACK
    delta         DOUBLE NOT NULL,       -- change of score
    score_after   DOUBLE,                -- NULL once deleted
    reason        VARCHAR NOT NULL,
    trial_id      VARCHAR,
    step          INTEGER,
    tick          INTEGER NOT NULL,
    before        JSON,
    after         JSON,
    undoes        BIGINT,                -- ROLLBACK rows: the event_id rolled back
    created_at    TIMESTAMP NOT NULL
);

-- One row per retrieval query, with what it returned (parallel lists).
CREATE TABLE IF NOT EXISTS retrievals (
    retrieval_id   BIGINT PRIMARY KEY,
    trial_id       VARCHAR,
    step           INTEGER,
    task           VARCHAR NOT NULL,
    goal_text      VARCHAR,
    features       JSON,
    kinds          VARCHAR[],
    k              INTEGER,
    experience_ids VARCHAR[],
    scores         DOUBLE[],
    latency_ms     DOUBLE,
    created_at     TIMESTAMP NOT NULL
);

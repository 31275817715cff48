-- Monte Carlo sets (issue 6). A set is its spec (every case is a pure
-- function of the spec and the case index), split into chunks of cases
-- that workers claim like design jobs; each case's outcome is stored once.

-- The set: what it is (id, key, mission, spec, nominal solution: never
-- changed), how far it is (state, counters, finalizer) and, once done, its
-- summary. A finished set is never changed.
CREATE TABLE mc_sets (
    id                TEXT PRIMARY KEY NOT NULL,
    client_key        TEXT UNIQUE,     -- optional idempotency key of the post
    mission           TEXT NOT NULL,
    spec              TEXT NOT NULL,   -- the engine's SetSpec, every default filled in (JSON)
    nominal           TEXT NOT NULL,   -- the nominal Powell solution (JSON), for the summary
    state             TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    cases_total       INTEGER NOT NULL CHECK (cases_total >= 1),
    chunk_cases       INTEGER NOT NULL CHECK (chunk_cases >= 1),
    chunks_total      INTEGER NOT NULL CHECK (chunks_total >= 1),
    chunks_done       INTEGER NOT NULL DEFAULT 0,
    cases_done        INTEGER NOT NULL DEFAULT 0,  -- outcomes stored
    finalized_by      TEXT,            -- replica computing the summary
    finalize_lease_ms INTEGER,         -- its claim holds until then (Unix ms)
    summary           TEXT,
    error             TEXT,
    created_at        TEXT NOT NULL,
    started_at        TEXT,
    finished_at       TEXT,
    updated_at        TEXT NOT NULL
);
CREATE INDEX mc_sets_unfinished ON mc_sets (state) WHERE state IN ('queued', 'running');

-- Work rows: cases [first_case, end_case) of a set; next_case is how far
-- the stored outcomes go (a released or taken-over chunk resumes there).
CREATE TABLE mc_chunks (
    set_id           TEXT NOT NULL REFERENCES mc_sets (id),
    chunk            INTEGER NOT NULL CHECK (chunk >= 0),
    first_case       INTEGER NOT NULL,
    next_case        INTEGER NOT NULL,
    end_case         INTEGER NOT NULL,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done')),
    attempt          INTEGER NOT NULL DEFAULT 0,
    claimed_by       TEXT,
    lease_expires_ms INTEGER,
    finished_at      TEXT,
    PRIMARY KEY (set_id, chunk),
    CHECK (first_case <= next_case AND next_case <= end_case AND first_case < end_case),
    CHECK (state <> 'done' OR next_case = end_case)
);
CREATE INDEX mc_chunks_open ON mc_chunks (set_id, chunk) WHERE state <> 'done';

-- Outcomes: one per (set, case index), never changed. Cases are
-- deterministic, so a second insert of one is dropped (ON CONFLICT DO NOTHING).
CREATE TABLE mc_cases (
    set_id     TEXT NOT NULL REFERENCES mc_sets (id),
    case_index INTEGER NOT NULL CHECK (case_index >= 0),
    outcome    TEXT NOT NULL,
    PRIMARY KEY (set_id, case_index)
);

CREATE TRIGGER mc_sets_identity BEFORE UPDATE ON mc_sets
WHEN NEW.id IS NOT OLD.id OR NEW.client_key IS NOT OLD.client_key OR NEW.mission IS NOT OLD.mission
  OR NEW.spec IS NOT OLD.spec OR NEW.nominal IS NOT OLD.nominal OR NEW.cases_total IS NOT OLD.cases_total
  OR NEW.chunk_cases IS NOT OLD.chunk_cases OR NEW.chunks_total IS NOT OLD.chunks_total
  OR NEW.created_at IS NOT OLD.created_at
BEGIN
    SELECT RAISE(ABORT, 'a Monte Carlo set''s identity and spec are never changed');
END;
CREATE TRIGGER mc_sets_finished BEFORE UPDATE ON mc_sets
WHEN OLD.state IN ('succeeded', 'failed', 'cancelled')
BEGIN
    SELECT RAISE(ABORT, 'finished Monte Carlo sets are never changed');
END;
CREATE TRIGGER mc_sets_kept BEFORE DELETE ON mc_sets
BEGIN
    SELECT RAISE(ABORT, 'Monte Carlo sets are never deleted');
END;
CREATE TRIGGER mc_cases_immutable BEFORE UPDATE ON mc_cases
BEGIN
    SELECT RAISE(ABORT, 'Monte Carlo case outcomes are never changed');
END;
CREATE TRIGGER mc_cases_kept BEFORE DELETE ON mc_cases
BEGIN
    SELECT RAISE(ABORT, 'Monte Carlo case outcomes are never deleted');
END;

-- Monte Carlo sets (issue 6): the same tables as SQLite's 0003, with the
-- leases on the database's clock. A set is its spec (every case is a pure
-- function of the spec and the case index), split into chunks of cases
-- that replicas claim like design jobs; each case's outcome is stored once.

-- The set: what it is (id, key, mission, spec, nominal solution: never
-- changed), how far it is (state, counters, finalizer) and, once done, its
-- summary. A finished set is never changed. The row is also the lock that
-- serialises the set's chunk finishes and its cancel, so exactly one
-- finish sees the last chunk done.
CREATE TABLE mc_sets (
    id                       TEXT PRIMARY KEY NOT NULL,
    seq                      BIGSERIAL NOT NULL,  -- insertion order
    client_key               TEXT UNIQUE,
    mission                  TEXT NOT NULL,
    spec                     TEXT NOT NULL,
    nominal                  TEXT NOT NULL,
    state                    TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    cases_total              BIGINT NOT NULL CHECK (cases_total >= 1),
    chunk_cases              BIGINT NOT NULL CHECK (chunk_cases >= 1),
    chunks_total             BIGINT NOT NULL CHECK (chunks_total >= 1),
    chunks_done              BIGINT NOT NULL DEFAULT 0,
    cases_done               BIGINT NOT NULL DEFAULT 0,
    finalized_by             TEXT,
    finalize_lease_expires_at TIMESTAMPTZ,
    summary                  TEXT,
    error                    TEXT,
    created_at               TEXT NOT NULL,
    started_at               TEXT,
    finished_at              TEXT,
    updated_at               TEXT NOT NULL
);
CREATE INDEX mc_sets_unfinished ON mc_sets (seq) WHERE state IN ('queued', 'running');

-- Work rows: cases [first_case, end_case) of a set; next_case is how far
-- the stored outcomes go (a released or taken-over chunk resumes there).
CREATE TABLE mc_chunks (
    set_id           TEXT NOT NULL REFERENCES mc_sets (id),
    chunk            BIGINT NOT NULL CHECK (chunk >= 0),
    first_case       BIGINT NOT NULL,
    next_case        BIGINT NOT NULL,
    end_case         BIGINT NOT NULL,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done')),
    attempt          BIGINT NOT NULL DEFAULT 0,
    claimed_by       TEXT,
    lease_expires_at TIMESTAMPTZ,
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
    case_index BIGINT NOT NULL CHECK (case_index >= 0),
    outcome    TEXT NOT NULL,
    PRIMARY KEY (set_id, case_index)
);

CREATE FUNCTION chango_mc_sets_guard() RETURNS trigger AS $$
BEGIN
    IF TG_OP = 'DELETE' THEN
        RAISE EXCEPTION 'Monte Carlo sets are never deleted';
    END IF;
    IF OLD.state IN ('succeeded', 'failed', 'cancelled') THEN
        RAISE EXCEPTION 'finished Monte Carlo sets are never changed';
    END IF;
    IF NEW.id IS DISTINCT FROM OLD.id OR NEW.client_key IS DISTINCT FROM OLD.client_key
       OR NEW.mission IS DISTINCT FROM OLD.mission OR NEW.spec IS DISTINCT FROM OLD.spec
       OR NEW.nominal IS DISTINCT FROM OLD.nominal OR NEW.cases_total IS DISTINCT FROM OLD.cases_total
       OR NEW.chunk_cases IS DISTINCT FROM OLD.chunk_cases OR NEW.chunks_total IS DISTINCT FROM OLD.chunks_total
       OR NEW.created_at IS DISTINCT FROM OLD.created_at OR NEW.seq IS DISTINCT FROM OLD.seq THEN
        RAISE EXCEPTION 'a Monte Carlo set''s identity and spec are never changed';
    END IF;
    RETURN NEW;
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER mc_sets_guard BEFORE UPDATE OR DELETE ON mc_sets
    FOR EACH ROW EXECUTE FUNCTION chango_mc_sets_guard();

CREATE FUNCTION chango_mc_cases_are_immutable() RETURNS trigger AS $$
BEGIN
    RAISE EXCEPTION 'Monte Carlo case outcomes are never changed or deleted';
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER mc_cases_immutable BEFORE UPDATE OR DELETE ON mc_cases
    FOR EACH ROW EXECUTE FUNCTION chango_mc_cases_are_immutable();
CREATE TRIGGER mc_cases_kept BEFORE TRUNCATE ON mc_cases
    FOR EACH STATEMENT EXECUTE FUNCTION chango_mc_cases_are_immutable();

CREATE FUNCTION chango_mc_sets_are_kept() RETURNS trigger AS $$
BEGIN
    RAISE EXCEPTION 'Monte Carlo sets are never deleted';
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER mc_sets_kept BEFORE TRUNCATE ON mc_sets
    FOR EACH STATEMENT EXECUTE FUNCTION chango_mc_sets_are_kept();

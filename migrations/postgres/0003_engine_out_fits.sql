-- Engine-out coefficient fits (issue 11): the same table as SQLite's 0004,
-- with the lease on the database's clock. A fit is a job on the workers:
-- the version it fits on (launch, version and that version's table
-- SHA-256), the request (solver, engine-out times, start), and once done
-- its result (the engine's EngineOutFit as JSON). A finished fit is never
-- changed, and no fit is ever deleted.
CREATE TABLE engine_out_fits (
    id               TEXT PRIMARY KEY NOT NULL,
    seq              BIGSERIAL NOT NULL,  -- insertion order
    launch           TEXT NOT NULL,
    version          BIGINT NOT NULL CHECK (version >= 1),
    chi_table_sha256 TEXT NOT NULL,
    request          TEXT NOT NULL,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    result           TEXT,
    error            TEXT,
    attempt          BIGINT NOT NULL DEFAULT 0,
    claimed_by       TEXT,
    lease_expires_at TIMESTAMPTZ,
    created_at       TEXT NOT NULL,
    started_at       TEXT,
    finished_at      TEXT,
    updated_at       TEXT NOT NULL,
    FOREIGN KEY (launch, version) REFERENCES versions (launch, version),
    CHECK (state <> 'succeeded' OR result IS NOT NULL)
);
CREATE INDEX engine_out_fits_open ON engine_out_fits (seq) WHERE state IN ('queued', 'running');
CREATE INDEX engine_out_fits_launch ON engine_out_fits (launch, created_at);

CREATE FUNCTION chango_engine_out_fits_guard() RETURNS trigger AS $$
BEGIN
    IF TG_OP = 'DELETE' THEN
        RAISE EXCEPTION 'engine-out fits are never deleted';
    END IF;
    IF OLD.state IN ('succeeded', 'failed', 'cancelled') THEN
        RAISE EXCEPTION 'finished engine-out fits are never changed';
    END IF;
    IF NEW.id IS DISTINCT FROM OLD.id OR NEW.launch IS DISTINCT FROM OLD.launch
       OR NEW.version IS DISTINCT FROM OLD.version
       OR NEW.chi_table_sha256 IS DISTINCT FROM OLD.chi_table_sha256
       OR NEW.request IS DISTINCT FROM OLD.request OR NEW.created_at IS DISTINCT FROM OLD.created_at
       OR NEW.seq IS DISTINCT FROM OLD.seq THEN
        RAISE EXCEPTION 'an engine-out fit''s version and request are never changed';
    END IF;
    RETURN NEW;
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER engine_out_fits_guard BEFORE UPDATE OR DELETE ON engine_out_fits
    FOR EACH ROW EXECUTE FUNCTION chango_engine_out_fits_guard();

CREATE FUNCTION chango_engine_out_fits_are_kept() RETURNS trigger AS $$
BEGIN
    RAISE EXCEPTION 'engine-out fits are never deleted';
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER engine_out_fits_kept BEFORE TRUNCATE ON engine_out_fits
    FOR EACH STATEMENT EXECUTE FUNCTION chango_engine_out_fits_are_kept();

-- Engine-out coefficient fits (issue 11). A fit is a job on the workers:
-- the version it fits on (launch, version and that version's table
-- SHA-256), the request (solver, engine-out times, start), and once done
-- its result (the engine's EngineOutFit as JSON: c1, c2, per-case errors,
-- summed cost, converged, iterations, flights, wall time, solver). A
-- finished fit is never changed, and no fit is ever deleted.
CREATE TABLE engine_out_fits (
    id               TEXT PRIMARY KEY NOT NULL,
    launch           TEXT NOT NULL,
    version          INTEGER NOT NULL CHECK (version >= 1),
    chi_table_sha256 TEXT NOT NULL,
    request          TEXT NOT NULL,   -- the post with every default filled in (JSON)
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    result           TEXT,            -- the fit (JSON), once succeeded
    error            TEXT,
    attempt          INTEGER NOT NULL DEFAULT 0,
    claimed_by       TEXT,
    lease_expires_ms INTEGER,         -- the claim holds until then (Unix ms)
    created_at       TEXT NOT NULL,
    started_at       TEXT,
    finished_at      TEXT,
    updated_at       TEXT NOT NULL,
    FOREIGN KEY (launch, version) REFERENCES versions (launch, version),
    CHECK (state <> 'succeeded' OR result IS NOT NULL)
);
CREATE INDEX engine_out_fits_open ON engine_out_fits (state) WHERE state IN ('queued', 'running');
CREATE INDEX engine_out_fits_launch ON engine_out_fits (launch, created_at);

CREATE TRIGGER engine_out_fits_identity BEFORE UPDATE ON engine_out_fits
WHEN NEW.id IS NOT OLD.id OR NEW.launch IS NOT OLD.launch OR NEW.version IS NOT OLD.version
  OR NEW.chi_table_sha256 IS NOT OLD.chi_table_sha256 OR NEW.request IS NOT OLD.request
  OR NEW.created_at IS NOT OLD.created_at
BEGIN
    SELECT RAISE(ABORT, 'an engine-out fit''s version and request are never changed');
END;
CREATE TRIGGER engine_out_fits_finished BEFORE UPDATE ON engine_out_fits
WHEN OLD.state IN ('succeeded', 'failed', 'cancelled')
BEGIN
    SELECT RAISE(ABORT, 'finished engine-out fits are never changed');
END;
CREATE TRIGGER engine_out_fits_kept BEFORE DELETE ON engine_out_fits
BEGIN
    SELECT RAISE(ABORT, 'engine-out fits are never deleted');
END;

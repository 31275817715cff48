-- The statistical load check (issue 24, docs/MODEL.md §10): the table in
-- force flown on N wind changes drawn for the time from a balloon's
-- release to the planned launch, stored once per (table, balloon) with its
-- spec (N, seed, month, hours, percentile) so that it is drawn again bit
-- for bit from what is stored. Written once, never changed or deleted.
CREATE TABLE protections (
    id               TEXT PRIMARY KEY NOT NULL,
    seq              BIGSERIAL NOT NULL,  -- insertion order
    launch           TEXT NOT NULL,
    version          BIGINT NOT NULL,
    chi_table_sha256 TEXT NOT NULL,
    balloon_id       TEXT NOT NULL,
    job_id           TEXT NOT NULL REFERENCES jobs (id),
    seed             TEXT NOT NULL,   -- the u64 seed in decimal (also in spec)
    spec             TEXT NOT NULL,   -- the engine's ProtectionSpec (JSON)
    verdict          TEXT NOT NULL CHECK (verdict IN ('GO', 'NO-GO')),
    result           TEXT NOT NULL,   -- the engine's ProtectionResult (JSON)
    created_at       TEXT NOT NULL,
    UNIQUE (launch, version, balloon_id),
    FOREIGN KEY (launch, version) REFERENCES versions (launch, version)
);
CREATE INDEX protections_by_launch ON protections (launch, created_at);

CREATE TRIGGER protections_are_immutable BEFORE UPDATE OR DELETE ON protections
    FOR EACH ROW EXECUTE FUNCTION chango_records_are_immutable();
CREATE TRIGGER protections_are_kept BEFORE TRUNCATE ON protections
    FOR EACH STATEMENT EXECUTE FUNCTION chango_records_are_immutable();

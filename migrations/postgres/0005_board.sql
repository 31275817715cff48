-- The launch-day board: stored assessments (the automatic check of each new
-- balloon against the selected table, and posted ones) and the selection
-- log. Both are written once and never changed or deleted.

-- An assessment: version `version` of `launch` flown on balloon
-- `balloon_id`'s prepared environment, with its load verdict. An automatic
-- check names the balloon's design job (one per job: UNIQUE job_id); a
-- `selection` check is a newly selected table flown on an earlier balloon.
CREATE TABLE assessments (
    id               TEXT PRIMARY KEY NOT NULL,
    seq              BIGSERIAL NOT NULL,  -- insertion order
    launch           TEXT NOT NULL,
    version          BIGINT NOT NULL,
    chi_table_sha256 TEXT NOT NULL,
    balloon_id       TEXT NOT NULL,
    job_id           TEXT UNIQUE REFERENCES jobs (id),
    kind             TEXT NOT NULL CHECK (kind IN ('automatic', 'selection', 'posted')),
    verdict          TEXT NOT NULL CHECK (verdict IN ('GO', 'NO-GO', 'none')),
    body             TEXT NOT NULL,   -- the assessment as the API shows it (JSON)
    created_at       TEXT NOT NULL,
    FOREIGN KEY (launch, version) REFERENCES versions (launch, version)
);
CREATE INDEX assessments_by_launch ON assessments (launch, created_at);

-- The selection log: per launch 1, 2, 3, … in the order tables were
-- selected; the highest is the table that will fly.
CREATE TABLE selections (
    launch           TEXT NOT NULL,
    seq              BIGINT NOT NULL CHECK (seq >= 1),
    version          BIGINT NOT NULL,
    chi_table_sha256 TEXT NOT NULL,
    note             TEXT NOT NULL,
    selected_by      TEXT NOT NULL,
    role             TEXT NOT NULL,
    created_at       TEXT NOT NULL,
    PRIMARY KEY (launch, seq),
    FOREIGN KEY (launch, version) REFERENCES versions (launch, version)
);

CREATE FUNCTION chango_records_are_immutable() RETURNS trigger AS $$
BEGIN
    RAISE EXCEPTION '% rows are never changed or deleted', TG_TABLE_NAME;
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER assessments_are_immutable BEFORE UPDATE OR DELETE ON assessments
    FOR EACH ROW EXECUTE FUNCTION chango_records_are_immutable();
CREATE TRIGGER assessments_are_kept BEFORE TRUNCATE ON assessments
    FOR EACH STATEMENT EXECUTE FUNCTION chango_records_are_immutable();
CREATE TRIGGER selections_are_immutable BEFORE UPDATE OR DELETE ON selections
    FOR EACH ROW EXECUTE FUNCTION chango_records_are_immutable();
CREATE TRIGGER selections_are_kept BEFORE TRUNCATE ON selections
    FOR EACH STATEMENT EXECUTE FUNCTION chango_records_are_immutable();

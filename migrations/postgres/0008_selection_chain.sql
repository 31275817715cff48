-- The selection log made tamper-evident (issue 25): every entry stores the
-- SHA-256 of the entry before it in its launch (prev_sha256; 64 zeros for
-- seq 1) and its own (entry_sha256), the SHA-256 of its canonical bytes
-- (src/service/store/chain.rs, ARCHITECTURE.md "The selection log's
-- chain"). New entries are written with both in the one INSERT.
--
-- Entries from before this migration start NULL and are filled by the
-- service at its first start after the migration (and before any new
-- entry of that launch), walking each launch in seq order: the same code
-- as SQLite's, which has no SHA-256 in SQL. The chain so computed vouches
-- for those rows as they were at that start, not before.
ALTER TABLE selections ADD COLUMN prev_sha256 TEXT;
ALTER TABLE selections ADD COLUMN entry_sha256 TEXT;

-- Still never changed or deleted, with one exception: the one-time fill
-- of the two chain columns of an entry that has none, every other column
-- as it was.
CREATE FUNCTION chango_selection_chain_fill_only() RETURNS trigger AS $$
BEGIN
    IF OLD.entry_sha256 IS NULL AND OLD.prev_sha256 IS NULL
       AND NEW.entry_sha256 IS NOT NULL AND NEW.prev_sha256 IS NOT NULL
       AND NEW.launch IS NOT DISTINCT FROM OLD.launch AND NEW.seq IS NOT DISTINCT FROM OLD.seq
       AND NEW.version IS NOT DISTINCT FROM OLD.version
       AND NEW.chi_table_sha256 IS NOT DISTINCT FROM OLD.chi_table_sha256
       AND NEW.note IS NOT DISTINCT FROM OLD.note
       AND NEW.selected_by IS NOT DISTINCT FROM OLD.selected_by
       AND NEW.role IS NOT DISTINCT FROM OLD.role
       AND NEW.created_at IS NOT DISTINCT FROM OLD.created_at
       AND NEW.over_no_go IS NOT DISTINCT FROM OLD.over_no_go THEN
        RETURN NEW;
    END IF;
    RAISE EXCEPTION 'the selection log is never changed';
END;
$$ LANGUAGE plpgsql;

DROP TRIGGER selections_are_immutable ON selections;
CREATE TRIGGER selections_are_immutable BEFORE UPDATE ON selections
    FOR EACH ROW EXECUTE FUNCTION chango_selection_chain_fill_only();
CREATE TRIGGER selections_rows_are_kept BEFORE DELETE ON selections
    FOR EACH ROW EXECUTE FUNCTION chango_records_are_immutable();

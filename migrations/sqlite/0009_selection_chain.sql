-- The selection log made tamper-evident (issue 25): every entry stores the
-- SHA-256 of the entry before it in its launch (prev_sha256; 64 zeros for
-- seq 1) and its own (entry_sha256), the SHA-256 of its canonical bytes
-- (src/service/store/chain.rs, ARCHITECTURE.md "The selection log's
-- chain"). New entries are written with both in the one INSERT.
--
-- Entries from before this migration: SQLite cannot compute SHA-256, so
-- the columns start NULL and the service fills them at its first start
-- after the migration (and before any new entry of that launch), walking
-- each launch in seq order. The chain so computed vouches for those rows
-- as they were at that start, not before.
ALTER TABLE selections ADD COLUMN prev_sha256 TEXT;
ALTER TABLE selections ADD COLUMN entry_sha256 TEXT;

-- Still never changed, with one exception: the one-time fill of the two
-- chain columns of an entry that has none, every other column as it was.
DROP TRIGGER selections_are_immutable;
CREATE TRIGGER selections_are_immutable BEFORE UPDATE ON selections
WHEN OLD.entry_sha256 IS NOT NULL OR OLD.prev_sha256 IS NOT NULL
  OR NEW.entry_sha256 IS NULL OR NEW.prev_sha256 IS NULL
  OR NEW.launch IS NOT OLD.launch OR NEW.seq IS NOT OLD.seq OR NEW.version IS NOT OLD.version
  OR NEW.chi_table_sha256 IS NOT OLD.chi_table_sha256 OR NEW.note IS NOT OLD.note
  OR NEW.selected_by IS NOT OLD.selected_by OR NEW.role IS NOT OLD.role
  OR NEW.created_at IS NOT OLD.created_at OR NEW.over_no_go IS NOT OLD.over_no_go
BEGIN
    SELECT RAISE(ABORT, 'the selection log is never changed');
END;

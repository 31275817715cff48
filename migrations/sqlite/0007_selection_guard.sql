-- Selection with a guard (issue 24): a selection of a table that is not GO
-- on the launch's newest balloon (NO-GO, or not checked on it) is refused
-- unless confirmed with a note; the log keeps what was confirmed over, as
-- JSON {"balloon_id", "failed", "reason"} (NULL: the table was GO).
-- Adding a column changes no row: the log stays as it was written.
ALTER TABLE selections ADD COLUMN over_no_go TEXT;

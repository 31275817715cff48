-- Issue 13: the readiness write probe and the retention of failed and
-- cancelled jobs' requests.

-- One row per replica, upserted by /readyz (at most every few seconds):
-- a store that takes this write takes the service's.
CREATE TABLE store_probe (
    replica    TEXT PRIMARY KEY NOT NULL,
    written_at TEXT NOT NULL
);

-- When the request and case of a failed or cancelled job were dropped by
-- the retention setting (NULL: kept). Versions keep their own request.
ALTER TABLE jobs ADD COLUMN request_pruned_at TEXT;
CREATE INDEX jobs_prunable ON jobs (finished_at) WHERE state IN ('failed', 'cancelled') AND request_pruned_at IS NULL;

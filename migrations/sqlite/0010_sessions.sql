-- Browser sessions (the board's login, issue 24): kept in the store so
-- that they survive a restart. Only the SHA-256 of the cookie value is
-- kept (a copy of this table opens no session), with the SHA-256 of the
-- token that opened it (the session ends when that token leaves the
-- tokens file: the service compares it with the file's digests). The CSRF
-- token of a session is derived from the cookie value, so it is not kept.
CREATE TABLE sessions (
    id_sha256    TEXT PRIMARY KEY NOT NULL,  -- SHA-256 (hex) of the cookie value
    token_sha256 TEXT NOT NULL,              -- SHA-256 (hex) of its token
    created_at   TEXT NOT NULL,              -- RFC 3339
    expires_at   TEXT NOT NULL               -- RFC 3339, the same width: compared as text
);
CREATE INDEX sessions_by_token ON sessions (token_sha256, created_at);
CREATE INDEX sessions_by_expiry ON sessions (expires_at);

//! `POST /v1/backup`: a consistent copy of the service's SQLite database,
//! taken while the service runs and answered as the body (designer
//! token). The service holds its SQLite file in exclusive locking mode, so
//! no other process can read it while it runs: `chango backup` asks the
//! service. The copy is `VACUUM INTO` a new file in the temporary folder
//! (one read transaction on the store's connection: designs and reads wait
//! for it, about a second for 100 MB), read back whole, deleted, and sent
//! with its SHA-256 in `X-Chango-Backup-Sha256`. A PostgreSQL store is
//! backed up with `pg_dump` (409 `backup_by_pg_dump` names the line).

use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};

use super::AppState;
use crate::service::domain::error::AppError;
use crate::service::store::{audit::sha256_hex, Backend, PG_DUMP_HINT};

/// The header carrying the body's SHA-256.
pub const BACKUP_SHA256_HEADER: &str = "x-chango-backup-sha256";

/// `POST /v1/backup`.
pub async fn post_backup(State(st): State<AppState>) -> Result<Response, AppError> {
    if st.store.backend() == Backend::Postgres {
        return Err(AppError::new(
            axum::http::StatusCode::CONFLICT,
            "backup_by_pg_dump",
            PG_DUMP_HINT,
        ));
    }
    let path = std::env::temp_dir().join(format!("chango-backup-{}.db", uuid::Uuid::new_v4()));
    let shown = path.display().to_string();
    let started = std::time::Instant::now();
    let written = st.store.backup_into(&shown).await;
    let bytes = match written {
        Ok(()) => {
            let p = path.clone();
            tokio::task::spawn_blocking(move || std::fs::read(&p))
                .await
                .map_err(AppError::internal)?
        }
        Err(e) => {
            let _ = std::fs::remove_file(&path);
            tracing::error!(path = %shown, error = %format!("{e:#}"), "backup failed");
            return Err(AppError::unavailable(
                "backup_failed",
                format!("the backup could not be written: {e:#}"),
                30,
            ));
        }
    };
    let _ = std::fs::remove_file(&path);
    let bytes = bytes.map_err(|e| AppError::internal(anyhow::Error::new(e)))?;
    let sha = sha256_hex(&bytes);
    tracing::info!(
        bytes = bytes.len(),
        sha256 = %sha,
        seconds = started.elapsed().as_secs_f64(),
        "backup taken"
    );
    let mut resp = (
        [
            (header::CONTENT_TYPE, "application/vnd.sqlite3"),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"chango-backup.db\"",
            ),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes,
    )
        .into_response();
    if let Ok(v) = HeaderValue::from_str(&sha) {
        resp.headers_mut().insert(BACKUP_SHA256_HEADER, v);
    }
    Ok(resp)
}

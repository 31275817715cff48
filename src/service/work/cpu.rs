//! Short CPU-bound work (an assessment, an adjusted table, a rendered
//! body) run off the async runtime, bounded by a semaphore. Its own module
//! so that the bodies ([`super::representation`]) and the handlers can use
//! it without importing the job pool.

use tokio::sync::Semaphore;
use tracing::Span;

use crate::service::domain::error::AppError;

/// Run short CPU work (an assessment, an adjusted table) off the runtime,
/// at most `permits` at a time, in the caller's span.
pub async fn run_cpu<T, F>(limit: &Semaphore, f: F) -> Result<T, AppError>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    let _permit = limit.acquire().await.map_err(AppError::internal)?;
    let span = Span::current();
    tokio::task::spawn_blocking(move || span.in_scope(f))
        .await
        .map_err(AppError::internal)
}

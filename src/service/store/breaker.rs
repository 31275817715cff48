//! Knowing that a PostgreSQL server is gone without waiting on it.
//!
//! A pool asked for a connection to a stopped server retries until its
//! acquire deadline, and a statement on a connection to a server that
//! stopped answering waits for the kernel; either way a request would wait
//! seconds for its 503. So every store call of a PostgreSQL store passes
//! through a [`Breaker`]:
//!
//! - a call that has not answered within [`SUSPECT_AFTER`] races a fresh
//!   connection to the server (a handshake and `SELECT 1`, bounded by
//!   [`REACH_TIMEOUT`]); if the server refuses or fails it, the store is
//!   *down* (a look that only runs out of time proves nothing on a loaded
//!   machine, so the call is then waited for: a server that hangs without
//!   refusing is bounded by the acquire and statement timeouts, not here): the call
//!   is dropped (a transaction rolls back) and answered
//!   [`StoreUnavailable`];
//! - while down, every call is answered [`StoreUnavailable`] at once, and
//!   a background task tries the server again every [`RECHECK_EVERY`],
//!   clearing the state when it answers; then the pool reconnects by
//!   itself (and the guard's repair renews it);
//! - a slow call to a server that answers (a busy pool, a long statement)
//!   is left to finish.
//!
//! So a store outage is answered within `SUSPECT_AFTER + REACH_TIMEOUT`
//! (0.75 s) for the call that finds it, and at once after. SQLite (a local
//! file) has no breaker: its faults are errors of the call itself.

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::{Backend, StoreResult, StoreUnavailable};

/// A call slower than this makes the breaker look at the server.
pub const SUSPECT_AFTER: Duration = Duration::from_millis(250);

/// Longest a look at the server may take (connect, handshake, `SELECT 1`).
pub const REACH_TIMEOUT: Duration = Duration::from_millis(500);

/// How often a down server is tried again.
pub const RECHECK_EVERY: Duration = Duration::from_secs(1);

#[derive(Debug)]
struct Down {
    since: Instant,
    reason: String,
}

/// See the module doc.
#[derive(Debug, Clone, Default)]
pub struct Breaker {
    inner: Option<Arc<Inner>>,
}

#[derive(Debug)]
struct Inner {
    url: String,
    backend: Backend,
    down: Mutex<Option<Down>>,
    rechecking: AtomicBool,
}

impl Breaker {
    /// No breaker: every call waits for its own answer.
    pub fn none() -> Breaker {
        Breaker::default()
    }

    /// A breaker for the store at `url` (PostgreSQL only).
    pub fn for_url(url: &str) -> Breaker {
        match Backend::of_url(url) {
            Some(Backend::Postgres) => Breaker {
                inner: Some(Arc::new(Inner {
                    url: url.to_string(),
                    backend: Backend::Postgres,
                    down: Mutex::new(None),
                    rechecking: AtomicBool::new(false),
                })),
            },
            _ => Breaker::none(),
        }
    }

    /// Why and for how long the store has been down, if it is.
    pub fn down(&self) -> Option<(String, Duration)> {
        let inner = self.inner.as_ref()?;
        let d = inner.down.lock().unwrap_or_else(|e| e.into_inner());
        d.as_ref().map(|d| (d.reason.clone(), d.since.elapsed()))
    }

    /// `call`, answered as the module doc says.
    pub async fn run<T>(&self, call: impl Future<Output = StoreResult<T>>) -> StoreResult<T> {
        let Some(inner) = &self.inner else {
            return call.await;
        };
        if let Some((reason, _)) = self.down() {
            return Err(inner.unavailable(&reason));
        }
        tokio::pin!(call);
        if let Ok(r) = tokio::time::timeout(SUSPECT_AFTER, &mut call).await {
            return r;
        }
        tokio::select! {
            r = &mut call => r,
            reach = reach(&inner.url) => match reach {
                Ok(()) => call.await,
                // A look that only ran out of time proves nothing (a loaded
                // machine opens connections slowly): the call is waited for.
                Err(Reach::Slow(_)) => call.await,
                Err(Reach::Refused(reason)) => {
                    Inner::mark_down(inner, reason.clone());
                    Err(inner.unavailable(&reason))
                }
            },
        }
    }
}

impl Inner {
    fn unavailable(&self, reason: &str) -> anyhow::Error {
        anyhow::Error::new(StoreUnavailable {
            backend: self.backend,
            reason: format!("the server does not answer ({reason})"),
            schema: false,
        })
    }

    fn mark_down(this: &Arc<Inner>, reason: String) {
        {
            let mut d = this.down.lock().unwrap_or_else(|e| e.into_inner());
            if d.is_none() {
                tracing::error!(backend = this.backend.as_str(), reason = %reason, "store down: calls are answered 503 at once until it answers again");
                *d = Some(Down {
                    since: Instant::now(),
                    reason,
                });
            }
        }
        if this.rechecking.swap(true, Ordering::SeqCst) {
            return;
        }
        let Ok(rt) = tokio::runtime::Handle::try_current() else {
            this.rechecking.store(false, Ordering::SeqCst);
            return;
        };
        let this = this.clone();
        rt.spawn(async move {
            loop {
                tokio::time::sleep(RECHECK_EVERY).await;
                match reach(&this.url).await {
                    Ok(()) => {
                        let was = this.down.lock().unwrap_or_else(|e| e.into_inner()).take();
                        if let Some(d) = was {
                            tracing::info!(
                                backend = this.backend.as_str(),
                                down_s = d.since.elapsed().as_secs_f64(),
                                "store answers again"
                            );
                        }
                        break;
                    }
                    Err(Reach::Slow(reason) | Reach::Refused(reason)) => {
                        if let Some(d) =
                            this.down.lock().unwrap_or_else(|e| e.into_inner()).as_mut()
                        {
                            d.reason = reason;
                        }
                    }
                }
            }
            this.rechecking.store(false, Ordering::SeqCst);
        });
    }
}

/// A fresh connection to the server answers `SELECT 1` within
/// [`REACH_TIMEOUT`].
/// Why a look at the server failed.
enum Reach {
    /// It did not finish within [`REACH_TIMEOUT`] (no proof of an outage).
    Slow(String),
    /// The server refused or failed the connection: it is gone.
    Refused(String),
}

async fn reach(url: &str) -> Result<(), Reach> {
    use sqlx::Connection;
    let look = async {
        let mut c = sqlx::PgConnection::connect(url)
            .await
            .map_err(|e| short(&e.to_string()))?;
        let r = sqlx::query("SELECT 1")
            .execute(&mut c)
            .await
            .map(|_| ())
            .map_err(|e| short(&e.to_string()));
        let _ = c.close().await;
        r
    };
    match tokio::time::timeout(REACH_TIMEOUT, look).await {
        Ok(r) => r.map_err(Reach::Refused),
        Err(_) => Err(Reach::Slow(format!(
            "no connection within {} ms",
            REACH_TIMEOUT.as_millis()
        ))),
    }
}

fn short(s: &str) -> String {
    s.chars().take(200).collect()
}

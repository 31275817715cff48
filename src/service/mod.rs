//! The service: HTTP API, design jobs on a worker pool, the store, settings
//! and telemetry. It depends on the engine; the engine knows nothing of it.
//!
//! [`Application::build`] wires everything from [`config::Settings`];
//! [`Application::run_until_stopped`] serves until SIGTERM or Ctrl-C, then
//! stops accepting, lets running designs finish for the grace period and
//! leaves the rest queued for the next start.

pub mod base;
pub mod config;
pub mod domain;
pub mod http;
pub mod store;
pub mod telemetry;
pub mod work;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;

use self::base::metrics::Metrics;
use self::base::time;
use self::config::Settings;
use self::domain::missions::Missions;
use self::http::api::AppState;
use self::http::auth::{Auth, Tokens};
use self::http::{api, server};
use self::store::{Store, StoreOptions};
use self::work::cache;
use self::work::jobs::{PoolOptions, WorkerPool};
use self::work::montecarlo::McRuntime;
use self::work::worker::{JobQueue, QueuedJob};

/// A built service, bound to its port, workers running.
pub struct Application {
    listener: TcpListener,
    addr: SocketAddr,
    router: axum::Router,
    pool: Arc<WorkerPool>,
    store: Arc<dyn Store>,
    metrics: Arc<Metrics>,
    limits: server::ConnLimits,
    grace: Duration,
    retention: tokio::task::JoinHandle<()>,
}

/// With no tokens the service must not be reachable from elsewhere: keep
/// the port, force the loopback address.
fn effective_listen(settings: &Settings, auth: bool) -> SocketAddr {
    let addr = settings.listen;
    if auth || addr.ip().is_loopback() {
        addr
    } else {
        SocketAddr::from(([127, 0, 0, 1], addr.port()))
    }
}

impl Application {
    /// Load tokens and missions, open the store (migrations), start the
    /// workers, re-queue unfinished jobs and bind the listener.
    pub async fn build(settings: Settings) -> anyhow::Result<Application> {
        settings.validate()?;
        server::check_open_file_limit(&settings)?;
        let tokens = match &settings.tokens_file {
            Some(p) => Tokens::from_file(p).map_err(|e| anyhow::anyhow!("tokens_file: {e}"))?,
            None => Tokens::none(),
        };
        let missions = Arc::new(Missions::load(settings.mission_dir.as_deref())?);
        let replica = settings.replica();
        let metrics = Arc::new(Metrics::new(&replica));
        // Bound first, so that while the store cannot be used (a full
        // disk, PostgreSQL not up yet) the probes answer why.
        let addr = effective_listen(&settings, tokens.enabled());
        let listener = TcpListener::bind(addr)
            .await
            .with_context(|| format!("binding {addr}"))?;
        let (listener, guarded) = open_store_waiting(
            listener,
            &settings,
            StoreOptions {
                replica: replica.clone(),
                lease: Duration::from_secs_f64(settings.lease_s),
                sqlite_exclusive: true,
            },
            metrics.clone(),
        )
        .await?;
        let store: Arc<dyn Store> = guarded.clone();
        let versions = Arc::new(cache::VersionCache::new(
            cache::VERSIONS_KEPT,
            cache::VERSION_BYTES_KEPT,
        ));
        let queue = JobQueue::new(settings.queue_bound);
        let mc = Arc::new(McRuntime::new());
        // Chunks and finalizations a previous process left running.
        let mc_recovered = store.recover_mc(&time::now_rfc3339()).await?;
        if mc_recovered > 0 {
            tracing::info!(
                claims = mc_recovered,
                "re-queued Monte Carlo chunks left unfinished by the previous process"
            );
        }
        // Engine-out fits a previous process left running.
        let fits_recovered = store.recover_fits(&time::now_rfc3339()).await?;
        if fits_recovered > 0 {
            tracing::info!(
                fits = fits_recovered,
                "re-queued engine-out fits left unfinished by the previous process"
            );
        }
        let pool = Arc::new(
            WorkerPool::start(
                PoolOptions {
                    workers: settings.workers,
                    job_timeout: Duration::from_secs_f64(settings.job_timeout_s),
                    lease: Duration::from_secs_f64(settings.lease_s),
                    protection: crate::service::work::protection::ProtectionSettings {
                        draws: settings.protection_draws,
                        percentile: settings.protection_percentile,
                        default_hours: settings.protection_default_hours,
                    },
                    priority: settings.worker_priority,
                },
                queue.clone(),
                store.clone(),
                metrics.clone(),
                versions.clone(),
                missions.clone(),
                mc.clone(),
            )
            .context("starting the design workers")?,
        );
        let recovered = store.recover_jobs(&time::now_rfc3339()).await?;
        if !recovered.is_empty() {
            tracing::info!(
                jobs = recovered.len(),
                "re-queued jobs left unfinished by the previous process"
            );
        }
        for rec in &recovered {
            queue.push_recovered(QueuedJob::of(rec));
        }
        // Statistical checks a previous process did not make.
        for launch in store.list_launches().await? {
            pool.protect_launch(&launch);
        }
        if !tokens.enabled() {
            if addr != settings.listen {
                tracing::warn!(
                    configured = %settings.listen, listening = %addr,
                    "no tokens configured: auth is off, so the service binds to loopback only"
                );
            } else {
                tracing::warn!("no tokens configured: auth is off; bound to loopback only");
            }
        } else {
            let (designers, readers) = tokens.counts();
            tracing::info!(designers, readers, "bearer tokens loaded");
        }
        let addr = listener.local_addr()?;
        let settings = Arc::new(settings);
        let retention = tokio::spawn(prune_requests(
            store.clone(),
            Duration::from_secs_f64(settings.failed_request_retention_h * 3600.0),
        ));
        let state = AppState::new(api::Shared {
            store: store.clone(),
            store_health: guarded,
            missions,
            pool: pool.clone(),
            montecarlo: mc,
            metrics: metrics.clone(),
            versions,
            cpu: Arc::new(Semaphore::new(settings.workers.max(2))),
            plots: Arc::default(),
            auth: Arc::new(Auth::with_store(
                tokens,
                settings.tokens_file.clone(),
                store.clone(),
            )),
            settings: settings.clone(),
        });
        let missions_n = state.missions.len();
        let state_backend = state.store.backend().as_str();
        let router = api::router(state);
        tracing::info!(
            %addr, workers = settings.workers, queue_bound = settings.queue_bound,
            missions = missions_n, backend = state_backend, replica = %replica,
            max_connections = settings.max_connections,
            "chango listening"
        );
        Ok(Application {
            listener,
            addr,
            router,
            pool,
            store,
            metrics,
            limits: server::ConnLimits::of(&settings),
            grace: Duration::from_secs(settings.shutdown_grace_s),
            retention,
        })
    }

    /// The bound port (useful with port 0).
    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// The bound address.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serve until SIGTERM or Ctrl-C.
    pub async fn run_until_stopped(self) -> anyhow::Result<()> {
        self.run_until(shutdown_signal()).await
    }

    /// Serve until `stop` completes, then shut down gracefully: stop
    /// accepting, and within one grace period let the connections finish
    /// their requests and the running designs finish (both at once).
    pub async fn run_until(
        self,
        stop: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<()> {
        let (stopped_tx, stopped_rx) = tokio::sync::oneshot::channel::<()>();
        let http = server::Server::new(self.listener, self.router, self.limits, self.metrics);
        let grace = self.grace;
        let serving = tokio::spawn(async move {
            http.run(
                async move {
                    stop.await;
                    let _ = stopped_tx.send(());
                },
                grace,
            )
            .await
        });
        // The accept loop ends only after the stop signal; an error here
        // is the serving task's panic.
        let _ = stopped_rx.await;
        tracing::info!(
            grace_s = self.grace.as_secs(),
            "stopped accepting; letting open requests and running designs finish"
        );
        let (served, ()) = tokio::join!(serving, self.pool.shutdown(self.grace));
        served.context("serving HTTP")?;
        self.retention.abort();
        self.store.close().await;
        tracing::info!("chango stopped");
        Ok(())
    }
}

/// The first wait before trying the store again at start.
const START_RETRY_FIRST: Duration = Duration::from_secs(1);

/// The longest wait between two tries of the store at start.
const START_RETRY_MAX: Duration = Duration::from_secs(10);

/// Why the store could not be opened, when it is a fault outside the
/// service (the disk full or unwritable, the database server down or
/// refusing): worth waiting for. `None` for anything else (a bad URL, a
/// schema newer than this binary), which ends the start.
fn store_fault_at_start(url: &str, e: &anyhow::Error) -> Option<String> {
    let backend = store::Backend::of_url(url)?;
    e.chain().find_map(|cause| {
        if let Some(u) = cause.downcast_ref::<store::StoreUnavailable>() {
            return Some(u.reason.clone());
        }
        if let Some(sq) = cause.downcast_ref::<sqlx::Error>() {
            return store::classify(backend, sq).map(|f| f.reason);
        }
        cause
            .downcast_ref::<std::io::Error>()
            .map(|io| format!("I/O error: {io}"))
    })
}

/// Open the store, and while it cannot be used for a fault outside the
/// service (see [`store_fault_at_start`]: a full disk is the case of issue
/// 25, which used to end the start) wait and try again, 1 s then doubling
/// up to 10 s, logging why at every try. Meanwhile `listener` serves
/// [`api::starting_router`] (`/readyz` 503 with the reason, every
/// other route 503 `starting` + Retry-After) on a second handle of the
/// same socket, stopped once the store opens. SIGTERM or Ctrl-C during the
/// wait ends the start with an error naming the reason.
async fn open_store_waiting(
    listener: TcpListener,
    settings: &Settings,
    options: StoreOptions,
    metrics: Arc<Metrics>,
) -> anyhow::Result<(TcpListener, Arc<store::guard::Guarded>)> {
    type Startup = (
        tokio::sync::oneshot::Sender<()>,
        tokio::task::JoinHandle<()>,
        Arc<std::sync::RwLock<api::Starting>>,
    );
    let url = &settings.database_url;
    let mut listener = listener;
    let mut starting: Option<Startup> = None;
    let mut delay = START_RETRY_FIRST;
    let mut attempts = 0u32;
    let stop_startup = |s: Option<Startup>| async move {
        if let Some((tx, task, _)) = s {
            let _ = tx.send(());
            let _ = task.await;
        }
    };
    loop {
        attempts += 1;
        let e = match store::connect_guarded(url, options.clone()).await {
            Ok(g) => {
                if starting.is_some() {
                    tracing::info!(attempts, "the store can be used now: starting");
                }
                stop_startup(starting.take()).await;
                return Ok((listener, g));
            }
            Err(e) => e,
        };
        let Some(reason) = store_fault_at_start(url, &e) else {
            stop_startup(starting.take()).await;
            return Err(e);
        };
        tracing::warn!(
            %reason, attempts, retry_in_s = delay.as_secs_f64(),
            "the store cannot be used at start (a full disk, an unwritable file or a database \
             server down): waiting, then trying again"
        );
        if starting.is_none() {
            // Two handles of one socket: this one serves the probes now,
            // the other goes to the service once the store opens.
            let std_listener = listener.into_std()?;
            let probe_listener = TcpListener::from_std(std_listener.try_clone()?)?;
            listener = TcpListener::from_std(std_listener)?;
            let why = Arc::new(std::sync::RwLock::new(api::Starting::default()));
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            let probes = server::Server::new(
                probe_listener,
                api::starting_router(why.clone()),
                server::ConnLimits::of(settings),
                metrics.clone(),
            );
            let task = tokio::spawn(probes.run(
                async move {
                    let _ = rx.await;
                },
                Duration::from_secs(1),
            ));
            tracing::warn!(
                addr = %listener.local_addr()?,
                probes = "/readyz answers 503 with the reason; other routes 503 starting",
                "chango waiting for its store"
            );
            starting = Some((tx, task, why));
        }
        if let Some((_, _, why)) = &starting {
            *why.write().unwrap_or_else(|e| e.into_inner()) = api::Starting {
                reason: reason.clone(),
                attempts,
                retry_in_s: delay.as_secs_f64(),
            };
        }
        tokio::select! {
            _ = tokio::time::sleep(delay) => {}
            _ = shutdown_signal() => {
                stop_startup(starting.take()).await;
                anyhow::bail!("stopped while waiting for the store ({reason})");
            }
        }
        delay = (delay * 2).min(START_RETRY_MAX);
    }
}

/// Drop the requests of failed and cancelled jobs older than `keep`
/// (`failed_request_retention_h`), at start and then every quarter of
/// `keep` (between 1 s and 1 h). A sweep the store refuses is tried at the
/// next one.
async fn prune_requests(store: Arc<dyn Store>, keep: Duration) {
    let every = (keep / 4).clamp(Duration::from_secs(1), Duration::from_secs(3600));
    loop {
        let cutoff = ::time::OffsetDateTime::now_utc()
            - ::time::Duration::try_from(keep).unwrap_or(::time::Duration::MAX);
        match store
            .prune_requests(&time::format_utc(cutoff), &time::now_rfc3339())
            .await
        {
            Ok(0) => {}
            Ok(n) => tracing::info!(
                jobs = n,
                "dropped the requests of failed and cancelled jobs past their retention"
            ),
            Err(e) => tracing::warn!(error = %e, "could not prune old requests; tried again later"),
        }
        tokio::time::sleep(every).await;
    }
}

/// SIGTERM or Ctrl-C.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!(error = %e, "cannot listen for Ctrl-C");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => tracing::info!("Ctrl-C: shutting down"),
        _ = term => tracing::info!("SIGTERM: shutting down"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_tokens_only_loopback() {
        let mut s = Settings {
            listen: "0.0.0.0:9000".parse().unwrap(),
            ..Settings::default()
        };
        assert_eq!(effective_listen(&s, false).to_string(), "127.0.0.1:9000");
        assert_eq!(effective_listen(&s, true).to_string(), "0.0.0.0:9000");
        s.listen = "[::1]:9000".parse().unwrap();
        assert_eq!(effective_listen(&s, false).to_string(), "[::1]:9000");
    }
}

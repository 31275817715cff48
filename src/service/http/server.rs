//! The HTTP/1.1 server under the router: an accept loop with a cap on the
//! connections served at once, a small reserve past the cap on which only
//! the probes answer, a header-read and an idle timeout per connection, and
//! a graceful drain on shutdown.
//!
//! `axum::serve` has none of these knobs, so connections are served here
//! with hyper's HTTP/1 connection builder, as `axum::serve` does inside.
//! hyper's own `header_read_timeout` is off: it starts whenever hyper waits
//! for a head, so it would also be the keep-alive idle timeout. Instead a
//! watchdog per connection reads the connection's activity (bytes moved,
//! requests in progress, when the current head began) and closes it when:
//! - a head is not complete `header_read_timeout` after the connection
//!   opened or after the head's first byte (a slow or silent client);
//! - no request is in progress and no byte has moved for `idle_timeout`
//!   (an idle keep-alive connection, a silent one owing its head when the
//!   idle timeout is the shorter, or a client that stopped reading its
//!   response).
//!
//! A request in progress (its handler running) is never cut by either; the
//! request timeout bounds it. On shutdown hyper finishes the requests in
//! progress and closes kept-alive connections between requests; the
//! watchdog closes the ones that owe a head (hyper would wait for a new
//! connection's first request), so silent clients cannot hold a stop.

use std::convert::Infallible;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, Response};
use axum::response::IntoResponse;
use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, OwnedSemaphorePermit, Semaphore};
use tokio::time::Instant;
use tower::ServiceExt;

use crate::service::base::metrics::Metrics;
use crate::service::config::Settings;
use crate::service::domain::error::AppError;

/// The routes a reserve connection answers: liveness, readiness, metrics.
pub const PROBE_PATHS: &[&str] = &["/healthz", "/readyz", "/metrics"];

/// Connection limits and timeouts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConnLimits {
    /// A head must be complete this long after the connection opened or
    /// after its first byte.
    pub header_read_timeout: Duration,
    /// No request in progress and no byte moved for this long: closed.
    pub idle_timeout: Duration,
    /// Connections served at once.
    pub max_connections: usize,
    /// Connections past the cap that answer only [`PROBE_PATHS`].
    pub reserve: usize,
}

impl ConnLimits {
    /// The limits of `settings`.
    pub fn of(settings: &Settings) -> ConnLimits {
        ConnLimits {
            header_read_timeout: Duration::from_secs_f64(settings.header_read_timeout_s),
            idle_timeout: Duration::from_secs_f64(settings.idle_timeout_s),
            max_connections: settings.max_connections,
            reserve: settings.connection_reserve,
        }
    }
}

/// The soft limit on open files of this process (Linux `/proc/self/limits`),
/// if it can be read.
pub fn open_file_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = text.lines().find(|l| l.starts_with("Max open files"))?;
    let soft = line
        .trim_start_matches("Max open files")
        .split_whitespace()
        .next()?;
    if soft == "unlimited" {
        Some(u64::MAX)
    } else {
        soft.parse().ok()
    }
}

/// File descriptors kept for everything but client connections: the
/// listener, the database pool and files, logs, the runtime.
pub const FDS_KEPT: u64 = 64;

/// Refuse connection settings this process could not honour: every
/// connection is a file descriptor, and one accept past the open-file
/// limit fails (EMFILE) instead of being answered.
pub fn check_open_file_limit(settings: &Settings) -> anyhow::Result<()> {
    let Some(limit) = open_file_limit() else {
        return Ok(());
    };
    let needed = (settings.max_connections + settings.connection_reserve) as u64 + FDS_KEPT;
    if needed > limit {
        anyhow::bail!(
            "setting max_connections: {} connections + a reserve of {} + {FDS_KEPT} kept \
             need {needed} file descriptors, above this process's open-file limit of {limit} \
             (raise it, e.g. LimitNOFILE= in the systemd unit, or lower max_connections)",
            settings.max_connections,
            settings.connection_reserve
        );
    }
    Ok(())
}

const NONE: u64 = u64::MAX;

/// What a connection is doing, updated by its I/O and its requests, read
/// by its watchdog. Times are milliseconds since the connection opened.
#[derive(Debug)]
struct Activity {
    opened: Instant,
    last_io_ms: AtomicU64,
    /// When the head being read began (`NONE` while a request is in
    /// progress, or between requests before the next one's first byte).
    head_since_ms: AtomicU64,
    in_flight: AtomicUsize,
}

/// Why the watchdog closed a connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    /// Fine until then; look again.
    Wait(Instant),
    HeaderTimeout,
    IdleTimeout,
    /// Shutting down, and no request has begun on it: hyper closes idle
    /// kept-alive connections itself, but waits for a new connection's
    /// first request.
    Drained,
}

impl Activity {
    fn new() -> Activity {
        Activity {
            opened: Instant::now(),
            last_io_ms: AtomicU64::new(0),
            // A new connection owes its first head at once.
            head_since_ms: AtomicU64::new(0),
            in_flight: AtomicUsize::new(0),
        }
    }

    fn now_ms(&self) -> u64 {
        self.opened.elapsed().as_millis() as u64
    }

    fn read(&self) {
        self.read_at(self.now_ms());
    }

    fn read_at(&self, now: u64) {
        self.last_io_ms.store(now, Ordering::Relaxed);
        if self.in_flight.load(Ordering::Acquire) == 0 {
            let _ =
                self.head_since_ms
                    .compare_exchange(NONE, now, Ordering::AcqRel, Ordering::Relaxed);
        }
    }

    fn wrote(&self) {
        self.wrote_at(self.now_ms());
    }

    fn wrote_at(&self, now: u64) {
        self.last_io_ms.store(now, Ordering::Relaxed);
    }

    fn request_started(self: &Arc<Self>) -> InFlight {
        self.in_flight.fetch_add(1, Ordering::AcqRel);
        self.head_since_ms.store(NONE, Ordering::Release);
        InFlight(self.clone())
    }

    fn check(&self, limits: &ConnLimits, draining: bool) -> Verdict {
        self.check_at(self.now_ms(), limits, draining)
    }

    fn check_at(&self, now: u64, limits: &ConnLimits, draining: bool) -> Verdict {
        let at = |ms: u64| self.opened + Duration::from_millis(ms);
        if self.in_flight.load(Ordering::Acquire) > 0 {
            let next = limits.header_read_timeout.min(limits.idle_timeout);
            return Verdict::Wait(at(now) + next);
        }
        let head = self.head_since_ms.load(Ordering::Acquire);
        if draining && head != NONE {
            return Verdict::Drained;
        }
        // No request in progress: the idle timeout runs whether or not a
        // head is owed (a silent connection is idle even when the header
        // timeout, if longer, has time left), and an owed head also has
        // its header timeout; the earlier closes.
        let last = self.last_io_ms.load(Ordering::Relaxed);
        let idle_deadline = last.saturating_add(limits.idle_timeout.as_millis() as u64);
        let header_deadline = if head != NONE {
            head.saturating_add(limits.header_read_timeout.as_millis() as u64)
        } else {
            NONE
        };
        if now >= header_deadline && header_deadline <= idle_deadline {
            Verdict::HeaderTimeout
        } else if now >= idle_deadline {
            Verdict::IdleTimeout
        } else if now >= header_deadline {
            Verdict::HeaderTimeout
        } else {
            Verdict::Wait(at(header_deadline.min(idle_deadline)))
        }
    }
}

/// A request in progress on a connection; its end is activity too.
struct InFlight(Arc<Activity>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.wrote();
        self.0.in_flight.fetch_sub(1, Ordering::AcqRel);
    }
}

/// The socket, noting every byte read or written.
struct Tracked {
    io: TcpStream,
    activity: Arc<Activity>,
}

impl AsyncRead for Tracked {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        let r = Pin::new(&mut this.io).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            this.activity.read();
        }
        r
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let r = Pin::new(&mut this.io).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            this.activity.wrote();
        }
        r
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let r = Pin::new(&mut this.io).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            this.activity.wrote();
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_shutdown(cx)
    }
}

/// The server's phase, broadcast to every connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Serving,
    /// Finish the request in progress, then close.
    Draining,
    /// Close now.
    Abort,
}

/// Which pool a connection holds a permit of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pool {
    Main,
    Reserve,
}

/// The accept loop, with its connections' permits.
pub struct Server {
    listener: TcpListener,
    router: Router,
    limits: ConnLimits,
    metrics: Arc<Metrics>,
}

impl Server {
    /// A server of `router` on a bound listener.
    pub fn new(
        listener: TcpListener,
        router: Router,
        limits: ConnLimits,
        metrics: Arc<Metrics>,
    ) -> Server {
        Server {
            listener,
            router,
            limits,
            metrics,
        }
    }

    /// Accept until `stop` completes; then stop accepting, let every
    /// connection finish the request in progress, and return once they
    /// are all closed or `drain` has passed (the rest are closed then).
    pub async fn run(self, stop: impl std::future::Future<Output = ()>, drain: Duration) {
        let Server {
            listener,
            router,
            limits,
            metrics,
        } = self;
        let main = Arc::new(Semaphore::new(limits.max_connections));
        let reserve = Arc::new(Semaphore::new(limits.reserve));
        let (phase_tx, phase_rx) = watch::channel(Phase::Serving);
        tokio::pin!(stop);
        loop {
            let accepted = tokio::select! {
                r = listener.accept() => r,
                _ = &mut stop => break,
            };
            let (stream, peer) = match accepted {
                Ok(x) => x,
                Err(e) => {
                    accept_error(e).await;
                    continue;
                }
            };
            let (permit, pool) = if let Ok(p) = main.clone().try_acquire_owned() {
                metrics.connections.accepted.fetch_add(1, Ordering::Relaxed);
                (p, Pool::Main)
            } else if let Ok(p) = reserve.clone().try_acquire_owned() {
                metrics.connections.reserve.fetch_add(1, Ordering::Relaxed);
                (p, Pool::Reserve)
            } else {
                metrics.connections.refused.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(%peer, "connection cap and reserve full: closed at once");
                drop(stream);
                continue;
            };
            if let Err(e) = stream.set_nodelay(true) {
                tracing::debug!(%peer, error = %e, "cannot set TCP_NODELAY");
            }
            tokio::spawn(serve_connection(Conn {
                stream,
                peer,
                pool,
                permit,
                router: router.clone(),
                limits,
                metrics: metrics.clone(),
                phase: phase_rx.clone(),
            }));
        }
        drop(listener);
        drop(phase_rx);
        let started = Instant::now();
        let _ = phase_tx.send(Phase::Draining);
        let all_closed = async {
            let _m = main.acquire_many(limits.max_connections as u32).await;
            let _r = reserve.acquire_many(limits.reserve as u32).await;
        };
        if tokio::time::timeout(drain, all_closed).await.is_err() {
            let open = (limits.max_connections - main.available_permits())
                + (limits.reserve - reserve.available_permits());
            tracing::warn!(
                open,
                drain_s = drain.as_secs_f64(),
                "connections still open after the drain: closing them"
            );
            let _ = phase_tx.send(Phase::Abort);
            let _ = tokio::time::timeout(Duration::from_secs(1), async {
                let _m = main.acquire_many(limits.max_connections as u32).await;
                let _r = reserve.acquire_many(limits.reserve as u32).await;
            })
            .await;
        } else {
            tracing::info!(
                seconds = started.elapsed().as_secs_f64(),
                "every HTTP connection closed"
            );
        }
    }
}

/// As `axum::serve`: errors of one connection (reset before accept) are
/// not the listener's; anything else (out of file descriptors) waits a
/// second before the next accept so the loop does not spin.
async fn accept_error(e: io::Error) {
    use io::ErrorKind::*;
    if matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    ) {
        return;
    }
    tracing::error!(error = %e, "accept failed; retrying in 1 s");
    tokio::time::sleep(Duration::from_secs(1)).await;
}

struct Conn {
    stream: TcpStream,
    peer: SocketAddr,
    pool: Pool,
    permit: OwnedSemaphorePermit,
    router: Router,
    limits: ConnLimits,
    metrics: Arc<Metrics>,
    phase: watch::Receiver<Phase>,
}

/// The answer on a reserve connection to anything but the probes.
fn busy() -> Response<Body> {
    AppError::unavailable(
        "too_many_connections",
        "the service is serving its connection cap (max_connections); \
         only /healthz, /readyz and /metrics answer until connections close",
        1,
    )
    .into_response()
}

async fn serve_connection(c: Conn) {
    let Conn {
        stream,
        peer,
        pool,
        permit,
        router,
        limits,
        metrics,
        mut phase,
    } = c;
    let open = match pool {
        Pool::Main => &metrics.connections.open,
        Pool::Reserve => &metrics.connections.open_reserve,
    };
    open.fetch_add(1, Ordering::Relaxed);
    let activity = Arc::new(Activity::new());
    let io = TokioIo::new(Tracked {
        io: stream,
        activity: activity.clone(),
    });
    let svc = {
        let activity = activity.clone();
        let metrics = metrics.clone();
        hyper::service::service_fn(move |mut req: Request<Incoming>| {
            // The client's address, for the handlers (failed-token throttling).
            req.extensions_mut()
                .insert(axum::extract::ConnectInfo(peer));
            let guard = activity.request_started();
            let router = router.clone();
            let metrics = metrics.clone();
            async move {
                let _guard = guard;
                let resp = if pool == Pool::Reserve && !PROBE_PATHS.contains(&req.uri().path()) {
                    metrics
                        .connections
                        .busy_answers
                        .fetch_add(1, Ordering::Relaxed);
                    busy()
                } else {
                    match router.oneshot(req).await {
                        Ok(r) => r,
                        Err(never) => match never {},
                    }
                };
                Ok::<_, Infallible>(resp)
            }
        })
    };
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        // One request per reserve connection: it must not hold its place.
        .keep_alive(pool == Pool::Main)
        // The watchdog below times heads (see the module comment).
        .header_read_timeout(None);
    let conn = builder.serve_connection(io, svc);
    tokio::pin!(conn);
    let mut draining = false;
    loop {
        let wake = match activity.check(&limits, draining) {
            Verdict::Wait(at) => at,
            Verdict::HeaderTimeout => {
                metrics
                    .connections
                    .header_timeouts
                    .fetch_add(1, Ordering::Relaxed);
                tracing::debug!(%peer, "request head not complete in time: connection closed");
                break;
            }
            Verdict::IdleTimeout => {
                metrics
                    .connections
                    .idle_timeouts
                    .fetch_add(1, Ordering::Relaxed);
                tracing::debug!(%peer, "idle connection closed");
                break;
            }
            Verdict::Drained => {
                tracing::debug!(%peer, "shutting down: connection without a request closed");
                break;
            }
        };
        tokio::select! {
            r = conn.as_mut() => {
                if let Err(e) = r {
                    tracing::debug!(%peer, error = %e, "connection ended with an error");
                }
                break;
            }
            _ = tokio::time::sleep_until(wake) => {}
            changed = phase.changed() => {
                let now = if changed.is_ok() { *phase.borrow_and_update() } else { Phase::Abort };
                match now {
                    Phase::Serving => {}
                    Phase::Draining => {
                        draining = true;
                        conn.as_mut().graceful_shutdown();
                    }
                    Phase::Abort => break,
                }
            }
        }
    }
    open.fetch_sub(1, Ordering::Relaxed);
    drop(permit);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ConnLimits {
        ConnLimits {
            header_read_timeout: Duration::from_millis(100),
            idle_timeout: Duration::from_millis(300),
            max_connections: 1,
            reserve: 1,
        }
    }

    fn waits(v: Verdict) -> bool {
        matches!(v, Verdict::Wait(_))
    }

    #[test]
    fn watchdog_times_heads_and_idleness_separately() {
        let l = limits(); // header 100 ms, idle 300 ms
                          // A new connection owes its head at once: the header timeout runs.
        let a = Arc::new(Activity::new());
        assert!(waits(a.check_at(99, &l, false)));
        assert_eq!(a.check_at(100, &l, false), Verdict::HeaderTimeout);
        // Bytes of the head do not extend it.
        a.read_at(90);
        assert_eq!(a.check_at(100, &l, false), Verdict::HeaderTimeout);

        // A request in progress is never cut, however long.
        let a = Arc::new(Activity::new());
        let guard = a.request_started();
        assert!(waits(a.check_at(5_000, &l, false)));
        drop(guard);
        a.wrote_at(5_000);
        // Between requests the idle timeout runs, not the header one.
        assert!(waits(a.check_at(5_200, &l, false)));
        assert_eq!(a.check_at(5_300, &l, false), Verdict::IdleTimeout);
        // The next head's first byte starts the header timeout again.
        a.read_at(5_250);
        assert!(waits(a.check_at(5_349, &l, false)));
        assert_eq!(a.check_at(5_350, &l, false), Verdict::HeaderTimeout);

        // Bytes moving out (a response being read) keep it alive; once
        // they stop, the idle timeout closes it.
        let a = Arc::new(Activity::new());
        drop(a.request_started());
        for t in (250..=1250).step_by(250) {
            a.wrote_at(t);
            assert!(waits(a.check_at(t + 10, &l, false)));
        }
        assert!(waits(a.check_at(1549, &l, false)));
        assert_eq!(a.check_at(1550, &l, false), Verdict::IdleTimeout);

        // Shutting down: a connection owing a head (a new one, or one that
        // began its next head) is closed; one between requests, or writing
        // a response, is left to hyper; a request in progress finishes.
        let a = Arc::new(Activity::new());
        assert_eq!(a.check_at(1, &l, true), Verdict::Drained);
        let guard = a.request_started();
        assert!(waits(a.check_at(2, &l, true)));
        drop(guard);
        a.wrote_at(3);
        assert!(waits(a.check_at(4, &l, true)));
        a.read_at(5);
        assert_eq!(a.check_at(6, &l, true), Verdict::Drained);
    }

    /// An idle timeout shorter than the header timeout is honoured too: a
    /// connection that owes a head but moves no byte for `idle_timeout` is
    /// idle, whatever time its head still has (before, only the header
    /// timeout ran while a head was owed, so a silent new connection lived
    /// for the longer of the two).
    #[test]
    fn a_short_idle_timeout_closes_a_silent_connection_owing_a_head() {
        let l = ConnLimits {
            header_read_timeout: Duration::from_millis(300),
            idle_timeout: Duration::from_millis(100),
            max_connections: 1,
            reserve: 1,
        };
        // A new connection that says nothing.
        let a = Arc::new(Activity::new());
        assert!(waits(a.check_at(99, &l, false)));
        assert_eq!(a.check_at(100, &l, false), Verdict::IdleTimeout);
        // A head trickled a byte every 90 ms is not idle; its header
        // timeout still closes it.
        let a = Arc::new(Activity::new());
        for t in (90..300).step_by(90) {
            a.read_at(t);
            assert!(waits(a.check_at(t + 5, &l, false)), "at {t} ms");
        }
        assert_eq!(a.check_at(300, &l, false), Verdict::HeaderTimeout);
        // Between requests: the next head's first byte, then silence.
        let a = Arc::new(Activity::new());
        drop(a.request_started());
        a.wrote_at(1_000);
        a.read_at(1_050);
        assert!(waits(a.check_at(1_149, &l, false)));
        assert_eq!(a.check_at(1_150, &l, false), Verdict::IdleTimeout);
    }

    #[test]
    fn open_file_limit_is_read_and_checked() {
        // (An unlimited or huge limit cannot be exceeded by a valid setting.)
        if let Some(limit) = open_file_limit().filter(|l| *l <= 1_000_000) {
            assert!(limit >= 16, "{limit}");
            let s = Settings {
                max_connections: usize::try_from(limit).unwrap(),
                ..Settings::default()
            };
            let e = check_open_file_limit(&s).unwrap_err().to_string();
            assert!(e.contains("max_connections"), "{e}");
        }
    }
}

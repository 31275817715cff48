//! Prometheus text exposition, written by hand: a few counters, gauges and
//! fixed-bucket histograms are all the service needs.
//!
//! Every series about this process carries `replica="…"`, so the replicas
//! sharing one PostgreSQL database can be told apart after aggregation;
//! `chango_jobs{state}` counts the shared database and is the same on every
//! replica, so it has no replica label.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, RwLock};

/// A histogram with fixed upper bounds (seconds or counts).
#[derive(Debug)]
pub struct Histogram {
    bounds: &'static [f64],
    counts: Vec<AtomicU64>,
    // Sum in micro-units so it stays an integer atomic.
    sum_micro: AtomicU64,
    count: AtomicU64,
}

impl Histogram {
    /// Empty, with these bucket bounds.
    pub fn new(bounds: &'static [f64]) -> Self {
        Histogram {
            bounds,
            counts: bounds.iter().map(|_| AtomicU64::new(0)).collect(),
            sum_micro: AtomicU64::new(0),
            count: AtomicU64::new(0),
        }
    }

    /// Record one value.
    pub fn observe(&self, v: f64) {
        if let Some(i) = self.bounds.iter().position(|b| v <= *b) {
            self.counts[i].fetch_add(1, Ordering::Relaxed);
        }
        let micro = if v.is_finite() && v > 0.0 {
            (v * 1e6) as u64
        } else {
            0
        };
        self.sum_micro.fetch_add(micro, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        let mut cumulative = 0;
        for (b, c) in self.bounds.iter().zip(&self.counts) {
            cumulative += c.load(Ordering::Relaxed);
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {cumulative}");
        }
        let count = self.count.load(Ordering::Relaxed);
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {count}");
        let braces = if labels.is_empty() {
            String::new()
        } else {
            format!("{{{labels}}}")
        };
        let _ = writeln!(
            out,
            "{name}_sum{braces} {}",
            self.sum_micro.load(Ordering::Relaxed) as f64 / 1e6
        );
        let _ = writeln!(out, "{name}_count{braces} {count}");
    }
}

const HTTP_BOUNDS: &[f64] = &[
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
];
const DESIGN_BOUNDS: &[f64] = &[
    0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0,
];
const ITERATION_BOUNDS: &[f64] = &[1.0, 2.0, 3.0, 5.0, 8.0, 13.0, 20.0, 50.0, 100.0, 200.0];

/// Request latency histograms by method, then route, then status.
type HttpSeries = BTreeMap<String, BTreeMap<String, BTreeMap<u16, Histogram>>>;

/// The service's metrics.
#[derive(Debug)]
pub struct Metrics {
    replica: String,
    /// Request latency by method, route and status. Nested so that a
    /// request that finds its histogram (every one but the first of its
    /// kind) looks it up by `&str` under the read lock, without allocating.
    http: RwLock<HttpSeries>,
    /// Wall time of a design, accepted by a worker to stored (s).
    pub design_duration_s: Histogram,
    /// A design's turnaround: accepted by the API (the job's `created_at`)
    /// to its version stored, queueing included (s).
    pub design_turnaround_s: Histogram,
    /// Powell iterations of finished designs.
    pub design_iterations: Histogram,
    finished: Mutex<BTreeMap<&'static str, u64>>,
    mc_cases: AtomicU64,
    mc_chunks: Mutex<BTreeMap<&'static str, u64>>,
    /// Connections: open now, and what happened to them.
    pub connections: ConnectionCounters,
}

/// What the server did with connections (`server.rs`).
#[derive(Debug, Default)]
pub struct ConnectionCounters {
    /// Open now, served normally (at most `max_connections`).
    pub open: AtomicU64,
    /// Open now on the reserve past the cap.
    pub open_reserve: AtomicU64,
    /// Accepted and served normally.
    pub accepted: AtomicU64,
    /// Accepted onto the reserve.
    pub reserve: AtomicU64,
    /// Closed at once: the cap and the reserve were full.
    pub refused: AtomicU64,
    /// Closed because a request head was not complete in time.
    pub header_timeouts: AtomicU64,
    /// Closed because the connection sat idle too long.
    pub idle_timeouts: AtomicU64,
    /// Requests answered 503 on the reserve (a route other than the probes).
    pub busy_answers: AtomicU64,
}

impl ConnectionCounters {
    fn render(&self, out: &mut String, r: &str) {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        out.push_str(
            "# HELP chango_http_connections_open Open HTTP connections: `main` under max_connections, `reserve` past it.\n\
             # TYPE chango_http_connections_open gauge\n",
        );
        let _ = writeln!(
            out,
            "chango_http_connections_open{{{r},pool=\"main\"}} {}",
            get(&self.open)
        );
        let _ = writeln!(
            out,
            "chango_http_connections_open{{{r},pool=\"reserve\"}} {}",
            get(&self.open_reserve)
        );
        out.push_str(
            "# HELP chango_http_connection_events_total Connections accepted (`accepted`, `reserve`), refused at the cap and the reserve (`refused`), closed by a timeout (`header_timeout`, `idle_timeout`), and requests answered 503 on the reserve (`busy`).\n\
             # TYPE chango_http_connection_events_total counter\n",
        );
        for (event, a) in [
            ("accepted", &self.accepted),
            ("reserve", &self.reserve),
            ("refused", &self.refused),
            ("header_timeout", &self.header_timeouts),
            ("idle_timeout", &self.idle_timeouts),
            ("busy", &self.busy_answers),
        ] {
            let _ = writeln!(
                out,
                "chango_http_connection_events_total{{{r},event=\"{event}\"}} {}",
                get(a)
            );
        }
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics::new("local")
    }
}

impl Metrics {
    /// Empty, for this replica.
    pub fn new(replica: &str) -> Self {
        Metrics {
            replica: replica.replace(['"', '\\', '\n'], "_"),
            http: RwLock::new(BTreeMap::new()),
            design_duration_s: Histogram::new(DESIGN_BOUNDS),
            design_turnaround_s: Histogram::new(DESIGN_BOUNDS),
            design_iterations: Histogram::new(ITERATION_BOUNDS),
            finished: Mutex::new(BTreeMap::new()),
            mc_cases: AtomicU64::new(0),
            mc_chunks: Mutex::new(BTreeMap::new()),
            connections: ConnectionCounters::default(),
        }
    }
}

/// Values read when the metrics are scraped.
#[derive(Debug, Default)]
pub struct Gauges {
    /// Jobs by state in the store.
    pub jobs_by_state: Vec<(&'static str, i64)>,
    /// Jobs waiting for a worker.
    pub queue_depth: usize,
    /// The most designs queued for one launch (from the store; `None`
    /// when the store did not answer).
    pub deepest_launch_queue: Option<i64>,
    /// `max_queued_per_launch`: the cap that launch queue runs into.
    pub launch_queue_cap: usize,
    /// Workers designing now.
    pub workers_busy: usize,
    /// Worker threads alive (fewer than `workers`: one died).
    pub workers_alive: usize,
    /// What `/readyz` would answer, without waiting on the store: the store
    /// answered this scrape and its breaker does not hold it down, every
    /// worker is alive, a mission is loaded.
    pub ready: bool,
    /// Workers configured.
    pub workers: usize,
    /// Store backend (`sqlite` or `postgresql`).
    pub backend: &'static str,
    /// Monte Carlo sets by state in the store.
    pub montecarlo_sets_by_state: Vec<(&'static str, i64)>,
    /// The database's size [bytes].
    pub store_size_bytes: Option<i64>,
    /// Rows per table.
    pub store_rows: Vec<(&'static str, i64)>,
    /// The store answered this scrape's questions in time.
    pub store_up: bool,
    /// Failed logins, failed bearer tokens, and requests answered 429 for
    /// them (totals since the start).
    pub auth_failures: (u64, u64, u64),
}

impl Metrics {
    /// Record one HTTP request (route = the matched path template).
    pub fn observe_http(&self, method: &str, route: &str, status: u16, seconds: f64) {
        {
            let m = self.http.read().unwrap_or_else(|e| e.into_inner());
            if let Some(h) = m
                .get(method)
                .and_then(|r| r.get(route))
                .and_then(|s| s.get(&status))
            {
                h.observe(seconds);
                return;
            }
        }
        let mut m = self.http.write().unwrap_or_else(|e| e.into_inner());
        m.entry(method.to_string())
            .or_default()
            .entry(route.to_string())
            .or_default()
            .entry(status)
            .or_insert_with(|| Histogram::new(HTTP_BOUNDS))
            .observe(seconds);
    }

    /// Mean design time so far [s].
    pub fn mean_design_s(&self) -> Option<f64> {
        let n = self.design_duration_s.count.load(Ordering::Relaxed);
        (n > 0).then(|| {
            self.design_duration_s.sum_micro.load(Ordering::Relaxed) as f64 / 1e6 / n as f64
        })
    }

    /// Count a finished job by outcome.
    pub fn job_finished(&self, outcome: &'static str) {
        *self
            .finished
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry(outcome)
            .or_insert(0) += 1;
    }

    /// Count Monte Carlo case outcomes this replica stored.
    pub fn mc_cases_done(&self, n: u64) {
        self.mc_cases.fetch_add(n, Ordering::Relaxed);
    }

    /// Count a Monte Carlo chunk run that ended (`done`, `released`,
    /// `lost`, `cancelled`, `failed`).
    pub fn mc_chunk_finished(&self, outcome: &'static str) {
        *self
            .mc_chunks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry(outcome)
            .or_insert(0) += 1;
    }

    /// The text exposition.
    pub fn render(&self, g: &Gauges) -> String {
        let mut out = String::with_capacity(4096);
        let r = format!("replica=\"{}\"", self.replica);
        out.push_str(
            "# HELP chango_replica_info This replica and its store backend.\n# TYPE chango_replica_info gauge\n",
        );
        let _ = writeln!(
            out,
            "chango_replica_info{{{r},backend=\"{}\"}} 1",
            g.backend
        );
        out.push_str("# HELP chango_store_up 1 when the store answered this scrape in time, 0 when it is down (its gauges are then left out).\n# TYPE chango_store_up gauge\n");
        let _ = writeln!(
            out,
            "chango_store_up{{{r},backend=\"{}\"}} {}",
            g.backend,
            u8::from(g.store_up)
        );
        out.push_str("# HELP chango_ready 1 when this replica is ready (the store answered this scrape and is not held down, every worker is alive, a mission is loaded): /readyz's checks without its write probe.\n# TYPE chango_ready gauge\n");
        let _ = writeln!(out, "chango_ready{{{r}}} {}", u8::from(g.ready));
        out.push_str("# HELP chango_auth_failures_total Tokens refused (kind: login form or bearer), from any address.\n# TYPE chango_auth_failures_total counter\n");
        let (logins, bearers, throttled) = g.auth_failures;
        let _ = writeln!(
            out,
            "chango_auth_failures_total{{{r},kind=\"login\"}} {logins}"
        );
        let _ = writeln!(
            out,
            "chango_auth_failures_total{{{r},kind=\"bearer\"}} {bearers}"
        );
        out.push_str("# HELP chango_auth_throttled_total Requests answered 429 because their address failed too many tokens.\n# TYPE chango_auth_throttled_total counter\n");
        let _ = writeln!(out, "chango_auth_throttled_total{{{r}}} {throttled}");
        out.push_str("# HELP chango_jobs Jobs in the store by state (the shared database: the same on every replica).\n# TYPE chango_jobs gauge\n");
        for (state, n) in &g.jobs_by_state {
            let _ = writeln!(out, "chango_jobs{{state=\"{state}\"}} {n}");
        }
        if let Some(n) = g.store_size_bytes {
            out.push_str("# HELP chango_store_size_bytes The database's size (SQLite: its pages; PostgreSQL: pg_database_size).\n# TYPE chango_store_size_bytes gauge\n");
            let _ = writeln!(
                out,
                "chango_store_size_bytes{{backend=\"{}\"}} {n}",
                g.backend
            );
        }
        if !g.store_rows.is_empty() {
            out.push_str("# HELP chango_store_rows Rows per table of the store.\n# TYPE chango_store_rows gauge\n");
            for (table, n) in &g.store_rows {
                let _ = writeln!(out, "chango_store_rows{{table=\"{table}\"}} {n}");
            }
        }
        out.push_str("# HELP chango_queue_depth Designs waiting for a worker of this replica.\n# TYPE chango_queue_depth gauge\n");
        let _ = writeln!(out, "chango_queue_depth{{{r}}} {}", g.queue_depth);
        out.push_str("# HELP chango_launch_queue_cap Designs one launch may have queued (max_queued_per_launch); a post past it is answered 429.\n# TYPE chango_launch_queue_cap gauge\n");
        let _ = writeln!(out, "chango_launch_queue_cap{{{r}}} {}", g.launch_queue_cap);
        if let Some(n) = g.deepest_launch_queue {
            out.push_str("# HELP chango_launch_queue_depth_max Designs queued for the launch with the most queued (the shared database: the same on every replica).\n# TYPE chango_launch_queue_depth_max gauge\n");
            let _ = writeln!(out, "chango_launch_queue_depth_max {n}");
        }
        out.push_str("# HELP chango_workers Design worker threads.\n# TYPE chango_workers gauge\n");
        let _ = writeln!(out, "chango_workers{{{r}}} {}", g.workers);
        out.push_str(
            "# HELP chango_workers_busy Workers designing now.\n# TYPE chango_workers_busy gauge\n",
        );
        let _ = writeln!(out, "chango_workers_busy{{{r}}} {}", g.workers_busy);
        out.push_str(
            "# HELP chango_workers_alive Design worker threads alive.\n# TYPE chango_workers_alive gauge\n",
        );
        let _ = writeln!(out, "chango_workers_alive{{{r}}} {}", g.workers_alive);
        out.push_str(
            "# HELP chango_jobs_finished_total Jobs finished by this replica, by outcome.\n\
             # TYPE chango_jobs_finished_total counter\n",
        );
        for (outcome, n) in self
            .finished
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
        {
            let _ = writeln!(
                out,
                "chango_jobs_finished_total{{{r},outcome=\"{outcome}\"}} {n}"
            );
        }
        out.push_str(
            "# HELP chango_design_duration_seconds Design time on a worker.\n\
             # TYPE chango_design_duration_seconds histogram\n",
        );
        self.design_duration_s
            .render(&mut out, "chango_design_duration_seconds", &r);
        out.push_str(
            "# HELP chango_design_turnaround_seconds A design's turnaround: posted to its version stored, queueing included.\n\
             # TYPE chango_design_turnaround_seconds histogram\n",
        );
        self.design_turnaround_s
            .render(&mut out, "chango_design_turnaround_seconds", &r);
        out.push_str(
            "# HELP chango_design_iterations Powell iterations of finished designs.\n\
             # TYPE chango_design_iterations histogram\n",
        );
        self.design_iterations
            .render(&mut out, "chango_design_iterations", &r);
        out.push_str("# HELP chango_montecarlo_sets Monte Carlo sets in the store by state (the shared database: the same on every replica).\n# TYPE chango_montecarlo_sets gauge\n");
        for (state, n) in &g.montecarlo_sets_by_state {
            let _ = writeln!(out, "chango_montecarlo_sets{{state=\"{state}\"}} {n}");
        }
        out.push_str(
            "# HELP chango_montecarlo_cases_total Monte Carlo case outcomes stored by this replica.\n\
             # TYPE chango_montecarlo_cases_total counter\n",
        );
        let _ = writeln!(
            out,
            "chango_montecarlo_cases_total{{{r}}} {}",
            self.mc_cases.load(Ordering::Relaxed)
        );
        out.push_str(
            "# HELP chango_montecarlo_chunks_total Monte Carlo chunk runs ended on this replica, by outcome.\n\
             # TYPE chango_montecarlo_chunks_total counter\n",
        );
        for (outcome, n) in self
            .mc_chunks
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
        {
            let _ = writeln!(
                out,
                "chango_montecarlo_chunks_total{{{r},outcome=\"{outcome}\"}} {n}"
            );
        }
        self.connections.render(&mut out, &r);
        out.push_str(
            "# HELP chango_http_request_duration_seconds HTTP request latency by route.\n\
             # TYPE chango_http_request_duration_seconds histogram\n",
        );
        let http = self.http.read().unwrap_or_else(|e| e.into_inner());
        for (method, routes) in http.iter() {
            for (route, statuses) in routes {
                for (status, h) in statuses {
                    let labels =
                        format!("{r},method=\"{method}\",route=\"{route}\",status=\"{status}\"");
                    h.render(&mut out, "chango_http_request_duration_seconds", &labels);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Series of one method, route or status stay apart, repeat requests
    /// add to their series, and the text is sorted by method, route, status.
    #[test]
    fn http_series_accumulate_apart_in_order() {
        let m = Metrics::new("r");
        for (method, route, status) in [
            ("POST", "/a", 202),
            ("GET", "/b", 404),
            ("GET", "/b", 200),
            ("GET", "/a", 200),
            ("GET", "/b", 200),
        ] {
            m.observe_http(method, route, status, 0.001);
        }
        let t = m.render(&Gauges::default());
        let counts: Vec<&str> = t
            .lines()
            .filter(|l| l.starts_with("chango_http_request_duration_seconds_count"))
            .collect();
        assert_eq!(
            counts,
            [
                r#"chango_http_request_duration_seconds_count{replica="r",method="GET",route="/a",status="200"} 1"#,
                r#"chango_http_request_duration_seconds_count{replica="r",method="GET",route="/b",status="200"} 2"#,
                r#"chango_http_request_duration_seconds_count{replica="r",method="GET",route="/b",status="404"} 1"#,
                r#"chango_http_request_duration_seconds_count{replica="r",method="POST",route="/a",status="202"} 1"#,
            ]
        );
    }

    #[test]
    fn histogram_is_cumulative() {
        let m = Metrics::new("dol-a");
        m.design_duration_s.observe(0.7);
        m.design_duration_s.observe(3.0);
        m.observe_http("GET", "/healthz", 200, 0.0001);
        let t = m.render(&Gauges::default());
        assert!(
            t.contains("chango_design_duration_seconds_bucket{replica=\"dol-a\",le=\"1\"} 1"),
            "{t}"
        );
        assert!(
            t.contains("chango_design_duration_seconds_bucket{replica=\"dol-a\",le=\"5\"} 2"),
            "{t}"
        );
        assert!(
            t.contains("chango_design_duration_seconds_count{replica=\"dol-a\"} 2"),
            "{t}"
        );
        assert!(t.contains("chango_queue_depth{replica=\"dol-a\"} 0"), "{t}");
        m.connections.refused.fetch_add(2, Ordering::Relaxed);
        let t = m.render(&Gauges::default());
        assert!(
            t.contains(
                "chango_http_connection_events_total{replica=\"dol-a\",event=\"refused\"} 2"
            ),
            "{t}"
        );
        assert!(
            t.contains("route=\"/healthz\",status=\"200\",le=\"0.0005\"} 1"),
            "{t}"
        );
    }
}

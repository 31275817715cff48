//! Typed settings of `chango serve`: defaults, then an optional TOML or JSON
//! file, then `CHANGO_*` environment variables, validated once at start so a
//! bad value stops the process with a message naming where it came from.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::store::Backend;

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Text,
    /// One JSON object per line (for a log collector).
    Json,
}

/// Every setting of the service.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Address to listen on (`CHANGO_LISTEN`).
    pub listen: SocketAddr,
    /// Store URL (`CHANGO_DATABASE_URL`): `postgres://user@host/db` (several
    /// replicas may share it), `sqlite://path`, `sqlite::memory:` or a file path.
    pub database_url: String,
    /// This replica's id in claims, logs and metrics (`CHANGO_REPLICA_ID`,
    /// default: host name and process id).
    pub replica_id: Option<String>,
    /// How long a claim on a job holds unless renewed (`CHANGO_LEASE_S`);
    /// a replica that dies loses its jobs to the others after this.
    pub lease_s: f64,
    /// Design worker threads (`CHANGO_WORKERS`, default: the number of cores).
    pub workers: usize,
    /// The worker threads' scheduling priority (`CHANGO_WORKER_PRIORITY`:
    /// `normal`, the default, so designs keep their turnaround under read
    /// load; or `idle`, Linux's SCHED_IDLE, for the best read tail while
    /// designs run, at the price of designs waiting while reads fill the cores).
    pub worker_priority: crate::service::work::jobs::WorkerPriority,
    /// Threads of the async runtime that answers requests
    /// (`CHANGO_RUNTIME_THREADS`; 0, the default, is the cores the workers
    /// leave, at least one): capped so that many reading clients cannot
    /// take the cores the design workers need (see [`Settings::runtime_threads_in_force`]).
    pub runtime_threads: usize,
    /// Designs that may wait for a worker before new posts get 503 (`CHANGO_QUEUE_BOUND`).
    pub queue_bound: usize,
    /// A design running longer than this is failed (`CHANGO_JOB_TIMEOUT_S`).
    pub job_timeout_s: f64,
    /// Bearer tokens file (`CHANGO_TOKENS_FILE`); absent: no auth, loopback only.
    pub tokens_file: Option<PathBuf>,
    /// Directory of extra mission JSON files (`CHANGO_MISSION_DIR`).
    pub mission_dir: Option<PathBuf>,
    /// Largest accepted request body (`CHANGO_BODY_LIMIT_BYTES`, default 4 MiB).
    pub body_limit_bytes: usize,
    /// Longest a request may take (`CHANGO_REQUEST_TIMEOUT_S`); designs run
    /// as jobs, so this bounds only the synchronous routes.
    pub request_timeout_s: u64,
    /// How long running designs may finish on shutdown (`CHANGO_SHUTDOWN_GRACE_S`).
    pub shutdown_grace_s: u64,
    /// Fewest complete levels a balloon profile must have (`CHANGO_MIN_PROFILE_LEVELS`).
    pub min_profile_levels: usize,
    /// Log format (`CHANGO_LOG_FORMAT`: `text` or `json`); the filter is `RUST_LOG`.
    pub log_format: LogFormat,
    /// Cases per Monte Carlo chunk, the unit workers and replicas claim
    /// (`CHANGO_MC_CHUNK_CASES`, default 16; fixed per set when it is posted).
    pub montecarlo_chunk_cases: u32,
    /// A request's head must be complete this many seconds after the
    /// connection opened or after the head's first byte
    /// (`CHANGO_HEADER_READ_TIMEOUT_S`, default 10); else the connection is closed.
    pub header_read_timeout_s: f64,
    /// A keep-alive connection with no request in progress and no bytes
    /// moving for this long is closed (`CHANGO_IDLE_TIMEOUT_S`, default 75).
    pub idle_timeout_s: f64,
    /// Connections served at once (`CHANGO_MAX_CONNECTIONS`, default 512).
    pub max_connections: usize,
    /// Connections accepted past `max_connections` that answer only
    /// `/healthz`, `/readyz` and `/metrics` (everything else: 503), one
    /// request each (`CHANGO_CONNECTION_RESERVE`, default 16). Past both,
    /// a connection is closed as soon as it is accepted.
    pub connection_reserve: usize,
    /// Jobs one launch may have queued at once (`CHANGO_MAX_QUEUED_PER_LAUNCH`,
    /// default 64); a post past it is refused with 429 and stores nothing.
    pub max_queued_per_launch: usize,
    /// Engine-out fits one launch may have queued at once
    /// (`CHANGO_MAX_QUEUED_FITS_PER_LAUNCH`, default 16); a post past it is
    /// refused with 429 and stores nothing, as a design's.
    pub max_queued_fits_per_launch: usize,
    /// Monte Carlo sets the service may have queued at once
    /// (`CHANGO_MAX_QUEUED_SETS`, default 16; a set belongs to a mission,
    /// not a launch); a post past it is refused with 429 and stores nothing.
    pub max_queued_sets: usize,
    /// Hours the request and case of a failed or cancelled job are kept
    /// after it finished (`CHANGO_FAILED_REQUEST_RETENTION_H`, default 168,
    /// a week); then they are dropped, the job's state and error kept.
    /// Versions and succeeded jobs are never pruned.
    pub failed_request_retention_h: f64,
    /// Draws N of the statistical load check of the table in force on each
    /// balloon (`CHANGO_PROTECTION_DRAWS`, default 2000; 0 switches it off;
    /// docs/MODEL.md §10 says why 2000).
    pub protection_draws: u32,
    /// The percentile of each indicator's peak that must be within its
    /// limit for the statistical check to be GO
    /// (`CHANGO_PROTECTION_PERCENTILE`, default 99.865, the one-sided
    /// 3-sigma level).
    pub protection_percentile: f64,
    /// Hours from a balloon's release to the launch when its post gives no
    /// `planned_launch_time` (`CHANGO_PROTECTION_DEFAULT_HOURS`, default 3,
    /// the Monte Carlo's second-wind default).
    pub protection_default_hours: f64,
    /// Minutes after its release past which the newest balloon is too old
    /// to stand for the winds of the launch: the board's verdict then turns
    /// grey and says STALE, naming the balloon and its age
    /// (`CHANGO_BOARD_MAX_BALLOON_AGE_MIN`, default 240: four hours, past
    /// which the statistical check's own wind-change spread reaches the
    /// limits on the reference mission, docs/MODEL.md §10; 0 switches the
    /// rule off).
    pub board_max_balloon_age_min: f64,
}

/// Longest `board_max_balloon_age_min` accepted \[min\]: a week.
pub const MAX_BALLOON_AGE_MIN: f64 = 7.0 * 24.0 * 60.0;

/// The default replica id: the host name and the process id.
pub fn default_replica_id() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let host: String = host
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        .take(48)
        .collect();
    let host = if host.is_empty() {
        "chango".to_string()
    } else {
        host
    };
    format!("{host}-{}", std::process::id())
}

impl Settings {
    /// The async runtime's thread count: `runtime_threads`, or when it is 0
    /// the machine's cores less the design workers, at least one. On 2
    /// cores with 1 worker that is 1 thread: with 2, 200 reading connections
    /// kept both cores and a design's POST to version took 4.2x its idle time
    /// (benches/load.sh part 1b), with 1 about 2x.
    pub fn runtime_threads_in_force(&self) -> usize {
        if self.runtime_threads > 0 {
            self.runtime_threads
        } else {
            default_workers().saturating_sub(self.workers).max(1)
        }
    }

    /// The replica id in force.
    pub fn replica(&self) -> String {
        self.replica_id.clone().unwrap_or_else(default_replica_id)
    }
}

/// The default worker count: the machine's cores.
pub fn default_workers() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            listen: SocketAddr::from(([127, 0, 0, 1], 8080)),
            database_url: "sqlite://chango.db".to_string(),
            replica_id: None,
            lease_s: 30.0,
            workers: default_workers(),
            worker_priority: crate::service::work::jobs::WorkerPriority::Normal,
            runtime_threads: 0,
            queue_bound: 64,
            job_timeout_s: 600.0,
            tokens_file: None,
            mission_dir: None,
            body_limit_bytes: 4 * 1024 * 1024,
            request_timeout_s: 30,
            shutdown_grace_s: 30,
            min_profile_levels: 5,
            log_format: LogFormat::Text,
            montecarlo_chunk_cases: crate::service::work::montecarlo::DEFAULT_CHUNK_CASES,
            header_read_timeout_s: 10.0,
            idle_timeout_s: 75.0,
            max_connections: 512,
            connection_reserve: 16,
            max_queued_per_launch: 64,
            max_queued_fits_per_launch: 16,
            max_queued_sets: 16,
            failed_request_retention_h: 168.0,
            protection_draws: crate::engine::montecarlo::protection::DEFAULT_DRAWS,
            protection_percentile: crate::engine::montecarlo::protection::DEFAULT_PERCENTILE,
            protection_default_hours: 3.0,
            board_max_balloon_age_min: 240.0,
        }
    }
}

/// A setting that could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The configuration file could not be read or parsed.
    #[error("configuration file {path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An environment variable has a bad value.
    #[error("environment variable {name}={value:?}: {message}")]
    Env {
        /// Variable name.
        name: String,
        /// Its value.
        value: String,
        /// What is wrong.
        message: String,
    },
    /// A value broke a rule.
    #[error("setting {key}: {message}")]
    Invalid {
        /// The setting's name (as in the file).
        key: &'static str,
        /// The rule.
        message: String,
    },
}

fn invalid(key: &'static str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key,
        message: message.into(),
    }
}

/// The environment variables read, with the setting each overrides.
pub const ENV_VARS: &[(&str, &str)] = &[
    ("CHANGO_LISTEN", "listen"),
    ("CHANGO_DATABASE_URL", "database_url"),
    ("CHANGO_REPLICA_ID", "replica_id"),
    ("CHANGO_LEASE_S", "lease_s"),
    ("CHANGO_WORKERS", "workers"),
    ("CHANGO_WORKER_PRIORITY", "worker_priority"),
    ("CHANGO_RUNTIME_THREADS", "runtime_threads"),
    ("CHANGO_QUEUE_BOUND", "queue_bound"),
    ("CHANGO_JOB_TIMEOUT_S", "job_timeout_s"),
    ("CHANGO_TOKENS_FILE", "tokens_file"),
    ("CHANGO_MISSION_DIR", "mission_dir"),
    ("CHANGO_BODY_LIMIT_BYTES", "body_limit_bytes"),
    ("CHANGO_REQUEST_TIMEOUT_S", "request_timeout_s"),
    ("CHANGO_SHUTDOWN_GRACE_S", "shutdown_grace_s"),
    ("CHANGO_MIN_PROFILE_LEVELS", "min_profile_levels"),
    ("CHANGO_LOG_FORMAT", "log_format"),
    ("CHANGO_MC_CHUNK_CASES", "montecarlo_chunk_cases"),
    ("CHANGO_HEADER_READ_TIMEOUT_S", "header_read_timeout_s"),
    ("CHANGO_IDLE_TIMEOUT_S", "idle_timeout_s"),
    ("CHANGO_MAX_CONNECTIONS", "max_connections"),
    ("CHANGO_CONNECTION_RESERVE", "connection_reserve"),
    ("CHANGO_MAX_QUEUED_PER_LAUNCH", "max_queued_per_launch"),
    (
        "CHANGO_MAX_QUEUED_FITS_PER_LAUNCH",
        "max_queued_fits_per_launch",
    ),
    ("CHANGO_MAX_QUEUED_SETS", "max_queued_sets"),
    (
        "CHANGO_FAILED_REQUEST_RETENTION_H",
        "failed_request_retention_h",
    ),
    ("CHANGO_PROTECTION_DRAWS", "protection_draws"),
    ("CHANGO_PROTECTION_PERCENTILE", "protection_percentile"),
    (
        "CHANGO_PROTECTION_DEFAULT_HOURS",
        "protection_default_hours",
    ),
    (
        "CHANGO_BOARD_MAX_BALLOON_AGE_MIN",
        "board_max_balloon_age_min",
    ),
];

fn parse_env<T: std::str::FromStr>(name: &str, value: &str) -> Result<T, ConfigError>
where
    T::Err: std::fmt::Display,
{
    value.trim().parse::<T>().map_err(|e| ConfigError::Env {
        name: name.to_string(),
        value: value.to_string(),
        message: e.to_string(),
    })
}

impl Settings {
    /// Read a TOML (`.toml`) or JSON (`.json`) settings file over the defaults.
    pub fn from_file(path: &Path) -> Result<Settings, ConfigError> {
        let file_err = |message: String| ConfigError::File {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file_err(e.to_string()))?;
        match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => toml::from_str(&text).map_err(|e| file_err(e.to_string())),
            Some("json") => {
                let de = &mut serde_json::Deserializer::from_str(&text);
                serde_path_to_error::deserialize(de)
                    .map_err(|e| file_err(format!("{}: {}", e.path(), e.inner())))
            }
            _ => Err(file_err(
                "the file name must end in .toml or .json".to_string(),
            )),
        }
    }

    /// Apply `CHANGO_*` variables, read through `get` (so tests need not
    /// touch the process environment).
    pub fn apply_env(&mut self, get: impl Fn(&str) -> Option<String>) -> Result<(), ConfigError> {
        for (name, _) in ENV_VARS {
            let Some(value) = get(name) else { continue };
            match *name {
                "CHANGO_LISTEN" => self.listen = parse_env(name, &value)?,
                "CHANGO_DATABASE_URL" => self.database_url = value,
                "CHANGO_REPLICA_ID" => {
                    let v = value.trim();
                    self.replica_id = (!v.is_empty()).then(|| v.to_string());
                }
                "CHANGO_LEASE_S" => self.lease_s = parse_env(name, &value)?,
                "CHANGO_WORKERS" => self.workers = parse_env(name, &value)?,
                "CHANGO_RUNTIME_THREADS" => self.runtime_threads = parse_env(name, &value)?,
                "CHANGO_QUEUE_BOUND" => self.queue_bound = parse_env(name, &value)?,
                "CHANGO_JOB_TIMEOUT_S" => self.job_timeout_s = parse_env(name, &value)?,
                "CHANGO_TOKENS_FILE" => self.tokens_file = non_empty_path(&value),
                "CHANGO_MISSION_DIR" => self.mission_dir = non_empty_path(&value),
                "CHANGO_BODY_LIMIT_BYTES" => self.body_limit_bytes = parse_env(name, &value)?,
                "CHANGO_REQUEST_TIMEOUT_S" => self.request_timeout_s = parse_env(name, &value)?,
                "CHANGO_SHUTDOWN_GRACE_S" => self.shutdown_grace_s = parse_env(name, &value)?,
                "CHANGO_MIN_PROFILE_LEVELS" => self.min_profile_levels = parse_env(name, &value)?,
                "CHANGO_MC_CHUNK_CASES" => self.montecarlo_chunk_cases = parse_env(name, &value)?,
                "CHANGO_HEADER_READ_TIMEOUT_S" => {
                    self.header_read_timeout_s = parse_env(name, &value)?
                }
                "CHANGO_IDLE_TIMEOUT_S" => self.idle_timeout_s = parse_env(name, &value)?,
                "CHANGO_MAX_CONNECTIONS" => self.max_connections = parse_env(name, &value)?,
                "CHANGO_CONNECTION_RESERVE" => self.connection_reserve = parse_env(name, &value)?,
                "CHANGO_MAX_QUEUED_PER_LAUNCH" => {
                    self.max_queued_per_launch = parse_env(name, &value)?
                }
                "CHANGO_MAX_QUEUED_FITS_PER_LAUNCH" => {
                    self.max_queued_fits_per_launch = parse_env(name, &value)?
                }
                "CHANGO_MAX_QUEUED_SETS" => self.max_queued_sets = parse_env(name, &value)?,
                "CHANGO_FAILED_REQUEST_RETENTION_H" => {
                    self.failed_request_retention_h = parse_env(name, &value)?
                }
                "CHANGO_PROTECTION_DRAWS" => self.protection_draws = parse_env(name, &value)?,
                "CHANGO_PROTECTION_PERCENTILE" => {
                    self.protection_percentile = parse_env(name, &value)?
                }
                "CHANGO_PROTECTION_DEFAULT_HOURS" => {
                    self.protection_default_hours = parse_env(name, &value)?
                }
                "CHANGO_BOARD_MAX_BALLOON_AGE_MIN" => {
                    self.board_max_balloon_age_min = parse_env(name, &value)?
                }
                "CHANGO_WORKER_PRIORITY" => {
                    use crate::service::work::jobs::WorkerPriority;
                    self.worker_priority = match value.trim() {
                        "normal" => WorkerPriority::Normal,
                        "idle" => WorkerPriority::Idle,
                        _ => {
                            return Err(ConfigError::Env {
                                name: name.to_string(),
                                value,
                                message: "must be `normal` or `idle`".to_string(),
                            })
                        }
                    }
                }
                "CHANGO_LOG_FORMAT" => {
                    self.log_format = match value.trim() {
                        "text" => LogFormat::Text,
                        "json" => LogFormat::Json,
                        _ => {
                            return Err(ConfigError::Env {
                                name: name.to_string(),
                                value,
                                message: "must be `text` or `json`".to_string(),
                            })
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Defaults, then `file` (if any), then the environment through `get`,
    /// then [`Settings::validate`].
    pub fn load(
        file: Option<&Path>,
        get: impl Fn(&str) -> Option<String>,
    ) -> Result<Settings, ConfigError> {
        let mut s = match file {
            Some(p) => Settings::from_file(p)?,
            None => Settings::default(),
        };
        s.apply_env(get)?;
        s.validate()?;
        Ok(s)
    }

    /// Check every rule that does not need the store.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::engine::montecarlo::protection::{MAX_DRAWS, MAX_HOURS};
        if self.protection_draws > MAX_DRAWS {
            return Err(invalid(
                "protection_draws",
                format!("must be 0..={MAX_DRAWS} (got {})", self.protection_draws),
            ));
        }
        let p = self.protection_percentile;
        if !(p.is_finite() && p > 0.0 && p <= 100.0) {
            return Err(invalid(
                "protection_percentile",
                format!("must be in (0, 100] (got {p})"),
            ));
        }
        let h = self.protection_default_hours;
        if !(h.is_finite() && (0.0..=MAX_HOURS).contains(&h)) {
            return Err(invalid(
                "protection_default_hours",
                format!("must be 0..={MAX_HOURS} hours (got {h})"),
            ));
        }
        let a = self.board_max_balloon_age_min;
        if !(a.is_finite() && (0.0..=MAX_BALLOON_AGE_MIN).contains(&a)) {
            return Err(invalid(
                "board_max_balloon_age_min",
                format!("must be 0..={MAX_BALLOON_AGE_MIN} minutes, 0 for off (got {a})"),
            ));
        }
        if self.runtime_threads > 1024 {
            return Err(ConfigError::Invalid {
                key: "runtime_threads",
                message: format!(
                    "must be 0 (the cores the workers leave) ..=1024 (got {})",
                    self.runtime_threads
                ),
            });
        }
        if !(1..=1024).contains(&self.workers) {
            return Err(invalid(
                "workers",
                format!("must be 1..=1024 (got {})", self.workers),
            ));
        }
        for (field, value) in [
            ("max_queued_per_launch", self.max_queued_per_launch),
            (
                "max_queued_fits_per_launch",
                self.max_queued_fits_per_launch,
            ),
            ("max_queued_sets", self.max_queued_sets),
        ] {
            if !(1..=100_000).contains(&value) {
                return Err(invalid(field, format!("must be 1..=100000 (got {value})")));
            }
        }
        if !(self.failed_request_retention_h.is_finite()
            && (0.0..=87_600.0).contains(&self.failed_request_retention_h))
        {
            return Err(invalid(
                "failed_request_retention_h",
                format!(
                    "must be 0..=87600 hours (got {})",
                    self.failed_request_retention_h
                ),
            ));
        }
        if !(1..=100_000).contains(&self.queue_bound) {
            return Err(invalid(
                "queue_bound",
                format!("must be 1..=100000 (got {})", self.queue_bound),
            ));
        }
        if !(self.job_timeout_s.is_finite()
            && self.job_timeout_s > 0.0
            && self.job_timeout_s <= 7.0 * 86400.0)
        {
            return Err(invalid(
                "job_timeout_s",
                format!(
                    "must be a number of seconds above 0 and at most a week (got {})",
                    self.job_timeout_s
                ),
            ));
        }
        if self.request_timeout_s == 0 {
            return Err(invalid("request_timeout_s", "must be at least 1 s"));
        }
        if self.body_limit_bytes < 1024 {
            return Err(invalid(
                "body_limit_bytes",
                format!("must be at least 1024 (got {})", self.body_limit_bytes),
            ));
        }
        if self.min_profile_levels < 2 {
            return Err(invalid(
                "min_profile_levels",
                format!("must be at least 2 (got {})", self.min_profile_levels),
            ));
        }
        if !(1..=10_000).contains(&self.montecarlo_chunk_cases) {
            return Err(invalid(
                "montecarlo_chunk_cases",
                format!("must be 1..=10000 (got {})", self.montecarlo_chunk_cases),
            ));
        }
        if !(self.header_read_timeout_s.is_finite()
            && (0.05..=600.0).contains(&self.header_read_timeout_s))
        {
            return Err(invalid(
                "header_read_timeout_s",
                format!("must be 0.05 to 600 s (got {})", self.header_read_timeout_s),
            ));
        }
        if !(self.idle_timeout_s.is_finite() && (0.05..=3600.0).contains(&self.idle_timeout_s)) {
            return Err(invalid(
                "idle_timeout_s",
                format!("must be 0.05 to 3600 s (got {})", self.idle_timeout_s),
            ));
        }
        if !(1..=1_000_000).contains(&self.max_connections) {
            return Err(invalid(
                "max_connections",
                format!("must be 1..=1000000 (got {})", self.max_connections),
            ));
        }
        if !(1..=1024).contains(&self.connection_reserve) {
            return Err(invalid(
                "connection_reserve",
                format!(
                    "must be 1..=1024, so /healthz answers at the connection cap (got {})",
                    self.connection_reserve
                ),
            ));
        }
        if Backend::of_url(&self.database_url).is_none() {
            return Err(invalid(
                "database_url",
                format!(
                    "must be postgres://…, sqlite://… or a file path (got {:?})",
                    self.database_url
                ),
            ));
        }
        if let Some(r) = &self.replica_id {
            let ok = !r.is_empty()
                && r.len() <= 64
                && r.chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
            if !ok {
                return Err(invalid(
                    "replica_id",
                    format!("must be 1 to 64 of A-Z a-z 0-9 - _ . (got {r:?})"),
                ));
            }
        }
        if !(self.lease_s.is_finite() && (0.5..=3600.0).contains(&self.lease_s)) {
            return Err(invalid(
                "lease_s",
                format!("must be 0.5 to 3600 s (got {})", self.lease_s),
            ));
        }
        if let Some(p) = &self.tokens_file {
            if !p.is_file() {
                return Err(invalid(
                    "tokens_file",
                    format!("{} is not a readable file", p.display()),
                ));
            }
        }
        if let Some(p) = &self.mission_dir {
            if !p.is_dir() {
                return Err(invalid(
                    "mission_dir",
                    format!("{} is not a directory", p.display()),
                ));
            }
        }
        Ok(())
    }
}

fn non_empty_path(v: &str) -> Option<PathBuf> {
    let v = v.trim();
    if v.is_empty() {
        None
    } else {
        Some(PathBuf::from(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn defaults_are_the_readme_start() {
        let s = Settings::load(None, env(&[])).unwrap();
        assert_eq!(s.listen.to_string(), "127.0.0.1:8080");
        assert_eq!(s.database_url, "sqlite://chango.db");
        assert_eq!(s.body_limit_bytes, 4 * 1024 * 1024);
        assert!(s.workers >= 1);
    }

    #[test]
    fn database_urls_pick_the_backend() {
        for (url, backend) in [
            ("postgres://postgres@127.0.0.1/chango", Backend::Postgres),
            ("postgresql://db/chango", Backend::Postgres),
            ("sqlite://chango.db", Backend::Sqlite),
            ("sqlite::memory:", Backend::Sqlite),
            ("/var/lib/chango/chango.db", Backend::Sqlite),
        ] {
            let s = Settings::load(None, env(&[("CHANGO_DATABASE_URL", url)])).unwrap();
            assert_eq!(Backend::of_url(&s.database_url), Some(backend), "{url}");
        }
        let s = Settings::load(None, env(&[("CHANGO_REPLICA_ID", "dol-a")])).unwrap();
        assert_eq!(s.replica(), "dol-a");
        assert!(Settings::default()
            .replica()
            .ends_with(&std::process::id().to_string()));
    }

    #[test]
    fn env_overrides_file() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, "workers = 3\nqueue_bound = 7\nlog_format = \"json\"\n").unwrap();
        let s = Settings::load(Some(&f), env(&[("CHANGO_WORKERS", "2")])).unwrap();
        assert_eq!(s.workers, 2);
        assert_eq!(s.queue_bound, 7);
        assert_eq!(s.log_format, LogFormat::Json);
    }

    /// Workers run at the normal priority unless told otherwise, so reads
    /// cannot starve designs; `idle` is read from the environment and the
    /// file, and anything else is refused naming the variable.
    #[test]
    fn worker_priority_defaults_to_normal() {
        use crate::service::work::jobs::WorkerPriority;
        let s = Settings::load(None, env(&[])).unwrap();
        assert_eq!(s.worker_priority, WorkerPriority::Normal);
        let s = Settings::load(None, env(&[("CHANGO_WORKER_PRIORITY", "idle")])).unwrap();
        assert_eq!(s.worker_priority, WorkerPriority::Idle);
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, "worker_priority = \"idle\"\n").unwrap();
        let s = Settings::load(Some(&f), env(&[])).unwrap();
        assert_eq!(s.worker_priority, WorkerPriority::Idle);
        // The runtime gets the cores the workers leave, at least one.
        let s = Settings::load(None, env(&[("CHANGO_WORKERS", "1000")])).unwrap();
        assert_eq!(s.runtime_threads_in_force(), 1);
        let s = Settings::load(None, env(&[("CHANGO_RUNTIME_THREADS", "3")])).unwrap();
        assert_eq!(s.runtime_threads_in_force(), 3);
        let e = Settings::load(None, env(&[("CHANGO_WORKER_PRIORITY", "high")])).unwrap_err();
        assert!(e.to_string().contains("CHANGO_WORKER_PRIORITY"), "{e}");
    }

    #[test]
    fn bad_values_name_their_source() {
        let e = Settings::load(None, env(&[("CHANGO_WORKERS", "many")])).unwrap_err();
        assert!(e.to_string().contains("CHANGO_WORKERS"), "{e}");
        let e = Settings::load(None, env(&[("CHANGO_WORKERS", "0")])).unwrap_err();
        assert!(e.to_string().contains("workers"), "{e}");
        let e = Settings::load(None, env(&[("CHANGO_DATABASE_URL", "mysql://x")])).unwrap_err();
        assert!(e.to_string().contains("database_url"), "{e}");
        let e = Settings::load(None, env(&[("CHANGO_LEASE_S", "0")])).unwrap_err();
        assert!(e.to_string().contains("lease_s"), "{e}");
        let e = Settings::load(None, env(&[("CHANGO_REPLICA_ID", "a b")])).unwrap_err();
        assert!(e.to_string().contains("replica_id"), "{e}");
        let e = Settings::load(None, env(&[("CHANGO_MC_CHUNK_CASES", "0")])).unwrap_err();
        assert!(e.to_string().contains("montecarlo_chunk_cases"), "{e}");
        let s = Settings::load(None, env(&[("CHANGO_MC_CHUNK_CASES", "4")])).unwrap();
        assert_eq!(s.montecarlo_chunk_cases, 4);
        for (name, value, key) in [
            ("CHANGO_HEADER_READ_TIMEOUT_S", "0", "header_read_timeout_s"),
            (
                "CHANGO_HEADER_READ_TIMEOUT_S",
                "NaN",
                "header_read_timeout_s",
            ),
            ("CHANGO_IDLE_TIMEOUT_S", "-1", "idle_timeout_s"),
            ("CHANGO_MAX_CONNECTIONS", "0", "max_connections"),
            ("CHANGO_CONNECTION_RESERVE", "0", "connection_reserve"),
            (
                "CHANGO_BOARD_MAX_BALLOON_AGE_MIN",
                "-1",
                "board_max_balloon_age_min",
            ),
            (
                "CHANGO_BOARD_MAX_BALLOON_AGE_MIN",
                "inf",
                "board_max_balloon_age_min",
            ),
            (
                "CHANGO_BOARD_MAX_BALLOON_AGE_MIN",
                "10081",
                "board_max_balloon_age_min",
            ),
        ] {
            let e = Settings::load(None, env(&[(name, value)])).unwrap_err();
            assert!(e.to_string().contains(key), "{name}={value}: {e}");
        }
        let e = Settings::load(None, env(&[("CHANGO_MAX_CONNECTIONS", "lots")])).unwrap_err();
        assert!(e.to_string().contains("CHANGO_MAX_CONNECTIONS"), "{e}");
        let s = Settings::load(
            None,
            env(&[
                ("CHANGO_HEADER_READ_TIMEOUT_S", "2.5"),
                ("CHANGO_IDLE_TIMEOUT_S", "30"),
                ("CHANGO_MAX_CONNECTIONS", "64"),
                ("CHANGO_CONNECTION_RESERVE", "4"),
            ]),
        )
        .unwrap();
        assert_eq!((s.max_connections, s.connection_reserve), (64, 4), "{s:?}");
        let off = Settings::load(None, env(&[("CHANGO_BOARD_MAX_BALLOON_AGE_MIN", "0")])).unwrap();
        assert!(
            off.board_max_balloon_age_min.abs() < 1e-12,
            "0 switches it off"
        );
        assert!((Settings::default().board_max_balloon_age_min - 240.0).abs() < 1e-12);
        assert!((s.header_read_timeout_s - 2.5).abs() < 1e-12);
        assert!((s.idle_timeout_s - 30.0).abs() < 1e-12);
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.json");
        std::fs::write(&f, r#"{"wrokers": 3}"#).unwrap();
        let e = Settings::load(Some(&f), env(&[])).unwrap_err();
        assert!(e.to_string().contains("wrokers"), "{e}");
    }
}

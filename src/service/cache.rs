//! Finished response bodies of Chi Table versions, kept in memory: a version
//! never changes once written, so its JSON views and CSV are built once
//! (and compressed once per coding asked for) and then served as shared
//! bytes, and the read path of the console and the range displays
//! (`GET …/chi-tables/latest`) touches neither the store nor JSON.
//!
//! The cache keeps at most [`VERSIONS_KEPT`] versions and
//! [`VERSION_BYTES_KEPT`] bytes of identity bodies (a version designed from
//! a large profile is megabytes), dropping the oldest inserted first.
//!
//! The latest version number per launch is learnt from the store on first
//! use and raised by the workers as they write versions. That is exact while
//! one process writes the database (the SQLite backend); with PostgreSQL,
//! where several replicas write, `latest` asks the store for the number
//! (`api::chi_tables`) and only the bodies come from here.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

use super::representation::Representation;

/// Versions whose bodies are kept.
pub const VERSIONS_KEPT: usize = 256;

/// Identity bytes of kept bodies (their compressed copies, made on demand,
/// add about a fifth).
pub const VERSION_BYTES_KEPT: usize = 256 << 20;

/// One version's finished bodies.
#[derive(Debug)]
pub struct CachedVersion {
    /// The full JSON view (`?view=full`, the default).
    pub full: Representation,
    /// The light JSON view (`?view=light`): no request, no environment.
    pub light: Representation,
    /// The `…/environment` sub-resource: the request and the environment.
    pub environment: Representation,
    /// The flight table CSV.
    pub csv: Representation,
    /// SHA-256 of the CSV.
    pub sha256: String,
}

impl CachedVersion {
    /// Identity bytes held.
    pub fn bytes(&self) -> usize {
        [&self.full, &self.light, &self.environment, &self.csv]
            .iter()
            .map(|r| r.body().len())
            .sum()
    }
}

#[derive(Debug, Default)]
struct Inner {
    bodies: HashMap<(String, i64), Arc<CachedVersion>>,
    order: VecDeque<(String, i64)>,
    bytes: usize,
    latest: HashMap<String, i64>,
}

/// The cache.
#[derive(Debug)]
pub struct VersionCache {
    inner: Mutex<Inner>,
    capacity: usize,
    max_bytes: usize,
}

impl VersionCache {
    /// Keep at most `capacity` versions' bodies and `max_bytes` of them
    /// (the oldest inserted go first; the newest is kept whatever its size).
    pub fn new(capacity: usize, max_bytes: usize) -> VersionCache {
        VersionCache {
            inner: Mutex::new(Inner::default()),
            capacity: capacity.max(1),
            max_bytes,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The latest version number known for a launch.
    pub fn latest(&self, launch: &str) -> Option<i64> {
        self.lock().latest.get(launch).copied()
    }

    /// A version exists: raise the launch's latest to it (never lower).
    pub fn note_version(&self, launch: &str, version: i64) {
        let mut g = self.lock();
        let e = g.latest.entry(launch.to_string()).or_insert(version);
        if *e < version {
            *e = version;
        }
    }

    /// A version's bodies, if kept.
    pub fn get(&self, launch: &str, version: i64) -> Option<Arc<CachedVersion>> {
        self.lock()
            .bodies
            .get(&(launch.to_string(), version))
            .cloned()
    }

    /// Keep a version's bodies.
    pub fn put(&self, launch: &str, version: i64, v: Arc<CachedVersion>) {
        let mut g = self.lock();
        let key = (launch.to_string(), version);
        g.bytes += v.bytes();
        match g.bodies.insert(key.clone(), v) {
            None => g.order.push_back(key),
            Some(old) => g.bytes -= old.bytes(),
        }
        while g.order.len() > self.capacity || (g.bytes > self.max_bytes && g.order.len() > 1) {
            if let Some(old) = g.order.pop_front() {
                if let Some(b) = g.bodies.remove(&old) {
                    g.bytes -= b.bytes();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::service::representation::Effort;
    use bytes::Bytes;

    fn body(tag: &str) -> Arc<CachedVersion> {
        let rep = |b: &str| {
            Representation::hashed("application/json", Bytes::from(b.to_string()), Effort::Kept)
        };
        Arc::new(CachedVersion {
            full: rep(tag),
            light: rep(""),
            environment: rep(""),
            csv: rep(""),
            sha256: String::new(),
        })
    }

    #[test]
    fn byte_budget_evicts_oldest_but_keeps_the_newest() {
        let c = VersionCache::new(10, 10);
        c.put("L", 1, body("aaaa"));
        c.put("L", 2, body("bbbb"));
        assert!(c.get("L", 1).is_some(), "8 bytes fit in 10");
        c.put("L", 3, body("cccc"));
        assert!(c.get("L", 1).is_none(), "12 bytes do not");
        assert!(c.get("L", 2).is_some() && c.get("L", 3).is_some());
        c.put("L", 4, body("a body far over the budget"));
        assert!(c.get("L", 4).is_some(), "the newest stays");
        assert!(c.get("L", 3).is_none() && c.get("L", 2).is_none());
        // Replacing a version does not count it twice.
        c.put("L", 4, body("dd"));
        c.put("L", 5, body("eeee"));
        assert!(c.get("L", 4).is_some() && c.get("L", 5).is_some());
    }

    #[test]
    fn latest_only_rises_and_capacity_evicts_oldest() {
        let c = VersionCache::new(2, usize::MAX);
        c.note_version("L", 3);
        c.note_version("L", 2);
        assert_eq!(c.latest("L"), Some(3));
        assert_eq!(c.latest("M"), None);
        c.put("L", 1, body("1"));
        c.put("L", 2, body("2"));
        c.put("L", 3, body("3"));
        assert!(c.get("L", 1).is_none());
        assert_eq!(c.get("L", 3).unwrap().full.body(), &Bytes::from("3"));
    }
}

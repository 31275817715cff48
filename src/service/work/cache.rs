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

use bytes::Bytes;
use serde::Serialize;
use serde_json::value::RawValue;
use serde_json::Value;
use uuid::Uuid;

use super::representation::{Effort, Representation};
use crate::service::store::VersionRecord;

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

/// The URL of a version.
pub fn version_url(launch: &str, version: i64) -> String {
    format!("/v1/launches/{launch}/chi-tables/{version}")
}

fn raw(s: &str) -> Result<&RawValue, serde_json::Error> {
    serde_json::from_str(s)
}

/// The JSON views of a version. `full` has every field; `light` leaves out
/// `request` (the measured profile as posted) and `environment` (the
/// prepared environment), which the `environment` view holds.
#[derive(Serialize)]
struct VersionView<'a> {
    launch: &'a str,
    version: i64,
    url: &'a str,
    csv_url: String,
    environment_url: String,
    job_id: Uuid,
    balloon_id: &'a str,
    created_at: &'a str,
    chi_table_sha256: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    provenance: Option<&'a RawValue>,
    #[serde(skip_serializing_if = "Option::is_none")]
    request: Option<&'a RawValue>,
    #[serde(skip_serializing_if = "Option::is_none")]
    environment: Option<&'a RawValue>,
    #[serde(skip_serializing_if = "Option::is_none")]
    result: Option<&'a RawValue>,
    /// The fly-back's load verdict as stored with the version (`null` for
    /// a version stored before verdicts, or whose mission had gone).
    #[serde(skip_serializing_if = "Option::is_none")]
    load_verdict: Option<&'a Value>,
}

impl CachedVersion {
    /// The JSON views and CSV of a stored version. Every ETag is the
    /// SHA-256 of its identity body (the CSV's is the table's SHA-256), so
    /// two versions with the same table still differ, and `latest` changes
    /// tag whenever it names another version. An error means a stored
    /// field is not the JSON it was written as (a bug or a corrupt store).
    pub fn build(v: &VersionRecord) -> Result<CachedVersion, serde_json::Error> {
        let url = version_url(&v.launch, v.head.version);
        let summary: Value = serde_json::from_str(&v.head.summary)?;
        let verdict = summary.get("load_verdict").unwrap_or(&Value::Null);
        let view = |light: bool, env_only: bool| -> Result<Bytes, serde_json::Error> {
            let view = VersionView {
                launch: &v.launch,
                version: v.head.version,
                url: &url,
                csv_url: format!("{url}?format=csv"),
                environment_url: format!("{url}/environment"),
                job_id: v.head.job_id,
                balloon_id: &v.head.balloon_id,
                created_at: &v.head.created_at,
                chi_table_sha256: &v.head.sha256,
                provenance: (!env_only).then(|| raw(&v.provenance)).transpose()?,
                request: (!light).then(|| raw(&v.request)).transpose()?,
                environment: (!light).then(|| raw(&v.environment)).transpose()?,
                result: (!env_only).then(|| raw(&v.result)).transpose()?,
                load_verdict: (!env_only).then_some(verdict),
            };
            Ok(Bytes::from(serde_json::to_vec(&view)?))
        };
        let json = |b: Bytes| Representation::hashed("application/json", b, Effort::Kept);
        Ok(CachedVersion {
            full: json(view(false, false)?),
            light: json(view(true, false)?),
            environment: json(view(false, true)?),
            csv: Representation::tagged(
                "text/csv; charset=utf-8",
                v.head.sha256.clone(),
                Bytes::from(v.csv.clone()),
                Effort::Kept,
            ),
            sha256: v.head.sha256.clone(),
        })
    }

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
    /// By launch, then version: looked up by `&str` without allocating.
    bodies: HashMap<String, HashMap<i64, Arc<CachedVersion>>>,
    order: VecDeque<(String, i64)>,
    bytes: usize,
    latest: HashMap<String, i64>,
}

/// The cell one version's fill goes through.
pub type FillCell = Arc<tokio::sync::OnceCell<Arc<CachedVersion>>>;

/// The cache.
#[derive(Debug)]
pub struct VersionCache {
    inner: Mutex<Inner>,
    /// Fills under way, one cell per version being read and built.
    fills: Mutex<HashMap<(String, i64), FillCell>>,
    capacity: usize,
    max_bytes: usize,
}

impl VersionCache {
    /// Keep at most `capacity` versions' bodies and `max_bytes` of them
    /// (the oldest inserted go first; the newest is kept whatever its size).
    pub fn new(capacity: usize, max_bytes: usize) -> VersionCache {
        VersionCache {
            inner: Mutex::new(Inner::default()),
            fills: Mutex::new(HashMap::new()),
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
            .get(launch)
            .and_then(|by_version| by_version.get(&version))
            .cloned()
    }

    /// The cell through which a missing version is filled: every caller
    /// that misses the same version while a fill is under way gets the same
    /// cell, so one of them reads and builds and the rest wait for it.
    pub fn fill_cell(&self, launch: &str, version: i64) -> FillCell {
        let mut fills = self.fills.lock().unwrap_or_else(|e| e.into_inner());
        fills
            .entry((launch.to_string(), version))
            .or_default()
            .clone()
    }

    /// A fill through `cell` is over (done or failed): forget the cell, so
    /// a failed fill is tried afresh by the next reader.
    pub fn fill_done(&self, launch: &str, version: i64, cell: &FillCell) {
        let mut fills = self.fills.lock().unwrap_or_else(|e| e.into_inner());
        let key = (launch.to_string(), version);
        if fills.get(&key).is_some_and(|c| Arc::ptr_eq(c, cell)) {
            fills.remove(&key);
        }
    }

    /// Keep a version's bodies.
    pub fn put(&self, launch: &str, version: i64, v: Arc<CachedVersion>) {
        let mut g = self.lock();
        let key = (launch.to_string(), version);
        g.bytes += v.bytes();
        match g
            .bodies
            .entry(launch.to_string())
            .or_default()
            .insert(version, v)
        {
            None => g.order.push_back(key),
            Some(old) => g.bytes -= old.bytes(),
        }
        while g.order.len() > self.capacity || (g.bytes > self.max_bytes && g.order.len() > 1) {
            let Some((launch, version)) = g.order.pop_front() else {
                break;
            };
            let Some(by_version) = g.bodies.get_mut(&launch) else {
                continue;
            };
            let gone = by_version.remove(&version);
            if by_version.is_empty() {
                g.bodies.remove(&launch);
            }
            if let Some(b) = gone {
                g.bytes -= b.bytes();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(tag: &str) -> Arc<CachedVersion> {
        let rep = |b: &str| {
            Representation::hashed("text/plain", Bytes::from(b.to_string()), Effort::Kept)
        };
        Arc::new(CachedVersion {
            full: rep(tag),
            light: rep(""),
            environment: rep(""),
            csv: rep(""),
            sha256: String::new(),
        })
    }

    /// 50 concurrent misses of one version make one fill; a failed fill
    /// leaves nothing behind, so the next miss tries again.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_misses_of_one_version_share_one_fill() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let cache = Arc::new(VersionCache::new(10, 1 << 20));
        let fills = Arc::new(AtomicUsize::new(0));
        let gate = Arc::new(tokio::sync::Barrier::new(50));
        let mut tasks = Vec::new();
        for _ in 0..50 {
            let (cache, fills, gate) = (cache.clone(), fills.clone(), gate.clone());
            tasks.push(tokio::spawn(async move {
                gate.wait().await;
                let cell = cache.fill_cell("L", 7);
                let got = cell
                    .get_or_try_init(|| async {
                        fills.fetch_add(1, Ordering::SeqCst);
                        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                        let b = body("seven");
                        cache.put("L", 7, b.clone());
                        Ok::<_, ()>(b)
                    })
                    .await
                    .cloned();
                cache.fill_done("L", 7, &cell);
                got.expect("fill").full.body().clone()
            }));
        }
        for t in tasks {
            assert_eq!(&t.await.expect("task")[..], b"seven");
        }
        assert_eq!(fills.load(Ordering::SeqCst), 1, "one fill for 50 misses");
        assert!(
            cache.fills.lock().expect("fills").is_empty(),
            "no cell left"
        );

        let cell = cache.fill_cell("L", 8);
        let failed = cell.get_or_try_init(|| async { Err::<Arc<CachedVersion>, _>("store down") });
        assert!(failed.await.is_err());
        cache.fill_done("L", 8, &cell);
        let again = cache.fill_cell("L", 8);
        assert!(
            !Arc::ptr_eq(&cell, &again) && again.get().is_none(),
            "a failed fill is retried"
        );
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
    fn launches_are_kept_apart_and_evicted_in_insertion_order() {
        let c = VersionCache::new(3, usize::MAX);
        let body = |t: &str| {
            let mut b = Arc::into_inner(body(t)).unwrap();
            b.sha256 = t.to_string();
            Arc::new(b)
        };
        c.put("L", 1, body("L1"));
        c.put("M", 1, body("M1"));
        c.put("L", 2, body("L2"));
        let tag = |launch, v| c.get(launch, v).map(|b| b.sha256.clone());
        assert_eq!(tag("L", 1).as_deref(), Some("L1"));
        assert_eq!(
            tag("M", 1).as_deref(),
            Some("M1"),
            "same number, other launch"
        );
        assert_eq!(tag("M", 2), None);
        c.put("M", 2, body("M2"));
        assert_eq!(
            tag("L", 1),
            None,
            "the oldest insert goes, whatever its launch"
        );
        assert_eq!(tag("M", 1).as_deref(), Some("M1"));
        c.put("N", 1, body("N1"));
        c.put("N", 2, body("N2"));
        assert_eq!(tag("M", 1), None);
        assert_eq!(tag("L", 2), None, "L's last version gone");
        // Read under one lock and released before asserting (a message
        // that locked again would deadlock instead of failing).
        let launches: Vec<String> = c.lock().bodies.keys().cloned().collect();
        assert_eq!(launches.len(), 2, "and L itself with it: {launches:?}");
        // A launch emptied and filled again is kept as new.
        c.put("L", 3, body("L3"));
        assert_eq!(tag("L", 3).as_deref(), Some("L3"));
        assert_eq!(tag("M", 2), None);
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

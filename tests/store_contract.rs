//! The `Store` contract, run against every backend: SQLite always, and
//! PostgreSQL on a fresh database per test (see `common::pg`: skipped with a
//! message on a machine without a server, a failure in CI). Idempotent job
//! creation, claim and finish transitions, version numbering 1..n under
//! concurrent finishes from two replicas, a job writing its version once,
//! versions never changed, recovery of unfinished jobs, and claiming across
//! replicas: held jobs skipped, expired leases taken over, the old holder
//! fenced off. The same for Monte Carlo sets: chunks claimed, resumed,
//! taken over and fenced, every case stored once, the set finished once.
//! And for engine-out fits: stored against an existing version only,
//! claimed once, renewed, taken over and fenced, finished once and never
//! changed or deleted, released and recovered. And for the launch-day
//! board: assessments stored once per id and per job, of existing versions
//! only, never changed; the selection log numbered 1..n per launch (also
//! under concurrent selections), copying the version's SHA-256, refusing
//! a missing version, never changed. And browser sessions: found by the
//! SHA-256 of their cookie until they expire or are deleted, at most a cap
//! per token (that token's own oldest going), kept over a reopening of the
//! store (a restart), and none but digests stored.

mod common;

use std::collections::HashSet;
use std::sync::Arc;
use std::time::Duration;

use chango::service::store::{
    self, AssessmentKind, ChunkStep, Created, Finish, JobProgress, JobState, McCase, McChunk,
    McCreated, McWork, NewAssessment, NewFit, NewJob, NewMcSet, NewProtection, NewSelection,
    NewSession, NewVersion, Recorded, Store, StoreOptions, VersionSelector,
};
use common::pg::PgDb;
use sqlx::Connection;
use uuid::Uuid;

enum Keep {
    Dir(#[allow(dead_code)] tempfile::TempDir),
    Pg(#[allow(dead_code)] PgDb),
}

struct Backend {
    name: &'static str,
    /// Replica `a`, 30 s lease.
    store: Arc<dyn Store>,
    url: String,
    _keep: Keep,
}

impl Backend {
    /// Another replica on the same database.
    async fn replica(&self, id: &str, lease: Duration) -> Arc<dyn Store> {
        open(&self.url, id, lease).await
    }
}

async fn open(url: &str, replica: &str, lease: Duration) -> Arc<dyn Store> {
    store::connect(
        url,
        StoreOptions {
            replica: replica.to_string(),
            lease,
            // Several claimants and raw statements on one SQLite file: the
            // service's exclusive locking would refuse them (the statements
            // under test are the same in both modes).
            sqlite_exclusive: false,
        },
    )
    .await
    .unwrap_or_else(|e| panic!("{url}: {e:?}"))
}

async fn backends(test: &str) -> Vec<Backend> {
    let dir = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}", dir.path().join("contract.db").display());
    let mut out = vec![Backend {
        name: "sqlite",
        store: open(&url, "a", Duration::from_secs(30)).await,
        url,
        _keep: Keep::Dir(dir),
    }];
    if let Some(db) = PgDb::create(&format!("store_contract::{test}")).await {
        let url = db.url.clone();
        out.push(Backend {
            name: "postgresql",
            store: open(&url, "a", Duration::from_secs(30)).await,
            url,
            _keep: Keep::Pg(db),
        });
    }
    out
}

/// Run one SQL statement straight at the database, past the store.
async fn raw_exec(url: &str, sql: &str) -> Result<(), sqlx::Error> {
    if url.starts_with("postgres") {
        let mut c = sqlx::PgConnection::connect(url).await?;
        let r = sqlx::query(sql).execute(&mut c).await.map(|_| ());
        let _ = c.close().await;
        r
    } else {
        let mut c = sqlx::SqliteConnection::connect(url).await?;
        let r = sqlx::query(sql).execute(&mut c).await.map(|_| ());
        let _ = c.close().await;
        r
    }
}

async fn created(
    s: &Arc<dyn Store>,
    launch: &str,
    balloon: &str,
) -> chango::service::store::JobRecord {
    match s.create_job(job(launch, balloon)).await.unwrap() {
        Created::New(j) => j,
        Created::Existing(j) => panic!("{launch}/{balloon} existed: {j:?}"),
    }
}

fn now() -> String {
    chango::service::base::time::now_rfc3339()
}

fn job(launch: &str, balloon: &str) -> NewJob {
    NewJob {
        id: Uuid::new_v4(),
        launch: launch.into(),
        balloon_id: balloon.into(),
        request: format!("{{\"balloon\":\"{balloon}\"}}"),
        case_json: "{}".into(),
        provenance: "{\"mission\":\"m\"}".into(),
        created_at: now(),
    }
}

fn version(tag: &str) -> NewVersion {
    NewVersion {
        environment: "{}".into(),
        result: format!("{{\"tag\":\"{tag}\"}}"),
        summary: "{}".into(),
        csv: format!("csv {tag}\n"),
        sha256: chango::engine::flight::chi_table::sha256_hex(format!("csv {tag}\n").as_bytes()),
        progress: JobProgress {
            iteration: 3,
            cost: 1e-9,
            cost_evaluations: 40,
        },
        created_at: now(),
    }
}

#[tokio::test]
async fn create_is_idempotent_per_launch_and_balloon() {
    const TEST: &str = "create_is_idempotent_per_launch_and_balloon";
    for b in backends(TEST).await {
        let s = &b.store;
        let Created::New(a) = s.create_job(job("L1", "B1")).await.unwrap() else {
            panic!("new")
        };
        assert_eq!(a.state, JobState::Queued);
        assert_eq!(a.attempt, 0);
        let Created::Existing(again) = s.create_job(job("L1", "B1")).await.unwrap() else {
            panic!("existing")
        };
        assert_eq!(again.id, a.id);
        let Created::New(other) = s.create_job(job("L2", "B1")).await.unwrap() else {
            panic!("other launch")
        };
        assert_ne!(other.id, a.id);
        assert_eq!(s.find_job("L1", "B1").await.unwrap().unwrap().id, a.id);
        assert!(s.launch_exists("L1").await.unwrap());
        assert!(!s.launch_exists("L3").await.unwrap());
        assert_eq!(s.list_jobs("L1").await.unwrap().len(), 1);
        // Launches are listed once each, sorted (the operations page).
        s.create_job(job("L2", "B2")).await.unwrap();
        assert_eq!(
            s.list_launches().await.unwrap(),
            vec!["L1".to_string(), "L2".to_string()]
        );
        s.ping().await.unwrap();
    }
}

#[tokio::test]
async fn transitions() {
    const TEST: &str = "transitions";
    for b in backends(TEST).await {
        let s = &b.store;
        let Created::New(a) = s.create_job(job("L", "A")).await.unwrap() else {
            panic!()
        };
        let claimed = s.claim_job(a.id, &now()).await.unwrap().unwrap();
        assert_eq!((claimed.state, claimed.attempt), (JobState::Running, 1));
        assert!(
            s.claim_job(a.id, &now()).await.unwrap().is_none(),
            "claimed twice"
        );
        let p = JobProgress {
            iteration: 2,
            cost: 0.5,
            cost_evaluations: 10,
        };
        s.set_progress(a.id, p, &now()).await.unwrap();
        assert_eq!(s.get_job(a.id).await.unwrap().unwrap().progress, Some(p));
        assert_eq!(
            s.succeed_job(a.id, version("a")).await.unwrap(),
            Finish::Done(Some(1))
        );
        let done = s.get_job(a.id).await.unwrap().unwrap();
        assert_eq!((done.state, done.version), (JobState::Succeeded, Some(1)));
        // Finishing again writes nothing.
        assert_eq!(
            s.succeed_job(a.id, version("a2")).await.unwrap(),
            Finish::NotRunning(JobState::Succeeded)
        );
        assert_eq!(
            s.cancel_job(a.id, &now()).await.unwrap(),
            Some(JobState::Succeeded)
        );
        assert_eq!(
            s.get_job(a.id).await.unwrap().unwrap().state,
            JobState::Succeeded
        );

        // Cancel while running: the finish is refused and no version is used.
        let Created::New(c) = s.create_job(job("L", "C")).await.unwrap() else {
            panic!()
        };
        s.claim_job(c.id, &now()).await.unwrap().unwrap();
        assert_eq!(
            s.cancel_job(c.id, &now()).await.unwrap(),
            Some(JobState::Running)
        );
        assert_eq!(
            s.succeed_job(c.id, version("c")).await.unwrap(),
            Finish::NotRunning(JobState::Cancelled)
        );
        // Failure.
        let Created::New(f) = s.create_job(job("L", "F")).await.unwrap() else {
            panic!()
        };
        s.claim_job(f.id, &now()).await.unwrap().unwrap();
        assert_eq!(
            s.fail_job(f.id, "no feasible run", &now()).await.unwrap(),
            Finish::Done(None)
        );
        let failed = s.get_job(f.id).await.unwrap().unwrap();
        assert_eq!(failed.error.as_deref(), Some("no feasible run"));
        assert_eq!(s.cancel_job(Uuid::new_v4(), &now()).await.unwrap(), None);

        let listed = s.list_versions("L").await.unwrap();
        assert_eq!(listed.len(), 1);
        assert_eq!(listed[0].job_id, a.id);
        let v = s
            .get_version("L", VersionSelector::Latest)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(v.head.version, 1);
        assert_eq!(v.csv, "csv a\n");
        assert_eq!(v.request, a.request);
        assert!(s
            .get_version("L", VersionSelector::Number(2))
            .await
            .unwrap()
            .is_none());
        let counts = s.job_counts().await.unwrap();
        let n = |st: JobState| counts.iter().find(|(x, _)| *x == st).unwrap().1;
        assert_eq!(
            (
                n(JobState::Succeeded),
                n(JobState::Cancelled),
                n(JobState::Failed)
            ),
            (1, 1, 1)
        );
    }
}

/// Versions are numbered 1..n per launch in finishing order, however many
/// finish at once on two replicas, and other launches number on their own.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_finishes_number_versions_contiguously() {
    const TEST: &str = "concurrent_finishes_number_versions_contiguously";
    for b in backends(TEST).await {
        let n = 24;
        let other = b.replica("b", Duration::from_secs(30)).await;
        let mut ids = Vec::new();
        for i in 0..n {
            let holder = if i % 2 == 0 { &b.store } else { &other };
            let launch = if i % 3 == 0 { "other" } else { "busy" };
            let Created::New(j) = b
                .store
                .create_job(job(launch, &format!("B{i}")))
                .await
                .unwrap()
            else {
                panic!()
            };
            holder.claim_job(j.id, &now()).await.unwrap().unwrap();
            ids.push((j.id, holder.clone()));
        }
        let tasks: Vec<_> = ids
            .iter()
            .map(|(id, holder)| {
                let s = holder.clone();
                let id = *id;
                tokio::spawn(
                    async move { s.succeed_job(id, version(&id.to_string())).await.unwrap() },
                )
            })
            .collect();
        for t in tasks {
            let f = t.await.unwrap();
            assert!(matches!(f, Finish::Done(Some(_))), "{}: {f:?}", b.name);
        }
        for (launch, count) in [("busy", 16), ("other", 8)] {
            let mut v: Vec<i64> = b
                .store
                .list_versions(launch)
                .await
                .unwrap()
                .iter()
                .map(|v| v.version)
                .collect();
            v.reverse();
            assert_eq!(v, (1..=count).collect::<Vec<i64>>(), "{}: {launch}", b.name);
            assert_eq!(
                b.store.latest_version(launch).await.unwrap(),
                Some(count),
                "{}",
                b.name
            );
        }
        assert_eq!(b.store.latest_version("none").await.unwrap(), None);
    }
}

#[tokio::test]
async fn versions_are_never_changed_and_recovery_requeues() {
    const TEST: &str = "versions_are_never_changed_and_recovery_requeues";
    for b in backends(TEST).await {
        let s = &b.store;
        let Created::New(a) = s.create_job(job("L", "A")).await.unwrap() else {
            panic!()
        };
        s.claim_job(a.id, &now()).await.unwrap().unwrap();
        s.succeed_job(a.id, version("a")).await.unwrap();
        // Straight at the database: the backend itself refuses to change a version.
        for sql in ["UPDATE versions SET csv = 'x'", "DELETE FROM versions"] {
            assert!(raw_exec(&b.url, sql).await.is_err(), "{}: {sql}", b.name);
        }
        if b.name == "postgresql" {
            assert!(raw_exec(&b.url, "TRUNCATE versions CASCADE").await.is_err());
        }
        let v = s
            .get_version("L", VersionSelector::Number(1))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(v.csv, "csv a\n", "{}", b.name);

        let Created::New(r) = s.create_job(job("L", "R")).await.unwrap() else {
            panic!()
        };
        let Created::New(q) = s.create_job(job("L", "Q")).await.unwrap() else {
            panic!()
        };
        s.claim_job(r.id, &now()).await.unwrap().unwrap();
        let recovered = s.recover_jobs(&now()).await.unwrap();
        let ids: Vec<Uuid> = recovered.iter().map(|j| j.id).collect();
        assert_eq!(ids, vec![r.id, q.id], "oldest first");
        assert!(recovered.iter().all(|j| j.state == JobState::Queued));
        // The re-run claims again (attempt 2) and writes the next version.
        assert_eq!(s.claim_job(r.id, &now()).await.unwrap().unwrap().attempt, 2);
        assert_eq!(
            s.succeed_job(r.id, version("r")).await.unwrap(),
            Finish::Done(Some(2))
        );
        s.requeue_job(r.id, &now()).await.unwrap();
        assert_eq!(
            s.get_job(r.id).await.unwrap().unwrap().state,
            JobState::Succeeded,
            "requeue only from running"
        );
    }
}

/// Claiming across replicas: the oldest claimable job first, a held job
/// skipped, an expired lease taken over (attempt + 1, new holder), the old
/// holder's renewal, finish and failure refused, the lease renewal keeping
/// a job held.
#[tokio::test]
async fn claims_skip_held_jobs_and_take_over_expired_leases() {
    const TEST: &str = "claims_skip_held_jobs_and_take_over_expired_leases";
    for b in backends(TEST).await {
        let a = &b.store;
        let short = b.replica("b", Duration::from_millis(400)).await;
        assert!(a.claim_next(&now()).await.unwrap().is_none(), "empty queue");
        let j1 = created(a, "L", "J1").await;
        let j2 = created(a, "L", "J2").await;
        let j3 = created(a, "L", "J3").await;

        let c1 = a.claim_next(&now()).await.unwrap().unwrap();
        assert_eq!((c1.id, c1.attempt), (j1.id, 1), "{}: oldest first", b.name);
        assert_eq!(c1.replica.as_deref(), Some("a"));
        let c2 = short.claim_next(&now()).await.unwrap().unwrap();
        assert_eq!(c2.id, j2.id, "{}: a held job is skipped", b.name);
        assert_eq!(c2.replica.as_deref(), Some("b"));
        // claim_job only takes queued jobs.
        assert!(short.claim_job(j1.id, &now()).await.unwrap().is_none());

        // b renews its lease for a while: j2 stays b's.
        for _ in 0..4 {
            tokio::time::sleep(Duration::from_millis(150)).await;
            assert!(short.renew_lease(j2.id).await.unwrap(), "{}", b.name);
        }
        let c3 = a.claim_next(&now()).await.unwrap().unwrap();
        assert_eq!(c3.id, j3.id, "{}: the renewed lease holds", b.name);
        assert!(a.claim_next(&now()).await.unwrap().is_none(), "{}", b.name);
        assert!(
            !a.renew_lease(j2.id).await.unwrap(),
            "only the holder renews"
        );

        // b stops renewing (it died): after its lease, a takes j2 over.
        tokio::time::sleep(Duration::from_millis(600)).await;
        let again = a.claim_next(&now()).await.unwrap().unwrap();
        assert_eq!(again.id, j2.id, "{}: expired lease taken over", b.name);
        assert_eq!(again.attempt, 2);
        assert_eq!(again.replica.as_deref(), Some("a"));
        // The old holder is fenced off: no renewal, no version, no failure.
        assert!(!short.renew_lease(j2.id).await.unwrap());
        assert_eq!(
            short.succeed_job(j2.id, version("late")).await.unwrap(),
            Finish::NotRunning(JobState::Running),
            "{}",
            b.name
        );
        assert_eq!(
            short.fail_job(j2.id, "late", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Running)
        );
        short.requeue_job(j2.id, &now()).await.unwrap();
        assert_eq!(
            a.get_job(j2.id).await.unwrap().unwrap().state,
            JobState::Running
        );
        assert_eq!(
            a.succeed_job(j2.id, version("j2")).await.unwrap(),
            Finish::Done(Some(1))
        );
        assert!(a.list_versions("L").await.unwrap().len() == 1);

        // A cancel through any replica ends the holder's lease.
        assert_eq!(
            short.cancel_job(j3.id, &now()).await.unwrap(),
            Some(JobState::Running)
        );
        assert!(!a.renew_lease(j3.id).await.unwrap());

        // Recovery at start: on PostgreSQL a live replica's job is left
        // alone; SQLite (one process per file) takes every running job back.
        let recovered = short.recover_jobs(&now()).await.unwrap();
        let ids: Vec<Uuid> = recovered.iter().map(|j| j.id).collect();
        if b.name == "postgresql" {
            assert!(ids.is_empty(), "{ids:?}");
            assert_eq!(
                a.get_job(j1.id).await.unwrap().unwrap().state,
                JobState::Running
            );
        } else {
            assert_eq!(ids, vec![j1.id]);
        }
    }
}

/// Many claimers on two replicas at once: every job goes to exactly one.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_claims_hand_each_job_to_one_replica() {
    const TEST: &str = "concurrent_claims_hand_each_job_to_one_replica";
    for b in backends(TEST).await {
        let other = b.replica("b", Duration::from_secs(30)).await;
        let n = 30;
        let mut all = HashSet::new();
        for i in 0..n {
            all.insert(created(&b.store, "L", &format!("B{i}")).await.id);
        }
        let tasks: Vec<_> = (0..8)
            .map(|k| {
                let s = if k % 2 == 0 {
                    b.store.clone()
                } else {
                    other.clone()
                };
                tokio::spawn(async move {
                    let mut mine = Vec::new();
                    while let Some(j) = s.claim_next(&now()).await.unwrap() {
                        mine.push(j.id);
                    }
                    mine
                })
            })
            .collect();
        let mut claimed = Vec::new();
        for t in tasks {
            claimed.extend(t.await.unwrap());
        }
        let distinct: HashSet<Uuid> = claimed.iter().copied().collect();
        assert_eq!(claimed.len(), n, "{}: a job claimed twice", b.name);
        assert_eq!(distinct, all, "{}", b.name);
        let counts = b.store.job_counts().await.unwrap();
        assert!(
            counts.contains(&(JobState::Running, n as i64)),
            "{counts:?}"
        );
    }
}

/// The per-launch queue cap holds when many posts arrive at the same
/// instant through two replicas: exactly `cap` are stored, the rest are
/// refused (None) and stored nothing, and another launch is unaffected.
/// Without the launch lock, PostgreSQL's concurrent INSERT … SELECT COUNT
/// statements each count the queue before the others commit and overshoot.
#[tokio::test]
async fn concurrent_capped_creates_never_exceed_the_launch_cap() {
    const TEST: &str = "concurrent_capped_creates_never_exceed_the_launch_cap";
    const CAP: i64 = 5;
    for b in backends(TEST).await {
        let other = b.replica("b", Duration::from_secs(30)).await;
        for round in 0..3 {
            let launch = format!("L{round}");
            let tasks: Vec<_> = (0..24)
                .map(|k| {
                    let s = if k % 2 == 0 {
                        b.store.clone()
                    } else {
                        other.clone()
                    };
                    let launch = launch.clone();
                    tokio::spawn(async move {
                        s.create_job_capped(job(&launch, &format!("B{k}")), CAP)
                            .await
                            .unwrap()
                    })
                })
                .collect();
            let mut stored = 0;
            for t in tasks {
                match t.await.unwrap() {
                    Some(Created::New(_)) => stored += 1,
                    Some(Created::Existing(j)) => panic!("{}: balloon existed: {j:?}", b.name),
                    None => {}
                }
            }
            assert_eq!(stored, CAP, "{} round {round}: stored", b.name);
            assert_eq!(
                b.store.list_jobs(&launch).await.unwrap().len() as i64,
                CAP,
                "{} round {round}: a refused post stored a job",
                b.name
            );
        }
    }
}

// ---- Monte Carlo sets -------------------------------------------------

fn mc_set(key: Option<&str>, cases: u32, chunk_cases: u32) -> NewMcSet {
    NewMcSet {
        id: Uuid::new_v4(),
        key: key.map(str::to_string),
        mission: "m".into(),
        spec: format!("{{\"cases\":{cases}}}"),
        nominal: "{\"launch_azimuth_deg\":90.0,\"pitch_rate_deg_s\":0.5}".into(),
        cases,
        chunk_cases,
        created_at: now(),
    }
}

fn mc_cases(range: std::ops::Range<u32>) -> Vec<McCase> {
    range
        .map(|i| McCase {
            index: i,
            outcome: format!("{{\"index\":{i}}}"),
        })
        .collect()
}

async fn claim_chunk(s: &Arc<dyn Store>) -> Option<McChunk> {
    match s.claim_mc_work(&now()).await.unwrap() {
        Some(McWork::Chunk(c)) => Some(c),
        Some(McWork::Finalize(id)) => panic!("a finalization of {id}, not a chunk"),
        None => None,
    }
}

async fn record(
    s: &Arc<dyn Store>,
    c: &McChunk,
    range: std::ops::Range<u32>,
    step: ChunkStep,
) -> Recorded {
    let end = range.end;
    s.record_mc_cases(c.set_id, c.chunk, &mc_cases(range), end, step, &now())
        .await
        .unwrap()
}

/// A set's life: created with its chunks (a key makes a second post find
/// it), chunks claimed in order (the set goes running), interim writes,
/// a release resuming where it stopped, a case stored twice kept once, the
/// last chunk handing its writer the finalization, the summary stored
/// exactly once, and nothing of a finished set or of an outcome changed.
#[tokio::test]
async fn mc_sets_run_chunk_by_chunk_and_finish_once() {
    const TEST: &str = "mc_sets_run_chunk_by_chunk_and_finish_once";
    for b in backends(TEST).await {
        let s = &b.store;
        let other = b.replica("b", Duration::from_secs(30)).await;
        let n = &b.name;
        let McCreated::New(set) = s.create_mc_set(mc_set(Some("K1"), 10, 4)).await.unwrap() else {
            panic!("{n}: new")
        };
        assert_eq!(
            (set.state, set.chunks_total, set.cases_done, set.cases_total),
            (JobState::Queued, 3, 0, 10),
            "{n}"
        );
        let McCreated::Existing(again) = s.create_mc_set(mc_set(Some("K1"), 10, 4)).await.unwrap()
        else {
            panic!("{n}: existing")
        };
        assert_eq!(again.id, set.id);
        assert_eq!(s.find_mc_set("K1").await.unwrap().unwrap().id, set.id);
        assert!(s.find_mc_set("K2").await.unwrap().is_none());
        // Without a key every post is a set of its own.
        let McCreated::New(_) = s.create_mc_set(mc_set(None, 1, 4)).await.unwrap() else {
            panic!()
        };
        let McCreated::New(_) = s.create_mc_set(mc_set(None, 1, 4)).await.unwrap() else {
            panic!()
        };

        let c0 = claim_chunk(s).await.unwrap();
        assert_eq!(
            (
                c0.set_id,
                c0.chunk,
                c0.first_case,
                c0.next_case,
                c0.end_case,
                c0.attempt
            ),
            (set.id, 0, 0, 0, 4, 1),
            "{n}: oldest set, first chunk"
        );
        let got = s.get_mc_set(set.id).await.unwrap().unwrap();
        assert_eq!(got.state, JobState::Running);
        assert!(got.started_at.is_some());
        let c1 = claim_chunk(&other).await.unwrap();
        assert_eq!((c1.chunk, c1.first_case, c1.end_case), (1, 4, 8), "{n}");
        let c2 = claim_chunk(s).await.unwrap();
        assert_eq!(
            (c2.chunk, c2.end_case),
            (2, 10),
            "{n}: the last chunk is short"
        );

        // Interim outcomes of chunk 0, then the rest.
        assert_eq!(
            record(s, &c0, 0..2, ChunkStep::Continue).await,
            Recorded::Written {
                inserted: 2,
                last: false
            }
        );
        assert_eq!(s.get_mc_set(set.id).await.unwrap().unwrap().cases_done, 2);
        // Only the holder writes.
        assert_eq!(
            record(&other, &c0, 2..4, ChunkStep::Done).await,
            Recorded::NotHeld,
            "{n}"
        );
        assert_eq!(
            record(s, &c0, 2..4, ChunkStep::Done).await,
            Recorded::Written {
                inserted: 2,
                last: false
            }
        );
        // Chunk 1 is given back after one case; it resumes at case 5.
        assert_eq!(
            record(&other, &c1, 4..5, ChunkStep::Release).await,
            Recorded::Written {
                inserted: 1,
                last: false
            }
        );
        assert!(!other.renew_mc_chunk(set.id, 1).await.unwrap());
        let c1 = claim_chunk(s).await.unwrap();
        assert_eq!(
            (c1.chunk, c1.first_case, c1.next_case, c1.attempt),
            (1, 4, 5, 2),
            "{n}: resumes where it stopped"
        );
        for _ in 0..2 {
            let k = claim_chunk(&other).await.unwrap();
            assert_ne!(k.set_id, set.id, "{n}: the keyless sets' chunks");
        }
        // A case written again (a re-run) is kept once.
        assert_eq!(
            record(s, &c1, 4..8, ChunkStep::Done).await,
            Recorded::Written {
                inserted: 3,
                last: false
            },
            "{n}"
        );
        let got = s.get_mc_set(set.id).await.unwrap().unwrap();
        assert_eq!((got.cases_done, got.chunks_done), (8, 2), "{n}");
        assert!(s.claim_mc_work(&now()).await.unwrap().is_none(), "{n}");

        // The last chunk: its writer holds the finalization; nobody else gets it.
        assert!(s.renew_mc_chunk(set.id, 2).await.unwrap());
        assert_eq!(
            record(s, &c2, 8..10, ChunkStep::Done).await,
            Recorded::Written {
                inserted: 2,
                last: true
            },
            "{n}"
        );
        assert!(other.claim_mc_work(&now()).await.unwrap().is_none(), "{n}");
        assert!(s.renew_mc_finalize(set.id).await.unwrap());
        assert!(!other.renew_mc_finalize(set.id).await.unwrap());
        assert_eq!(
            other
                .complete_mc_set(set.id, "{\"by\":\"b\"}", &now())
                .await
                .unwrap(),
            Finish::NotRunning(JobState::Running),
            "{n}: only the finalizer completes"
        );
        assert_eq!(
            s.complete_mc_set(set.id, "{\"by\":\"a\"}", &now())
                .await
                .unwrap(),
            Finish::Done(None)
        );
        assert_eq!(
            s.complete_mc_set(set.id, "{\"again\":1}", &now())
                .await
                .unwrap(),
            Finish::NotRunning(JobState::Succeeded)
        );
        let done = s.get_mc_set(set.id).await.unwrap().unwrap();
        assert_eq!(done.state, JobState::Succeeded);
        assert_eq!(done.summary.as_deref(), Some("{\"by\":\"a\"}"));
        assert_eq!((done.cases_done, done.chunks_done), (10, 3));
        assert!(done.finished_at.is_some());
        assert_eq!(
            s.cancel_mc_set(set.id, &now()).await.unwrap(),
            Some(JobState::Succeeded)
        );
        assert_eq!(
            s.fail_mc_set(set.id, "late", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Succeeded)
        );

        // Outcomes in index order, paged.
        let all = s.list_mc_cases(set.id, 0, 100).await.unwrap();
        assert_eq!(
            all.iter().map(|c| c.index).collect::<Vec<_>>(),
            (0..10).collect::<Vec<_>>(),
            "{n}"
        );
        assert_eq!(all[7].outcome, "{\"index\":7}");
        let page = s.list_mc_cases(set.id, 3, 4).await.unwrap();
        assert_eq!(
            page.iter().map(|c| c.index).collect::<Vec<_>>(),
            vec![3, 4, 5, 6]
        );

        // Straight at the database: outcomes and finished sets never change.
        for sql in [
            "UPDATE mc_cases SET outcome = 'x'",
            "DELETE FROM mc_cases",
            "UPDATE mc_sets SET summary = 'x'",
            "DELETE FROM mc_sets",
        ] {
            assert!(raw_exec(&b.url, sql).await.is_err(), "{n}: {sql}");
        }
        if b.name == "postgresql" {
            assert!(raw_exec(&b.url, "TRUNCATE mc_cases").await.is_err());
        }
        // A running set's spec is never changed either.
        assert!(
            raw_exec(
                &b.url,
                "UPDATE mc_sets SET spec = '{}' WHERE state = 'running'"
            )
            .await
            .is_err(),
            "{n}"
        );
        let counts = s.mc_set_counts().await.unwrap();
        assert!(
            counts.contains(&(JobState::Succeeded, 1)),
            "{n}: {counts:?}"
        );
        assert!(counts.contains(&(JobState::Running, 2)), "{n}: {counts:?}");
    }
}

/// Leases: a chunk whose holder stopped renewing is taken over (attempt
/// + 1) and the old holder is fenced off; a dead finalizer's claim is taken
/// over too; a cancel stops renewals, records and claims; recovery at start
/// gives back what this replica held.
#[tokio::test]
async fn mc_chunks_are_taken_over_fenced_and_cancelled() {
    const TEST: &str = "mc_chunks_are_taken_over_fenced_and_cancelled";
    for b in backends(TEST).await {
        let a = &b.store;
        let n = &b.name;
        let short = b.replica("b", Duration::from_millis(400)).await;
        let McCreated::New(set) = a.create_mc_set(mc_set(None, 4, 2)).await.unwrap() else {
            panic!()
        };
        let c0 = claim_chunk(&short).await.unwrap();
        let c1 = claim_chunk(&short).await.unwrap();
        assert!(claim_chunk(a).await.is_none(), "{n}: both held");
        tokio::time::sleep(Duration::from_millis(600)).await;
        // b died: a takes chunk 0 over; b can no longer write or renew it.
        let t0 = claim_chunk(a).await.unwrap();
        assert_eq!((t0.chunk, t0.attempt), (0, 2), "{n}");
        assert!(!short.renew_mc_chunk(set.id, 0).await.unwrap(), "{n}");
        assert_eq!(
            record(&short, &c0, 0..2, ChunkStep::Done).await,
            Recorded::NotHeld,
            "{n}: a lapsed holder cannot write"
        );
        assert_eq!(
            record(a, &t0, 0..2, ChunkStep::Done).await,
            Recorded::Written {
                inserted: 2,
                last: false
            }
        );
        // b's late finish of chunk 1 still counts while nobody took it over.
        assert_eq!(
            record(&short, &c1, 2..4, ChunkStep::Done).await,
            Recorded::Written {
                inserted: 2,
                last: true
            },
            "{n}"
        );
        // b dies while finalizing: a takes the finalization over.
        assert!(a.claim_mc_work(&now()).await.unwrap().is_none(), "{n}");
        tokio::time::sleep(Duration::from_millis(600)).await;
        assert_eq!(
            a.claim_mc_work(&now()).await.unwrap(),
            Some(McWork::Finalize(set.id)),
            "{n}"
        );
        assert_eq!(
            short.complete_mc_set(set.id, "{}", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Running)
        );
        assert_eq!(
            a.complete_mc_set(set.id, "{}", &now()).await.unwrap(),
            Finish::Done(None)
        );

        // Cancel: no renewal, no record, no claim; the outcomes stay.
        let McCreated::New(cs) = a.create_mc_set(mc_set(None, 6, 2)).await.unwrap() else {
            panic!()
        };
        let k0 = claim_chunk(a).await.unwrap();
        assert_eq!(
            record(a, &k0, 0..1, ChunkStep::Continue).await,
            Recorded::Written {
                inserted: 1,
                last: false
            }
        );
        assert_eq!(
            short.cancel_mc_set(cs.id, &now()).await.unwrap(),
            Some(JobState::Running)
        );
        assert_eq!(
            a.cancel_mc_set(cs.id, &now()).await.unwrap(),
            Some(JobState::Cancelled)
        );
        assert!(!a.renew_mc_chunk(cs.id, 0).await.unwrap(), "{n}");
        assert_eq!(
            record(a, &k0, 1..2, ChunkStep::Done).await,
            Recorded::NotHeld
        );
        assert!(a.claim_mc_work(&now()).await.unwrap().is_none(), "{n}");
        let got = a.get_mc_set(cs.id).await.unwrap().unwrap();
        assert_eq!((got.state, got.cases_done), (JobState::Cancelled, 1));
        assert_eq!(a.list_mc_cases(cs.id, 0, 10).await.unwrap().len(), 1);
        assert_eq!(a.cancel_mc_set(Uuid::new_v4(), &now()).await.unwrap(), None);

        // A failure ends a set for every replica.
        let McCreated::New(fs) = a.create_mc_set(mc_set(None, 2, 2)).await.unwrap() else {
            panic!()
        };
        assert_eq!(
            short
                .fail_mc_set(fs.id, "cannot prepare", &now())
                .await
                .unwrap(),
            Finish::Done(None)
        );
        let failed = a.get_mc_set(fs.id).await.unwrap().unwrap();
        assert_eq!(
            (failed.state, failed.error.as_deref()),
            (JobState::Failed, Some("cannot prepare"))
        );
        assert!(a.claim_mc_work(&now()).await.unwrap().is_none(), "{n}");

        // Recovery: what a held at its previous start goes back to queued.
        let McCreated::New(rs) = a.create_mc_set(mc_set(None, 2, 2)).await.unwrap() else {
            panic!()
        };
        let r0 = claim_chunk(a).await.unwrap();
        assert_eq!(r0.set_id, rs.id);
        assert_eq!(a.recover_mc(&now()).await.unwrap(), 1, "{n}");
        let again = claim_chunk(&short).await.unwrap();
        assert_eq!((again.set_id, again.attempt), (rs.id, 2), "{n}");
    }
}

/// Many claimers on two replicas finish one set's chunks at once: every
/// chunk is run once, every case stored once, and exactly one finish sees
/// the set's last chunk.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn mc_concurrent_chunks_finish_the_set_exactly_once() {
    const TEST: &str = "mc_concurrent_chunks_finish_the_set_exactly_once";
    for b in backends(TEST).await {
        let other = b.replica("b", Duration::from_secs(30)).await;
        let McCreated::New(set) = b.store.create_mc_set(mc_set(None, 60, 3)).await.unwrap() else {
            panic!()
        };
        let tasks: Vec<_> = (0..8)
            .map(|k| {
                let s = if k % 2 == 0 {
                    b.store.clone()
                } else {
                    other.clone()
                };
                tokio::spawn(async move {
                    let (mut chunks, mut lasts) = (0, 0);
                    while let Some(c) = claim_chunk(&s).await {
                        let r = record(&s, &c, c.next_case..c.end_case, ChunkStep::Done).await;
                        let Recorded::Written { last, .. } = r else {
                            panic!("{r:?}")
                        };
                        chunks += 1;
                        lasts += u32::from(last);
                    }
                    (chunks, lasts)
                })
            })
            .collect();
        let (mut chunks, mut lasts) = (0, 0);
        for t in tasks {
            let (c, l) = t.await.unwrap();
            chunks += c;
            lasts += l;
        }
        assert_eq!((chunks, lasts), (20, 1), "{}", b.name);
        let got = b.store.get_mc_set(set.id).await.unwrap().unwrap();
        assert_eq!((got.cases_done, got.chunks_done), (60, 20), "{}", b.name);
        let all = b.store.list_mc_cases(set.id, 0, 1000).await.unwrap();
        assert_eq!(
            all.iter().map(|c| c.index).collect::<Vec<_>>(),
            (0..60).collect::<Vec<_>>()
        );
    }
}

fn new_fit(launch: &str, version: i64, sha: &str) -> NewFit {
    NewFit {
        id: Uuid::new_v4(),
        launch: launch.into(),
        version,
        chi_table_sha256: sha.into(),
        request: "{\"solver\":\"levenberg_marquardt\"}".into(),
        created_at: now(),
    }
}

/// Engine-out fits: a fit needs its version; one claim at a time, the
/// oldest first; the holder renews and finishes, another replica cannot;
/// an expired lease is taken over (attempt + 1) and the old holder fenced
/// off; a finished fit is never changed (by the store or straight at the
/// database) nor deleted; release and recovery put a running fit back.
#[tokio::test]
async fn engine_out_fits_are_claimed_fenced_and_kept() {
    const TEST: &str = "engine_out_fits_are_claimed_fenced_and_kept";
    for b in backends(TEST).await {
        let s = &b.store;
        let name = b.name;
        let Created::New(j) = s.create_job(job("L", "A")).await.unwrap() else {
            panic!()
        };
        s.claim_job(j.id, &now()).await.unwrap().unwrap();
        s.succeed_job(j.id, version("a")).await.unwrap();
        let sha = s
            .get_version("L", VersionSelector::Number(1))
            .await
            .unwrap()
            .unwrap()
            .head
            .sha256;
        // No version 2: the database refuses the fit.
        assert!(
            s.create_fit(new_fit("L", 2, &sha)).await.is_err(),
            "{name}: a fit of a missing version"
        );
        let first = s.create_fit(new_fit("L", 1, &sha)).await.unwrap();
        assert_eq!(
            (
                first.state,
                first.attempt,
                first.version,
                first.result.clone()
            ),
            (JobState::Queued, 0, 1, None),
            "{name}"
        );
        assert_eq!(first.chi_table_sha256, sha);
        let second = s.create_fit(new_fit("L", 1, &sha)).await.unwrap();

        // Oldest first, one claim each.
        let c1 = s.claim_fit(&now()).await.unwrap().unwrap();
        assert_eq!(
            (c1.id, c1.state, c1.attempt),
            (first.id, JobState::Running, 1)
        );
        assert_eq!(c1.replica.as_deref(), Some("a"));
        let c2 = s.claim_fit(&now()).await.unwrap().unwrap();
        assert_eq!(c2.id, second.id);
        assert!(
            s.claim_fit(&now()).await.unwrap().is_none(),
            "{name}: nothing left"
        );

        // Another replica can neither claim (the leases hold), renew nor finish.
        let other = b.replica("b", Duration::from_secs(30)).await;
        assert!(other.claim_fit(&now()).await.unwrap().is_none());
        assert!(s.renew_fit(first.id).await.unwrap());
        assert!(!other.renew_fit(first.id).await.unwrap());
        assert_eq!(
            other.complete_fit(first.id, "{}", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Running)
        );
        assert_eq!(
            other.fail_fit(first.id, "no", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Running)
        );

        // The holder finishes once; then nothing changes it.
        assert_eq!(
            s.complete_fit(first.id, "{\"c1_deg_per_ft\":1e-4}", &now())
                .await
                .unwrap(),
            Finish::Done(None)
        );
        let done = s.get_fit(first.id).await.unwrap().unwrap();
        assert_eq!(done.state, JobState::Succeeded);
        assert_eq!(done.result.as_deref(), Some("{\"c1_deg_per_ft\":1e-4}"));
        assert!(done.finished_at.is_some());
        assert_eq!(
            s.complete_fit(first.id, "{}", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Succeeded)
        );
        assert_eq!(
            s.fail_fit(first.id, "late", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Succeeded)
        );
        s.release_fit(first.id, &now()).await.unwrap();
        assert_eq!(
            s.get_fit(first.id).await.unwrap().unwrap(),
            done,
            "{name}: release only from running"
        );
        for sql in [
            "UPDATE engine_out_fits SET result = 'x' WHERE state = 'succeeded'",
            "DELETE FROM engine_out_fits",
            // Identity of an unfinished fit too.
            "UPDATE engine_out_fits SET request = '{}' WHERE state = 'running'",
        ] {
            assert!(raw_exec(&b.url, sql).await.is_err(), "{name}: {sql}");
        }
        if name == "postgresql" {
            assert!(raw_exec(&b.url, "TRUNCATE engine_out_fits").await.is_err());
        }
        assert!(s.complete_fit(Uuid::new_v4(), "{}", &now()).await.is_err());
        assert!(s.get_fit(Uuid::new_v4()).await.unwrap().is_none());

        // Release: queued again, claimed again (attempt 2), then failed.
        s.release_fit(second.id, &now()).await.unwrap();
        let back = s.get_fit(second.id).await.unwrap().unwrap();
        assert_eq!((back.state, back.replica.clone()), (JobState::Queued, None));
        let again = s.claim_fit(&now()).await.unwrap().unwrap();
        assert_eq!((again.id, again.attempt), (second.id, 2));
        assert_eq!(
            s.fail_fit(second.id, "flight failed", &now())
                .await
                .unwrap(),
            Finish::Done(None)
        );
        let failed = s.get_fit(second.id).await.unwrap().unwrap();
        assert_eq!(
            (failed.state, failed.error.as_deref()),
            (JobState::Failed, Some("flight failed"))
        );

        // Taken over: a short lease runs out, replica a claims it (attempt
        // + 1) and the old holder is fenced off.
        let third = s.create_fit(new_fit("L", 1, &sha)).await.unwrap();
        let short = b.replica("c", Duration::from_millis(100)).await;
        assert_eq!(short.claim_fit(&now()).await.unwrap().unwrap().id, third.id);
        assert!(s.claim_fit(&now()).await.unwrap().is_none(), "{name}: held");
        tokio::time::sleep(Duration::from_millis(300)).await;
        let taken = s.claim_fit(&now()).await.unwrap().unwrap();
        assert_eq!((taken.id, taken.attempt), (third.id, 2));
        assert_eq!(taken.replica.as_deref(), Some("a"));
        assert!(!short.renew_fit(third.id).await.unwrap());
        assert_eq!(
            short.complete_fit(third.id, "{}", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Running)
        );

        // Recovery at start puts this replica's running fit back.
        assert_eq!(s.recover_fits(&now()).await.unwrap(), 1, "{name}");
        assert_eq!(
            s.get_fit(third.id).await.unwrap().unwrap().state,
            JobState::Queued
        );
        assert_eq!(s.recover_fits(&now()).await.unwrap(), 0);
    }
}

fn assessment(
    launch: &str,
    version: i64,
    sha: &str,
    job: Option<Uuid>,
    verdict: &str,
) -> NewAssessment {
    NewAssessment {
        id: Uuid::new_v4(),
        launch: launch.into(),
        version,
        chi_table_sha256: sha.into(),
        balloon_id: "B2".into(),
        job_id: job,
        kind: if job.is_some() {
            AssessmentKind::Automatic
        } else {
            AssessmentKind::Posted
        },
        verdict: verdict.into(),
        body: format!("{{\"verdict\":\"{verdict}\"}}"),
        created_at: now(),
        figure: Some(format!("{{\"figure of\":\"{verdict}\"}}")),
    }
}

fn selection(launch: &str, version: i64, by: &str) -> NewSelection {
    NewSelection {
        launch: launch.into(),
        version,
        note: format!("note by {by}"),
        selected_by: by.into(),
        role: "designer".into(),
        created_at: now(),
        over_no_go: None,
    }
}

#[tokio::test]
async fn assessments_and_selections_are_kept_as_written() {
    const TEST: &str = "assessments_and_selections_are_kept_as_written";
    for b in backends(TEST).await {
        let s = &b.store;
        let name = b.name;
        let Created::New(a) = s.create_job(job("L", "A")).await.unwrap() else {
            panic!()
        };
        s.claim_job(a.id, &now()).await.unwrap().unwrap();
        s.succeed_job(a.id, version("a")).await.unwrap();
        let sha1 = s
            .get_version("L", VersionSelector::Number(1))
            .await
            .unwrap()
            .unwrap()
            .head
            .sha256;
        let j2 = created(s, "L", "B2").await;

        // An automatic check, stored once per job: a second check of the
        // same job (a re-run) keeps the first.
        let first = assessment("L", 1, &sha1, Some(j2.id), "NO-GO");
        let stored = s.store_assessment(first.clone()).await.unwrap();
        assert_eq!(stored.id, first.id, "{name}");
        assert_eq!(stored.verdict, "NO-GO");
        assert_eq!(stored.kind, AssessmentKind::Automatic);
        assert_eq!(stored.job_id, Some(j2.id));
        let again = s
            .store_assessment(assessment("L", 1, &sha1, Some(j2.id), "GO"))
            .await
            .unwrap();
        assert_eq!(
            (again.id, again.verdict.as_str(), again.body.as_str()),
            (first.id, "NO-GO", first.body.as_str()),
            "{name}: the first check is kept"
        );
        // The same id again: the row as first written.
        assert_eq!(
            s.store_assessment(first.clone()).await.unwrap().id,
            first.id
        );
        // Its figure, written with it, read apart (not with the record),
        // and the first check's kept with it.
        assert_eq!(
            s.get_assessment_figure("L", first.id).await.unwrap(),
            first.figure,
            "{name}"
        );
        assert_eq!(
            s.get_assessment_figure("L", again.id).await.unwrap(),
            first.figure
        );
        assert!(s
            .get_assessment_figure("other", first.id)
            .await
            .unwrap()
            .is_none());
        assert!(s
            .get_assessment_figure("L", Uuid::new_v4())
            .await
            .unwrap()
            .is_none());
        assert_eq!(stored.figure, None, "a record read back has no figure");
        // One without a figure (its table could not be flown).
        let bare = NewAssessment {
            figure: None,
            ..assessment("L", 1, &sha1, None, "NO-GO")
        };
        let bare = s.store_assessment(bare).await.unwrap();
        assert!(s
            .get_assessment_figure("L", bare.id)
            .await
            .unwrap()
            .is_none());
        // Posted assessments: any number, no job.
        let p1 = s
            .store_assessment(assessment("L", 1, &sha1, None, "GO"))
            .await
            .unwrap();
        let p2 = s
            .store_assessment(assessment("L", 1, &sha1, None, "none"))
            .await
            .unwrap();
        assert_ne!(p1.id, p2.id);
        assert_eq!(p1.kind, AssessmentKind::Posted);
        // Of an existing version only; a verdict the schema knows.
        assert!(
            s.store_assessment(assessment("L", 9, &sha1, None, "GO"))
                .await
                .is_err(),
            "{name}: an assessment of a missing version"
        );
        assert!(
            s.store_assessment(assessment("L", 1, &sha1, None, "MAYBE"))
                .await
                .is_err(),
            "{name}: an unknown verdict"
        );
        let all = s.list_assessments("L").await.unwrap();
        let ids: Vec<Uuid> = all.iter().map(|a| a.id).collect();
        assert_eq!(
            ids,
            vec![first.id, bare.id, p1.id, p2.id],
            "{name}: oldest first"
        );
        assert!(s.list_assessments("other").await.unwrap().is_empty());
        assert_eq!(
            s.get_assessment("L", p2.id).await.unwrap().unwrap().verdict,
            "none"
        );
        assert!(s.get_assessment("other", p2.id).await.unwrap().is_none());

        // Selections: 1, 2, … per launch, the version's hash copied, a
        // missing version refused with nothing stored.
        assert!(s.list_selections("L").await.unwrap().is_empty());
        assert!(s
            .select_version(selection("L", 2, "x"))
            .await
            .unwrap()
            .is_none());
        assert!(s.list_selections("L").await.unwrap().is_empty(), "{name}");
        let s1 = s
            .select_version(selection("L", 1, "ann"))
            .await
            .unwrap()
            .unwrap();
        assert_eq!((s1.seq, s1.version), (1, 1));
        assert_eq!(s1.chi_table_sha256, sha1);
        assert_eq!(
            (s1.selected_by.as_str(), s1.role.as_str()),
            ("ann", "designer")
        );
        assert_eq!(s1.note, "note by ann");
        assert_eq!(s1.over_no_go, None, "not confirmed over anything");
        s.claim_job(j2.id, &now()).await.unwrap().unwrap();
        s.succeed_job(j2.id, version("b")).await.unwrap();
        let s2 = s
            .select_version(selection("L", 2, "bob"))
            .await
            .unwrap()
            .unwrap();
        assert_eq!((s2.seq, s2.version), (2, 2));
        assert_ne!(s2.chi_table_sha256, sha1);
        // A selection confirmed over a NO-GO keeps what it was confirmed
        // over, as written.
        let over = r#"{"balloon_id":"B","failed":["q_alpha_total_pa_deg"],"reason":"r"}"#;
        let s2b = s
            .select_version(NewSelection {
                over_no_go: Some(over.into()),
                ..selection("L", 1, "cy")
            })
            .await
            .unwrap()
            .unwrap();
        assert_eq!(s2b.seq, 3);
        assert_eq!(s2b.over_no_go.as_deref(), Some(over), "{name}");
        assert_eq!(s.list_selections("L").await.unwrap()[0], s2b);
        // Concurrent selections from two replicas: every one stored, numbers contiguous.
        let other = b.replica("b", Duration::from_secs(30)).await;
        let mut tasks = Vec::new();
        for i in 0..6 {
            let st = if i % 2 == 0 { s.clone() } else { other.clone() };
            tasks.push(tokio::spawn(async move {
                st.select_version(selection("L", 1 + i % 2, &format!("c{i}")))
                    .await
                    .unwrap()
                    .unwrap()
                    .seq
            }));
        }
        let mut seqs: Vec<i64> = Vec::new();
        for t in tasks {
            seqs.push(t.await.unwrap());
        }
        seqs.sort();
        assert_eq!(seqs, (4..=9).collect::<Vec<i64>>(), "{name}");
        let log = s.list_selections("L").await.unwrap();
        assert_eq!(log.len(), 9);
        assert_eq!(log[0].seq, 9, "newest first");
        assert_eq!(log[8], s1);
        // Another launch counts from 1.
        let Created::New(m) = s.create_job(job("M", "A")).await.unwrap() else {
            panic!()
        };
        s.claim_job(m.id, &now()).await.unwrap().unwrap();
        s.succeed_job(m.id, version("m")).await.unwrap();
        assert_eq!(
            s.select_version(selection("M", 1, "z"))
                .await
                .unwrap()
                .unwrap()
                .seq,
            1
        );

        // Statistical checks: once per (launch, version, balloon), the
        // first kept, a seed above i64::MAX read back exactly.
        let np = |verdict: &str| NewProtection {
            id: Uuid::new_v4(),
            launch: "L".into(),
            version: 1,
            chi_table_sha256: sha1.clone(),
            balloon_id: j2.balloon_id.clone(),
            job_id: j2.id,
            seed: u64::MAX - 7,
            spec: "{\"draws\":16}".into(),
            verdict: verdict.into(),
            result: format!("{{\"verdict\":\"{verdict}\"}}"),
            created_at: now(),
        };
        assert!(s.list_protections("L").await.unwrap().is_empty());
        let first = np("GO");
        let p1 = s.store_protection(first.clone()).await.unwrap();
        assert_eq!(p1, first, "{name}");
        let p1b = s.store_protection(np("NO-GO")).await.unwrap();
        assert_eq!(p1b, first, "{name}: the first kept");
        let p2 = s
            .store_protection(NewProtection {
                version: 2,
                ..np("NO-GO")
            })
            .await
            .unwrap();
        assert_eq!(p2.verdict, "NO-GO");
        assert_eq!(
            s.list_protections("L").await.unwrap(),
            vec![p1, p2],
            "{name}"
        );
        assert!(s.list_protections("M").await.unwrap().is_empty());

        // Straight at the database: none is ever changed or deleted.
        for sql in [
            "UPDATE assessments SET verdict = 'GO'",
            "DELETE FROM assessments",
            "UPDATE selections SET version = 1",
            "DELETE FROM selections",
            "UPDATE protections SET verdict = 'GO'",
            "DELETE FROM protections",
            "UPDATE assessment_figures SET figure = '{}'",
            "DELETE FROM assessment_figures",
        ] {
            assert!(raw_exec(&b.url, sql).await.is_err(), "{name}: {sql}");
        }
        if name == "postgresql" {
            for sql in [
                "TRUNCATE assessments",
                "TRUNCATE selections",
                "TRUNCATE protections",
                "TRUNCATE assessment_figures",
            ] {
                assert!(raw_exec(&b.url, sql).await.is_err(), "{name}: {sql}");
            }
        }
        assert_eq!(s.list_assessments("L").await.unwrap().len(), 4);
        assert_eq!(s.list_selections("L").await.unwrap()[8], s1);
        assert_eq!(s.list_protections("L").await.unwrap().len(), 2);
        let stats = s.stats().await.unwrap();
        let rows: std::collections::HashMap<_, _> = stats.rows.into_iter().collect();
        assert_eq!(
            (rows["assessments"], rows["selections"], rows["protections"]),
            (4, 10, 2),
            "{name}"
        );
    }
}

fn session(id: &str, token: &str, created_at: &str, expires_at: &str) -> NewSession {
    NewSession {
        id_sha256: common::sha256_hex(id.as_bytes()),
        token_sha256: common::sha256_hex(token.as_bytes()),
        created_at: created_at.into(),
        expires_at: expires_at.into(),
    }
}

/// Sessions: found by digest while live, gone at expiry and on delete,
/// capped per token with the token's own oldest going (another token's
/// kept), and still there when the store is opened again (a restart).
#[tokio::test]
async fn sessions_are_capped_per_token_expire_and_survive_a_reopening() {
    const TEST: &str = "sessions_are_capped_per_token_expire_and_survive_a_reopening";
    for b in backends(TEST).await {
        let s = &b.store;
        let t0 = "2026-12-24T10:00:00.000000Z";
        let later = "2026-12-24T22:00:00.000000Z";
        let far = "2026-12-25T10:00:00.000000Z";
        // A designer's session and three of a reader's, cap 2.
        assert_eq!(
            s.create_session(session("d1", "designer", t0, later), 2)
                .await
                .unwrap(),
            0
        );
        for (i, at) in ["2026-12-24T10:00:01.000000Z", "2026-12-24T10:00:02.000000Z"]
            .iter()
            .enumerate()
        {
            let gone = s
                .create_session(session(&format!("r{i}"), "reader", at, later), 2)
                .await
                .unwrap();
            assert_eq!(gone, 0, "{}: under the cap", b.name);
        }
        let gone = s
            .create_session(
                session("r2", "reader", "2026-12-24T10:00:03.000000Z", later),
                2,
            )
            .await
            .unwrap();
        assert_eq!(gone, 1, "{}: the reader's oldest went", b.name);
        let id = |x: &str| common::sha256_hex(x.as_bytes());
        let now = "2026-12-24T11:00:00.000000Z";
        assert!(
            s.get_session(&id("r0"), now).await.unwrap().is_none(),
            "{}",
            b.name
        );
        for live in ["r1", "r2", "d1"] {
            let got = s.get_session(&id(live), now).await.unwrap();
            assert_eq!(
                got.map(|x| x.id_sha256),
                Some(id(live)),
                "{}: {live}",
                b.name
            );
        }
        let reader = common::sha256_hex(b"reader");
        let listed: Vec<String> = s
            .list_sessions(&reader, now)
            .await
            .unwrap()
            .into_iter()
            .map(|x| x.id_sha256)
            .collect();
        assert_eq!(listed, vec![id("r1"), id("r2")], "{}: oldest first", b.name);
        // Nothing but digests is stored: the cookie values are not there.
        let row = s.get_session(&id("d1"), now).await.unwrap().unwrap();
        assert_eq!(row.token_sha256, common::sha256_hex(b"designer"));
        assert_eq!(row.expires_at, later);
        // Expired at `later`: not found, and deleted by the next login.
        assert!(
            s.get_session(&id("d1"), later).await.unwrap().is_none(),
            "{}",
            b.name
        );
        // A restart: the same database opened again still has them.
        let again = b.replica("b", Duration::from_secs(30)).await;
        assert!(
            again.get_session(&id("r2"), now).await.unwrap().is_some(),
            "{}",
            b.name
        );
        assert!(again.delete_session(&id("r2")).await.unwrap());
        assert!(
            !again.delete_session(&id("r2")).await.unwrap(),
            "deleted once"
        );
        assert!(
            s.get_session(&id("r2"), now).await.unwrap().is_none(),
            "{}",
            b.name
        );
        // The login after every expiry clears them (r1 and d1 expired at `later`).
        let gone = again
            .create_session(
                session("r3", "reader", far, "2026-12-25T22:00:00.000000Z"),
                2,
            )
            .await
            .unwrap();
        assert_eq!(gone, 2, "{}: the expired sessions went", b.name);
        again.close().await;
    }
}

/// The selection log is a hash chain on every backend: each entry stores
/// the previous entry's hash (64 zeros for the first) and its own, the
/// SHA-256 of its canonical bytes, written with the entry, also under
/// concurrent selections from two replicas; entries from before the chain
/// (rows without hashes) get theirs at the next start, in seq order, and
/// the next selection links to them; a hash once written is never changed;
/// `verify`'s audit passes on the store and names the first entry changed
/// past the service.
#[tokio::test]
async fn the_selection_log_is_a_hash_chain() {
    use chango::service::store::{audit, chain};
    const TEST: &str = "the_selection_log_is_a_hash_chain";
    for b in backends(TEST).await {
        let s = &b.store;
        let name = b.name;
        for (i, balloon) in ["A", "B"].into_iter().enumerate() {
            let j = created(s, "L", balloon).await;
            s.claim_job(j.id, &now()).await.unwrap().unwrap();
            s.succeed_job(j.id, version(&format!("v{i}")))
                .await
                .unwrap();
        }
        let first = s
            .select_version(selection("L", 1, "ann"))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(first.prev_sha256, chain::GENESIS, "{name}");
        assert_eq!(
            first.entry_sha256,
            chain::entry_sha256(&chain::EntryFields::of(&first))
        );
        assert_eq!(first.entry_sha256.len(), 64);
        // Concurrent selections from two replicas: still one line.
        let other = b.replica("b", Duration::from_secs(30)).await;
        let mut tasks = Vec::new();
        for i in 0..6 {
            let st = if i % 2 == 0 { s.clone() } else { other.clone() };
            tasks.push(tokio::spawn(async move {
                st.select_version(selection("L", 1 + i % 2, &format!("c{i}")))
                    .await
                    .unwrap()
                    .unwrap()
            }));
        }
        for t in tasks {
            t.await.unwrap();
        }
        let mut log = s.list_selections("L").await.unwrap();
        log.reverse();
        assert_eq!(log.len(), 7, "{name}");
        let mut prev = chain::GENESIS.to_string();
        for e in &log {
            assert_eq!(
                e.prev_sha256,
                prev,
                "{name}: seq {} links to seq {}",
                e.seq,
                e.seq - 1
            );
            assert_eq!(
                e.entry_sha256,
                chain::entry_sha256(&chain::EntryFields::of(e)),
                "{name}"
            );
            prev = e.entry_sha256.clone();
        }
        assert_eq!(
            audit::audit_url(&b.url).await.unwrap(),
            Ok(audit::AuditCounts {
                launches: 1,
                versions: 2,
                fits: 0,
                assessments: 0,
                protections: 0,
                selections: 7,
            }),
            "{name}"
        );

        // A hash once written is never changed; nor is any other column.
        for sql in [
            "UPDATE selections SET entry_sha256 = 'x' WHERE seq = 1",
            "UPDATE selections SET prev_sha256 = NULL, entry_sha256 = NULL WHERE seq = 2",
            "UPDATE selections SET note = 'n' WHERE seq = 3",
            "DELETE FROM selections WHERE seq = 7",
        ] {
            assert!(raw_exec(&b.url, sql).await.is_err(), "{name}: {sql}");
        }

        // Entries from before the chain: written straight at the database
        // without hashes (as the rows the migration found), including one
        // with a note of quotes and a newline.
        let legacy = |launch: &str, seq: i64, note: &str| {
            format!(
                "INSERT INTO selections (launch, seq, version, chi_table_sha256, note, \
                 selected_by, role, created_at) SELECT '{launch}', {seq}, 1, sha256, '{}', 'old', \
                 'designer', '2026-01-01T00:00:00.000000Z' FROM versions \
                 WHERE launch = '{launch}' AND version = 1",
                note.replace('\'', "''")
            )
        };
        raw_exec(&b.url, &legacy("L", 8, "old \"one\"\nline"))
            .await
            .unwrap();
        raw_exec(&b.url, &legacy("L", 9, "old two")).await.unwrap();
        // Another launch whose whole log is from before the chain.
        let j = created(s, "M", "A").await;
        s.claim_job(j.id, &now()).await.unwrap().unwrap();
        s.succeed_job(j.id, version("m")).await.unwrap();
        raw_exec(&b.url, &legacy("M", 1, "m1")).await.unwrap();
        // Before a start fills them, the audit names the first.
        let m = audit::audit_url(&b.url).await.unwrap().unwrap_err();
        assert_eq!(
            (m.kind, m.launch.as_str(), m.id.as_str()),
            ("selection", "L", "8"),
            "{name}: {m}"
        );
        assert!(m.expected.starts_with("none"), "{m}");

        // A start fills the chain in seq order; the next selection of M
        // links to its filled entry.
        drop(other);
        let reopened = b.replica("c", Duration::from_secs(30)).await;
        let l_log = reopened.list_selections("L").await.unwrap();
        assert_eq!((l_log[0].seq, l_log[1].seq, l_log[2].seq), (9, 8, 7));
        assert_eq!(l_log[1].prev_sha256, l_log[2].entry_sha256, "{name}");
        assert_eq!(l_log[0].prev_sha256, l_log[1].entry_sha256, "{name}");
        assert_eq!(l_log[1].note, "old \"one\"\nline");
        for e in &l_log {
            assert_eq!(
                e.entry_sha256,
                chain::entry_sha256(&chain::EntryFields::of(e))
            );
        }
        let m1 = reopened.list_selections("M").await.unwrap().pop().unwrap();
        assert_eq!(m1.prev_sha256, chain::GENESIS, "{name}");
        assert_eq!(
            m1.entry_sha256,
            chain::entry_sha256(&chain::EntryFields::of(&m1))
        );
        let m2 = reopened
            .select_version(selection("M", 1, "new"))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(
            (m2.seq, m2.prev_sha256.as_str()),
            (2, m1.entry_sha256.as_str()),
            "{name}"
        );
        let clean = audit::audit_url(&b.url).await.unwrap().unwrap();
        assert_eq!(
            (clean.launches, clean.versions, clean.selections),
            (2, 3, 11),
            "{name}"
        );

        // A hole in the numbers (an entry deleted past the service, or a
        // row written past it) is named.
        raw_exec(&b.url, &legacy("L", 20, "late")).await.unwrap();
        let gap = audit::audit_url(&b.url).await.unwrap().unwrap_err();
        assert_eq!(
            (gap.launch.as_str(), gap.id.as_str()),
            ("L", "20"),
            "{name}: {gap}"
        );
        assert_eq!(
            (gap.expected.as_str(), gap.found.as_str()),
            ("seq 10", "seq 20")
        );
    }
}

/// Issue 25's caps and fit cancel, on every backend: a capped fit insert
/// stores nothing once the launch has `max` fits queued (another launch's
/// fits and running ones do not count); a capped set insert likewise over
/// every queued set, while a set posted again with its key is returned
/// whatever the count; `cancel_fit` moves a queued or running fit to
/// cancelled (the state before returned), fences its holder (no renewal,
/// no completion) and leaves a finished fit as it was.
#[tokio::test]
async fn fit_and_set_caps_hold_and_fits_cancel() {
    const TEST: &str = "fit_and_set_caps_hold_and_fits_cancel";
    for b in backends(TEST).await {
        let s = &b.store;
        let name = b.name;
        let mut shas = Vec::new();
        for launch in ["L", "M"] {
            let Created::New(j) = s.create_job(job(launch, "A")).await.unwrap() else {
                panic!()
            };
            s.claim_job(j.id, &now()).await.unwrap().unwrap();
            s.succeed_job(j.id, version(launch)).await.unwrap();
            shas.push(
                s.get_version(launch, VersionSelector::Number(1))
                    .await
                    .unwrap()
                    .unwrap()
                    .head
                    .sha256,
            );
        }
        let capped = |launch: &'static str, sha: String| {
            let s = s.clone();
            async move {
                s.create_fit_capped(new_fit(launch, 1, &sha), 2)
                    .await
                    .unwrap()
            }
        };
        let a = capped("L", shas[0].clone()).await.expect("first");
        let second = capped("L", shas[0].clone()).await.expect("second");
        assert!(
            capped("L", shas[0].clone()).await.is_none(),
            "{name}: over the cap"
        );
        assert!(
            capped("M", shas[1].clone()).await.is_some(),
            "{name}: another launch"
        );
        // A running fit is not queued: a place frees.
        let running = s.claim_fit(&now()).await.unwrap().unwrap();
        assert_eq!(running.id, a.id);
        let c = capped("L", shas[0].clone()).await.expect("after a claim");
        assert_eq!(
            s.stats()
                .await
                .unwrap()
                .rows
                .iter()
                .find(|(t, _)| *t == "engine_out_fits")
                .map(|r| r.1),
            Some(4),
            "{name}: a refused insert stored nothing"
        );

        // Cancel: running, then queued, then again (finished).
        assert_eq!(
            s.cancel_fit(running.id, &now()).await.unwrap(),
            Some(JobState::Running)
        );
        assert!(!s.renew_fit(running.id).await.unwrap(), "{name}: fenced");
        assert_eq!(
            s.complete_fit(running.id, "{}", &now()).await.unwrap(),
            Finish::NotRunning(JobState::Cancelled)
        );
        assert_eq!(
            s.cancel_fit(second.id, &now()).await.unwrap(),
            Some(JobState::Queued)
        );
        let got = s.get_fit(second.id).await.unwrap().unwrap();
        assert_eq!((got.state, got.result), (JobState::Cancelled, None));
        assert!(got.finished_at.is_some(), "{name}");
        assert_eq!(
            s.cancel_fit(second.id, &now()).await.unwrap(),
            Some(JobState::Cancelled)
        );
        assert_eq!(s.cancel_fit(Uuid::new_v4(), &now()).await.unwrap(), None);
        // Only c is queued on L now; the next claim takes c, not a cancelled one.
        assert_eq!(s.claim_fit(&now()).await.unwrap().unwrap().launch, "M");
        assert_eq!(s.claim_fit(&now()).await.unwrap().unwrap().id, c.id);

        // Sets: at most 1 queued.
        let Some(McCreated::New(first)) = s
            .create_mc_set_capped(mc_set(Some("K1"), 2, 2), 1)
            .await
            .unwrap()
        else {
            panic!("{name}: the first set")
        };
        assert!(
            s.create_mc_set_capped(mc_set(None, 2, 2), 1)
                .await
                .unwrap()
                .is_none(),
            "{name}: over the set cap"
        );
        assert!(
            s.create_mc_set_capped(mc_set(Some("K2"), 2, 2), 1)
                .await
                .unwrap()
                .is_none(),
            "{name}: over the set cap, a new key"
        );
        let Some(McCreated::Existing(again)) = s
            .create_mc_set_capped(mc_set(Some("K1"), 2, 2), 1)
            .await
            .unwrap()
        else {
            panic!("{name}: the key's set")
        };
        assert_eq!(again.id, first.id);
        assert!(s.find_mc_set("K2").await.unwrap().is_none(), "{name}");
    }
}

//! The service under faults outside a request's content, on loopback:
//! slow and idle clients against the header-read and idle timeouts and the
//! connection cap (the probes still answer at the cap), SIGTERM with idle
//! connections open, and heavy bodies (negotiated gzip and br, 304s on
//! versions and plots, the light version view), and store faults: an
//! unwritable SQLite store during a design's and during an engine-out
//! fit's finish, SIGKILL while a finish is pending, a dropped and
//! re-created PostgreSQL database, and the per-launch queue cap with the
//! retention of refused work.
//!
//! Every test records its answers in a `Ledger` and ends with the checks of
//! `common::invariants` (no 5xx but the documented 503s, no version lost or
//! doubled, nothing stored by a refused request). Each is bounded in time
//! (the bounds are stated where they are asserted); the one child process
//! is killed by its pid when its guard drops.

mod common;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use common::invariants::{assert_nothing_stored, assert_versions_exact, within, Answer, Ledger};
use common::*;
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

// ---------------------------------------------------------------- helpers

/// A client that opens a new connection for every request (so each probe
/// is one connection, as a health checker's is).
fn fresh_client() -> reqwest::Client {
    reqwest::Client::builder()
        .pool_max_idle_per_host(0)
        .timeout(Duration::from_secs(10))
        .build()
        .unwrap()
}

/// Read until the server closes the connection; when it did, or `None`
/// if it is still open at `deadline`. Bytes the server sends (a response)
/// are read and dropped.
async fn closed_by(stream: &mut (impl AsyncReadExt + Unpin), deadline: Instant) -> Option<Instant> {
    let mut buf = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return Some(Instant::now()),
            Ok(Ok(_)) => continue,
            Err(_) => return None,
        }
    }
}

/// Read one response with a `Content-Length` from a kept-alive connection:
/// its status and body.
async fn read_response(stream: &mut TcpStream) -> (u16, Vec<u8>) {
    let mut data = Vec::new();
    let mut buf = [0u8; 8192];
    let head_end = loop {
        if let Some(i) = data.windows(4).position(|w| w == b"\r\n\r\n") {
            break i + 4;
        }
        let n = tokio::time::timeout(Duration::from_secs(10), stream.read(&mut buf))
            .await
            .expect("a response within 10 s")
            .unwrap();
        assert!(
            n > 0,
            "closed before a response: {:?}",
            String::from_utf8_lossy(&data)
        );
        data.extend_from_slice(&buf[..n]);
    };
    let head = String::from_utf8_lossy(&data[..head_end]).to_string();
    let status: u16 = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    let length: usize = head
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("content-length")
                .then(|| v.trim().parse().unwrap())
        })
        .expect("a Content-Length");
    while data.len() < head_end + length {
        let n = stream.read(&mut buf).await.unwrap();
        assert!(n > 0);
        data.extend_from_slice(&buf[..n]);
    }
    (status, data[head_end..head_end + length].to_vec())
}

/// `chango_http_connections_open` (main, reserve), asked on a new connection.
async fn open_connections(client: &reqwest::Client, base: &str, ledger: &Ledger) -> (u64, u64) {
    let r = client.get(format!("{base}/metrics")).send().await.unwrap();
    let (status, _, body) = ledger.record("GET /metrics", r).await;
    assert_eq!(status, 200);
    let text = String::from_utf8_lossy(&body).to_string();
    let gauge = |pool: &str| {
        text.lines()
            .find(|l| {
                l.starts_with("chango_http_connections_open{")
                    && l.contains(&format!("pool=\"{pool}\""))
            })
            .and_then(|l| l.split_whitespace().last())
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or_else(|| panic!("no open-connections gauge for {pool} in\n{text}"))
    };
    (gauge("main"), gauge("reserve"))
}

fn metric(text: &str, event: &str) -> u64 {
    text.lines()
        .find(|l| {
            l.starts_with("chango_http_connection_events_total{")
                && l.contains(&format!("event=\"{event}\""))
        })
        .and_then(|l| l.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

async fn metrics_text(client: &reqwest::Client, base: &str) -> String {
    client
        .get(format!("{base}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

// ------------------------------------------------- slow and idle clients

const CAP: usize = 8;
const RESERVE: usize = 2;
const HEADER_S: f64 = 3.0;

fn capped(s: &mut chango::service::config::Settings) {
    s.header_read_timeout_s = HEADER_S;
    s.idle_timeout_s = 5.0;
    s.max_connections = CAP;
    s.connection_reserve = RESERVE;
}

/// The cap filled with silent and slow-header connections: the probes
/// answer on the reserve, everything else gets a documented 503 and
/// stores nothing, a connection past the reserve is closed at once, every
/// slow connection is closed by the header timeout (3 s, not before, at
/// most 2 s late), and the service serves again right after.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_clients_are_cut_at_the_header_timeout_and_probes_answer_at_the_cap() {
    let app = TestApp::spawn_with(Options {
        tweak: Some(capped),
        ..Default::default()
    })
    .await;
    let addr = app.addr();
    let base = app.base.clone();
    let ledger = Ledger::default();
    let probe = fresh_client();

    // Half silent, half sending a head one byte every 100 ms.
    let mut held: Vec<(Instant, tokio::net::tcp::OwnedReadHalf)> = Vec::new();
    // (Dropping a write half would send FIN: the silent ones keep theirs.)
    let mut silent_writers = Vec::new();
    let mut tricklers = Vec::new();
    for i in 0..CAP {
        let opened = Instant::now();
        let (read, mut write) = TcpStream::connect(addr).await.unwrap().into_split();
        if i % 2 == 1 {
            tricklers.push(tokio::spawn(async move {
                let started = Instant::now();
                let mut sent = 0usize;
                if write
                    .write_all(b"GET /v1/missions HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
                    .await
                    .is_err()
                {
                    return (sent, started.elapsed());
                }
                // Bounded: at most 10 s of bytes.
                while started.elapsed() < Duration::from_secs(10) {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    if write.write_all(b"a").await.is_err() {
                        break;
                    }
                    sent += 1;
                }
                (sent, started.elapsed())
            }));
        } else {
            silent_writers.push(write);
        }
        held.push((opened, read));
    }
    // Every held connection is accepted (the probe itself is on the reserve).
    tokio::time::sleep(Duration::from_millis(200)).await;
    within(Duration::from_millis(1500), "the cap filled", || async {
        let (main, reserve) = open_connections(&probe, &base, &ledger).await;
        main == CAP as u64 && reserve >= 1
    })
    .await;

    // At the cap: liveness and readiness answer, promptly.
    for path in ["/healthz", "/readyz"] {
        let t = Instant::now();
        let r = probe.get(format!("{base}{path}")).send().await.unwrap();
        let (status, _, body) = ledger.record(format!("GET {path} at the cap"), r).await;
        assert_eq!(status, 200, "{path}: {}", String::from_utf8_lossy(&body));
        assert!(
            t.elapsed() < Duration::from_secs(1),
            "{path} took {:?}",
            t.elapsed()
        );
    }
    // Everything else: 503 too_many_connections with Retry-After.
    let r = probe
        .get(format!("{base}/v1/missions"))
        .send()
        .await
        .unwrap();
    let (status, headers, body) = ledger.record("GET /v1/missions at the cap", r).await;
    assert_eq!(status, 503, "{}", String::from_utf8_lossy(&body));
    assert_eq!(headers["retry-after"], "1");
    let e: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(e["error"]["code"], "too_many_connections", "{e}");
    let r = probe
        .post(format!("{base}/v1/launches/capped/designs"))
        .json(&design_body("B-refused"))
        .send()
        .await
        .unwrap();
    let (status, _, _) = ledger.record("POST a design at the cap", r).await;
    assert_eq!(status, 503);

    // The reserve filled too: the next connection is closed at once.
    let mut reserve_held = Vec::new();
    for _ in 0..RESERVE {
        reserve_held.push((Instant::now(), TcpStream::connect(addr).await.unwrap()));
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut past = TcpStream::connect(addr).await.unwrap();
    let t = Instant::now();
    let closed = closed_by(&mut past, t + Duration::from_secs(1)).await;
    assert!(
        closed.is_some(),
        "a connection past the cap and the reserve stayed open"
    );

    // Every slow connection is closed by the header timeout, bytes or not.
    let timeout = Duration::from_secs_f64(HEADER_S);
    let slack = Duration::from_secs(2);
    let mut last_closed = Instant::now();
    for (i, (opened, mut read)) in held.into_iter().enumerate() {
        let at = closed_by(&mut read, opened + timeout + slack)
            .await
            .unwrap_or_else(|| {
                panic!(
                    "held connection {i} still open {:?} after it opened",
                    timeout + slack
                )
            });
        let after = at - opened;
        assert!(
            after + Duration::from_millis(150) >= timeout,
            "connection {i} closed after {after:?}, before the {timeout:?} header timeout"
        );
        last_closed = last_closed.max(at);
    }
    for (i, (opened, mut s)) in reserve_held.into_iter().enumerate() {
        let at = closed_by(&mut s, opened + timeout + slack).await;
        assert!(at.is_some(), "reserve connection {i} still open");
    }
    drop(silent_writers);
    for t in tricklers {
        let (sent, lasted) = t.await.unwrap();
        assert!(
            sent >= 20 && lasted + Duration::from_millis(300) >= timeout,
            "a trickler sent {sent} bytes over {lasted:?}: it was cut before the header timeout"
        );
    }

    // Recovered: the next request is served.
    let recovered = within(
        Duration::from_secs(5),
        "served again after the cap",
        || async {
            let r = probe
                .get(format!("{base}/v1/missions"))
                .send()
                .await
                .unwrap();
            ledger.record("GET /v1/missions after the cap", r).await.0 == 200
        },
    )
    .await;
    eprintln!(
        "cap: served again {:?} after the last slow connection closed ({recovered:?} of polling)",
        last_closed.elapsed()
    );

    let text = metrics_text(&probe, &base).await;
    assert!(
        metric(&text, "header_timeout") >= (CAP + RESERVE) as u64,
        "{text}"
    );
    assert!(metric(&text, "refused") >= 1, "{text}");
    assert!(metric(&text, "busy") >= 2, "{text}");
    ledger.assert_no_undocumented_5xx();
    assert_nothing_stored(&app.client, &base, "capped", "B-refused").await;
    assert_versions_exact(&app.client, &base, "capped", &[]).await;
    app.stop().await;
}

/// A kept-alive connection is closed by the idle timeout (4 s) after its
/// response, not by the shorter header timeout (1 s); a request whose body
/// arrives slowly over 2 s is answered (the header timeout ends with the
/// head; the request timeout bounds the rest) and its design stored once.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_keepalive_is_closed_after_the_idle_timeout_and_slow_bodies_are_not_cut() {
    let app = TestApp::spawn_with(Options {
        tweak: Some(|s| {
            s.header_read_timeout_s = 1.0;
            s.idle_timeout_s = 4.0;
        }),
        ..Default::default()
    })
    .await;
    let addr = app.addr();
    let ledger = Ledger::default();

    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        .await
        .unwrap();
    let (status, _) = read_response(&mut s).await;
    assert_eq!(status, 200);
    let answered = Instant::now();
    let closed = closed_by(&mut s, answered + Duration::from_secs(7))
        .await
        .expect("idle keep-alive connection closed within 7 s");
    let idle = closed - answered;
    assert!(
        idle >= Duration::from_millis(3800) && idle <= Duration::from_millis(5500),
        "an idle keep-alive connection closed after {idle:?} (idle timeout 4 s, header timeout 1 s)"
    );

    // The body in four parts, 0.6 s apart: 1.8 s past the end of the head.
    let body = serde_json::to_vec(&design_body("B-slow")).unwrap();
    let mut s = TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST /v1/launches/slowbody/designs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).await.unwrap();
    for part in body.chunks(body.len().div_ceil(4)) {
        tokio::time::sleep(Duration::from_millis(600)).await;
        s.write_all(part).await.unwrap();
    }
    let (status, answer) = read_response(&mut s).await;
    let job: Value = serde_json::from_slice(&answer).unwrap();
    ledger.push(Answer {
        what: "POST with a slow body".into(),
        status,
        code: job["error"]["code"].as_str().map(str::to_string),
        retry_after: None,
    });
    assert_eq!(status, 202, "{job}");
    let done = app
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");

    ledger.assert_no_undocumented_5xx();
    assert_versions_exact(&app.client, &app.base, "slowbody", &["B-slow"]).await;
    app.stop().await;
}

/// SIGTERM with idle keep-alive and silent connections open (idle and
/// header timeouts far longer than the test): `chango serve` closes them
/// and exits 0 within 5 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_does_not_wait_for_idle_connections() {
    let dir = tempfile::tempdir().unwrap();
    let server = child::Server::spawn(&[
        (
            "CHANGO_DATABASE_URL",
            format!("sqlite://{}", dir.path().join("chango.db").display()),
        ),
        ("CHANGO_WORKERS", "1".to_string()),
        ("CHANGO_IDLE_TIMEOUT_S", "600".to_string()),
        ("CHANGO_HEADER_READ_TIMEOUT_S", "600".to_string()),
    ]);
    let addr: SocketAddr = server.base.trim_start_matches("http://").parse().unwrap();
    let mut open = Vec::new();
    for _ in 0..3 {
        let mut s = TcpStream::connect(addr).await.unwrap();
        s.write_all(b"GET /v1/missions HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            .await
            .unwrap();
        assert_eq!(read_response(&mut s).await.0, 200);
        open.push(s);
    }
    for _ in 0..2 {
        open.push(TcpStream::connect(addr).await.unwrap());
    }
    let mut partial = TcpStream::connect(addr).await.unwrap();
    partial
        .write_all(b"GET /v1/missions HTTP/1.1\r\nHo")
        .await
        .unwrap();
    open.push(partial);
    tokio::time::sleep(Duration::from_millis(200)).await;

    let t = Instant::now();
    let status = tokio::task::spawn_blocking(move || server.terminate())
        .await
        .unwrap();
    let took = t.elapsed();
    assert!(status.success(), "{status:?}");
    assert!(
        took < Duration::from_secs(5),
        "SIGTERM to exit took {took:?}"
    );
    for (i, s) in open.iter_mut().enumerate() {
        assert!(
            closed_by(s, Instant::now() + Duration::from_secs(1))
                .await
                .is_some(),
            "connection {i} still open after the exit"
        );
    }
}

// ------------------------------------------------------------ heavy bodies

/// A service with one Tampa design stored as version 1 of `launch`.
async fn designed(launch: &str, balloon: &str) -> TestApp {
    let app = TestApp::spawn().await;
    let (s, job) = app
        .post_json(
            &format!("/v1/launches/{launch}/designs"),
            &design_body(balloon),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    let done = app
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    app
}

async fn fetch(
    app: &TestApp,
    ledger: &Ledger,
    path: &str,
    accept_encoding: Option<&str>,
    if_none_match: Option<&str>,
) -> (u16, reqwest::header::HeaderMap, bytes::Bytes) {
    let mut rb = app.client.get(app.url(path));
    if let Some(a) = accept_encoding {
        rb = rb.header("accept-encoding", a);
    }
    if let Some(t) = if_none_match {
        rb = rb.header("if-none-match", t);
    }
    let r = rb.send().await.unwrap();
    ledger
        .record(
            format!("GET {path} ae={accept_encoding:?} inm={if_none_match:?}"),
            r,
        )
        .await
}

fn decode(coding: &str, body: &[u8]) -> Vec<u8> {
    use std::io::Read;
    let mut out = Vec::new();
    match coding {
        "gzip" => flate2::read::GzDecoder::new(body)
            .read_to_end(&mut out)
            .unwrap(),
        "br" => brotli::Decompressor::new(body, 4096)
            .read_to_end(&mut out)
            .unwrap(),
        other => panic!("unexpected coding {other}"),
    };
    out
}

fn header<'a>(h: &'a reqwest::header::HeaderMap, name: &str) -> Option<&'a str> {
    h.get(name).and_then(|v| v.to_str().ok())
}

/// gzip and br are negotiated on every kind of response (versions, their
/// light and environment views, the CSV, plots, listings), each decodes to
/// exactly the plain body, and the light and environment views split the
/// full one without losing a field.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn responses_are_compressed_as_negotiated_and_decode_to_the_plain_body() {
    let launch = "gz";
    let app = designed(launch, "B-gz").await;
    let ledger = Ledger::default();
    let v = format!("/v1/launches/{launch}/chi-tables/1");
    let paths = [
        v.clone(),
        format!("{v}?view=light"),
        format!("{v}/environment"),
        format!("{v}?format=csv"),
        format!("{v}/plot.svg"),
        format!("{v}/winds.svg"),
        format!("/v1/launches/{launch}/chi-tables"),
        format!("/v1/launches/{launch}/jobs"),
        "/v1/missions".to_string(),
    ];
    for path in &paths {
        let (s, h, plain) = fetch(&app, &ledger, path, None, None).await;
        assert_eq!(s, 200, "{path}");
        assert!(
            header(&h, "content-encoding").is_none(),
            "{path}: compressed unasked"
        );
        for (accept, want) in [
            ("gzip", "gzip"),
            ("br", "br"),
            ("gzip, deflate, br", "br"),
            ("br;q=0.2, gzip;q=0.9", "gzip"),
        ] {
            let (s, h, body) = fetch(&app, &ledger, path, Some(accept), None).await;
            assert_eq!(s, 200, "{path}");
            assert_eq!(
                header(&h, "content-encoding"),
                Some(want),
                "{path} with {accept}"
            );
            assert!(
                header(&h, "vary")
                    .is_some_and(|v| v.to_ascii_lowercase().contains("accept-encoding")),
                "{path}: Vary {:?}",
                header(&h, "vary")
            );
            assert!(body.len() < plain.len(), "{path}: {want} is not smaller");
            assert_eq!(decode(want, &body), plain.to_vec(), "{path} with {accept}");
        }
        let (_, h, body) = fetch(
            &app,
            &ledger,
            path,
            Some("identity, br;q=0, gzip;q=0"),
            None,
        )
        .await;
        assert!(header(&h, "content-encoding").is_none(), "{path}");
        assert_eq!(body, plain, "{path}");
    }

    // The light view and the environment split the full one.
    let (_, full) = app.get_json(&v).await;
    let (_, light) = app.get_json(&format!("{v}?view=light")).await;
    let (_, env) = app.get_json(&format!("{v}/environment")).await;
    assert!(
        light.get("request").is_none() && light.get("environment").is_none(),
        "{light}"
    );
    for key in [
        "launch",
        "version",
        "job_id",
        "balloon_id",
        "created_at",
        "chi_table_sha256",
        "provenance",
        "result",
    ] {
        assert_eq!(light[key], full[key], "light view {key}");
    }
    for key in ["request", "environment"] {
        assert_eq!(env[key], full[key], "environment view {key}");
    }
    assert_eq!(light["environment_url"], format!("{v}/environment"));
    assert!(
        env.get("result").is_none(),
        "the environment view has no result"
    );
    let (s, e) = app.get_json(&format!("{v}?view=tiny")).await;
    assert_eq!(s, 422, "{e}");
    assert_eq!(e["error"]["field"], "view");
    ledger.assert_no_undocumented_5xx();
    assert_versions_exact(&app.client, &app.base, launch, &["B-gz"]).await;
    app.stop().await;
}

/// `If-None-Match` answers 304 on every version representation and every
/// plot, per coding (each coding has its own strong ETag; `W/` and `*`
/// match, another coding's tag does not); `latest` changes ETag when it
/// names a new version, even one with the same table, while that table's
/// CSV (the same bytes) stays 304.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn versions_and_plots_answer_304_to_a_current_etag() {
    let launch = "etag";
    let app = designed(launch, "B-e1").await;
    let ledger = Ledger::default();
    let v = format!("/v1/launches/{launch}/chi-tables/1");
    let (s, assessment) = app
        .post_json(&format!("{v}/assessments"), &design_body("B-e1-newer"))
        .await;
    assert_eq!(s, 200, "{assessment}");
    let assessment_plot = assessment["plot_url"].as_str().unwrap().to_string();
    let paths = [
        v.clone(),
        format!("{v}?view=light"),
        format!("{v}/environment"),
        format!("{v}?format=csv"),
        format!("{v}/plot.svg"),
        format!("{v}/winds.svg"),
        // (The design-space plot answers through the same code as the
        // assessment plot, a kept plot; it takes seconds to compute, so it
        // is left to tests/service_plots.rs.)
        assessment_plot,
    ];
    for path in &paths {
        let mut tags = Vec::new();
        for coding in [None, Some("gzip"), Some("br")] {
            let (s, h, plain) = fetch(&app, &ledger, path, coding, None).await;
            assert_eq!(s, 200, "{path}");
            let tag = header(&h, "etag")
                .unwrap_or_else(|| panic!("{path}: no ETag"))
                .to_string();
            assert!(
                tag.starts_with('"') && tag.ends_with('"'),
                "{path}: {tag} is not strong"
            );
            if coding.is_none() {
                // The identity ETag is the SHA-256 of the body.
                assert_eq!(tag, format!("\"{}\"", sha256_hex(&plain)), "{path}");
            }
            for inm in [
                tag.clone(),
                format!("W/{tag}"),
                format!("\"other\", {tag}"),
                "*".to_string(),
            ] {
                let (s, h304, body) = fetch(&app, &ledger, path, coding, Some(&inm)).await;
                assert_eq!(s, 304, "{path} {coding:?} If-None-Match {inm}");
                assert!(body.is_empty());
                assert_eq!(header(&h304, "etag"), Some(tag.as_str()), "{path}");
            }
            tags.push(tag);
        }
        tags.sort();
        tags.dedup();
        assert_eq!(tags.len(), 3, "{path}: one ETag per coding: {tags:?}");
        // Another coding's tag is another representation: 200.
        let (_, h, _) = fetch(&app, &ledger, path, None, None).await;
        let identity = header(&h, "etag").unwrap().to_string();
        let (s, _, _) = fetch(&app, &ledger, path, Some("gzip"), Some(&identity)).await;
        assert_eq!(s, 200, "{path}: the identity tag matched a gzip answer");
    }

    // `latest` before and after a second version with the same table.
    let latest = format!("/v1/launches/{launch}/chi-tables/latest");
    let (_, h, _) = fetch(&app, &ledger, &latest, None, None).await;
    let tag_v1 = header(&h, "etag").unwrap().to_string();
    let (_, h, _) = fetch(&app, &ledger, &format!("{latest}?format=csv"), None, None).await;
    let csv_tag = header(&h, "etag").unwrap().to_string();
    let (s, job) = app
        .post_json(
            &format!("/v1/launches/{launch}/designs"),
            &design_body("B-e2"),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    app.wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    let (s, h, body) = fetch(&app, &ledger, &latest, None, Some(&tag_v1)).await;
    assert_eq!(s, 200, "latest kept version 1's ETag");
    assert_ne!(header(&h, "etag"), Some(tag_v1.as_str()));
    let now: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(now["version"], 2);
    let (s, _, _) = fetch(
        &app,
        &ledger,
        &format!("{latest}?format=csv"),
        None,
        Some(&csv_tag),
    )
    .await;
    assert_eq!(s, 304, "the same table's CSV is the same bytes");

    ledger.assert_no_undocumented_5xx();
    assert_versions_exact(&app.client, &app.base, launch, &["B-e1", "B-e2"]).await;
    app.stop().await;
}

// ------------------------------------------------------------ store faults
//
// The store made unusable under a running `chango serve` (a child process,
// so that a signal would show as its exit status): every answer during the
// fault is a documented 503 or a success, nothing a refused post sent is
// stored, and once the fault clears the same process serves again within
// the stated bound, with every version written once. Each test prints a
// `FAULT` line: the fault, what was answered during it, and the times to
// recover (the note's table).

/// `chattr` attributes on `paths`, undone (in reverse) when dropped, so a
/// failing test leaves no immutable file behind.
struct Immutable {
    paths: Vec<std::path::PathBuf>,
}

impl Immutable {
    fn set(paths: Vec<std::path::PathBuf>) -> Immutable {
        for p in &paths {
            let out = std::process::Command::new("chattr")
                .arg("+i")
                .arg(p)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "chattr +i {}: {}",
                p.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Immutable { paths }
    }

    fn clear(&mut self) {
        for p in self.paths.iter().rev() {
            let _ = std::process::Command::new("chattr")
                .arg("-i")
                .arg(p)
                .status();
        }
        self.paths.clear();
    }
}

impl Drop for Immutable {
    fn drop(&mut self) {
        self.clear();
    }
}

/// Whether `chattr +i` works in `dir` (root on a filesystem with the
/// immutable attribute). `Err` says why not; a missing tool fails under
/// `CI=true`, where it must be there.
fn immutable_attribute_works(dir: &std::path::Path) -> Result<(), String> {
    let probe = dir.join("chattr-probe");
    std::fs::write(&probe, b"x").unwrap();
    let tried = std::process::Command::new("chattr")
        .arg("+i")
        .arg(&probe)
        .output();
    let out = match tried {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "chattr is missing (e2fsprogs): the unwritable-SQLite tests must run in CI"
            );
            return Err("chattr is not installed (e2fsprogs)".into());
        }
        Err(e) => return Err(format!("chattr could not run: {e}")),
    };
    if !out.status.success() {
        return Err(format!(
            "chattr +i is refused here: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let _ = std::process::Command::new("chattr")
        .arg("-i")
        .arg(&probe)
        .status();
    let _ = std::fs::remove_file(&probe);
    // The attribute must stop this process (root) from writing.
    Ok(())
}

/// GET a JSON answer, recorded.
async fn get_recorded(
    client: &reqwest::Client,
    ledger: &Ledger,
    base: &str,
    path: &str,
) -> (u16, Value) {
    let r = client.get(format!("{base}{path}")).send().await.unwrap();
    let (status, _, body) = ledger.record(format!("GET {path}"), r).await;
    (status, serde_json::from_slice(&body).unwrap_or(Value::Null))
}

async fn post_recorded(
    client: &reqwest::Client,
    ledger: &Ledger,
    base: &str,
    path: &str,
    body: &Value,
) -> (u16, Value, Option<String>) {
    let r = client
        .post(format!("{base}{path}"))
        .json(body)
        .send()
        .await
        .unwrap();
    let (status, headers, bytes) = ledger.record(format!("POST {path}"), r).await;
    let retry = headers
        .get("retry-after")
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
        retry,
    )
}

/// Post `body` until the store takes it again (202), allowing only the
/// documented 503 meanwhile; the accepted job's id and how long it took.
async fn post_until_accepted(
    client: &reqwest::Client,
    ledger: &Ledger,
    base: &str,
    path: &str,
    body: &Value,
    limit: Duration,
    what: &str,
) -> (String, Duration) {
    let id = std::sync::Mutex::new(None::<String>);
    let took = within(limit, what, || async {
        let (s, job, _) = post_recorded(client, ledger, base, path, body).await;
        assert!(s == 202 || s == 503, "{s} {job}");
        if s == 202 {
            *id.lock().unwrap() = Some(job["id"].as_str().unwrap().to_string());
        }
        s == 202
    })
    .await;
    (id.into_inner().unwrap().expect("accepted"), took)
}

/// Poll `path` (a job or a fit) until it answers 200 with `done(state)`,
/// recording every answer.
async fn state_until(
    client: &reqwest::Client,
    ledger: &Ledger,
    base: &str,
    path: &str,
    limit: Duration,
    done: impl Fn(&str) -> bool,
) -> Value {
    let start = Instant::now();
    loop {
        let (status, body) = get_recorded(client, ledger, base, path).await;
        if status == 200 && done(body["state"].as_str().unwrap_or("")) {
            return body;
        }
        assert!(
            start.elapsed() < limit,
            "{path}: not done within {limit:?}: {status} {body}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Poll a job until `done(state)`, recording every answer.
async fn job_until(
    client: &reqwest::Client,
    ledger: &Ledger,
    base: &str,
    id: &str,
    limit: Duration,
    done: impl Fn(&str) -> bool,
) -> Value {
    state_until(client, ledger, base, &format!("/v1/jobs/{id}"), limit, done).await
}

/// Poll an engine-out fit until `done(state)`, recording every answer.
async fn fit_until(
    client: &reqwest::Client,
    ledger: &Ledger,
    base: &str,
    id: &str,
    limit: Duration,
    done: impl Fn(&str) -> bool,
) -> Value {
    let path = format!("/v1/engine-out-fits/{id}");
    state_until(client, ledger, base, &path, limit, done).await
}

/// Make every file of the SQLite store in `db` (database, WAL, any -shm)
/// and the folder itself immutable, until the guard is cleared or dropped.
fn immutable_store(db: &std::path::Path) -> Immutable {
    let mut paths: Vec<_> = std::fs::read_dir(db)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    paths.sort();
    paths.push(db.to_path_buf());
    Immutable::set(paths)
}

fn rfc3339_s(t: &str) -> f64 {
    let t = time::OffsetDateTime::parse(t, &time::format_description::well_known::Rfc3339).unwrap();
    t.unix_timestamp_nanos() as f64 / 1e9
}

fn sqlite_server(dir: &std::path::Path) -> child::Server {
    child::Server::spawn(&[
        (
            "CHANGO_DATABASE_URL",
            format!("sqlite://{}", dir.join("db").join("chango.db").display()),
        ),
        ("CHANGO_WORKERS", "1".to_string()),
        (
            "CHANGO_MISSION_DIR",
            dir.join("missions").display().to_string(),
        ),
    ])
}

/// A slow design stored as version 1; the time a slow design takes [s].
async fn first_version(client: &reqwest::Client, ledger: &Ledger, base: &str, launch: &str) -> f64 {
    let (s, job, _) = post_recorded(
        client,
        ledger,
        base,
        &format!("/v1/launches/{launch}/designs"),
        &slow_body("B1"),
    )
    .await;
    assert_eq!(s, 202, "{job}");
    let done = job_until(
        client,
        ledger,
        base,
        job["id"].as_str().unwrap(),
        Duration::from_secs(180),
        |s| s == "succeeded",
    )
    .await;
    rfc3339_s(done["finished_at"].as_str().unwrap())
        - rfc3339_s(done["started_at"].as_str().unwrap())
}

/// What the SQLite fault tests share: a service with version 1 stored and
/// a second design (B2) running when every file of the store (database,
/// WAL, any -shm, and their folder) is made immutable; the fault is held
/// until well after B2's design is done, so its finish meets the fault.
struct SqliteFault {
    dir: tempfile::TempDir,
    server: child::Server,
    client: reqwest::Client,
    ledger: Ledger,
    attr: Immutable,
    b2: String,
    launch: &'static str,
}

async fn sqlite_fault(launch: &'static str) -> Option<SqliteFault> {
    let dir = tempfile::tempdir().unwrap();
    if let Err(why) = immutable_attribute_works(dir.path()) {
        eprintln!("SKIPPED the unwritable-SQLite test: {why}");
        return None;
    }
    std::fs::create_dir_all(dir.path().join("db")).unwrap();
    write_slow_mission(&dir.path().join("missions"));
    let server = sqlite_server(dir.path());
    let base = server.base.clone();
    let client = fresh_client();
    let ledger = Ledger::default();
    let design_s = first_version(&client, &ledger, &base, launch).await;

    let (s, job, _) = post_recorded(
        &client,
        &ledger,
        &base,
        &format!("/v1/launches/{launch}/designs"),
        &slow_body("B2"),
    )
    .await;
    assert_eq!(s, 202, "{job}");
    let b2 = job["id"].as_str().unwrap().to_string();
    job_until(&client, &ledger, &base, &b2, Duration::from_secs(30), |s| {
        s == "running"
    })
    .await;
    // No -shm: exclusive locking keeps the WAL index in the heap.
    let db = dir.path().join("db");
    assert!(
        !db.join("chango.db-shm").exists(),
        "an -shm file exists: the WAL index is in a shared map"
    );
    let attr = immutable_store(&db);
    eprintln!("fault set; a slow design takes {design_s:.1} s");
    let mut f = SqliteFault {
        dir,
        server,
        client,
        ledger,
        attr,
        b2,
        launch,
    };
    f.during(design_s).await;
    Some(f)
}

impl SqliteFault {
    fn base(&self) -> String {
        self.server.base.clone()
    }

    /// During the fault: readiness says the store cannot write (within
    /// 5 s: a probe every 2 s), a post is 503 `store_unavailable` naming
    /// the backend and stores nothing, reads answer 200 or that 503, and
    /// the process lives through B2's finish (held 2 design times + 3 s).
    async fn during(&mut self, design_s: f64) {
        let base = self.base();
        let started = Instant::now();
        let (client, ledger) = (&self.client, &self.ledger);
        let ready_503 = within(
            Duration::from_secs(5),
            "readyz 503 under the fault",
            || async {
                let (s, body) = get_recorded(client, ledger, &base, "/readyz").await;
                if s == 503 {
                    let msg = body["error"]["message"].as_str().unwrap_or("");
                    assert!(
                        msg.contains("sqlite") && msg.contains("cannot write"),
                        "{body}"
                    );
                } else {
                    assert_eq!(s, 200, "{body}");
                }
                s == 503
            },
        )
        .await;
        let (s, e, retry) = post_recorded(
            client,
            ledger,
            &base,
            &format!("/v1/launches/{}/designs", self.launch),
            &slow_body("B-refused"),
        )
        .await;
        assert_eq!(s, 503, "a post under the fault: {e}");
        assert_eq!(e["error"]["code"], "store_unavailable", "{e}");
        assert!(
            e["error"]["message"].as_str().unwrap().contains("sqlite"),
            "{e}"
        );
        assert!(retry.is_some());
        let hold = Duration::from_secs_f64(2.0 * design_s + 3.0);
        while started.elapsed() < hold {
            for path in [
                format!("/v1/launches/{}/chi-tables", self.launch),
                format!("/v1/jobs/{}", self.b2),
                "/metrics".to_string(),
            ] {
                let (s, body) = get_recorded(client, ledger, &base, &path).await;
                assert!(s == 200 || s == 503, "{path}: {s} {body}");
            }
            assert!(
                self.server.child.try_wait().unwrap().is_none(),
                "the server died under the fault: {:?}",
                self.server.child.try_wait()
            );
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        let (_, job) = get_recorded(client, ledger, &base, &format!("/v1/jobs/{}", self.b2)).await;
        eprintln!(
            "under the fault: readyz 503 after {ready_503:?}; POST 503 store_unavailable; B2 {}",
            job["state"]
        );
    }
}

/// SQLite's files made immutable (`chattr +i`) while a design runs: no
/// SIGBUS, readiness 503, posts 503 `store_unavailable` storing nothing,
/// no 500; after `chattr -i` the same process is ready and takes posts
/// within 10 s, the design whose finish met the fault is stored once, and
/// versions are exactly 1..3.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unwritable_sqlite_answers_503_and_recovers_without_a_restart() {
    let Some(mut f) = sqlite_fault("immut").await else {
        return;
    };
    let base = f.base();
    f.attr.clear();
    let cleared = Instant::now();
    let (client, ledger) = (&f.client, &f.ledger);
    let ready = within(
        Duration::from_secs(10),
        "readyz 200 after the fault",
        || async { get_recorded(client, ledger, &base, "/readyz").await.0 == 200 },
    )
    .await;
    let (b3_id, write) = post_until_accepted(
        client,
        ledger,
        &base,
        "/v1/launches/immut/designs",
        &design_body("B3"),
        Duration::from_secs(10),
        "a post accepted after the fault",
    )
    .await;
    let b2 = job_until(
        client,
        ledger,
        &base,
        &f.b2,
        Duration::from_secs(120),
        |s| s == "succeeded",
    )
    .await;
    let b2_stored = cleared.elapsed();
    job_until(
        client,
        ledger,
        &base,
        &b3_id,
        Duration::from_secs(120),
        |s| s == "succeeded",
    )
    .await;
    assert!(
        f.server.child.try_wait().unwrap().is_none(),
        "the server exited"
    );
    eprintln!(
        "FAULT sqlite files immutable | during: readyz 503 not_ready, POST 503 store_unavailable, reads 200 | after clearing: readyz 200 in {:.2} s, POST 202 in {:.2} s, B2 (finish met the fault, attempt {}) stored in {:.2} s",
        ready.as_secs_f64(),
        write.as_secs_f64(),
        b2["attempt"],
        b2_stored.as_secs_f64()
    );
    ledger.assert_no_undocumented_5xx();
    assert_nothing_stored(client, &base, "immut", "B-refused").await;
    assert_versions_exact(client, &base, "immut", &["B1", "B2", "B3"]).await;
    let _ = &f.dir;
}

/// SIGKILL while a design's finish cannot be written (the SQLite files
/// immutable): after the fault clears, a new process on the same file
/// runs the job again and stores it once; versions are exactly 1..2 and
/// the refused post stored nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_during_a_finish_the_store_refused_loses_nothing() {
    let Some(mut f) = sqlite_fault("killed").await else {
        return;
    };
    f.server.child.kill().unwrap();
    let status = f.server.child.wait().unwrap();
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(9), "{status:?}");
    }
    f.attr.clear();
    let restarted = Instant::now();
    let server = sqlite_server(f.dir.path());
    let base = server.base.clone();
    let (client, ledger) = (&f.client, &f.ledger);
    let b2 = job_until(
        client,
        ledger,
        &base,
        &f.b2,
        Duration::from_secs(120),
        |s| s == "succeeded",
    )
    .await;
    assert!(b2["attempt"].as_i64().unwrap() >= 2, "{b2}");
    eprintln!(
        "FAULT SIGKILL with a finish pending under immutable files | after clearing and restarting: B2 re-run (attempt {}) and stored in {:.2} s",
        b2["attempt"],
        restarted.elapsed().as_secs_f64()
    );
    ledger.assert_no_undocumented_5xx();
    assert_nothing_stored(client, &base, "killed", "B-refused").await;
    assert_versions_exact(client, &base, "killed", &["B1", "B2"]).await;
}

/// An engine-out fit whose finish meets the fault (the SQLite files made
/// immutable while it runs, held for twice a fit's run time + 3 s, well
/// inside the 30 s the outcome is retried): the same run's outcome is
/// stored once after the fault clears (attempt 1, not run again), within
/// 10 s, and equals a fit of the same table made without a fault; no 500.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fit_whose_finish_meets_the_fault_is_stored_once_after_it_clears() {
    let dir = tempfile::tempdir().unwrap();
    if let Err(why) = immutable_attribute_works(dir.path()) {
        eprintln!("SKIPPED the unwritable-SQLite fit test: {why}");
        return;
    }
    std::fs::create_dir_all(dir.path().join("db")).unwrap();
    write_slow_mission(&dir.path().join("missions"));
    let server = sqlite_server(dir.path());
    let base = server.base.clone();
    let client = fresh_client();
    let ledger = Ledger::default();
    let (client, ledger) = (&client, &ledger);
    let (s, job, _) = post_recorded(
        client,
        ledger,
        &base,
        "/v1/launches/fitfault/designs",
        // The slow mission: a fit on its table runs long enough to set the
        // fault while it runs.
        &slow_body("B1"),
    )
    .await;
    assert_eq!(s, 202, "{job}");
    job_until(
        client,
        ledger,
        &base,
        job["id"].as_str().unwrap(),
        Duration::from_secs(120),
        |s| s == "succeeded",
    )
    .await;
    let post = "/v1/launches/fitfault/chi-tables/1/engine-out-fit";
    let body = serde_json::json!({ "engine_out_times_s": [40.0, 80.0], "solver": "lm" });
    // A fit without a fault: its run time, and the result to compare.
    let (s, first, _) = post_recorded(client, ledger, &base, post, &body).await;
    assert_eq!(s, 202, "{first}");
    let first = fit_until(
        client,
        ledger,
        &base,
        first["id"].as_str().unwrap(),
        Duration::from_secs(180),
        |s| s == "succeeded",
    )
    .await;
    let fit_s = rfc3339_s(first["finished_at"].as_str().unwrap())
        - rfc3339_s(first["started_at"].as_str().unwrap());

    let (s, second, _) = post_recorded(client, ledger, &base, post, &body).await;
    assert_eq!(s, 202, "{second}");
    let id = second["id"].as_str().unwrap().to_string();
    fit_until(client, ledger, &base, &id, Duration::from_secs(30), |s| {
        s == "running"
    })
    .await;
    let mut attr = immutable_store(&dir.path().join("db"));
    let hold = Duration::from_secs_f64(2.0 * fit_s + 3.0);
    assert!(
        hold < Duration::from_secs(25),
        "a fit takes {fit_s:.1} s: the fault would outlast the outcome's retry"
    );
    let started = Instant::now();
    let mut server = server;
    while started.elapsed() < hold {
        let (s, body) =
            get_recorded(client, ledger, &base, &format!("/v1/engine-out-fits/{id}")).await;
        assert!(s == 200 || s == 503, "{s} {body}");
        if s == 200 {
            assert_eq!(body["state"], "running", "stored under the fault: {body}");
        }
        assert!(
            server.child.try_wait().unwrap().is_none(),
            "the server died under the fault"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    attr.clear();
    let cleared = Instant::now();
    let stored = fit_until(client, ledger, &base, &id, Duration::from_secs(10), |s| {
        s == "succeeded"
    })
    .await;
    let took = cleared.elapsed();
    assert_eq!(stored["attempt"], 1, "the fit ran again: {stored}");
    assert_eq!(
        stored["result"]["c1_deg_per_ft"], first["result"]["c1_deg_per_ft"],
        "the same table and request fit to the same coefficients"
    );
    assert_eq!(
        stored["result"]["c2_deg_per_ft2"],
        first["result"]["c2_deg_per_ft2"]
    );
    eprintln!(
        "FAULT sqlite files immutable at a fit's finish | during: fit reads 200 running or 503 | after clearing: the same run's fit stored in {:.2} s (attempt {})",
        took.as_secs_f64(),
        stored["attempt"]
    );
    ledger.assert_no_undocumented_5xx();
}

/// The PostgreSQL database dropped under a running service, then created
/// again, empty: during it readiness is 503 and every route a documented
/// 503 (never 500); once it is back the same process runs the migrations
/// again and is ready and takes posts within 15 s. (The versions of the
/// dropped database went with it; the new database numbers from 1.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropped_postgres_database_answers_503_and_recovers_when_it_is_back() {
    let Some(db) = common::pg::PgDb::create("faults::dropped_postgres_database").await else {
        return;
    };
    let name = db
        .url
        .rsplit('/')
        .next()
        .unwrap()
        .split('?')
        .next()
        .unwrap()
        .to_string();
    let server = child::Server::spawn(&[
        ("CHANGO_DATABASE_URL", db.url.clone()),
        ("CHANGO_WORKERS", "1".to_string()),
    ]);
    let base = server.base.clone();
    let client = fresh_client();
    let ledger = Ledger::default();
    let (s, job, _) = post_recorded(
        &client,
        &ledger,
        &base,
        "/v1/launches/pg/designs",
        &design_body("B1"),
    )
    .await;
    assert_eq!(s, 202, "{job}");
    job_until(
        &client,
        &ledger,
        &base,
        job["id"].as_str().unwrap(),
        Duration::from_secs(120),
        |s| s == "succeeded",
    )
    .await;

    let admin = common::pg::admin_url();
    let admin_exec = |sql: String| {
        let admin = admin.clone();
        async move {
            use sqlx::Connection;
            let mut c = sqlx::PgConnection::connect(&admin).await.unwrap();
            sqlx::query(&sql).execute(&mut c).await.unwrap();
            let _ = c.close().await;
        }
    };
    admin_exec(format!("DROP DATABASE {name} WITH (FORCE)")).await;
    let dropped = Instant::now();
    let ready_503 = within(
        Duration::from_secs(5),
        "readyz 503 with the database gone",
        || async { get_recorded(&client, &ledger, &base, "/readyz").await.0 == 503 },
    )
    .await;
    for path in [
        "/v1/launches/pg/chi-tables",
        "/v1/launches/pg/chi-tables/latest",
        "/v1/launches/pg/jobs",
    ] {
        let (s, e) = get_recorded(&client, &ledger, &base, path).await;
        assert_eq!(s, 503, "{path} with the database gone: {e}");
        assert_eq!(e["error"]["code"], "store_unavailable", "{e}");
        assert!(
            e["error"]["message"]
                .as_str()
                .unwrap()
                .contains("postgresql"),
            "{e}"
        );
    }
    let (s, e, _) = post_recorded(
        &client,
        &ledger,
        &base,
        "/v1/launches/pg/designs",
        &design_body("B-refused"),
    )
    .await;
    assert_eq!(s, 503, "{e}");
    assert_eq!(e["error"]["code"], "store_unavailable", "{e}");
    tokio::time::sleep(Duration::from_secs(2)).await;

    admin_exec(format!("CREATE DATABASE {name}")).await;
    let back = Instant::now();
    let ready = within(
        Duration::from_secs(15),
        "readyz 200 once the database is back",
        || async { get_recorded(&client, &ledger, &base, "/readyz").await.0 == 200 },
    )
    .await;
    let (b2_id, write) = post_until_accepted(
        &client,
        &ledger,
        &base,
        "/v1/launches/pg/designs",
        &design_body("B2"),
        Duration::from_secs(15),
        "a post accepted once the database is back",
    )
    .await;
    job_until(
        &client,
        &ledger,
        &base,
        &b2_id,
        Duration::from_secs(120),
        |s| s == "succeeded",
    )
    .await;
    eprintln!(
        "FAULT postgresql database dropped (held {:.1} s), then created empty | during: readyz 503 after {:.2} s, reads and posts 503 store_unavailable | after: readyz 200 in {:.2} s, POST 202 in {:.2} s (migrations re-run)",
        back.duration_since(dropped).as_secs_f64(),
        ready_503.as_secs_f64(),
        ready.as_secs_f64(),
        write.as_secs_f64()
    );
    assert!(server.child.id() > 0);
    ledger.assert_no_undocumented_5xx();
    assert_nothing_stored(&client, &base, "pg", "B-refused").await;
    assert_versions_exact(&client, &base, "pg", &["B2"]).await;
    drop(server);
    drop(db);
}

/// Bounded disk: a launch with `max_queued_per_launch` (1) designs queued
/// refuses the next post with 429 `launch_queue_full` + Retry-After and
/// stores nothing, while another launch is served; the requests of
/// cancelled jobs are dropped by the retention sweep (retention 0 h: the
/// next sweep, within 1 s) and their state kept; `/metrics` carries the
/// database size and the rows per table.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn launch_queue_cap_refuses_and_retention_drops_cancelled_requests() {
    let app = TestApp::spawn_with(Options {
        workers: 1,
        slow_mission: true,
        tweak: Some(|s| {
            s.max_queued_per_launch = 1;
            s.failed_request_retention_h = 0.0;
        }),
        ..Default::default()
    })
    .await;
    let (client, base) = (app.client.clone(), app.base.clone());
    let ledger = Ledger::default();
    let post = |launch: &'static str, balloon: &'static str| {
        let (client, base, ledger) = (&client, &base, &ledger);
        async move {
            post_recorded(
                client,
                ledger,
                base,
                &format!("/v1/launches/{launch}/designs"),
                &slow_body(balloon),
            )
            .await
        }
    };
    let (s, a, _) = post("capped", "A").await;
    assert_eq!(s, 202, "{a}");
    let a = a["id"].as_str().unwrap().to_string();
    app.wait_running(&a, Duration::from_secs(30)).await;
    let (s, b, _) = post("capped", "B").await;
    assert_eq!(s, 202, "{b}");
    let (s, e, retry) = post("capped", "C").await;
    assert_eq!(s, 429, "{e}");
    assert_eq!(e["error"]["code"], "launch_queue_full", "{e}");
    assert!(retry.is_some(), "429 without Retry-After");
    let (s, d, _) = post("other", "D").await;
    assert_eq!(s, 202, "another launch is not capped by this one: {d}");
    let ids = [
        a,
        b["id"].as_str().unwrap().to_string(),
        d["id"].as_str().unwrap().to_string(),
    ];
    for id in &ids {
        let (s, j) = app.delete(&format!("/v1/jobs/{id}")).await;
        assert_eq!(s, 200, "{j}");
    }
    for id in &ids {
        app.wait_job(id, Duration::from_secs(60)).await;
    }
    let text = metrics_text(&client, &base).await;
    let gauge = |prefix: &str| -> i64 {
        text.lines()
            .find(|l| l.starts_with(prefix))
            .and_then(|l| l.split_whitespace().last())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {prefix} in\n{text}"))
    };
    assert_eq!(gauge("chango_store_rows{table=\"jobs\"}"), 3);
    assert_eq!(gauge("chango_store_rows{table=\"versions\"}"), 0);
    assert!(gauge("chango_store_size_bytes{") >= 4096);
    // The sweep runs every second with a retention of 0 h.
    tokio::time::sleep(Duration::from_millis(2500)).await;
    ledger.assert_no_undocumented_5xx();
    assert_nothing_stored(&client, &base, "capped", "C").await;
    for id in &ids {
        let (_, j) = app.get_json(&format!("/v1/jobs/{id}")).await;
        assert_eq!(j["state"], "cancelled", "{j}");
    }
    let dir = app.stop().await;
    use sqlx::Connection;
    let url = format!("sqlite://{}", dir.path().join("chango.db").display());
    let mut c = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let rows: Vec<(String, String, Option<String>)> = sqlx::query_as(
        "SELECT balloon_id, request, request_pruned_at FROM jobs ORDER BY balloon_id",
    )
    .fetch_all(&mut c)
    .await
    .unwrap();
    assert_eq!(rows.len(), 3, "{rows:?}");
    for (balloon, request, pruned) in &rows {
        assert_eq!(request, "{}", "{balloon}: request kept past its retention");
        assert!(pruned.is_some(), "{balloon}");
    }
    let _ = c.close().await;
}

// ------------------------------------------------------- full disk at start

/// A small tmpfs mounted on a folder, unmounted when dropped (after the
/// child that used it is gone: declare it before the server).
struct SmallDisk {
    dir: std::path::PathBuf,
}

impl SmallDisk {
    /// `size` as mount(8) takes it (`8m`); `Err` says why it cannot be
    /// mounted here (not root, no CAP_SYS_ADMIN in the container).
    fn mount(dir: &std::path::Path, size: &str) -> Result<SmallDisk, String> {
        std::fs::create_dir_all(dir).unwrap();
        let out = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .output()
            .map_err(|e| format!("mount could not run: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "mount -t tmpfs is refused here: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(SmallDisk {
            dir: dir.to_path_buf(),
        })
    }

    /// Fill the disk with one file, to its last byte (ENOSPC).
    fn fill(&self) -> std::path::PathBuf {
        use std::io::Write;
        let path = self.dir.join("filler");
        let mut f = std::fs::File::create(&path).unwrap();
        let block = vec![0u8; 64 * 1024];
        loop {
            match f.write(&block) {
                Ok(0) => break,
                Ok(_) => {}
                Err(e) => {
                    assert_eq!(e.raw_os_error(), Some(28), "not ENOSPC: {e}");
                    break;
                }
            }
        }
        // Byte by byte to the end: not one is left.
        while f.write(&[0]).map(|n| n > 0).unwrap_or(false) {}
        path
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.dir)
            .status();
    }
}

/// A full disk at start (issue 25: the service exited): the database on a
/// real full filesystem (an 8 MiB tmpfs filled to ENOSPC; the realest
/// full disk without a device of its own, since the kernel answers every
/// write ENOSPC exactly as a full disk does, unlike a read-only folder or
/// an injected error). `chango serve` stays up and logs why at every try,
/// with a growing wait; `/readyz` answers 503 naming the reason, other
/// routes 503 `starting` + Retry-After, `/healthz` 200; once the space is
/// freed the same process starts within the next try (at most 10 s after,
/// asserted with 15 s) and designs. Loopback only; the child is killed by
/// pid and the tmpfs unmounted when the test ends.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_at_start_is_waited_for_and_readyz_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("disk");
    let disk = match SmallDisk::mount(&mnt, "8m") {
        Ok(d) => d,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let filler = disk.fill();
    let mut server = child::Server::spawn_until(
        &[
            (
                "CHANGO_DATABASE_URL",
                format!("sqlite://{}", mnt.join("chango.db").display()),
            ),
            ("CHANGO_WORKERS", "1".to_string()),
        ],
        "chango waiting for its store",
    );
    let client = fresh_client();
    let base = server.base.clone();

    let r = client.get(format!("{base}/readyz")).send().await.unwrap();
    assert_eq!(r.status(), 503);
    assert!(r.headers().contains_key("retry-after"));
    let ready: Value = r.json().await.unwrap();
    assert_eq!(ready["status"], "starting", "{ready}");
    let reason = ready["reason"].as_str().unwrap().to_string();
    assert!(
        reason.contains("full") || reason.contains("No space"),
        "the reason names the full disk: {ready}"
    );
    assert!(ready["error"]["code"] == "not_ready", "{ready}");
    let r = client.get(format!("{base}/healthz")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let r = client
        .post(format!("{base}/v1/launches/full/designs"))
        .json(&design_body("F1"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 503);
    assert!(r.headers().contains_key("retry-after"));
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["error"]["code"], "starting", "{e}");

    // Every try is logged with its reason and the wait, which grows.
    let mut waits = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while waits.len() < 3 && Instant::now() < deadline {
        if let Ok(line) = server.logs.recv_timeout(Duration::from_millis(200)) {
            let Ok(v) = serde_json::from_str::<Value>(&line) else {
                continue;
            };
            if v["message"]
                .as_str()
                .is_some_and(|m| m.starts_with("the store cannot be used at start"))
            {
                assert!(v["reason"].as_str().is_some_and(|r| !r.is_empty()), "{v}");
                waits.push(v["retry_in_s"].as_f64().unwrap());
            }
        }
    }
    assert!(waits.len() >= 2, "tries logged: {waits:?}");
    assert!(waits.windows(2).all(|w| w[1] > w[0]), "backoff: {waits:?}");
    assert!(
        server.child.try_wait().unwrap().is_none(),
        "the service exited"
    );

    // Space again: the same process starts and designs.
    std::fs::remove_file(&filler).unwrap();
    let freed = Instant::now();
    within(
        Duration::from_secs(15),
        "ready after the space came back",
        || async {
            let r = client.get(format!("{base}/readyz")).send().await;
            matches!(r, Ok(r) if r.status() == 200)
        },
    )
    .await;
    eprintln!(
        "FULL DISK: tries logged with waits {waits:?} s; ready {:.1} s after the space came back",
        freed.elapsed().as_secs_f64()
    );
    let r = client
        .post(format!("{base}/v1/launches/full/designs"))
        .json(&design_body("F1"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    let path = format!("/v1/jobs/{}", job["id"].as_str().unwrap());
    let ledger = Ledger::default();
    let done = state_until(
        &client,
        &ledger,
        &base,
        &path,
        Duration::from_secs(120),
        |s| s == "succeeded" || s == "failed",
    )
    .await;
    assert_eq!(done["state"], "succeeded", "{done}");
    drop(server);
    drop(disk);
}

//! Issue 25's nine defects, each as the attacker or operator met it, over
//! HTTP against the real application (each of these failed before its
//! fix), and the service items of issue 23 and 25 that go with them.

mod common;

use std::io::Read as _;
use std::time::{Duration, Instant};

use common::{design_body, designed_app, Options, TestApp, DESIGNER, READER};
use serde_json::{json, Value};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

const LIMIT: Duration = Duration::from_secs(120);

fn no_redirects() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

fn header(r: &reqwest::Response, name: &str) -> Option<String> {
    r.headers()
        .get(name)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string)
}

/// A raw HTTP/1.1 exchange (bytes the client libraries refuse to send):
/// the status, the head, and the body as sent.
async fn raw(addr: std::net::SocketAddr, request: &[u8]) -> (u16, String, Vec<u8>) {
    let mut s = TcpStream::connect(addr).await.unwrap();
    s.write_all(request).await.unwrap();
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(20), s.read_to_end(&mut buf)).await;
    let split = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("a complete head");
    let head = String::from_utf8_lossy(&buf[..split]).to_string();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (status, head, buf[split + 4..].to_vec())
}

/// #1: `…/cases` with `Accept-Encoding: gzip` answered 200, then cut the
/// connection with 0 bytes (a panic: the outcome stream was polled after
/// its end by the compression layer). Now the gzip body decodes to the
/// identity body, which holds both outcomes.
#[tokio::test]
async fn compressed_monte_carlo_cases_are_read_whole() {
    let app = TestApp::spawn().await;
    let (s, set) = app
        .post_json(
            "/v1/montecarlo",
            &json!({ "cases": 2, "seed": 3, "month": 1, "solver": "newton" }),
        )
        .await;
    assert_eq!(s, 202, "{set}");
    let id = set["id"].as_str().unwrap().to_string();
    let (done, _) = app.wait_set(&id, LIMIT).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let path = format!("/v1/montecarlo/{id}/cases");
    let plain = app.get(&path).await.bytes().await.unwrap();
    assert_eq!(plain.iter().filter(|b| **b == b'\n').count(), 2);
    for coding in ["gzip", "br", "gzip, deflate, br"] {
        let r = app
            .client
            .get(app.url(&path))
            .header("accept-encoding", coding)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200);
        let enc = header(&r, "content-encoding").unwrap_or_default();
        let body = r
            .bytes()
            .await
            .expect("the whole body, not a cut connection");
        let decoded = match enc.as_str() {
            "gzip" => {
                let mut out = Vec::new();
                flate2::read::GzDecoder::new(&body[..])
                    .read_to_end(&mut out)
                    .unwrap();
                out
            }
            "br" => {
                let mut out = Vec::new();
                brotli::Decompressor::new(&body[..], 4096)
                    .read_to_end(&mut out)
                    .unwrap();
                out
            }
            _ => body.to_vec(),
        };
        assert_eq!(decoded, plain.to_vec(), "{coding} ({enc})");
    }
}

async fn login(
    app: &TestApp,
    token: &str,
    next: &str,
) -> (u16, Option<String>, Option<String>, String) {
    let body: String = form_urlencoded::Serializer::new(String::new())
        .append_pair("token", token)
        .append_pair("next", next)
        .finish();
    let r = no_redirects()
        .post(app.url("/login"))
        .header("content-type", "application/x-www-form-urlencoded")
        .body(body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let loc = header(&r, "location");
    let cookie = header(&r, "set-cookie");
    (status, loc, cookie, r.text().await.unwrap_or_default())
}

/// #2: `next` must be a path of this site, checked after percent-decoding;
/// `/<TAB>/evil.example/` (which browsers read as `//evil.example/`) and
/// its kin go to `/`.
#[tokio::test]
async fn login_never_redirects_off_site() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    for next in [
        "/\t/evil.example/",
        "/%09/evil.example/",
        "//evil.example/",
        "/\\evil.example/",
        "/%5C/evil.example/",
        "/%2F/evil.example/",
        "https://evil.example/",
        "/ /evil.example/",
    ] {
        let (s, loc, cookie, body) = login(&app, DESIGNER, next).await;
        assert_eq!(s, 303, "{next:?}: {body}");
        assert_eq!(loc.as_deref(), Some("/"), "{next:?}");
        assert!(cookie.is_some(), "{next:?}: the login itself succeeds");
    }
    let (s, loc, _, _) = login(&app, DESIGNER, "/launches/L1").await;
    assert_eq!((s, loc.as_deref()), (303, Some("/launches/L1")));
    // The form's own hidden field is the checked value too.
    let r = app
        .client
        .get(app.url("/login?next=/%09/evil.example/"))
        .send()
        .await
        .unwrap();
    let page = r.text().await.unwrap();
    assert!(page.contains("name=\"next\" value=\"/\""), "{page}");
}

/// #3: control characters in `next` made a 500 ("failed to parse header
/// value") that also set a fresh session cookie. Now a redirect to `/`
/// (a success) or, for a wrong token, a 401 page without a cookie.
#[tokio::test]
async fn login_with_control_characters_is_never_a_500() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    for next in ["/\n", "/\r", "/\x7f", "/\0", "/%0d%0aSet-Cookie:x=1"] {
        let (s, loc, cookie, body) = login(&app, DESIGNER, next).await;
        assert_eq!(s, 303, "{next:?}: {body}");
        assert_eq!(loc.as_deref(), Some("/"), "{next:?}");
        assert!(cookie.is_some_and(|c| c.starts_with("chango_session=")));
        let (s, _, cookie, _) = login(&app, "wrong-token-0123456789", next).await;
        assert_eq!(s, 401, "{next:?}");
        assert_eq!(cookie, None, "{next:?}: no session on an error");
    }
}

/// #4: 4 200 reader logins dropped the designer's session (a global cap of
/// 4 096, oldest out). Now each token's own oldest session goes.
#[tokio::test]
async fn reader_logins_do_not_log_the_designer_out() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let (s, _, cookie, _) = login(&app, DESIGNER, "/").await;
    assert_eq!(s, 303);
    let designer = cookie.unwrap().split(';').next().unwrap().to_string();
    let client = no_redirects();
    for _ in 0..4200 {
        let r = client
            .post(app.url("/login"))
            .header("content-type", "application/x-www-form-urlencoded")
            .body(format!("token={READER}&next=%2F"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 303);
    }
    let r = client
        .get(app.url("/"))
        .header("cookie", &designer)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "the designer's session ended");
}

/// A TCP relay between the service and PostgreSQL that the test can stop
/// (closing its port and every relayed connection) and start again on the
/// same port: a PostgreSQL outage without touching the shared server.
struct Relay {
    port: u16,
    stop: Option<tokio::sync::watch::Sender<bool>>,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Relay {
    async fn start(port: u16) -> Relay {
        let l = tokio::net::TcpListener::bind(("127.0.0.1", port))
            .await
            .unwrap();
        let port = l.local_addr().unwrap().port();
        let (tx, rx) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(async move {
            let mut stop = rx.clone();
            loop {
                tokio::select! {
                    _ = stop.changed() => return,
                    a = l.accept() => {
                        let Ok((mut inbound, _)) = a else { continue };
                        let mut stop = rx.clone();
                        tokio::spawn(async move {
                            let Ok(mut out) = TcpStream::connect("127.0.0.1:5432").await else { return };
                            tokio::select! {
                                _ = tokio::io::copy_bidirectional(&mut inbound, &mut out) => {}
                                _ = stop.changed() => {}
                            }
                        });
                    }
                }
            }
        });
        Relay {
            port,
            stop: Some(tx),
            task: Some(task),
        }
    }

    async fn stop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(true);
        }
        if let Some(t) = self.task.take() {
            let _ = t.await;
        }
    }
}

/// #5: while PostgreSQL was down `/metrics` answered nothing for 30 s,
/// `/readyz` took 6 s and store routes 10 s. Now, through an outage: every
/// route answers within 1 s (store routes 503 + Retry-After, `/readyz`
/// 503, `/healthz` 200, `/metrics` 200 with `chango_store_up 0`), and the
/// service is ready again after the server is back. The outage lasts
/// 30 s, and every route of the router is asked round after round.
#[tokio::test]
async fn a_postgres_outage_is_answered_within_a_second_on_every_route() {
    let Some(db) = common::pg::PgDb::create("a_postgres_outage_is_answered_within_a_second").await
    else {
        return;
    };
    let mut relay = Relay::start(0).await;
    let port = relay.port;
    let url = db
        .url
        .replace("127.0.0.1:5432", &format!("127.0.0.1:{port}"));
    assert!(
        url.contains(&format!(":{port}/")),
        "the relay cannot stand in for {}",
        db.url
    );
    std::env::set_var("CHANGO_HARDENING_PG_URL", &url);
    let app = TestApp::spawn_with(Options {
        tweak: Some(|s| {
            s.database_url = std::env::var("CHANGO_HARDENING_PG_URL").unwrap();
        }),
        ..Options::default()
    })
    .await;
    let (s, job) = app
        .post_json("/v1/launches/PG1/designs", &design_body("B1"))
        .await;
    assert_eq!(s, 202, "{job}");
    let done = app.wait_job(job["id"].as_str().unwrap(), LIMIT).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let (s, _) = app.get_json("/readyz").await;
    assert_eq!(s, 200);

    relay.stop().await;
    let outage = Instant::now();
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(5))
        .build()
        .unwrap();
    let routes: &[(&str, &str, u16)] = &[
        ("GET", "/v1/launches/PG1/chi-tables", 503),
        ("GET", "/v1/launches/PG1/chi-tables/1", 0),
        ("GET", "/v1/launches/PG1/jobs", 503),
        ("POST", "/v1/launches/PG1/designs", 503),
        ("GET", "/v1/launches/PG1/selection", 503),
        ("GET", "/launches/PG1", 503),
        ("GET", "/", 503),
        ("GET", "/readyz", 503),
        ("GET", "/healthz", 200),
        ("GET", "/metrics", 200),
    ];
    let mut slowest = Duration::ZERO;
    // Three rounds: the first finds the outage, the others know it.
    for round in 0..3 {
        for (method, path, want) in routes {
            let started = Instant::now();
            let rb = if *method == "POST" {
                client
                    .post(app.url(path))
                    .json(&design_body(&format!("X{round}")))
            } else {
                client.get(app.url(path))
            };
            let r = rb.send().await.unwrap();
            let took = started.elapsed();
            slowest = slowest.max(took);
            let status = r.status().as_u16();
            let retry = header(&r, "retry-after");
            let text = r.text().await.unwrap();
            assert!(
                took < Duration::from_secs(1),
                "round {round}: {method} {path} took {took:?} ({status} {text})"
            );
            // A version already kept in memory may still be served.
            if *want != 0 {
                assert_eq!(status, *want, "round {round}: {method} {path}: {text}");
            }
            if status == 503 {
                assert!(retry.is_some(), "{method} {path}: no Retry-After");
                assert!(text.contains("\"code\""), "{method} {path}: {text}");
            }
            if *path == "/metrics" {
                assert!(
                    text.lines()
                        .any(|l| l.starts_with("chango_store_up{") && l.ends_with(" 0")),
                    "{text}"
                );
            }
        }
    }
    // Then every route the router has, round after round, until the
    // server has been away 30 s: each answers within 1 s, never a 500,
    // and a 503 says when to come back.
    let any_id = "00000000-0000-4000-8000-000000000000";
    let mut answers = 0;
    while outage.elapsed() < Duration::from_secs(30) {
        for r in chango::service::http::api::routes() {
            let path = r
                .path
                .replace("{launch}", "PG1")
                .replace("{version}", "1")
                .replace("{id}", any_id);
            let started = Instant::now();
            let rb = match r.method {
                "POST" if path.ends_with("/designs") => {
                    client.post(app.url(&path)).json(&design_body("X9"))
                }
                "POST" => client.post(app.url(&path)).json(&serde_json::json!({})),
                "DELETE" => client.delete(app.url(&path)),
                _ => client.get(app.url(&path)),
            };
            let resp = rb
                .send()
                .await
                .unwrap_or_else(|e| panic!("{} {path}: {e:?}", r.method));
            let took = started.elapsed();
            slowest = slowest.max(took);
            let status = resp.status().as_u16();
            let retry = header(&resp, "retry-after");
            let text = resp.text().await.unwrap();
            answers += 1;
            assert!(
                took < Duration::from_secs(1),
                "{} {path} took {took:?} ({status} {text})",
                r.method
            );
            assert!(
                status < 500 || status == 503,
                "{} {path}: {status} {text}",
                r.method
            );
            if status == 503 {
                assert!(retry.is_some(), "{} {path}: no Retry-After", r.method);
            }
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    eprintln!(
        "{answers} answers in a {:.0} s outage, slowest {slowest:?}",
        outage.elapsed().as_secs_f64()
    );

    let _relay = Relay::start(port).await;
    let back = Instant::now();
    loop {
        let (s, r) = app.get_json("/readyz").await;
        if s == 200 {
            break;
        }
        assert!(
            back.elapsed() < Duration::from_secs(30),
            "not ready again: {r}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let (s, v) = app.get_json("/v1/launches/PG1/chi-tables").await;
    assert_eq!(s, 200, "{v}");
    app.stop().await;
}

/// #6: a request past the request timeout got a bare 503 (no body, no
/// Retry-After). Now the JSON `timeout` error with Retry-After.
#[tokio::test]
async fn the_request_timeout_is_the_json_timeout_error() {
    let app = TestApp::spawn_with(Options {
        tweak: Some(|s| s.request_timeout_s = 1),
        ..Options::default()
    })
    .await;
    // A body that never finishes arriving: the handler waits past 1 s.
    let mut s = TcpStream::connect(app.addr()).await.unwrap();
    s.write_all(
        b"POST /v1/launches/T1/designs HTTP/1.1\r\nHost: localhost\r\n\
          Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"mis",
    )
    .await
    .unwrap();
    let mut buf = Vec::new();
    let started = Instant::now();
    // Until the service closes the connection (it does after an answer to
    // a request whose body it did not read), or 5 s.
    let _ = tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut buf)).await;
    let text = String::from_utf8_lossy(&buf).to_string();
    assert!(started.elapsed() < Duration::from_secs(5), "{text}");
    assert!(text.starts_with("HTTP/1.1 503"), "{text}");
    let lower = text.to_ascii_lowercase();
    assert!(lower.contains("\r\nretry-after: "), "{text}");
    assert!(lower.contains("content-type: application/json"), "{text}");
    assert!(text.contains("\"code\":\"timeout\""), "{text}");
}

/// #8: `[1]` to `…/selection` wrote the permanent log; `[]` to
/// `…/engine-out-fit` queued a fit. Now 422 naming the body, nothing stored.
#[tokio::test]
async fn only_json_objects_are_bodies() {
    let app = designed_app("A1", &["B1"]).await;
    for (path, body) in [
        ("/v1/launches/A1/selection", "[1]"),
        ("/v1/launches/A1/selection", "[2,\"note\"]"),
        ("/v1/launches/A1/chi-tables/1/engine-out-fit", "[]"),
        ("/v1/launches/A1/designs", "\"x\""),
        ("/v1/montecarlo", "[8, 1]"),
    ] {
        let (s, e) = app.post_raw(path, body).await;
        assert_eq!(s, 422, "{path} {body}: {e}");
        assert_eq!(e["error"]["field"], "body", "{path} {body}: {e}");
    }
    let (s, sel) = app.get_json("/v1/launches/A1/selection").await;
    assert_eq!(s, 200);
    assert_eq!(sel["history"], json!([]), "{sel}");
}

async fn with_host(
    app: &TestApp,
    method: &str,
    path: &str,
    host: &str,
    origin: Option<&str>,
    body: Option<&str>,
) -> (u16, String) {
    let body = body.unwrap_or("");
    let origin = origin
        .map(|o| format!("Origin: {o}\r\n"))
        .unwrap_or_default();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {host}\r\n{origin}Content-Type: application/json\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let (s, _, b) = raw(app.addr(), req.as_bytes()).await;
    (s, String::from_utf8_lossy(&b).to_string())
}

/// #9: with auth off, `Host: attacker.example:PORT` (a DNS-rebinding
/// page) got the board's CSRF token and changed the table in force. Now
/// such a Host is refused, and a write whose Origin is another site too.
#[tokio::test]
async fn with_auth_off_the_host_and_origin_must_be_this_service() {
    let app = designed_app("H1", &["B1"]).await;
    let port = app.addr().port();
    let evil = format!("attacker.example:{port}");
    let evil_origin = format!("http://{evil}");
    let sel = r#"{"version":1,"note":"x"}"#;
    for (m, p, body) in [
        ("GET", "/", None),
        ("GET", "/launches/H1", None),
        ("GET", "/v1/launches/H1/chi-tables", None),
        ("POST", "/v1/launches/H1/selection", Some(sel)),
    ] {
        let (s, b) = with_host(&app, m, p, &evil, Some(&evil_origin), body).await;
        assert_eq!(s, 403, "{m} {p}: {b}");
        assert!(b.contains("host_not_allowed"), "{b}");
    }
    // A good Host but another site's Origin: reads are fine, writes are not.
    let good = format!("127.0.0.1:{port}");
    let (s, b) = with_host(
        &app,
        "POST",
        "/v1/launches/H1/selection",
        &good,
        Some("http://attacker.example"),
        Some(sel),
    )
    .await;
    assert_eq!(s, 403, "{b}");
    assert!(b.contains("origin_not_allowed"), "{b}");
    let (s, sel_now) = app.get_json("/v1/launches/H1/selection").await;
    assert_eq!(s, 200);
    assert_eq!(sel_now["history"], json!([]), "the table in force changed");
    // This service's own names pass.
    for host in [
        good.clone(),
        format!("localhost:{port}"),
        format!("[::1]:{port}"),
    ] {
        let (s, b) = with_host(&app, "GET", "/v1/launches/H1/chi-tables", &host, None, None).await;
        assert_eq!(s, 200, "{host}: {b}");
    }
    let (s, b) = with_host(
        &app,
        "POST",
        "/v1/launches/H1/selection",
        &good,
        Some(&format!("http://{good}")),
        Some(sel),
    )
    .await;
    assert_eq!(s, 201, "{b}");
}

/// Issue 25, sessions and guessing: failed bearer tokens and logins from
/// one address are throttled (429 + Retry-After) after the free ones,
/// counted in `/metrics`; the right token is not looked at while blocked.
#[tokio::test]
async fn failed_tokens_are_throttled_per_address() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let free = chango::service::http::throttle::FREE_FAILURES;
    for i in 0..free {
        let r = app
            .client
            .get(app.url("/v1/missions"))
            .bearer_auth(format!("guess-{i:020}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 401);
    }
    let (s, _, _, _) = login(&app, "guess-login-0123456789", "/").await;
    assert_eq!(s, 401, "the last free failure");
    let r = app
        .client
        .get(app.url("/v1/missions"))
        .bearer_auth(DESIGNER)
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.status(),
        429,
        "blocked: not even the right token is looked at"
    );
    let retry: u64 = header(&r, "retry-after").unwrap().parse().unwrap();
    assert!((1..=60).contains(&retry), "{retry}");
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["error"]["code"], "too_many_failures");
    let (s, _, cookie, _) = login(&app, DESIGNER, "/").await;
    assert_eq!((s, cookie), (429, None));
    let m = app.client.get(app.url("/metrics")).send().await.unwrap();
    let text = m.text().await.unwrap();
    let value = |prefix: &str| -> u64 {
        text.lines()
            .find(|l| l.starts_with(prefix))
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{prefix} not in {text}"))
    };
    let bearer = text
        .lines()
        .find(|l| l.starts_with("chango_auth_failures_total{") && l.contains("kind=\"bearer\""))
        .unwrap();
    let login_line = text
        .lines()
        .find(|l| l.starts_with("chango_auth_failures_total{") && l.contains("kind=\"login\""))
        .unwrap();
    assert!(bearer.ends_with(&format!(" {free}")), "{bearer}");
    assert!(login_line.ends_with(" 1"), "{login_line}");
    assert!(value("chango_auth_throttled_total{") >= 2);
    // After the block, the right token works again and clears the count.
    tokio::time::sleep(Duration::from_secs(retry)).await;
    let r = app
        .client
        .get(app.url("/v1/missions"))
        .bearer_auth(DESIGNER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
}

/// Issue 23 and 25: every error is JSON with a code (a form route's 413
/// too), JSON bodies end with a newline, `expected i64` is "must be an
/// integer", an unknown route suggests the nearest, and a browser gets an
/// HTML 404 with a link back.
#[tokio::test]
async fn errors_say_what_to_do() {
    let app = TestApp::spawn_with(Options {
        body_limit_bytes: 1024,
        ..Options::default()
    })
    .await;
    // 413 on a form route.
    let r = app
        .client
        .post(app.url("/launches/L1/selection"))
        .header("content-type", "application/x-www-form-urlencoded")
        .body("x".repeat(4096))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 413);
    let e: Value = r.json().await.expect("a JSON error");
    assert_eq!(e["error"]["code"], "payload_too_large");
    // Newline-terminated JSON: views, lists and errors.
    for path in ["/v1/missions", "/healthz", "/v1/jobs/nope", "/nope"] {
        let body = app.get(path).await.bytes().await.unwrap();
        assert!(body.ends_with(b"}\n"), "{path}: {body:?}");
    }
    // The rule, not serde's type name.
    let (s, e) = app
        .post_json("/v1/launches/L1/selection", &json!({ "version": "3" }))
        .await;
    assert_eq!(s, 422, "{e}");
    assert_eq!(e["error"]["field"], "version");
    let m = e["error"]["message"].as_str().unwrap();
    assert!(
        m.contains("must be an integer") && !m.contains("i64"),
        "{m}"
    );
    // The nearest route.
    let (s, e) = app
        .post_json("/v1/launches/L1/design", &design_body("B1"))
        .await;
    assert_eq!(s, 404);
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("did you mean /v1/launches/L1/designs?"),
        "{e}"
    );
    // A browser on a mistyped launch: HTML, escaped, with a link back.
    let r = app
        .client
        .get(app.url("/launches/Nosuch1"))
        .header("accept", "text/html,application/xhtml+xml,*/*;q=0.8")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    assert!(header(&r, "content-type").unwrap().starts_with("text/html"));
    let page = r.text().await.unwrap();
    assert!(page.contains("href=\"/\""), "{page}");
    assert!(page.contains("Nosuch1"), "{page}");
    // A program still gets JSON.
    let (s, e) = app.get_json("/launches/nosuch").await;
    assert_eq!((s, e["error"]["code"].as_str()), (404, Some("not_found")));
}

/// Issue 25: HTML and SVG carry anti-framing, nosniff and a policy that
/// allows the page's own inline script and style (by hash) and nothing
/// from elsewhere.
#[tokio::test]
async fn pages_and_plots_carry_the_security_headers() {
    let app = designed_app("S1", &["B1"]).await;
    for path in ["/", "/launches/S1", "/v1/launches/S1/chi-tables/1/plot.svg"] {
        let r = app.get(path).await;
        assert_eq!(r.status(), 200, "{path}");
        assert_eq!(
            header(&r, "x-frame-options").as_deref(),
            Some("DENY"),
            "{path}"
        );
        assert_eq!(
            header(&r, "x-content-type-options").as_deref(),
            Some("nosniff"),
            "{path}"
        );
        let csp = header(&r, "content-security-policy").unwrap_or_default();
        assert!(csp.starts_with("default-src 'none'"), "{path}: {csp}");
        assert!(csp.contains("frame-ancestors 'none'"), "{path}: {csp}");
        assert!(!csp.contains("http"), "{path}: {csp}");
        let body = r.text().await.unwrap();
        if path == "/launches/S1" {
            // The board's scripts are this origin's files (`/static/board.js`)
            // and its inline style is allowed by its hash; nothing inline
            // runs and nothing is allowed wholesale.
            assert!(body.contains("<script src=\"/static/"), "{body}");
            assert!(!body.contains("<script>"), "no inline script: {body}");
            let want = chango::service::http::api::edge::page_policy(&body);
            assert_eq!(csp, want);
            assert!(
                csp.contains("script-src 'self';") && !csp.contains("unsafe-inline"),
                "{csp}"
            );
        }
    }
}

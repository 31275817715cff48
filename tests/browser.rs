//! The operations page and the launch-day board in a real headless
//! browser (chromium). The board's test drives the browser over the
//! DevTools protocol (a small WebSocket client below, loopback only): it
//! logs in through the form as a reader and as a designer, selects a
//! table from the page and logs out; another runs a real `chango serve`
//! child, stops it with SIGTERM and starts it again on the same port and
//! SQLite file, and watches the board go STALE and come back without a new
//! login. The screenshots are left in `target/browser-screenshots/`.
//!
//! Its own harness (libtest-mimic), so that a machine without chromium
//! reports the test as *not run* — `ignored (chromium is not installed …)`
//! in `cargo test`'s summary — instead of counting it as passed. Under
//! `CI=true` a missing browser is a failure: `.ci/run` installs it.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use libtest_mimic::{Arguments, Completion, Failed, Trial};
use roxmltree::Document;
use serde_json::{json, Value};

const LAUNCH: &str = "artemis-2";
const BROWSER_TEST: &str = "ops_page_in_a_headless_browser";
const BOARD_TEST: &str = "board_login_select_logout_in_a_headless_browser";
const RESTART_TEST: &str = "board_of_a_stopped_and_restarted_service_in_a_headless_browser";

/// Where the screenshots are kept: `target/browser-screenshots/` (kept
/// after the run, to be looked at; not committed).
fn screenshots() -> PathBuf {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let dir = tmp
        .parent()
        .map(|t| t.join("browser-screenshots"))
        .unwrap_or_else(|| tmp.join("browser-screenshots"));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn main() {
    let args = Arguments::from_args();
    let trials = vec![
        Trial::ignorable_test(BROWSER_TEST, ops_page_in_a_headless_browser),
        Trial::ignorable_test(BOARD_TEST, board_in_a_headless_browser),
        Trial::ignorable_test(RESTART_TEST, || with_chromium(board_restart)),
        Trial::test(
            "a_missing_browser_is_reported_as_not_run",
            a_missing_browser_is_reported_as_not_run,
        ),
    ];
    libtest_mimic::run(&args, trials).exit();
}

fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

fn find_chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

/// Run chromium headless with a fresh profile; its stdout, or a panic with
/// its stderr. Killed (by its own pid) after `limit`.
fn chromium(bin: &Path, profile: &Path, extra: &[String], url: &str, limit: Duration) -> String {
    let mut child = Command::new(bin)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--virtual-time-budget=3000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start chromium");
    let start = Instant::now();
    loop {
        match child.try_wait().expect("wait for chromium") {
            Some(_) => break,
            None if start.elapsed() > limit => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("chromium output");
                panic!(
                    "chromium did not finish in {limit:?}: {}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(100)),
        }
    }
    let out = child.wait_with_output().expect("chromium output");
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run `test` with the chromium found, or say why not: ignored outside
/// CI, failed under CI=true.
fn with_chromium<F, Fut>(test: F) -> Result<Completion, Failed>
where
    F: FnOnce(PathBuf) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let Some(bin) = find_chromium() else {
        if ci() {
            return Err(
                "chromium is not installed and CI=true: .ci/run installs it (apt-get install chromium)"
                    .into(),
            );
        }
        return Ok(Completion::ignored_with(
            "NOT RUN: chromium is not installed; apt-get install -y chromium",
        ));
    };
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
        .block_on(test(bin));
    Ok(Completion::Completed)
}

fn ops_page_in_a_headless_browser() -> Result<Completion, Failed> {
    with_chromium(ops_page)
}

fn board_in_a_headless_browser() -> Result<Completion, Failed> {
    with_chromium(board)
}

async fn ops_page(bin: PathBuf) {
    let app = designed_app(LAUNCH, &["B-0412"]).await;
    let url = app.url("/");
    // The SVG the page embeds is also served on its own route.
    let svg = app
        .get_svg(&format!("/v1/launches/{LAUNCH}/chi-tables/1/plot.svg"))
        .await;
    let doc = Document::parse(&svg).unwrap();
    let w: f64 = doc
        .root_element()
        .attribute("width")
        .unwrap()
        .parse()
        .unwrap();
    assert!(w > 0.0);

    let artifacts = screenshots();
    let shot = artifacts.join("ops_page.png");
    let _ = std::fs::remove_file(&shot);
    let (bin2, shot2, url2) = (bin.clone(), shot.clone(), url.clone());
    let dom = tokio::task::spawn_blocking(move || {
        let profile = tempfile::tempdir().unwrap();
        let dom = chromium(
            &bin2,
            profile.path(),
            &["--dump-dom".to_string()],
            &url2,
            Duration::from_secs(90),
        );
        let profile = tempfile::tempdir().unwrap();
        chromium(
            &bin2,
            profile.path(),
            &[
                format!("--screenshot={}", shot2.display()),
                "--window-size=1280,1400".to_string(),
                "--hide-scrollbars".to_string(),
            ],
            &url2,
            Duration::from_secs(90),
        );
        dom
    })
    .await
    .unwrap();
    std::fs::write(artifacts.join("ops_page.dom.html"), &dom).unwrap();
    assert!(dom.contains("chango operations"), "{dom}");
    assert!(dom.contains("data-version=\"1\""), "the version is listed");
    assert!(dom.contains("B-0412"));
    // The load handler wrote the decoded size of the inline table plot.
    let img = dom
        .find("id=\"table-plot-artemis-2\"")
        .map(|i| {
            let start = dom[..i].rfind("<img").unwrap();
            let end = i + dom[i..].find('>').unwrap();
            dom[start..=end].to_string()
        })
        .expect("the table plot image is on the page");
    assert!(img.contains("data-complete=\"true\""), "{img}");
    let size = img
        .split("data-natural-size=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("natural size recorded");
    let (w, h) = size.split_once('x').unwrap();
    let (w, h): (u32, u32) = (w.parse().unwrap(), h.parse().unwrap());
    assert!(w > 0 && h > 0, "the image decoded to {w}x{h}");
    let png = std::fs::read(&shot).expect("the screenshot was written");
    assert!(png.len() > 10_000 && png.starts_with(b"\x89PNG"));
    eprintln!("screenshot: {}", shot.display());
    app.stop().await;
}

/// This binary run again on the browser test alone, with a PATH where no
/// chromium can be found: outside CI the summary must count it as ignored
/// (not passed) and say why; with CI=true the run must fail.
fn a_missing_browser_is_reported_as_not_run() -> Result<(), Failed> {
    let me = std::env::current_exe().map_err(|e| e.to_string())?;
    let empty = tempfile::tempdir().map_err(|e| e.to_string())?;
    let run = |ci: bool| {
        let mut c = Command::new(&me);
        c.args(["--exact", BROWSER_TEST, "--test-threads", "1"])
            .env("PATH", empty.path())
            .env_remove("CI");
        if ci {
            c.env("CI", "true");
        }
        c.output().expect("run the browser test binary")
    };
    let out = run(false);
    let stdout = String::from_utf8_lossy(&out.stdout);
    if stdout.contains(BOARD_TEST) {
        return Err(format!("only the one test was asked for: {stdout}").into());
    }
    if !out.status.success() {
        return Err(format!("without chromium outside CI the run must succeed: {stdout}").into());
    }
    for want in [
        "0 passed; 0 failed; 1 ignored",
        "ignored (NOT RUN: chromium is not installed",
    ] {
        if !stdout.contains(want) {
            return Err(format!("the summary must say `{want}`: {stdout}").into());
        }
    }
    let out = run(true);
    let stdout = String::from_utf8_lossy(&out.stdout);
    if out.status.success() || !stdout.contains("0 passed; 1 failed") {
        return Err(format!("without chromium under CI=true the run must fail: {stdout}").into());
    }
    Ok(())
}

// ---- The DevTools protocol over a WebSocket (RFC 6455), client side ----

/// A headless chromium with its DevTools endpoint on loopback; killed (by
/// its own pid) when dropped.
struct Browser {
    child: Child,
    port: u16,
    _profile: tempfile::TempDir,
}

impl Browser {
    fn start(bin: &Path, window: (u32, u32)) -> Browser {
        let profile = tempfile::tempdir().unwrap();
        let mut child = Command::new(bin)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--hide-scrollbars",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--window-size={},{}", window.0, window.1))
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start chromium");
        // "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/…"
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
                    let port: u16 = rest.split('/').next().unwrap().parse().unwrap();
                    let _ = tx.send(port);
                }
            }
        });
        let port = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(p) => p,
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("chromium did not open its DevTools port in 60 s");
            }
        };
        Browser {
            child,
            port,
            _profile: profile,
        }
    }

    /// The first page target's DevTools session.
    fn page(&self) -> Cdp {
        let start = Instant::now();
        loop {
            let list = http_get(self.port, "/json/list");
            let targets: Value = serde_json::from_str(&list).unwrap_or(Value::Null);
            if let Some(ws) = targets
                .as_array()
                .into_iter()
                .flatten()
                .find(|t| t["type"] == "page")
                .and_then(|t| t["webSocketDebuggerUrl"].as_str())
            {
                return Cdp::connect(self.port, ws);
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "no page target: {list}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn http_get(port: u16, path: &str) -> String {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out.split_once("\r\n\r\n")
        .map(|x| x.1.to_string())
        .unwrap_or_default()
}

/// One DevTools session: commands by id, events skipped.
struct Cdp {
    ws: TcpStream,
    next_id: u64,
}

impl Cdp {
    fn connect(port: u16, url: &str) -> Cdp {
        let path = url.splitn(4, '/').nth(3).map(|p| format!("/{p}")).unwrap();
        let mut ws = TcpStream::connect(("127.0.0.1", port)).unwrap();
        ws.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        write!(
            ws,
            "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: Y2hhbmdvLWJvYXJkLXRlc3Q=\r\n\
             Sec-WebSocket-Version: 13\r\n\r\n"
        )
        .unwrap();
        let mut head = Vec::new();
        let mut b = [0u8; 1];
        while !head.ends_with(b"\r\n\r\n") {
            ws.read_exact(&mut b).unwrap();
            head.push(b[0]);
        }
        let head = String::from_utf8_lossy(&head);
        assert!(head.starts_with("HTTP/1.1 101"), "{head}");
        Cdp { ws, next_id: 0 }
    }

    fn send_text(&mut self, text: &str) {
        // One masked text frame (a client must mask; the key need not be secret here).
        let key = [0x5a, 0x13, 0xc7, 0x2e];
        let p = text.as_bytes();
        let mut f = vec![0x81u8];
        match p.len() {
            n if n < 126 => f.push(0x80 | n as u8),
            n if n <= 0xffff => {
                f.push(0x80 | 126);
                f.extend_from_slice(&(n as u16).to_be_bytes());
            }
            n => {
                f.push(0x80 | 127);
                f.extend_from_slice(&(n as u64).to_be_bytes());
            }
        }
        f.extend_from_slice(&key);
        f.extend(p.iter().enumerate().map(|(i, b)| b ^ key[i % 4]));
        self.ws.write_all(&f).unwrap();
    }

    fn read_message(&mut self) -> String {
        let mut msg = Vec::new();
        loop {
            let mut h = [0u8; 2];
            self.ws.read_exact(&mut h).unwrap();
            let fin = h[0] & 0x80 != 0;
            let op = h[0] & 0x0f;
            let mut len = u64::from(h[1] & 0x7f);
            if len == 126 {
                let mut b = [0u8; 2];
                self.ws.read_exact(&mut b).unwrap();
                len = u64::from(u16::from_be_bytes(b));
            } else if len == 127 {
                let mut b = [0u8; 8];
                self.ws.read_exact(&mut b).unwrap();
                len = u64::from_be_bytes(b);
            }
            let mut payload = vec![0u8; len as usize];
            self.ws.read_exact(&mut payload).unwrap();
            match op {
                0x8 => panic!("the DevTools socket closed"),
                0x9 | 0xa => continue, // ping / pong
                _ => msg.extend_from_slice(&payload),
            }
            if fin {
                return String::from_utf8(msg).unwrap();
            }
        }
    }

    /// Run a command; its answer (`result` or `error`).
    fn call_raw(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        self.send_text(&json!({"id": id, "method": method, "params": params}).to_string());
        loop {
            let m: Value = serde_json::from_str(&self.read_message()).unwrap();
            if m["id"] == id {
                return m;
            }
        }
    }

    /// Run a command; its result.
    fn call(&mut self, method: &str, params: Value) -> Value {
        let m = self.call_raw(method, params);
        assert!(m["error"].is_null(), "{method}: {m}");
        m["result"].clone()
    }

    /// Evaluate JavaScript in the page (promises awaited); its value.
    fn eval(&mut self, expr: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
        );
        assert!(r["exceptionDetails"].is_null(), "{expr}: {r}");
        r["result"]["value"].clone()
    }

    /// Wait until `expr` is true in the page.
    fn wait_for(&mut self, expr: &str, limit: Duration) {
        let start = Instant::now();
        loop {
            // The page may be between two documents: an exception is "not yet".
            let r = self.call_raw(
                "Runtime.evaluate",
                json!({"expression": format!("!!({expr})"), "returnByValue": true}),
            );
            if r["result"]["result"]["value"] == true {
                return;
            }
            if start.elapsed() > limit {
                let body = self.eval("document.location.href + ' ' + document.body.innerText");
                panic!("not true after {limit:?}: {expr}; page: {body}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn navigate(&mut self, url: &str) {
        self.call("Page.navigate", json!({"url": url}));
        self.wait_for(
            "document.readyState === 'complete'",
            Duration::from_secs(30),
        );
    }

    /// A PNG of the whole page.
    fn screenshot(&mut self, path: &Path) {
        let r = self.call(
            "Page.captureScreenshot",
            json!({"format": "png", "captureBeyondViewport": true}),
        );
        let png = base64_decode(r["data"].as_str().unwrap());
        assert!(png.starts_with(b"\x89PNG"), "a PNG");
        std::fs::write(path, &png).unwrap();
        eprintln!("screenshot: {}", path.display());
    }
}

fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => u32::from(c - b'A'),
            b'a'..=b'z' => u32::from(c - b'a') + 26,
            b'0'..=b'9' => u32::from(c - b'0') + 52,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c}"),
        }
    };
    let bytes: Vec<u8> = s
        .bytes()
        .filter(|c| *c != b'=' && !c.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, c) in chunk.iter().enumerate() {
            n |= val(*c) << (18 - 6 * i);
        }
        let k = chunk.len() - 1;
        for i in 0..k {
            out.push((n >> (16 - 8 * i)) as u8);
        }
    }
    out
}

const BOARD_LAUNCH: &str = "artemis-3";

/// Log in through the form with `token`; lands on `next`.
fn log_in(page: &mut Cdp, base: &str, path: &str, token: &str) {
    page.navigate(&format!("{base}{path}"));
    // Sent to the login form, with the board as where to go next.
    page.wait_for(
        "document.getElementById('login-form')",
        Duration::from_secs(10),
    );
    assert_eq!(
        page.eval("location.pathname"),
        json!("/login"),
        "a browser without a session is sent to the login form"
    );
    page.eval(&format!(
        "document.getElementById('token').value = {}; document.getElementById('login-button').click(); true",
        json!(token)
    ));
    page.wait_for(
        &format!(
            "location.pathname === {} && document.readyState === 'complete'",
            json!(path)
        ),
        Duration::from_secs(20),
    );
}

async fn board(bin: PathBuf) {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        // No time to the launch: every statistical draw is the balloon as
        // measured, so a table GO as measured is GO (not NO-GO by chance).
        tweak: Some(|s| s.protection_default_hours = 0.0),
        ..Options::default()
    })
    .await;
    // Two balloons; v1 selected before the second, so that the second has
    // both verdicts: v1's automatic check on it, and its own v2.
    // The second has a strong wind change (3 RRA sigma over 6-18 km).
    for (i, body) in [design_body("B-0900"), changed_body("B-1130", 3.0)]
        .iter()
        .enumerate()
    {
        let (s, job) = app
            .post_json(&format!("/v1/launches/{BOARD_LAUNCH}/designs"), body)
            .await;
        assert_eq!(s, 202, "{job}");
        let done = app
            .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(240))
            .await;
        assert_eq!(done["state"], "succeeded", "{done}");
        if i == 0 {
            // Nothing selected: the board never says GO; it says so, and
            // shows what the latest version would give, labelled.
            let html = app
                .get(&format!("/launches/{BOARD_LAUNCH}/live"))
                .await
                .text()
                .await
                .unwrap();
            let v = &html[html.find("id=\"verdict\"").unwrap()..];
            let v = &v[..v.find("</section>").unwrap()];
            assert!(v.contains("data-kind=\"no-selection\""), "{v}");
            assert!(v.contains("NO TABLE SELECTED"), "{v}");
            assert!(v.contains("the latest version v1 would give"), "{v}");
            assert!(!v.contains("class=\"GO\""), "{v}");
            let (s, e) = app
                .post_json(
                    &format!("/v1/launches/{BOARD_LAUNCH}/selection"),
                    &json!({"version": 1, "note": "first balloon"}),
                )
                .await;
            assert_eq!(s, 201, "{e}");
        }
    }
    let artifacts = screenshots();
    let base = app.base.clone();
    let shots = artifacts.clone();
    tokio::task::spawn_blocking(move || {
        let browser = Browser::start(&bin, (1600, 1200));
        let mut page = browser.page();
        page.call("Page.enable", json!({}));
        let path = format!("/launches/{BOARD_LAUNCH}");

        // A reader: the board with both verdicts of the second balloon, no
        // selection form, and a selection posted from the page refused.
        log_in(&mut page, &base, &path, READER);
        page.wait_for("document.getElementById('verdict')", Duration::from_secs(10));
        assert_eq!(page.eval("document.getElementById('who').dataset.role"), json!("reader"));
        let row = "document.querySelector('tr.balloon[data-balloon=\"B-1130\"]')";
        assert_eq!(
            page.eval(&format!("{row}.querySelector('[data-cell=selected]').dataset.version")),
            json!("1")
        );
        // v1 on the changed winds: NO-GO; B-1130's own design: GO.
        for (cell, want) in [("selected", "NO-GO"), ("own", "GO")] {
            let v = page.eval(&format!("{row}.querySelector('[data-cell={cell}]').dataset.verdict"));
            assert_eq!(v, json!(want), "{cell}");
        }
        assert_eq!(
            page.eval(&format!("{row}.querySelector('[data-cell=own]').dataset.version")),
            json!("2")
        );
        let big = page.eval("document.querySelector('#verdict .word').textContent");
        assert_eq!(big, json!("NO-GO"), "v1 on the newest balloon");
        // Readable across a room: the verdict's type is at least 80 px.
        let px = page.eval("parseFloat(getComputedStyle(document.querySelector('#verdict .word')).fontSize)");
        assert!(px.as_f64().unwrap() >= 80.0, "{px}");
        assert_eq!(page.eval("!!document.getElementById('select-form')"), json!(false));
        assert_eq!(page.eval("!!document.getElementById('reader-note')"), json!(true));
        let status = page.eval(&format!(
            "fetch('{path}/selection', {{method: 'POST', headers: {{'Content-Type': 'application/x-www-form-urlencoded'}}, body: 'version=2&note=x'}}).then(r => r.status)"
        ));
        assert_eq!(status, json!(403), "a reader cannot select");
        // A session may read /v1 (the board's CSV link), never write there.
        let csv = page.eval(&format!(
            "fetch('/v1/launches/{BOARD_LAUNCH}/chi-tables/selected?format=csv').then(r => r.status + ' ' + r.headers.get('x-chi-table-version'))"
        ));
        assert_eq!(csv, json!("200 1"));
        let status = page.eval(&format!(
            "fetch('/v1/launches/{BOARD_LAUNCH}/selection', {{method: 'POST', headers: {{'Content-Type': 'application/json'}}, body: '{{\"version\": 2}}'}}).then(r => r.status)"
        ));
        assert_eq!(status, json!(401), "a session never writes /v1");
        // The live part is polled and swapped in.
        page.wait_for(
            "Number(document.getElementById('live').dataset.polls || 0) >= 1",
            Duration::from_secs(20),
        );
        page.screenshot(&shots.join("board_reader.png"));

        // The verdict carries its age at the top.
        let age = page.eval("document.querySelector('#verdict .age').textContent");
        let age = age.as_str().unwrap().to_string();
        assert!(age.starts_with("checked on B-1130 at "), "{age}");
        assert!(age.contains(" s ago") || age.contains(" min ago"), "{age}");
        // The service out of reach (the browser offline): within 2 poll
        // periods (+1 s of the page's clock) the verdict says STALE, grey,
        // with why; and it comes back by itself.
        page.call("Network.enable", json!({}));
        page.call(
            "Network.emulateNetworkConditions",
            json!({"offline": true, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1}),
        );
        let cut = std::time::Instant::now();
        page.wait_for(
            "document.querySelector('#verdict .word').textContent === 'STALE'",
            Duration::from_secs(25),
        );
        let took = cut.elapsed();
        eprintln!("STALE {took:?} after the cut");
        // 2 poll periods (10 s) after the last answer, which came at most
        // one period before the cut, plus the page's 1 s tick and the
        // test's own polling: at most 2 periods + 3 s after the cut.
        assert!(took <= Duration::from_secs(13), "STALE after {took:?}");
        let why = page.eval("document.querySelector('#verdict .why').textContent");
        assert!(why.as_str().unwrap().contains("no answer from the service"), "{why}");
        let bg = page.eval("getComputedStyle(document.getElementById('verdict')).backgroundColor");
        assert_eq!(bg, json!("rgb(119, 119, 119)"), "grey when stale");
        page.screenshot(&shots.join("board_stale.png"));
        page.call(
            "Network.emulateNetworkConditions",
            json!({"offline": false, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1}),
        );
        page.wait_for(
            "document.querySelector('#verdict .word').textContent === 'NO-GO' && !document.getElementById('verdict').classList.contains('STALE')",
            Duration::from_secs(20),
        );

        // Log out: the session ends, the board asks for a login again.
        page.eval("document.getElementById('logout').click(); true");
        page.wait_for("location.pathname === '/login'", Duration::from_secs(10));
        page.navigate(&format!("{base}{path}"));
        assert_eq!(page.eval("location.pathname"), json!("/login"));

        // A designer: select v2 from the page and see it on the board.
        log_in(&mut page, &base, &path, DESIGNER);
        assert_eq!(page.eval("document.getElementById('who').dataset.role"), json!("designer"));
        assert_eq!(
            page.eval("document.getElementById('selected-version').dataset.version"),
            json!("1")
        );
        // A post without the page's CSRF token is refused.
        let status = page.eval(&format!(
            "fetch('{path}/selection', {{method: 'POST', headers: {{'Content-Type': 'application/x-www-form-urlencoded'}}, body: 'version=2&csrf=forged'}}).then(r => r.status)"
        ));
        assert_eq!(status, json!(403), "CSRF token checked");
        page.eval(
            "document.getElementById('select-version').value = '2'; \
             document.getElementById('select-note').value = 'B-1130 design flies'; \
             document.getElementById('select-button').click(); true",
        );
        page.wait_for(
            "document.readyState === 'complete' && document.getElementById('selected-version') && \
             document.getElementById('selected-version').dataset.version === '2' && \
             document.getElementById('selected-version').dataset.source === 'selection'",
            Duration::from_secs(20),
        );
        let text = page.eval("document.getElementById('selected').innerText");
        assert!(text.as_str().unwrap().contains("B-1130 design flies"), "{text}");
        // v2 on the newest balloon is its own design: GO. The earlier
        // balloon is flown with v2 in the background; wait for its cell
        // (the board's polling brings it).
        // GO once the statistical check of v2 on B-1130 is stored (PENDING,
        // in blue, until then).
        page.wait_for(
            "document.querySelector('#verdict .word').textContent === 'GO'",
            Duration::from_secs(60),
        );
        page.wait_for(
            "document.querySelector('tr.balloon[data-balloon=\"B-0900\"] [data-cell=selected]').dataset.version === '2'",
            Duration::from_secs(30),
        );
        page.screenshot(&shots.join("board_designer.png"));
        page.eval("document.getElementById('logout').click(); true");
        page.wait_for("location.pathname === '/login'", Duration::from_secs(10));
        page.screenshot(&shots.join("board_logged_out.png"));
    })
    .await
    .unwrap();
    // The selection made from the page is in the log, by the designer's token.
    let (s, sel) = app
        .get_json(&format!("/v1/launches/{BOARD_LAUNCH}/selection"))
        .await;
    assert_eq!(s, 200);
    assert_eq!(sel["current"]["version"], 2, "{sel}");
    assert_eq!(sel["current"]["selected_by"]["label"], "console");
    assert_eq!(sel["history"].as_array().unwrap().len(), 2);
    for f in [
        "board_reader.png",
        "board_stale.png",
        "board_designer.png",
        "board_logged_out.png",
    ] {
        let png = std::fs::read(artifacts.join(f)).unwrap();
        assert!(png.len() > 10_000, "{f}");
    }
    app.stop().await;
}

const RESTART_LAUNCH: &str = "artemis-4";

/// A designer's JSON call on a child server: status and body.
async fn child_json(base: &str, method: &str, path: &str, body: Option<&Value>) -> (u16, Value) {
    let c = reqwest::Client::new();
    let mut rb = match method {
        "POST" => c.post(format!("{base}{path}")),
        _ => c.get(format!("{base}{path}")),
    }
    .header("authorization", format!("Bearer {DESIGNER}"));
    if let Some(b) = body {
        rb = rb.json(b);
    }
    let r = rb.send().await.expect("the child answers");
    let s = r.status().as_u16();
    (s, r.json().await.unwrap_or(Value::Null))
}

/// Post a design to the child and wait (bounded) for it to succeed.
async fn child_design(base: &str, body: &Value) {
    let (s, job) = child_json(
        base,
        "POST",
        &format!("/v1/launches/{RESTART_LAUNCH}/designs"),
        Some(body),
    )
    .await;
    assert_eq!(s, 202, "{job}");
    let id = job["id"].as_str().unwrap().to_string();
    let start = Instant::now();
    loop {
        let (_, j) = child_json(base, "GET", &format!("/v1/jobs/{id}"), None).await;
        match j["state"].as_str() {
            Some("succeeded") => return,
            Some("failed") | Some("cancelled") => panic!("{j}"),
            _ => {}
        }
        assert!(start.elapsed() < Duration::from_secs(300), "{j}");
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

/// `chango serve` as a child on `listen`, with the tokens and SQLite file
/// of `dir`, small statistical checks and no balloon-age rule (the test's
/// balloons were released in 1999).
fn child_server(dir: &Path, listen: &str) -> common::child::Server {
    let tokens = dir.join("tokens");
    if !tokens.exists() {
        std::fs::write(
            &tokens,
            format!("designer {DESIGNER} console\nreader {READER} display\n"),
        )
        .unwrap();
    }
    common::child::Server::spawn(&[
        ("CHANGO_LISTEN", listen.to_string()),
        (
            "CHANGO_DATABASE_URL",
            format!("sqlite://{}", dir.join("chango.db").display()),
        ),
        ("CHANGO_TOKENS_FILE", tokens.display().to_string()),
        ("CHANGO_WORKERS", "2".to_string()),
        ("CHANGO_PROTECTION_DRAWS", "16".to_string()),
        ("CHANGO_BOARD_MAX_BALLOON_AGE_MIN", "0".to_string()),
        ("CHANGO_SHUTDOWN_GRACE_S", "5".to_string()),
    ])
}

/// Issue 24, "what it must show": a real service process, SIGTERMed and
/// started again on the same port and SQLite file. With nothing selected
/// the board never shows GO; a balloon's warning is on its row; selecting
/// a NO-GO table from the form needs the confirmation step and the log
/// says so; after the SIGTERM the verdict is STALE within 2 poll periods;
/// after the restart it comes back by itself, without a new login.
async fn board_restart(bin: PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let server = child_server(dir.path(), "127.0.0.1:0");
    let base = server.base.clone();
    let listen = base.trim_start_matches("http://").to_string();
    child_design(&base, &design_body("B-0900")).await;
    let shots = screenshots();
    let path = format!("/launches/{RESTART_LAUNCH}");
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<&'static str>();
    let (back_tx, back_rx) = std::sync::mpsc::channel::<()>();
    let (b2, base2, path2, shots2) = (bin.clone(), base.clone(), path.clone(), shots.clone());
    // The browser on its own thread; this task drives the service by
    // messages: "second balloon", "stop", "restart".
    let browser = tokio::task::spawn_blocking(move || {
        let browser = Browser::start(&b2, (1600, 1400));
        let mut page = browser.page();
        page.call("Page.enable", json!({}));
        log_in(&mut page, &base2, &path2, DESIGNER);
        let word = "document.querySelector('#verdict .word').textContent";
        // Nothing selected: never GO, and it says so.
        assert_eq!(page.eval(word), json!("NO TABLE SELECTED"));
        page.screenshot(&shots2.join("restart_1_nothing_selected.png"));
        // The second balloon: a strong wind change, released 30 h before the
        // planned launch (two warnings).
        tx.send("second balloon").unwrap();
        back_rx.recv().unwrap();
        page.wait_for(
            "document.querySelector('tr.version[data-version=\"1\"][data-verdict=\"NO-GO\"]')",
            Duration::from_secs(120),
        );
        // Still nothing selected: NO TABLE SELECTED, whatever v2 would give.
        assert_eq!(page.eval(word), json!("NO TABLE SELECTED"));
        assert_eq!(
            page.eval("document.getElementById('verdict').classList.contains('GO')"),
            json!(false)
        );
        let row =
            "document.querySelector('tr.balloon[data-balloon=\"B-1130\"] [data-cell=warnings]')";
        page.wait_for(
            &format!("{row} && Number({row}.dataset.count) >= 1"),
            Duration::from_secs(20),
        );
        let warned = page.eval(&format!("{row}.innerText"));
        assert!(
            warned
                .as_str()
                .unwrap()
                .contains("release_time_far_from_planned"),
            "{warned}"
        );
        let in_verdict = page.eval("document.getElementById('verdict-warnings').innerText");
        assert!(
            in_verdict
                .as_str()
                .unwrap()
                .contains("release_time_far_from_planned"),
            "{in_verdict}"
        );
        page.screenshot(&shots2.join("restart_2_warnings_no_selection.png"));
        // Select v1, NO-GO on the newest balloon: the confirmation step.
        page.eval(
            "document.getElementById('select-version').value = '1'; \
             document.getElementById('select-button').click(); true",
        );
        page.wait_for(
            "document.getElementById('confirm-form')",
            Duration::from_secs(20),
        );
        let reason = page.eval("document.getElementById('confirm-reason').textContent");
        assert!(
            reason
                .as_str()
                .unwrap()
                .contains("NO-GO on the newest balloon B-1130"),
            "{reason}"
        );
        let failed = page.eval("document.getElementById('confirm-failed').innerText");
        assert!(
            !failed.as_str().unwrap().trim().is_empty(),
            "the failed indicators are named"
        );
        page.screenshot(&shots2.join("restart_3_confirmation_step.png"));
        page.eval(
            "document.getElementById('confirm-note').value = 'range safety accepts the risk'; \
             document.getElementById('confirm-button').click(); true",
        );
        page.wait_for(
            &format!(
                "location.pathname === {} && document.getElementById('selected-version') && \
                 document.getElementById('selected-version').dataset.version === '1' && \
                 document.getElementById('selected-version').dataset.source === 'selection'",
                json!(path2)
            ),
            Duration::from_secs(20),
        );
        let log = page.eval("document.getElementById('selected-over-no-go').innerText");
        assert!(
            log.as_str().unwrap().contains("selected over a NO-GO"),
            "{log}"
        );
        assert_eq!(
            page.eval("document.querySelector('tr.log-entry[data-seq=\"1\"]').dataset.overNoGo"),
            json!("true")
        );
        assert_eq!(page.eval(word), json!("NO-GO"), "v1 on B-1130");
        page.screenshot(&shots2.join("restart_4_selected_over_no_go.png"));
        // Stop the service: STALE within 2 poll periods of the last answer.
        page.wait_for(
            "Number(document.getElementById('live').dataset.polls || 0) >= 1",
            Duration::from_secs(20),
        );
        let polls = page.eval("Number(document.getElementById('live').dataset.polls)");
        page.wait_for(
            &format!("Number(document.getElementById('live').dataset.polls) > {polls}"),
            Duration::from_secs(20),
        );
        tx.send("stop").unwrap();
        back_rx.recv().unwrap();
        let stopped = Instant::now();
        page.wait_for(&format!("{word} === 'STALE'"), Duration::from_secs(30));
        let took = stopped.elapsed();
        eprintln!("STALE {took:?} after the SIGTERMed service exited");
        assert!(took <= Duration::from_secs(13), "STALE after {took:?}");
        let why = page.eval("document.querySelector('#verdict .why').textContent");
        assert!(
            why.as_str().unwrap().contains("no answer from the service"),
            "{why}"
        );
        let bg = page.eval("getComputedStyle(document.getElementById('verdict')).backgroundColor");
        assert_eq!(bg, json!("rgb(119, 119, 119)"), "grey when stale");
        page.screenshot(&shots2.join("restart_5_service_stopped_stale.png"));
        // Started again on the same port and file: back by itself, same session.
        tx.send("restart").unwrap();
        back_rx.recv().unwrap();
        let restarted = Instant::now();
        page.wait_for(
            &format!(
                "{word} === 'NO-GO' && !document.getElementById('verdict').classList.contains('STALE')"
            ),
            Duration::from_secs(30),
        );
        eprintln!("verdict back {:?} after the restart", restarted.elapsed());
        assert_eq!(page.eval("location.pathname"), json!(path2), "no new login");
        assert_eq!(
            page.eval("document.getElementById('who').dataset.role"),
            json!("designer")
        );
        page.screenshot(&shots2.join("restart_6_back_after_restart.png"));
    });
    let mut server = Some(server);
    let drive = async {
        while let Some(what) = rx.recv().await {
            match what {
                "second balloon" => {
                    let mut second = changed_body("B-1130", 3.0);
                    second["planned_launch_time"] = json!("1999-05-05T06:00:00Z");
                    child_design(&base, &second).await;
                }
                "stop" => {
                    let status = server.take().unwrap().terminate();
                    eprintln!("the service exited after SIGTERM: {status}");
                }
                "restart" => server = Some(child_server(dir.path(), &listen)),
                _ => unreachable!(),
            }
            back_tx.send(()).unwrap();
        }
    };
    drive.await;
    browser.await.unwrap();
    for f in [
        "restart_1_nothing_selected.png",
        "restart_2_warnings_no_selection.png",
        "restart_3_confirmation_step.png",
        "restart_4_selected_over_no_go.png",
        "restart_5_service_stopped_stale.png",
        "restart_6_back_after_restart.png",
    ] {
        let png = std::fs::read(shots.join(f)).unwrap();
        assert!(png.len() > 10_000, "{f}");
    }
    // The selection log: confirmed over NO-GO, by the designer's token.
    let base = server.as_ref().unwrap().base.clone();
    let (s, sel) = child_json(
        &base,
        "GET",
        &format!("/v1/launches/{RESTART_LAUNCH}/selection"),
        None,
    )
    .await;
    assert_eq!(s, 200);
    assert_eq!(sel["current"]["version"], 1, "{sel}");
    assert_eq!(
        sel["current"]["confirmed_over_no_go"]["balloon_id"], "B-1130",
        "{sel}"
    );
    if let Some(s) = server.take() {
        let _ = s.terminate();
    }
}

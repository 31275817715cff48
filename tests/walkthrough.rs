//! The README's service walk-through, `deploy/walkthrough.sh`, run as
//! written against a real `chango serve` (a child process on a free
//! loopback port, a fresh SQLite file in a temporary folder, killed by its
//! pid when the test ends): once without tokens, once with a tokens file and
//! a designer token; and the ways it must stop (no token, a reader's
//! token). The README shows the script verbatim.

mod common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::child::Server;
use common::{sha256_hex, DESIGNER, READER};
use roxmltree::Document;
use serde_json::Value;

/// Longest a whole walk-through may take (debug build: two designs, an
/// assessment, a Newton set of two cases, a fit at two engine-out times,
/// on a shared 2-core machine).
const LIMIT: Duration = Duration::from_secs(600);

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/walkthrough.sh")
}

/// A server on its own fresh SQLite file, with `tokens` as its tokens file
/// when given.
fn server(dir: &Path, tokens: Option<&str>) -> Server {
    let mut env = vec![
        (
            "CHANGO_DATABASE_URL",
            dir.join("chango.db").display().to_string(),
        ),
        // The Monte Carlo post runs the set's nominal design before it
        // answers: seconds in a release build, longer in this debug one.
        ("CHANGO_REQUEST_TIMEOUT_S", "600".to_string()),
    ];
    if let Some(t) = tokens {
        let file = dir.join("tokens");
        std::fs::write(&file, t).expect("write the tokens file");
        env.push(("CHANGO_TOKENS_FILE", file.display().to_string()));
    }
    Server::spawn(&env)
}

/// What a run of the script did.
struct Run {
    ok: bool,
    stdout: String,
    stderr: String,
    took: Duration,
}

/// Run the script against `base` with `token` (TMPDIR in `tmp`, so its
/// folder is made there); killed by its pid after [`LIMIT`].
fn walk(base: &str, token: Option<&str>, tmp: &Path) -> Run {
    let out = tmp.join("walk.out");
    let err = tmp.join("walk.err");
    let mut cmd = Command::new("bash");
    cmd.arg(script())
        .arg(base)
        .env_clear()
        .env("PATH", std::env::var("PATH").unwrap_or_default())
        .env("TMPDIR", tmp)
        .env("MC_CASES", "2")
        .env("WAIT_S", "300")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(&err).unwrap());
    if let Some(t) = token {
        cmd.env("TOKEN", t);
    }
    let t0 = Instant::now();
    let mut child = cmd.spawn().expect("bash runs the script");
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "the walk-through took over {LIMIT:?}; its output:\n{}",
                std::fs::read_to_string(&out).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let read = |p: &Path| {
        let mut s = String::new();
        std::fs::File::open(p)
            .unwrap()
            .read_to_string(&mut s)
            .unwrap();
        s
    };
    Run {
        ok: status.success(),
        stdout: read(&out),
        stderr: read(&err),
        took: t0.elapsed(),
    }
}

/// The folder the script printed on its first line.
fn folder(run: &Run) -> PathBuf {
    let first = run.stdout.lines().next().unwrap_or("");
    let dir = first
        .strip_prefix("walkthrough: files in ")
        .unwrap_or_else(|| panic!("first line {first:?}"));
    PathBuf::from(dir)
}

fn json(dir: &Path, name: &str) -> Value {
    let text = std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// An SVG document with its namespace and at least one drawn series.
fn assert_svg(dir: &Path, name: &str) {
    let text = std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    let doc = Document::parse(&text).unwrap_or_else(|e| panic!("{name} is not XML: {e}"));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg", "{name}");
    assert_eq!(
        root.tag_name().namespace(),
        Some("http://www.w3.org/2000/svg"),
        "{name}"
    );
    assert!(
        doc.descendants()
            .any(|n| n.attribute("class") == Some("series")),
        "{name} draws no series"
    );
}

/// The files the script promises, checked independently of its own checks.
fn assert_files(run: &Run, tmp: &Path) {
    assert!(
        run.ok,
        "the walk-through failed after {:?}:\n{}\n{}",
        run.took, run.stdout, run.stderr
    );
    let dir = folder(run);
    assert!(
        dir.starts_with(tmp),
        "{} is not under TMPDIR",
        dir.display()
    );
    let job = json(&dir, "job.json");
    assert_eq!(job["state"], "succeeded", "{job}");
    let version = job["version"].as_i64().expect("the job's version");
    let versions = json(&dir, "versions.json");
    let listed = versions["versions"]
        .as_array()
        .expect("versions")
        .iter()
        .find(|v| v["version"] == version)
        .and_then(|v| v["chi_table_sha256"].as_str())
        .expect("the version in the listing")
        .to_string();
    let csv = std::fs::read(dir.join("chi_table.csv")).expect("chi_table.csv");
    assert!(csv.starts_with(b"delta_altitude_ft"), "a CSV table");
    assert_eq!(sha256_hex(&csv), listed, "the CSV is the listed table");
    let selected = std::fs::read(dir.join("selected.csv")).expect("selected.csv");
    assert_eq!(sha256_hex(&selected), listed);
    for svg in ["chi_table.svg", "assessment.svg", "iterations.svg"] {
        assert_svg(&dir, svg);
    }
    let assessment = json(&dir, "assessment.json");
    assert!(
        assessment["load_verdict"]["verdict"].is_string(),
        "{assessment}"
    );
    assert_eq!(json(&dir, "scan-job.json")["state"], "succeeded");
    assert_eq!(json(&dir, "mc-set.json")["state"], "succeeded");
    let cases = std::fs::read_to_string(dir.join("mc-cases.jsonl")).unwrap();
    assert_eq!(cases.lines().count(), 2);
    for l in cases.lines() {
        serde_json::from_str::<Value>(l).expect("one JSON outcome a line");
    }
}

#[test]
fn the_walkthrough_runs_without_tokens() {
    let tmp = tempfile::tempdir().unwrap();
    let srv = server(tmp.path(), None);
    let run = walk(&srv.base, None, tmp.path());
    assert_files(&run, tmp.path());
    eprintln!("WALKTHROUGH without tokens: {:?}", run.took);
    let status = srv.terminate();
    assert!(status.success(), "{status}");
}

#[test]
fn the_walkthrough_runs_with_a_designer_token_and_stops_without_one() {
    let tmp = tempfile::tempdir().unwrap();
    let srv = server(
        tmp.path(),
        Some(&format!(
            "designer {DESIGNER} walk-designer\nreader {READER} walk-reader\n"
        )),
    );
    // No token: the first post is refused; the script stops there and
    // says what to do, having written no plot.
    let none = walk(&srv.base, None, tmp.path());
    assert!(!none.ok, "{}", none.stdout);
    assert!(
        none.stderr.contains("answered 401") && none.stderr.contains("set TOKEN"),
        "{}",
        none.stderr
    );
    assert!(!folder(&none).join("chi_table.svg").exists());
    assert!(!folder(&none).join("job.json").exists());
    // A reader's token may read but not post.
    let reader = walk(&srv.base, Some(READER), tmp.path());
    assert!(!reader.ok, "{}", reader.stdout);
    assert!(
        reader.stderr.contains("answered 403") && reader.stderr.contains("designer token"),
        "{}",
        reader.stderr
    );
    let run = walk(&srv.base, Some(DESIGNER), tmp.path());
    assert_files(&run, tmp.path());
    eprintln!("WALKTHROUGH with a designer token: {:?}", run.took);
    let status = srv.terminate();
    assert!(status.success(), "{status}");
}

#[test]
fn the_walkthrough_stops_when_no_service_answers() {
    let tmp = tempfile::tempdir().unwrap();
    // A port nothing listens on: bound, then closed.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let run = walk(&format!("http://127.0.0.1:{port}"), None, tmp.path());
    assert!(!run.ok);
    assert!(
        run.stderr.contains("no answer from") && run.stderr.contains("/readyz"),
        "{}",
        run.stderr
    );
}

#[test]
fn the_readme_shows_the_script_verbatim() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
        .expect("README.md");
    let script = std::fs::read_to_string(script()).expect("the script");
    let block = format!("```sh\n{script}```\n");
    assert!(
        readme.contains(&block),
        "README.md does not show deploy/walkthrough.sh verbatim in a ```sh block"
    );
}

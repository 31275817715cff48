//! The operations page in a real headless browser (chromium).
//!
//! Its own harness (libtest-mimic), so that a machine without chromium
//! reports the test as *not run* — `ignored (chromium is not installed …)`
//! in `cargo test`'s summary — instead of counting it as passed. Under
//! `CI=true` a missing browser is a failure: `.ci/run` installs it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use libtest_mimic::{Arguments, Completion, Failed, Trial};
use roxmltree::Document;

const LAUNCH: &str = "artemis-2";
const BROWSER_TEST: &str = "ops_page_in_a_headless_browser";

fn main() {
    let args = Arguments::from_args();
    let trials = vec![
        Trial::ignorable_test(BROWSER_TEST, ops_page_in_a_headless_browser),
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

fn ops_page_in_a_headless_browser() -> Result<Completion, Failed> {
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
        .block_on(ops_page(bin));
    Ok(Completion::Completed)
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

    let artifacts = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("browser");
    std::fs::create_dir_all(&artifacts).unwrap();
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

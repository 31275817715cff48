//! The plot routes and the operations page against the real application
//! (port 0, fresh database); the page in a real browser is `tests/browser.rs`.

mod common;

use std::time::{Duration, Instant};

use common::*;
use roxmltree::{Document, Node};
use serde_json::Value;

const LAUNCH: &str = "artemis-2";

fn series_count(svg: &str) -> usize {
    let doc = Document::parse(svg).expect("well-formed SVG");
    doc.descendants()
        .filter(|n| {
            n.has_tag_name("g")
                && n.attribute("class")
                    .is_some_and(|c| c.split_whitespace().any(|x| x == "series"))
        })
        .count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plot_routes_assessment_link_and_ops_page() {
    let app = designed_app(LAUNCH, &["B-0001", "B-0002"]).await;
    let base = format!("/v1/launches/{LAUNCH}/chi-tables");
    let one = app.get_svg(&format!("{base}/2/plot.svg")).await;
    assert_eq!(series_count(&one), 4);
    let two = app
        .get_svg(&format!("{base}/latest/plot.svg?compare=1"))
        .await;
    assert_eq!(series_count(&two), 8);
    assert!(two.contains("v2 (B-0002)") && two.contains("v1 (B-0001)"));
    let (status, err) = app.get_json(&format!("{base}/2/plot.svg?compare=9")).await;
    assert_eq!(status, 404, "{err}");
    let winds = app.get_svg(&format!("{base}/1/winds.svg")).await;
    // Measured, monthly mean and prepared, north and east.
    assert_eq!(series_count(&winds), 6);
    let t0 = Instant::now();
    let ds = app.get_svg(&format!("{base}/1/design-space.svg")).await;
    let first = t0.elapsed();
    assert_eq!(series_count(&ds), 1);
    assert!(ds.contains(r#"class="contour""#));
    let t1 = Instant::now();
    let again = app.get_svg(&format!("{base}/1/design-space.svg")).await;
    assert_eq!(ds, again, "cached per version");
    assert!(
        t1.elapsed() < first,
        "the second request is served from the cache"
    );
    // An assessment carries the link to its plot.
    let (status, a) = app
        .post_json(
            &format!("{base}/1/assessments"),
            &sounding_body("B-0003", "iem_raob_KTBW_1999050400Z.txt"),
        )
        .await;
    assert_eq!(status, 200, "{a}");
    let url = a["plot_url"].as_str().expect("plot_url").to_string();
    assert!(url.starts_with(&format!("{base}/1/assessments/")), "{url}");
    let plot = app.get_svg(&url).await;
    // Three panels (q·alpha_t, q·|beta|, alpha_t), two flights each.
    assert_eq!(series_count(&plot), 6);
    let (status, _) = app
        .get_json(&format!(
            "{base}/1/assessments/00000000-0000-4000-8000-000000000000/plot.svg"
        ))
        .await;
    assert_eq!(status, 404);
    // The operations page.
    let r = app.get("/").await;
    assert_eq!(r.status().as_u16(), 200);
    let html = r.text().await.unwrap();
    assert!(html.contains("http-equiv=\"refresh\""));
    assert!(html.contains("B-0001") && html.contains("B-0002"));
    let v2 = html.find("data-version=\"2\"").expect("v2 listed");
    let v1 = html.find("data-version=\"1\"").expect("v1 listed");
    assert!(v2 < v1, "newest first");
    assert!(html.contains("data:image/svg+xml"));
    assert!(!html.contains("http://") || !html.contains("src=\"http"));
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ops_page_needs_only_a_reader_token() {
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let r = app.client.get(app.url("/")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 401);
    let r = app
        .client
        .get(app.url("/"))
        .bearer_auth(READER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    app.stop().await;
}

fn has_class(n: &Node<'_, '_>, c: &str) -> bool {
    n.attribute("class")
        .is_some_and(|a| a.split_whitespace().any(|x| x == c))
}

/// What an assessment plot says of its verdict: the title's last word(s),
/// the verdict line's `data-verdict`, and each judged peak's indicator
/// and value (`data-value`, in the plot's unit).
struct SaysVerdict {
    title: String,
    word: String,
    peaks: Vec<(String, f64)>,
}

fn says_verdict(svg: &str) -> SaysVerdict {
    let doc = Document::parse(svg).expect("well-formed SVG");
    let title = doc
        .descendants()
        .find(|n| n.has_tag_name("text") && has_class(n, "title"))
        .and_then(|n| n.text())
        .expect("a title")
        .to_string();
    let word = doc
        .descendants()
        .find(|n| n.has_tag_name("text") && has_class(n, "verdict"))
        .and_then(|n| n.attribute("data-verdict"))
        .expect("a verdict line")
        .to_string();
    let peaks = doc
        .descendants()
        .filter(|n| n.has_tag_name("g") && has_class(n, "peak"))
        .map(|n| {
            (
                n.attribute("data-indicator").unwrap().to_string(),
                n.attribute("data-value").unwrap().parse().unwrap(),
            )
        })
        .collect();
    SaysVerdict { title, word, peaks }
}

/// The plot of a stored assessment `a` says the stored verdict: its word
/// (in the title and the verdict line) and, for each indicator, the
/// stored judged peak (kPa·deg for the load indicators, deg for
/// alpha_t), to the 0.01 the SVG writes its numbers with.
fn assert_plot_says(svg: &str, a: &Value) {
    let says = says_verdict(svg);
    let word = a["verdict"].as_str().unwrap();
    assert!(word == "GO" || word == "NO-GO", "{a}");
    assert!(
        says.title.ends_with(&format!("— {word}")),
        "title {:?} for a stored {word}",
        says.title
    );
    assert_eq!(says.word, word);
    let stored = a["load_verdict"]["indicators"].as_array().unwrap();
    assert_eq!(says.peaks.len(), stored.len());
    for i in stored {
        let name = i["indicator"].as_str().unwrap();
        let scale = if name == "alpha_total_deg" {
            1.0
        } else {
            1000.0
        };
        let want = i["peak"]["value"].as_f64().unwrap() / scale;
        let (_, got) = says
            .peaks
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no judged peak of {name}"));
        assert!(
            (got - want).abs() <= 0.005 + 1e-9,
            "{name}: {got} vs {want}"
        );
    }
}

async fn assessments(app: &TestApp, launch: &str) -> Vec<Value> {
    let (s, list) = app
        .get_json(&format!("/v1/launches/{launch}/assessments"))
        .await;
    assert_eq!(s, 200, "{list}");
    list["assessments"].as_array().unwrap().clone()
}

/// Issue 24, item 6: a posted assessment's and an automatic check's plot
/// URLs carry the assessment's own id and answer 200 with the stored
/// verdict, the same bytes again after a restart on the same SQLite file
/// (drawn from the store, nothing kept in memory); and the statistical
/// check has its plot too.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plot_urls_of_posted_and_automatic_assessments_answer_after_a_restart() {
    const L: &str = "plots-restart";
    // B-0002's design job flies v1 (in force) on its balloon first: the
    // automatic check.
    let app = designed_app(L, &["B-0001", "B-0002"]).await;
    let (status, posted) = app
        .post_json(
            &format!("/v1/launches/{L}/chi-tables/1/assessments"),
            &sounding_body("B-0003", TAMPA),
        )
        .await;
    assert_eq!(status, 200, "{posted}");
    let all = assessments(&app, L).await;
    let automatic = all
        .iter()
        .find(|a| a["kind"] == "automatic" && a["balloon_id"] == "B-0002")
        .expect("the automatic check of B-0002")
        .clone();
    let stored_posted = all
        .iter()
        .find(|a| a["id"] == posted["id"])
        .expect("the posted assessment is stored")
        .clone();
    let mut urls = Vec::new();
    for a in [&stored_posted, &automatic] {
        let id = a["id"].as_str().unwrap();
        let url = a["plot_url"]
            .as_str()
            .expect("every flown assessment has a plot_url");
        assert_eq!(
            url,
            format!("/v1/launches/{L}/chi-tables/1/assessments/{id}/plot.svg"),
            "the plot URL carries the assessment's own id"
        );
        let svg = app.get_svg(url).await;
        assert_plot_says(&svg, a);
        urls.push((url.to_string(), svg, a.clone()));
    }
    assert_eq!(posted["plot_url"], stored_posted["plot_url"]);
    // The statistical check of v1 on B-0002 and its plot.
    let start = Instant::now();
    let protection = loop {
        let (_, list) = app.get_json(&format!("/v1/launches/{L}/protections")).await;
        if let Some(p) = list["protections"]
            .as_array()
            .and_then(|a| a.iter().find(|p| p["balloon_id"] == "B-0002"))
        {
            break p.clone();
        }
        assert!(start.elapsed() < Duration::from_secs(300), "{list}");
        tokio::time::sleep(Duration::from_millis(250)).await;
    };
    let purl = protection["plot_url"]
        .as_str()
        .expect("plot_url")
        .to_string();
    assert_eq!(
        purl,
        format!("{}/plot.svg", protection["url"].as_str().unwrap())
    );
    let psvg = app.get_svg(&purl).await;
    assert_eq!(
        says_verdict(&psvg).word,
        protection["verdict"].as_str().unwrap()
    );

    let dir = app.stop().await;
    let app = TestApp::spawn_with(Options {
        dir: Some(dir),
        ..Options::default()
    })
    .await;
    for (url, before, a) in &urls {
        let svg = app.get_svg(url).await;
        assert_plot_says(&svg, a);
        assert_eq!(&svg, before, "{url}: the same plot after the restart");
    }
    assert_eq!(app.get_svg(&purl).await, psvg);
    // Another version's path, or an id that is no assessment: 404.
    let id = automatic["id"].as_str().unwrap();
    let (s, e) = app
        .get_json(&format!(
            "/v1/launches/{L}/chi-tables/2/assessments/{id}/plot.svg"
        ))
        .await;
    assert_eq!(s, 404, "{e}");
    app.stop().await;
}

/// The `<tr>` of version `n` in the ops page's versions table of `launch`.
fn version_row(html: &str, n: i64) -> String {
    let start = html
        .find(&format!("data-version=\"{n}\" data-in-force="))
        .unwrap_or_else(|| panic!("v{n} listed"));
    let from = html[..start].rfind("<tr").unwrap();
    let end = start + html[start..].find("</tr>").unwrap();
    html[from..end].to_string()
}

/// Issue 24, item 7: the operations page agrees with itself. The version
/// in force is marked (and is the one plotted inline, not the newest);
/// each version has its verdict on the newest balloon, the stored one;
/// the page says when it was made, with its age; a browser session has a
/// log-out control; the busy workers agree with the jobs in flight.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ops_page_marks_the_table_in_force_and_agrees_with_itself() {
    const L: &str = "ops-self";
    let app = TestApp::spawn_with(Options {
        tokens: true,
        ..Options::default()
    })
    .await;
    let designer = |path: &str, body: &Value| {
        app.client
            .post(app.url(path))
            .bearer_auth(DESIGNER)
            .json(body)
            .send()
    };
    for b in ["B-0001", "B-0002"] {
        let r = designer(&format!("/v1/launches/{L}/designs"), &design_body(b))
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 202);
        let job: Value = r.json().await.unwrap();
        let done = app
            .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
            .await;
        assert_eq!(done["state"], "succeeded", "{done}");
    }
    // v1 selected (confirmed, whatever it is on B-0002): v2 is the newest.
    let r = designer(
        &format!("/v1/launches/{L}/selection"),
        &serde_json::json!({"version": 1, "note": "ops page test", "confirm": "no-go"}),
    )
    .await
    .unwrap();
    assert_eq!(r.status().as_u16(), 201, "{}", r.text().await.unwrap());
    let page = |client: &reqwest::Client, cookie: Option<String>| {
        let mut rb = client.get(app.url("/"));
        rb = match cookie {
            Some(c) => rb.header("cookie", c),
            None => rb.bearer_auth(READER),
        };
        rb.send()
    };
    let r = page(&app.client, None).await.unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let html = r.text().await.unwrap();
    let v1 = version_row(&html, 1);
    let v2 = version_row(&html, 2);
    assert!(
        v1.contains("data-in-force=\"true\"") && v1.contains("IN FORCE (selected)"),
        "{v1}"
    );
    assert!(
        v2.contains("data-in-force=\"false\"") && !v2.contains("IN FORCE"),
        "{v2}"
    );
    // The inline plot is v1's (in force) over v2 (the latest).
    assert!(
        html.contains(&format!("id=\"table-plot-{L}\" data-version=\"1\"")),
        "inline plot of v1"
    );
    assert!(html.contains("Chi Table v1, the table in force (dashed: v2, the latest version)"));
    // v1's verdict on B-0002 is its stored automatic check's, combined.
    let (_, list) = app.get_json(&format!("/v1/launches/{L}/assessments")).await;
    let check = list["assessments"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["kind"] == "automatic" && a["balloon_id"] == "B-0002" && a["version"] == 1)
        .expect("v1's automatic check on B-0002")
        .clone();
    let want = check["combined_verdict"].as_str().unwrap();
    assert!(
        v1.contains(&format!("class=\"verdict\" data-verdict=\"{want}\"")),
        "v1 on B-0002 is {want}: {v1}"
    );
    assert!(html.contains("verdict on the newest balloon (B-0002)"));
    // As of: the page's own time, parseable, with its age.
    let at = html
        .split("id=\"as-of\" data-at=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("as of");
    chango::service::base::time::parse_rfc3339(at).expect("an RFC 3339 time");
    assert!(html.contains("s ago"));
    // Nothing in flight: none busy, and no job listed.
    assert!(html.contains(" alive, none busy"), "busy cell");
    // A bearer token cannot log out; a browser session can.
    assert!(!html.contains("id=\"logout\""));
    let plain = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let r = plain
        .post(app.url("/login"))
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("token={READER}&next=%2F"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 303);
    let cookie = r.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let html = page(&plain, Some(cookie))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(html.contains("id=\"logout\""), "a log-out button");
    app.stop().await;
}

/// The busy cell is counted from the jobs in flight the page lists: one
/// design running (the slow mission keeps it running long enough to
/// look) is "1 busy designing" beside its row, never "none busy".
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ops_pages_busy_workers_agree_with_the_job_in_flight() {
    let app = TestApp::spawn_with(Options {
        slow_mission: true,
        workers: 2,
        ..Options::default()
    })
    .await;
    let (s, job) = app
        .post_json("/v1/launches/ops-busy/designs", &slow_body("B-0001"))
        .await;
    assert_eq!(s, 202, "{job}");
    let id = job["id"].as_str().unwrap().to_string();
    app.wait_running(&id, Duration::from_secs(60)).await;
    let html = app.get("/").await.text().await.unwrap();
    // Still running when the page was made (the slow design takes tens of
    // seconds): its row is there and the cell counts it.
    let row = html
        .find(&format!("<td>{id}</td><td>running</td>"))
        .map(|_| ())
        .ok_or("the running job is not listed");
    assert_eq!(
        row,
        Ok(()),
        "the slow design was running when the page was made"
    );
    assert!(
        html.contains("2 of 2 alive, 1 busy designing"),
        "the busy cell beside the running {id}"
    );
    let (s, _) = app.delete(&format!("/v1/jobs/{id}")).await;
    assert!(s == 200 || s == 202, "cancel: {s}");
    app.stop().await;
}

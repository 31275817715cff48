//! The plot routes and the operations page against the real application
//! (port 0, fresh database); the page in a real browser is `tests/browser.rs`.

mod common;

use std::time::Instant;

use common::*;
use roxmltree::Document;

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
    assert_eq!(series_count(&plot), 4);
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

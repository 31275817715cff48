//! Every value a request can carry comes out of every page escaped: an
//! XSS payload in the launch id, the balloon id, the notes and the labels
//! (token label, role, the release time, a verdict's detail) is rendered
//! as text, never as markup. The ids are refused by the API's id rule
//! before they are stored; the views escape them all the same.

use maud::html;
use uuid::Uuid;

use super::board::{live, page, LiveExtras};
use super::login::login;
use super::overview::overview;
use super::refused;
use crate::service::http::api::board_data::{
    BoardData, Cell, Now, NowKind, Row, VersionLine, Warning,
};
use crate::service::http::auth::{Caller, Role};
use crate::service::store::{JobRecord, JobState, SelectionRecord, VersionSummary};
use crate::service::work::checks::Selected;

/// Breaks out of an attribute and opens two elements.
const XSS: &str = "\"><img src=x onerror=alert(1)><script>alert(1)</script>'&";

fn cell(version: i64) -> Cell {
    Cell {
        verdict: "NO-GO".into(),
        version,
        detail: format!("detail {XSS}"),
        q_alpha: Some((41_000.0, 40_000.0, -2.5)),
        source: format!("source {XSS}"),
        stale: false,
        at: XSS.into(),
        deterministic: "NO-GO".into(),
        statistical: None,
    }
}

fn board() -> BoardData {
    let job = |balloon: String, state| JobRecord {
        id: Uuid::new_v4(),
        launch: XSS.into(),
        balloon_id: balloon,
        state,
        request: "{}".into(),
        case_json: "{}".into(),
        provenance: "{}".into(),
        progress: None,
        replica: None,
        error: None,
        version: None,
        attempt: 1,
        created_at: XSS.into(),
        started_at: None,
        finished_at: None,
    };
    let version = VersionSummary {
        version: 1,
        job_id: Uuid::new_v4(),
        balloon_id: format!("B1{XSS}"),
        summary: "{}".into(),
        sha256: format!("{XSS}0123456789abcdef"),
        created_at: XSS.into(),
    };
    let selection = SelectionRecord {
        launch: XSS.into(),
        seq: 1,
        version: 1,
        chi_table_sha256: XSS.into(),
        note: format!("note {XSS}"),
        selected_by: format!("label {XSS}"),
        role: XSS.into(),
        created_at: XSS.into(),
        over_no_go: None,
        prev_sha256: XSS.into(),
        entry_sha256: XSS.into(),
    };
    BoardData {
        launch: format!("L{XSS}"),
        selected: Some(Selected {
            version: 1,
            selection: Some(selection.clone()),
        }),
        selected_summary: Some(version.clone()),
        history: vec![selection],
        rows: vec![
            Row {
                job: job(format!("B1{XSS}"), JobState::Succeeded),
                release_time: XSS.into(),
                own: Some(cell(1)),
                on_selected: Some(cell(1)),
                warnings: vec![Warning {
                    code: format!("wind_gap{XSS}"),
                    message: format!("gap {XSS}"),
                }],
            },
            Row {
                job: job(format!("B2{XSS}"), JobState::Running),
                release_time: XSS.into(),
                own: None,
                on_selected: Some(cell(1)),
                warnings: vec![Warning {
                    code: "release_time_far_from_planned".into(),
                    message: format!("far {XSS}"),
                }],
            },
        ],
        versions: vec![version],
        lines: vec![VersionLine {
            version: 1,
            balloon_id: format!("B1{XSS}"),
            word: "NO-GO".into(),
            failed: vec![format!("q_alpha_total_pa_deg{XSS}")],
            reason: format!("reason {XSS}"),
            needs_confirm: true,
            statistical: false,
        }],
        now: Now {
            kind: NowKind::Checked,
            balloon: Some(format!("B2{XSS}")),
            version: Some(1),
            cell: Some(cell(1)),
        },
    }
}

fn caller() -> Caller {
    Caller {
        label: format!("console {XSS}"),
        role: Role::Designer,
        csrf: Some(XSS.into()),
        session: Some("s".into()),
    }
}

/// The payload appears only escaped: no element it opens, no attribute it
/// closes; and it is there as text (`min` times at least).
fn assert_escaped(page: &str, what: &str, min: usize) {
    assert!(
        !page.contains("<img src=x"),
        "{what}: an unescaped <img>\n{page}"
    );
    assert!(
        !page.contains("<script>alert"),
        "{what}: an unescaped <script>\n{page}"
    );
    assert!(
        !page.contains("\"><img"),
        "{what}: an attribute broken out of\n{page}"
    );
    let escaped =
        "&quot;&gt;&lt;img src=x onerror=alert(1)&gt;&lt;script&gt;alert(1)&lt;/script&gt;'&amp;";
    let n = page.matches(escaped).count();
    assert!(
        n >= min,
        "{what}: the payload escaped {n} times, want >= {min}\n{page}"
    );
}

#[test]
fn every_page_escapes_every_value() {
    let d = board();
    let c = caller();
    let extras = LiveExtras {
        jobs: vec![super::board::JobLine {
            balloon_id: format!("B2{XSS}"),
            state: "running".into(),
            progress: XSS.into(),
            created_at: XSS.into(),
        }],
        winds: Some(Err(XSS.into())),
        now: XSS.into(),
        max_balloon_age_s: 0.0,
    };
    let live_part = live(&d, &extras).into_string();
    // Launch (in the form's action), balloons (rows, trend, verdict),
    // notes, labels, roles, times, details, sources, the job lines.
    assert_escaped(&live_part, "the board's live part", 20);
    let whole = page(&d, &c, &extras).into_string();
    assert_escaped(&whole, "the board", 24);
    let confirm = super::board::confirm_page(
        &c,
        &d.launch,
        1,
        XSS,
        &[XSS.to_string()],
        &format!("note {XSS}"),
    )
    .into_string();
    assert_escaped(&confirm, "the confirmation step", 4);
    // The only script is the board's own, from this service.
    assert_eq!(whole.matches("<script").count(), 1, "{whole}");
    assert!(whole.contains("<script src=\"/static/board.js\"></script>"));
    let ov = overview(std::slice::from_ref(&d), "2026-11-01T14:05:00.000000Z").into_string();
    assert_escaped(&ov, "the overview", 3);
    let form = login(true, &format!("/{XSS}"), Some(XSS), 12).into_string();
    assert_escaped(&form, "the login form", 2);
    let no = refused(Some(&c), XSS, &format!("/{XSS}")).into_string();
    assert_escaped(&no, "a refusal", 3);
    // And the template itself is markup: a value in `(..)` is text.
    assert_eq!(html! { p { (XSS) } }.into_string().matches('<').count(), 2);
}

/// A board whose balloons have the selected table's q·alpha_t peaks
/// `peaks_kpa` against a 40 kPa·deg limit.
fn trend_board(peaks_kpa: &[f64]) -> BoardData {
    let mut d = board();
    let template = d.rows[0].clone();
    d.rows = peaks_kpa
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut r = template.clone();
            r.job.balloon_id = format!("B-{}", 1000 + i);
            let mut c = cell(1);
            c.verdict = if *p <= 40.0 { "GO" } else { "NO-GO" }.into();
            c.q_alpha = Some((p * 1000.0, 40_000.0, (40.0 - p) / 40.0 * 100.0));
            r.on_selected = Some(c);
            r
        })
        .collect();
    d
}

/// The font size of a text element: its own, else its parent's, else the
/// document's.
fn font_size(n: roxmltree::Node) -> f64 {
    n.ancestors()
        .find_map(|a| a.attribute("font-size"))
        .expect("a font size on the text or the svg")
        .parse()
        .unwrap()
}

fn num(n: roxmltree::Node, a: &str) -> f64 {
    n.attribute(a).unwrap().parse().unwrap()
}

#[test]
fn the_trend_is_legible_and_its_labels_clear_of_its_lines() {
    use super::board::{q_alpha_svg, segment_hits_box, text_box};
    let cases: &[&[f64]] = &[
        &[41.0],
        &[30.0, 50.0],
        &[20.0, 20.0, 20.0, 60.0],
        &[35.0, 45.0, 30.0, 55.0],
        &[10.0, 60.0, 20.0, 70.0, 5.0],
        &[39.0, 41.0, 39.0, 41.0, 39.0, 41.0],
        &[38.0, 39.0, 40.5, 42.0, 41.0, 39.5, 40.0, 44.0],
    ];
    let mut naive_crossed = 0;
    for peaks in cases {
        let svg = q_alpha_svg(&trend_board(peaks)).into_string();
        let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
        // Every text (and the subscript's tspan) at 14 px or more: the
        // SVG is shown at its own size (width attribute = viewBox width).
        let root = doc.root_element();
        assert_eq!(root.attribute("width"), Some("1100"));
        assert!(root.attribute("viewBox").unwrap().starts_with("0 0 1100 "));
        for t in doc
            .descendants()
            .filter(|n| n.has_tag_name("text") || n.has_tag_name("tspan"))
        {
            let fs = font_size(t);
            assert!(fs >= 14.0, "{peaks:?}: {fs} px text {:?}", t.text());
        }
        // The subscript is kept: "q·α" then a tspan "t" shifted down.
        let sub = doc
            .descendants()
            .find(|n| n.has_tag_name("tspan") && n.attribute("baseline-shift") == Some("sub"))
            .expect("a subscript tspan");
        assert_eq!(sub.text(), Some("t"));
        // The lines: the trend's segments and the limit.
        let trend: Vec<(f64, f64)> = doc
            .descendants()
            .find(|n| n.attribute("class") == Some("trend"))
            .map(|n| {
                n.attribute("points")
                    .unwrap()
                    .split(' ')
                    .map(|p| {
                        let (a, b) = p.split_once(',').unwrap();
                        (a.parse().unwrap(), b.parse().unwrap())
                    })
                    .collect()
            })
            .unwrap_or_default();
        let lim = doc
            .descendants()
            .find(|n| n.attribute("class") == Some("limit"))
            .unwrap();
        let mut lines: Vec<((f64, f64), (f64, f64))> =
            trend.windows(2).map(|s| (s[0], s[1])).collect();
        lines.push((
            (num(lim, "x1"), num(lim, "y1")),
            (num(lim, "x2"), num(lim, "y2")),
        ));
        let labels: Vec<_> = doc
            .descendants()
            .filter(|n| {
                n.has_tag_name("text")
                    && matches!(
                        n.attribute("class"),
                        Some("limit-label" | "value-label" | "balloon-label" | "tick")
                    )
            })
            .collect();
        assert_eq!(
            labels.len(),
            1 + 2 * peaks.len()
                + labels
                    .iter()
                    .filter(|n| n.attribute("class") == Some("tick"))
                    .count()
        );
        for t in &labels {
            let text: String = t
                .descendants()
                .filter(|n| n.is_text())
                .filter_map(|n| n.text())
                .collect();
            let b = text_box(
                num(*t, "x"),
                num(*t, "y"),
                t.attribute("text-anchor").unwrap_or("start"),
                font_size(*t),
                &text,
            );
            for (a, c) in &lines {
                assert!(
                    !segment_hits_box(*a, *c, b, 0.0),
                    "{peaks:?}: label {text:?} at {b:?} crosses the line {a:?}-{c:?}"
                );
            }
        }
        // Where the limit's label used to sit (right end, above the line):
        // the trend crosses it in some of these cases, so the test bites.
        let limit_label = labels
            .iter()
            .find(|n| n.attribute("class") == Some("limit-label"))
            .unwrap();
        let text: String = limit_label.text().unwrap().to_string();
        let old = text_box(1070.0 - 4.0, num(lim, "y1") - 8.0, "end", 18.0, &text);
        if trend
            .windows(2)
            .any(|s| segment_hits_box(s[0], s[1], old, 0.0))
        {
            naive_crossed += 1;
        }
    }
    assert!(
        naive_crossed >= 1,
        "no case puts the trend over the old label place"
    );
}

#[test]
fn with_nothing_selected_the_verdict_is_never_go() {
    let mut d = board();
    let mut go = cell(1);
    go.verdict = "GO".into();
    d.now = Now {
        kind: NowKind::NoTableSelected,
        balloon: Some("B-1".into()),
        version: Some(1),
        cell: Some(go),
    };
    let html = live(
        &d,
        &LiveExtras {
            jobs: vec![],
            winds: None,
            now: String::new(),
            max_balloon_age_s: 0.0,
        },
    )
    .into_string();
    let v = &html[html.find("id=\"verdict\"").unwrap()..];
    let v = &v[..v.find("</section>").unwrap()];
    assert!(
        v.starts_with("id=\"verdict\" class=\"none\" data-verdict=\"none\""),
        "{v}"
    );
    assert!(v.contains("NO TABLE SELECTED"), "{v}");
    assert!(v.contains("the latest version v1 would give"), "{v}");
    let ov = overview(std::slice::from_ref(&d), "2026-11-01T14:05:00.000000Z").into_string();
    assert!(
        ov.contains("NO TABLE SELECTED") && !ov.contains("data-verdict=\"GO\""),
        "{ov}"
    );
}

fn plain_extras(now: &str, max_age_s: f64) -> LiveExtras {
    LiveExtras {
        jobs: vec![],
        winds: None,
        now: now.into(),
        max_balloon_age_s: max_age_s,
    }
}

fn verdict_of(html: &str) -> &str {
    let v = &html[html.find("id=\"verdict\"").unwrap()..];
    &v[..v.find("</section>").unwrap()]
}

/// PENDING (a check not finished) has its own class and words, never the
/// NO-GO red: both the selected table not checked yet and the statistical
/// check pending on a deterministic GO.
#[test]
fn pending_is_neither_go_nor_no_go() {
    let mut d = board();
    let mut c = cell(1);
    c.verdict = "PENDING".into();
    d.now = Now {
        kind: NowKind::Checked,
        balloon: Some("B-1".into()),
        version: Some(1),
        cell: Some(c),
    };
    let html = live(&d, &plain_extras("", 0.0)).into_string();
    let v = verdict_of(&html);
    assert!(v.starts_with("id=\"verdict\" class=\"PENDING\""), "{v}");
    assert!(v.contains("not a verdict yet"), "{v}");
    d.now.kind = NowKind::Pending;
    d.now.cell = None;
    let html = live(&d, &plain_extras("", 0.0)).into_string();
    let v = verdict_of(&html);
    assert!(
        v.starts_with("id=\"verdict\" class=\"PENDING\" data-verdict=\"pending\""),
        "{v}"
    );
    assert!(
        v.contains(">PENDING<") && v.contains("not a verdict yet"),
        "{v}"
    );
    // Its colour is not NO-GO's.
    let style = super::STYLE;
    let rule = |class: &str| {
        let at = style.find(&format!(".{class}{{background:")).unwrap();
        style[at..]
            .split('}')
            .next()
            .unwrap()
            .split(':')
            .nth(1)
            .unwrap()
            .to_string()
    };
    assert_ne!(rule("PENDING"), rule("NO-GO"));
    assert_ne!(rule("PENDING"), rule("GO"));
}

/// The newest balloon older than the setting: STALE, grey, naming the
/// balloon's release, the age and the setting; younger, or the rule off:
/// the verdict as it is.
#[test]
fn an_old_newest_balloon_makes_the_verdict_stale() {
    let mut d = board();
    d.rows[1].release_time = "2026-12-24T08:00:00Z".into();
    let at = |now: &str, max_s: f64| live(&d, &plain_extras(now, max_s)).into_string();
    let html = at("2026-12-24T12:30:00.000000Z", 4.0 * 3600.0);
    let v = verdict_of(&html);
    assert!(v.starts_with("id=\"verdict\" class=\"STALE\""), "{v}");
    assert!(v.contains("data-stale=\"balloon-age\""), "{v}");
    assert!(
        v.contains("released at 2026-12-24 08:00:00Z (4 h 30 min ago)"),
        "{v}"
    );
    assert!(
        v.contains("the 240 min of the setting board_max_balloon_age_min"),
        "{v}"
    );
    assert!(
        v.contains("class=\"word\" data-was=\"NO-GO\">STALE<"),
        "{v}"
    );
    // 3 h 59 min: not stale; the rule off: not stale.
    for (now, max_s) in [
        ("2026-12-24T11:59:00.000000Z", 4.0 * 3600.0),
        ("2026-12-30T00:00:00.000000Z", 0.0),
    ] {
        let html = at(now, max_s);
        let v = verdict_of(&html);
        assert!(
            v.starts_with("id=\"verdict\" class=\"NO-GO\""),
            "{now}: {v}"
        );
        assert!(!v.contains("data-stale"), "{v}");
    }
    // The newest balloon's warnings are in the verdict; every balloon's on its row.
    let html = at("2026-12-24T09:00:00.000000Z", 0.0);
    let v = verdict_of(&html);
    assert!(
        v.contains("id=\"verdict-warnings\" data-count=\"1\""),
        "{v}"
    );
    assert!(
        v.contains("data-code=\"release_time_far_from_planned\""),
        "{v}"
    );
    assert_eq!(
        html.matches("data-cell=\"warnings\" data-count=\"1\"")
            .count(),
        2
    );
}

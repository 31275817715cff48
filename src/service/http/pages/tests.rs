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
use crate::service::http::api::board_data::{BoardData, Cell, Row};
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
            },
            Row {
                job: job(format!("B2{XSS}"), JobState::Running),
                release_time: XSS.into(),
                own: None,
                on_selected: Some(cell(1)),
            },
        ],
        versions: vec![version],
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
    };
    let live_part = live(&d, &extras).into_string();
    // Launch (in the form's action), balloons (rows, trend, verdict),
    // notes, labels, roles, times, details, sources, the job lines.
    assert_escaped(&live_part, "the board's live part", 20);
    let whole = page(&d, &c, live(&d, &extras)).into_string();
    assert_escaped(&whole, "the board", 24);
    // The only script is the board's own, from this service.
    assert_eq!(whole.matches("<script").count(), 1, "{whole}");
    assert!(whole.contains("<script src=\"/static/board.js\"></script>"));
    let ov = overview(std::slice::from_ref(&d)).into_string();
    assert_escaped(&ov, "the overview", 3);
    let form = login(true, &format!("/{XSS}"), Some(XSS), 12).into_string();
    assert_escaped(&form, "the login form", 2);
    let no = refused(Some(&c), XSS, &format!("/{XSS}")).into_string();
    assert_escaped(&no, "a refusal", 3);
    // And the template itself is markup: a value in `(..)` is text.
    assert_eq!(html! { p { (XSS) } }.into_string().matches('<').count(), 2);
}

//! The launch-day board's view: the page at `/launches/{launch}`, its live
//! part (polled every [`POLL_S`] seconds from `…/live` by
//! [`BOARD_JS`], served as `/static/board.js`), and the q·alpha_t trend
//! drawn as inline SVG. Every value is escaped by `html!`; the wind
//! figure goes in as a `data:` URI of the SVG this service drew.

use maud::{html, Markup};

use crate::service::http::api::embed::data_uri;

use super::{badge, layout};
use crate::plot::svg::text_width;
use crate::service::http::api::board_data::{BoardData, Cell, NowKind, Row};
use crate::service::http::auth::Caller;

/// Seconds between two polls of the board's live part.
pub const POLL_S: u32 = 5;
/// Seconds without an answer from the service after which the board's
/// verdict turns grey and says STALE: two poll periods.
pub const STALE_AFTER_S: u32 = 2 * POLL_S;

/// The board's script (same origin, no inline script): polls the live
/// part and swaps it in; on a failed poll it shows the note that the
/// board could not be updated.
pub const BOARD_JS: &str = r#"(function () {
  var live = document.getElementById('live');
  if (!live) return;
  var url = location.pathname.replace(/\/$/, '') + '/live';
  var poll = 1000 * Number(live.getAttribute('data-poll-s') || 5);
  var staleAfter = 1000 * Number(live.getAttribute('data-stale-after-s') || 10);
  var n = 0, lastOk = Date.now(), lastErr = '';
  function ago(ms) {
    var s = Math.max(0, Math.round(ms / 1000));
    return s < 120 ? s + ' s ago' : Math.round(s / 60) + ' min ago';
  }
  function clock(t) { return new Date(t).toISOString().slice(11, 19) + ' Z'; }
  // The verdict's age, and STALE when the page has not heard from the
  // service for longer than the setting: grey, with why.
  function tick() {
    var v = document.getElementById('verdict');
    if (!v) return;
    var a = v.querySelector('.age');
    if (a) {
      var t = Date.parse(a.getAttribute('data-checked-at'));
      var sp = a.querySelector('.ago');
      if (sp && !isNaN(t)) sp.textContent = ', ' + ago(Date.now() - t);
    }
    if (Date.now() - lastOk <= staleAfter) return;
    var reason = 'STALE: no answer from the service since ' + clock(lastOk) + ' (' +
      ago(Date.now() - lastOk) + (lastErr ? '; ' + lastErr : '') + '): the verdict below may be out of date';
    v.classList.add('STALE');
    v.setAttribute('data-stale', 'true');
    var w = v.querySelector('.word');
    if (w && w.textContent !== 'STALE') { w.setAttribute('data-was', w.textContent); w.textContent = 'STALE'; }
    var y = v.querySelector('.why');
    if (!y) { y = document.createElement('div'); y.className = 'why'; v.insertBefore(y, v.firstChild); }
    y.textContent = reason;
    document.getElementById('stale-note').hidden = false;
  }
  function refresh() {
    fetch(url, {credentials: 'same-origin', cache: 'no-store'}).then(function (r) {
      if (!r.ok) throw ('answer ' + r.status + (r.status === 401 ? ', signed out' : ''));
      return r.text();
    }).then(function (t) {
      live.innerHTML = t;
      n++;
      lastOk = Date.now();
      lastErr = '';
      live.setAttribute('data-polls', String(n));
      document.getElementById('stale-note').hidden = true;
      tick();
    }).catch(function (e) {
      lastErr = typeof e === 'string' ? e : 'the service cannot be reached';
      tick();
    });
  }
  setInterval(refresh, poll);
  setInterval(tick, 1000);
  tick();
})();
"#;

/// The width the wind-change figure is shown at \[px\]: 1.5 times the
/// plot's own 960 px, so that its smallest text (10-12 px in the SVG) is
/// 15 px or more at the board's scale. Its section scrolls sideways on a
/// narrower screen rather than shrink it.
pub const WINDS_SHOWN_W: u32 = 1440;

/// One job in flight as the board lists it.
#[derive(Debug, Clone)]
pub struct JobLine {
    /// Its balloon.
    pub balloon_id: String,
    /// `queued` or `running`.
    pub state: String,
    /// Its progress, as a person reads it.
    pub progress: String,
    /// When it was accepted.
    pub created_at: String,
}

/// What the live part shows besides the board's data.
#[derive(Debug, Clone)]
pub struct LiveExtras {
    /// The jobs in flight.
    pub jobs: Vec<JobLine>,
    /// The wind-change figure (SVG this service drew), or why it is missing.
    pub winds: Option<Result<String, String>>,
    /// When the page was made (RFC 3339).
    pub now: String,
}

fn cell(c: Option<&Cell>, what: &str) -> Markup {
    match c {
        None => html! { td class="muted" data-cell=(what) { "—" } },
        Some(c) => html! {
            td class=(if c.stale { "stale" } else { "" }) data-cell=(what)
                data-version=(c.version) data-verdict=(c.verdict) {
                (badge(&c.verdict)) " v" (c.version)
                @if let Some((p, l, m)) = c.q_alpha {
                    br;
                    "q·α" sub { "t" } " " (format!("{:.1}", p / 1000.0)) " of "
                    (format!("{:.1}", l / 1000.0)) " kPa·deg (" (format!("{m:+.0}")) " %)"
                }
                br;
                span class="muted" { (c.source) "; " (c.detail) }
            }
        },
    }
}

/// Font size of the trend's text \[px\]: at least 14 at the board's scale
/// (the SVG is drawn at its own size, 1 px a px).
pub const TREND_FONT: f64 = 18.0;
/// Font size of the subscript in "q·αt" \[px\].
pub const TREND_SUB_FONT: f64 = 14.0;

/// A text's box \[px\] (left, top, right, bottom) from its anchor point,
/// its anchor and its font size, with the plot's own width estimate
/// (`plot::svg::text_width`, no font metrics): from one font size above
/// the baseline to a quarter below it (descenders).
pub fn text_box(x: f64, y: f64, anchor: &str, size: f64, s: &str) -> [f64; 4] {
    let w = text_width(s, size);
    let left = match anchor {
        "end" => x - w,
        "middle" => x - w / 2.0,
        _ => x,
    };
    [left, y - size, left + w, y + 0.25 * size]
}

/// Whether the segment a–b passes through the box `r` (grown by `pad`).
pub fn segment_hits_box(a: (f64, f64), b: (f64, f64), r: [f64; 4], pad: f64) -> bool {
    let [l, t, rr, bo] = [r[0] - pad, r[1] - pad, r[2] + pad, r[3] + pad];
    // Liang–Barsky clipping of the segment to the box.
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-dx, a.0 - l),
        (dx, rr - a.0),
        (-dy, a.1 - t),
        (dy, bo - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let u = q / p;
            if p < 0.0 {
                t0 = t0.max(u);
            } else {
                t1 = t1.min(u);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

fn boxes_meet(a: [f64; 4], b: [f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// The selected table's q·alpha_t peak per balloon against the limit:
/// text at [`TREND_FONT`], every label placed clear of the trend line,
/// the limit's line and the points (boxes from `plot::svg::text_width`).
pub fn q_alpha_svg(d: &BoardData) -> Markup {
    let points: Vec<(&Row, &Cell, f64, f64)> = d
        .rows
        .iter()
        .filter_map(|r| {
            // Every balloon's check: the table in force now, or (hollow)
            // the one in force when it arrived.
            let c = r.on_selected.as_ref()?;
            let (p, l, _) = c.q_alpha?;
            Some((r, c, p, l))
        })
        .collect();
    let (w, h) = (1100.0_f64, 400.0_f64);
    let (x0, x1, y0, y1) = (110.0, w - 30.0, h - 80.0, 40.0);
    let fs = TREND_FONT;
    let f1 = |v: f64| format!("{v:.1}");
    let Some(limit) = points.first().map(|p| p.3) else {
        return html! {
            svg xmlns="http://www.w3.org/2000/svg" class="q-alpha" width=(w) height=(h)
                viewBox={ "0 0 " (w) " " (h) } font-family="sans-serif" font-size=(fs) role="img" {
                title { "q·alpha_t peak of the selected table per balloon, against the limit" }
                rect width=(w) height=(h) fill="#fff" {}
                text x=(w / 2.0) y=(h / 2.0) text-anchor="middle" {
                    "no balloon checked against the selected table yet"
                }
            }
        };
    };
    let (top, step) = nice_axis(points.iter().map(|p| p.2).fold(limit * 1.2, f64::max));
    let y = |v: f64| y0 - (v / top) * (y0 - y1);
    let n = points.len();
    let x = |i: usize| {
        if n == 1 {
            (x0 + x1) / 2.0
        } else {
            x0 + 40.0 + (x1 - x0 - 80.0) * i as f64 / (n - 1) as f64
        }
    };
    let ticks = (top / step).round() as u32;
    let xy: Vec<(f64, f64)> = (0..n).map(|i| (x(i), y(points[i].2))).collect();
    let ly = y(limit);
    // The lines every label keeps clear of: the trend, the limit.
    let mut lines: Vec<((f64, f64), (f64, f64))> = xy.windows(2).map(|s| (s[0], s[1])).collect();
    lines.push(((x0, ly), (x1, ly)));
    let dots: Vec<[f64; 4]> = xy
        .iter()
        .map(|&(cx, cy)| [cx - 9.0, cy - 9.0, cx + 9.0, cy + 9.0])
        .collect();
    let clear = |b: [f64; 4], taken: &[[f64; 4]]| {
        !lines.iter().any(|(a, c)| segment_hits_box(*a, *c, b, 2.0))
            && !dots.iter().any(|d| boxes_meet(*d, b))
            && !taken.iter().any(|t| boxes_meet(*t, b))
            && b[1] >= y1 - 30.0
            && b[3] <= y0
    };
    // Each peak's value above its point, else below, else beside.
    let mut taken: Vec<[f64; 4]> = Vec::new();
    let mut values = Vec::with_capacity(n);
    for (i, &(cx, cy)) in xy.iter().enumerate() {
        let s = format!("{:.1}", points[i].2 / 1000.0);
        let tries = [
            (cx, cy - 16.0, "middle"),
            (cx, cy + 16.0 + fs, "middle"),
            (cx + 14.0, cy + fs * 0.35, "start"),
            (cx - 14.0, cy + fs * 0.35, "end"),
            (cx, cy - 16.0 - fs, "middle"),
            (cx, cy + 16.0 + 2.0 * fs, "middle"),
        ];
        let pick = tries
            .iter()
            .find(|(tx, ty, a)| clear(text_box(*tx, *ty, a, fs, &s), &taken))
            .unwrap_or(&tries[0]);
        taken.push(text_box(pick.0, pick.1, pick.2, fs, &s));
        values.push((pick.0, pick.1, pick.2, s));
    }
    // The limit's label: along its line, above or below, where it is clear.
    let limit_text = format!("limit {:.1} kPa·deg", limit / 1000.0);
    let lw = text_width(&limit_text, fs);
    let mut limit_tries = Vec::new();
    for k in 0..=8 {
        let right = x1 - 4.0 - (x1 - x0 - 8.0 - lw) * f64::from(k) / 8.0;
        limit_tries.push((right, ly - 8.0));
        limit_tries.push((right, ly + 8.0 + fs));
    }
    let limit_at = limit_tries
        .iter()
        .copied()
        .find(|(tx, ty)| clear(text_box(*tx, *ty, "end", fs, &limit_text), &taken))
        .unwrap_or(limit_tries[0]);
    let path: Vec<String> = xy.iter().map(|(a, b)| format!("{a:.1},{b:.1}")).collect();
    let mid = f1((y0 + y1) / 2.0);
    html! {
        svg xmlns="http://www.w3.org/2000/svg" class="q-alpha" width=(w) height=(h)
            viewBox={ "0 0 " (w) " " (h) } font-family="sans-serif" font-size=(fs) role="img" {
            title { "q·alpha_t peak of the selected table per balloon, against the limit" }
            rect width=(w) height=(h) fill="#fff" {}
            line x1=(x0) y1=(y0) x2=(x1) y2=(y0) stroke="#333" {}
            line x1=(x0) y1=(y0) x2=(x0) y2=(y1) stroke="#333" {}
            text class="axis-title" x="24" y=(mid) transform={ "rotate(-90 24 " (mid) ")" } text-anchor="middle" {
                "q·α" tspan baseline-shift="sub" font-size=(TREND_SUB_FONT) { "t" } " peak [kPa·deg]"
            }
            @for k in 0..=ticks {
                @let v = step * f64::from(k);
                text class="tick" x=(f1(x0 - 8.0)) y=(f1(y(v) + 6.0)) text-anchor="end" { (kpa(v)) }
                line class="grid" x1=(x0) y1=(f1(y(v))) x2=(x1) y2=(f1(y(v))) stroke="#ddd" {}
            }
            line class="limit" data-value=(limit) x1=(x0) y1=(f1(ly)) x2=(x1) y2=(f1(ly))
                stroke="#b00020" stroke-width="3" stroke-dasharray="10,6" {}
            text class="limit-label" x=(f1(limit_at.0)) y=(f1(limit_at.1)) fill="#b00020" text-anchor="end" font-weight="bold" {
                (limit_text)
            }
            polyline class="trend" points=(path.join(" ")) fill="none" stroke="#333" stroke-width="2" {}
            @for (i, (r, c, p, _)) in points.iter().enumerate() {
                circle class="peak" data-balloon=(r.job.balloon_id) data-value=(p) data-verdict=(c.verdict)
                    cx=(f1(xy[i].0)) cy=(f1(xy[i].1)) r="9"
                    data-version=(c.version)
                    fill=(if c.stale { "#fff" } else if c.verdict == "GO" { "#0a7d20" } else { "#b00020" })
                    stroke=(if c.verdict == "GO" { "#0a7d20" } else { "#b00020" }) stroke-width="3" {}
                text class="balloon-label" x=(f1(xy[i].0)) y=(f1(y0 + 28.0)) text-anchor="middle" { (r.job.balloon_id) }
                text class="value-label" x=(f1(values[i].0)) y=(f1(values[i].1)) text-anchor=(values[i].2) font-weight="bold" {
                    (values[i].3)
                }
            }
        }
    }
}

/// An axis from 0 over `max` [Pa·deg]: its top and tick step, the step
/// 1, 2, 2.5 or 5 times a power of ten kPa·deg, about four ticks.
pub fn nice_axis(max: f64) -> (f64, f64) {
    let max = max.max(1.0);
    let raw = max / 4.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    ((max / step).ceil() * step, step)
}

/// Pa·deg in kPa·deg, without trailing zeros.
fn kpa(v: f64) -> String {
    let s = format!("{:.2}", v / 1000.0);
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A release time as `YYYY-MM-DD HH:MM:SSZ` (RFC 3339 shortened).
pub fn short_time(t: &str) -> String {
    match (t.get(..10), t.get(11..19)) {
        (Some(d), Some(h)) if t.len() >= 19 => format!("{d} {h}Z"),
        _ => t.to_string(),
    }
}

/// The verdict block: the table in force on the newest balloon, with
/// when it was checked; never GO while nothing is selected.
fn verdict(d: &BoardData) -> Markup {
    let n = &d.now;
    let balloon = n.balloon.as_deref().unwrap_or("");
    let age = |c: &Cell| {
        html! {
            div class="age" data-checked-at=(c.at) {
                "checked on " (balloon) " at " (clock(&c.at))
                span class="ago" {}
            }
        }
    };
    match (n.kind, &n.cell) {
        (NowKind::Checked, Some(c)) => html! {
            section id="verdict" class=(if c.verdict == "GO" { "GO" } else { "NO-GO" })
                data-verdict=(c.verdict) data-version=(c.version) data-balloon=(balloon) data-kind="checked" {
                (age(c))
                div class="word" { (c.verdict) }
                div class="what" {
                    "selected table v" (c.version) " on the newest balloon " (balloon)
                    " — " (c.detail) " (" (c.source) ")"
                }
            }
        },
        (NowKind::Pending, _) => html! {
            section id="verdict" class="none" data-verdict="pending"
                data-version=[n.version] data-balloon=(balloon) data-kind="pending" {
                div class="word" { "PENDING" }
                div class="what" {
                    "selected table v" (n.version.unwrap_or(0)) " is not checked on the newest balloon "
                    (balloon) " yet"
                }
            }
        },
        (NowKind::NoTableSelected, cell) => html! {
            section id="verdict" class="none" data-verdict="none"
                data-version=[n.version] data-balloon=(balloon) data-kind="no-selection"
                data-latest-verdict=[cell.as_ref().map(|c| c.verdict.as_str())] {
                @if let Some(c) = cell { (age(c)) }
                div class="word" { "NO TABLE SELECTED" }
                div class="what" id="latest-would" {
                    @match cell {
                        Some(c) => {
                            "the latest version v" (c.version) " would give " (badge(&c.verdict))
                            " on the newest balloon " (balloon) " — " (c.detail) " (" (c.source) ")"
                        }
                        None => {
                            "the latest version v" (n.version.unwrap_or(0))
                            " is not checked on the newest balloon " (balloon) " yet"
                        }
                    }
                }
            }
        },
        _ => html! {
            section id="verdict" class="none" data-verdict="none" data-kind="nothing" {
                div class="word" { "NO VERDICT" }
                div class="what" { "no balloon has been flown with a Chi Table yet" }
            }
        },
    }
}

/// The time of day of an RFC 3339 time, `HH:MM:SS Z`.
fn clock(t: &str) -> String {
    match t.get(11..19) {
        Some(h) => format!("{h} Z"),
        None => t.to_string(),
    }
}

/// The selected table and the selection log.
fn selected(d: &BoardData) -> Markup {
    html! {
        section id="selected" {
            h2 { "Selected table" }
            @match (&d.selected, &d.selected_summary) {
                (Some(s), Some(v)) => {
                    p id="selected-version" data-version=(s.version)
                        data-source=(if s.selection.is_some() { "selection" } else { "latest" }) {
                        b { "v" (s.version) } ", designed on balloon " (v.balloon_id) " — "
                        @match &s.selection {
                            Some(sel) => {
                                "selected by " (sel.selected_by) " (" (sel.role) ") at " (sel.created_at)
                                @if !sel.note.is_empty() { ": “" (sel.note) "”" }
                            }
                            None => { "none selected yet: the latest version is in force" }
                        }
                    }
                    p {
                        "SHA-256 of the flight table: "
                        b class="sha-head" { (v.sha256.get(..12).unwrap_or(&v.sha256)) "…" }
                        br;
                        code id="selected-sha" { (v.sha256) }
                    }
                }
                _ => { p id="selected-version" data-version="" { "no Chi Table yet" } }
            }
            @if !d.history.is_empty() {
                details {
                    summary { "selection log" }
                    table class="log" {
                        tr { th { "#" } th { "version" } th { "by" } th { "at" } th { "SHA-256" } th { "note" } }
                        @for s in &d.history {
                            tr {
                                td { (s.seq) } td { "v" (s.version) }
                                td { (s.selected_by) " (" (s.role) ")" } td { (s.created_at) }
                                td class="sha" { (s.chi_table_sha256) } td { (s.note) }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The board's live part (swapped in by the script on every poll).
pub fn live(d: &BoardData, x: &LiveExtras) -> Markup {
    let sel_label = d
        .selected
        .as_ref()
        .map(|s| format!("selected table (v{}) on it", s.version))
        .unwrap_or_else(|| "selected table on it".into());
    html! {
        (verdict(d))
        (selected(d))
        section id="timeline" {
            h2 { "Balloons" }
            table {
                tr { th { "balloon" } th { "released" } th { "design job" } th { (sel_label) } th { "its own design" } }
                @for r in d.rows.iter().rev() {
                    tr class="balloon" data-balloon=(r.job.balloon_id) {
                        td { b { (r.job.balloon_id) } }
                        td { (short_time(&r.release_time)) }
                        td { (r.job.state.as_str()) }
                        (cell(r.on_selected.as_ref(), "selected"))
                        (cell(r.own.as_ref(), "own"))
                    }
                }
            }
        }
        section id="q-alpha" {
            h2 { "q·α" sub { "t" } " peak of the selected table, balloon by balloon" }
            p class="muted" { "filled: the selected table; hollow: the table in force when the balloon arrived" }
            (q_alpha_svg(d))
        }
        @match &x.winds {
            Some(Ok(svg)) => {
                section id="winds" class="wide" {
                    h2 { "Wind change" }
                    img class="plot" id="winds-plot" width=(WINDS_SHOWN_W) height=(WINDS_SHOWN_W * 3 / 4)
                        alt="winds of the newest balloon and of the selected table's design balloon"
                        src=(data_uri(svg));
                }
            }
            Some(Err(e)) => { section id="winds" { p class="err" { "wind plot unavailable: " (e) } } }
            None => {}
        }
        section id="jobs" {
            h2 { "Jobs in flight" }
            @if x.jobs.is_empty() {
                p { "none" }
            } @else {
                table {
                    tr { th { "balloon" } th { "state" } th { "progress" } th { "accepted" } }
                    @for j in &x.jobs {
                        tr class="job" { td { (j.balloon_id) } td { (j.state) } td { (j.progress) } td { (j.created_at) } }
                    }
                }
            }
        }
        p class="muted" id="as-of" { "as of " (x.now) " · versions: " (d.versions.len()) }
    }
}

/// The designer's selection form, or the reader's note.
fn select_form(d: &BoardData, caller: &Caller) -> Markup {
    if caller.role < crate::service::http::auth::Role::Designer {
        return html! {
            section id="select" {
                p class="muted" id="reader-note" { "Selecting the table that will fly needs a designer token." }
            }
        };
    }
    let newest = d.versions.first().map(|v| v.version).unwrap_or(1);
    html! {
        section id="select" {
            h2 { "Select the table that will fly" }
            form id="select-form" method="post" action={ "/launches/" (d.launch) "/selection" } {
                input type="hidden" name="csrf" value=(caller.csrf.as_deref().unwrap_or(""));
                label { "version " input id="select-version" name="version" type="number" min="1" value=(newest) required; }
                " "
                label { "note " input id="select-note" name="note" size="40" maxlength="2000"; }
                " "
                button id="select-button" { "Select" }
            }
        }
    }
}

/// The whole board.
pub fn page(d: &BoardData, caller: &Caller, live_part: Markup) -> Markup {
    let l = &d.launch;
    layout(
        &format!("{l} — launch-day board"),
        Some(caller),
        html! {
            p {
                a href="/" { "all launches" } " · "
                a href={ "/v1/launches/" (l) "/chi-tables/selected?format=csv" } { "selected table CSV" }
            }
            div id="live" data-poll-s=(POLL_S) data-stale-after-s=(STALE_AFTER_S) { (live_part) }
            (select_form(d, caller))
            p id="stale-note" class="err" hidden {
                "the board could not be updated (signed out, or the service is down): reload"
            }
            script src="/static/board.js" {}
        },
    )
}

#[cfg(test)]
mod tests {
    use super::{kpa, nice_axis, short_time};

    #[test]
    fn axes_have_round_ticks() {
        // 48 kPa·deg: raw step 12 -> 20 (the next of 1, 2, 2.5, 5 x 10^k), top 60.
        assert_eq!(nice_axis(48_000.0), (60_000.0, 20_000.0));
        assert_eq!(nice_axis(10_000.0), (10_000.0, 2_500.0));
        assert_eq!(kpa(12_500.0), "12.5");
        assert_eq!(kpa(40_000.0), "40");
        assert_eq!(
            short_time("1999-05-04T00:00:00.000000Z"),
            "1999-05-04 00:00:00Z"
        );
        assert_eq!(short_time("soon"), "soon");
    }
}

//! The launch-day board's view: the page at `/launches/{launch}`, its live
//! part (polled every [`POLL_S`] seconds from `…/live` by
//! [`BOARD_JS`], served as `/static/board.js`), and the q·alpha_t trend
//! drawn as inline SVG. Every value is escaped by `html!`; the wind
//! figure goes in as a `data:` URI of the SVG this service drew.

use maud::{html, Markup};

use crate::service::http::api::embed::data_uri;

use super::{badge, layout};
use crate::plot::svg::text_width;
use crate::service::http::api::board_data::{BoardData, Cell, NowKind, Row, Warning};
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
  var n = 0, lastOk = Date.now(), lastErr = '', etag = '', lastHtml = null;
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
    var asOf = document.getElementById('as-of-time');
    if (asOf) asOf.textContent = 'as of ' + clock(lastOk) + ' (the last answer from the service, ' + ago(Date.now() - lastOk) + ')';
    if (Date.now() - lastOk <= staleAfter) return;
    var reason = 'STALE: no answer from the service since ' + clock(lastOk) + ' (' +
      ago(Date.now() - lastOk) + (lastErr ? '; ' + lastErr : '') + '): the verdict below may be out of date';
    v.classList.add('STALE');
    v.setAttribute('data-stale', 'connection');
    var w = v.querySelector('.word');
    if (w && w.textContent !== 'STALE') { w.setAttribute('data-was', w.textContent); w.textContent = 'STALE'; }
    var y = v.querySelector('.why');
    if (!y) { y = document.createElement('div'); y.className = 'why'; v.insertBefore(y, v.firstChild); }
    y.textContent = reason;
    document.getElementById('stale-note').hidden = false;
  }
  // The live part: the verdict and the versions' list go to their places
  // at the top, the rest into #live.
  function swap(html) {
    var t = document.createElement('template');
    t.innerHTML = html;
    ['verdict', 'versions'].forEach(function (id) {
      var fresh = t.content.getElementById(id), old = document.getElementById(id);
      if (fresh && old) old.replaceWith(fresh);
      else if (fresh) fresh.remove();
    });
    live.replaceChildren(t.content);
    // The form follows the version in force until someone types in it.
    var i = document.getElementById('select-version'), vs = document.getElementById('versions');
    if (i && vs && !i.hasAttribute('data-touched') && document.activeElement !== i && vs.getAttribute('data-in-force'))
      i.value = vs.getAttribute('data-in-force');
  }
  document.addEventListener('input', function (e) {
    if (e.target && e.target.id === 'select-version') e.target.setAttribute('data-touched', 'true');
  });
  function ok() {
    n++;
    lastOk = Date.now();
    lastErr = '';
    live.setAttribute('data-polls', String(n));
    document.getElementById('stale-note').hidden = true;
  }
  function refresh() {
    var h = etag ? {'If-None-Match': etag} : {};
    fetch(url, {credentials: 'same-origin', cache: 'no-store', headers: h}).then(function (r) {
      if (r.status === 304) return null;
      if (!r.ok) throw ('answer ' + r.status + (r.status === 401 ? ', signed out' : ''));
      etag = r.headers.get('ETag') || '';
      return r.text().then(function (t) { lastHtml = t; return t; });
    }).then(function (t) {
      if (t === null) {
        // Unchanged: the service answered and the page is as it was; a
        // STALE the page set itself goes (the last answer drawn again).
        var v = document.getElementById('verdict');
        if (v && v.getAttribute('data-stale') === 'connection' && lastHtml !== null) swap(lastHtml);
        live.setAttribute('data-not-modified', String(Number(live.getAttribute('data-not-modified') || 0) + 1));
      } else {
        swap(t);
      }
      ok();
      tick();
    }).catch(function (e) {
      lastErr = typeof e === 'string' ? e : 'the service cannot be reached';
      tick();
    });
  }
  // A version chosen in the list goes into the form.
  document.addEventListener('click', function (e) {
    var b = e.target.closest && e.target.closest('button.choose');
    if (!b) return;
    var i = document.getElementById('select-version');
    if (i) { i.value = b.getAttribute('data-version'); i.setAttribute('data-touched', 'true'); i.focus(); }
  });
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
    /// The newest balloon's greatest age before the verdict is STALE \[s\]
    /// (the setting `board_max_balloon_age_min`; 0: no such rule).
    pub max_balloon_age_s: f64,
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
                    fill=(if c.stale { "#fff" } else { point_colour(&c.verdict) })
                    stroke=(point_colour(&c.verdict)) stroke-width="3" {}
                text class="balloon-label" x=(f1(xy[i].0)) y=(f1(y0 + 28.0)) text-anchor="middle" { (r.job.balloon_id) }
                text class="value-label" x=(f1(values[i].0)) y=(f1(values[i].1)) text-anchor=(values[i].2) font-weight="bold" {
                    (values[i].3)
                }
            }
        }
    }
}

/// A trend point's colour: GO green, PENDING blue (not a verdict yet),
/// anything else red.
fn point_colour(verdict: &str) -> &'static str {
    match verdict {
        "GO" => "#0a7d20",
        "PENDING" => "#1f5fa8",
        _ => "#b00020",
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

/// The class and words of a verdict word: GO green, NO-GO red, PENDING
/// (a check not finished) blue, anything else grey.
fn verdict_class(word: &str) -> &'static str {
    match word {
        "GO" => "GO",
        "NO-GO" => "NO-GO",
        "PENDING" => "PENDING",
        _ => "none",
    }
}

/// Why the newest balloon is too old to stand for the launch's winds, when
/// it is: its release more than `max_s` before `now` (both RFC 3339).
pub fn balloon_too_old(release: &str, now: &str, max_s: f64) -> Option<String> {
    if max_s <= 0.0 {
        return None;
    }
    let r = crate::service::base::time::parse_rfc3339(release).ok()?;
    let n = crate::service::base::time::parse_rfc3339(now).ok()?;
    let age = (n - r).as_seconds_f64();
    (age > max_s).then(|| {
        format!(
            "STALE: the newest balloon was released at {} ({}), more than the {} min of the setting board_max_balloon_age_min: post a newer balloon",
            short_time(release),
            age_words(age),
            crate::engine::environment::measured::short_number(max_s / 60.0)
        )
    })
}

/// An age in whole minutes, hours and days, as a person says it.
fn age_words(s: f64) -> String {
    let m = (s / 60.0).floor() as i64;
    match m {
        m if m < 120 => format!("{m} min ago"),
        m if m < 48 * 60 => format!("{} h {} min ago", m / 60, m % 60),
        m => format!("{} days ago", m / (24 * 60)),
    }
}

/// The newest balloon's warnings in the verdict block.
fn verdict_warnings(w: &[Warning]) -> Markup {
    html! {
        @if !w.is_empty() {
            ul class="warnings" id="verdict-warnings" data-count=(w.len()) {
                @for w in w {
                    li data-code=(w.code) { b { "warning " (w.code) ": " } (w.message) }
                }
            }
        }
    }
}

/// The verdict block: the table in force on the newest balloon, with
/// when it was checked at the top; never GO while nothing is selected;
/// STALE (grey, with why) when the newest balloon is older than the
/// setting; the newest balloon's warnings under it.
fn verdict(d: &BoardData, x: &LiveExtras) -> Markup {
    let n = &d.now;
    let balloon = n.balloon.as_deref().unwrap_or("");
    let newest = d.rows.last();
    let too_old =
        newest.and_then(|r| balloon_too_old(&r.release_time, &x.now, x.max_balloon_age_s));
    let warnings = newest.map(|r| r.warnings.as_slice()).unwrap_or(&[]);
    let age = |c: &Cell| {
        html! {
            div class="age" data-checked-at=(c.at) {
                "checked on " (balloon) " at " (clock(&c.at))
                span class="ago" {}
            }
        }
    };
    let (class, word, kind, body) = match (n.kind, &n.cell) {
        (NowKind::Checked, Some(c)) => (
            verdict_class(&c.verdict),
            c.verdict.clone(),
            "checked",
            html! {
                (age(c))
                (word_div(&c.verdict, too_old.is_some()))
                div class="what" {
                    @if c.verdict == "PENDING" {
                        "not a verdict yet: selected table v" (c.version) " on the newest balloon "
                        (balloon) " — " (c.detail) " (" (c.source) ")"
                    } @else {
                        "selected table v" (c.version) " on the newest balloon " (balloon)
                        " — " (c.detail) " (" (c.source) ")"
                    }
                }
            },
        ),
        (NowKind::Pending, _) => (
            "PENDING",
            "PENDING".to_string(),
            "pending",
            html! {
                (word_div("PENDING", too_old.is_some()))
                div class="what" {
                    "not a verdict yet: selected table v" (n.version.unwrap_or(0))
                    " is not checked on the newest balloon " (balloon) " yet"
                }
            },
        ),
        (NowKind::NoTableSelected, cell) => (
            "none",
            "none".to_string(),
            "no-selection",
            html! {
                @if let Some(c) = cell { (age(c)) }
                (word_div("NO TABLE SELECTED", too_old.is_some()))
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
            },
        ),
        _ => (
            "none",
            "none".to_string(),
            "nothing",
            html! {
                div class="word" { "NO VERDICT" }
                div class="what" { "no balloon has been flown with a Chi Table yet" }
            },
        ),
    };
    let data_verdict = match kind {
        "pending" => "pending".to_string(),
        "checked" => word,
        _ => "none".to_string(),
    };
    let latest = match (n.kind, &n.cell) {
        (NowKind::NoTableSelected, Some(c)) => Some(c.verdict.as_str()),
        _ => None,
    };
    html! {
        section id="verdict" class=(if too_old.is_some() { "STALE" } else { class }) data-verdict=(data_verdict)
            data-version=[n.version] data-balloon=(balloon) data-kind=(kind)
            data-latest-verdict=[latest]
            data-stale=[too_old.as_ref().map(|_| "balloon-age")]
            data-newest-release=[newest.map(|r| r.release_time.as_str())] {
            @if let Some(why) = &too_old { div class="why" { (why) } }
            (body)
            (verdict_warnings(warnings))
        }
    }
}

/// The verdict's big word; STALE in its place (the word kept in
/// `data-was`) when the data are too old.
fn word_div(word: &str, stale: bool) -> Markup {
    html! {
        @if stale {
            div class="word" data-was=(word) { "STALE" }
        } @else {
            div class="word" { (word) }
        }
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
            @if let Some(s) = d.history.first().filter(|s| s.over_no_go.is_some()) {
                p class="err" id="selected-over-no-go" {
                    "v" (s.version) " was selected over a NO-GO: " (over_words(s.over_no_go.as_deref().unwrap_or("")))
                }
            }
            @if !d.history.is_empty() {
                details {
                    summary { "selection log" }
                    table class="log" {
                        tr { th { "#" } th { "version" } th { "by" } th { "at" } th { "SHA-256" } th { "note" } th { "guard" } }
                        @for s in &d.history {
                            tr class="log-entry" data-seq=(s.seq) data-over-no-go=(s.over_no_go.is_some()) {
                                td { (s.seq) } td { "v" (s.version) }
                                td { (s.selected_by) " (" (s.role) ")" } td { (s.created_at) }
                                td class="sha" { (s.chi_table_sha256) } td { (s.note) }
                                td {
                                    @match &s.over_no_go {
                                        Some(o) => { b class="err" { "confirmed over NO-GO" } " " (over_words(o)) }
                                        None => { "GO when selected" }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// What a selection was confirmed over (its stored `over_no_go` JSON), in words.
fn over_words(o: &str) -> String {
    let v: serde_json::Value = serde_json::from_str(o).unwrap_or(serde_json::Value::Null);
    let failed: Vec<&str> = v["failed"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|f| f.as_str())
        .map(crate::service::http::api::board_data::indicator_name)
        .collect();
    let mut s = format!("on balloon {}", v["balloon_id"].as_str().unwrap_or("?"));
    if !failed.is_empty() {
        s.push_str(&format!(", over the limit on {}", failed.join(", ")));
    } else if let Some(r) = v["reason"].as_str() {
        s.push_str(&format!(" ({r})"));
    }
    s
}

/// One balloon's warnings in its row.
fn row_warnings(w: &[Warning]) -> Markup {
    html! {
        td class="warnings" data-cell="warnings" data-count=(w.len()) {
            @if w.is_empty() { span class="muted" { "none" } }
            @for w in w {
                div class="warning" data-code=(w.code) { b { (w.code) } ": " (w.message) }
            }
        }
    }
}

/// The versions and where each stands on the newest balloon (polled).
fn versions_list(d: &BoardData) -> Markup {
    let newest = d
        .rows
        .last()
        .map(|r| r.job.balloon_id.as_str())
        .unwrap_or("—");
    let in_force = d.selected.as_ref().map(|s| s.version);
    html! {
        section id="versions" data-in-force=[in_force] {
            @if d.lines.is_empty() {
                p class="muted" { "no Chi Table yet" }
            } @else {
                table {
                    tr { th { "version" } th { "designed on" } th { "on the newest balloon " (newest) } th {} }
                    @for l in &d.lines {
                        tr class="version" data-version=(l.version) data-verdict=(l.word)
                            data-needs-confirm=(l.needs_confirm) data-in-force=(in_force == Some(l.version)) {
                            td { b { "v" (l.version) } @if in_force == Some(l.version) { " (in force)" } }
                            td { (l.balloon_id) }
                            td {
                                (badge(&l.word)) " "
                                @if !l.failed.is_empty() {
                                    @if l.statistical { "GO as measured; statistically " }
                                    "over the limit on "
                                    (l.failed.iter().map(|f| crate::service::http::api::board_data::indicator_name(f)).collect::<Vec<_>>().join(", "))
                                } @else {
                                    span class="muted" { (l.reason) }
                                }
                            }
                            td { button type="button" class="choose" data-version=(l.version) { "choose" } }
                        }
                    }
                }
            }
        }
    }
}

/// The board's live part (swapped in by the script on every poll): the
/// verdict and the versions' list (moved to the top by the script), then
/// the rest.
pub fn live(d: &BoardData, x: &LiveExtras) -> Markup {
    html! {
        (verdict(d, x))
        (versions_list(d))
        (live_rest(d, x))
    }
}

/// The live part below the verdict and the form.
fn live_rest(d: &BoardData, x: &LiveExtras) -> Markup {
    let sel_label = d
        .selected
        .as_ref()
        .map(|s| format!("selected table (v{}) on it", s.version))
        .unwrap_or_else(|| "selected table on it".into());
    html! {
        (selected(d))
        section id="timeline" {
            h2 { "Balloons" }
            table {
                tr { th { "balloon" } th { "released" } th { "design job" } th { (sel_label) } th { "its own design" } th { "warnings" } }
                @for r in d.rows.iter().rev() {
                    tr class="balloon" data-balloon=(r.job.balloon_id) {
                        td { b { (r.job.balloon_id) } }
                        td { (short_time(&r.release_time)) }
                        td { (r.job.state.as_str()) }
                        (cell(r.on_selected.as_ref(), "selected"))
                        (cell(r.own.as_ref(), "own"))
                        (row_warnings(&r.warnings))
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
        p class="muted" id="as-of" { span id="as-of-time" {} " · versions: " (d.versions.len()) }
    }
}

/// The designer's selection form, pre-filled with the version in force
/// (not the newest), or the reader's note; beside it the versions with
/// where each stands on the newest balloon.
fn select_form(d: &BoardData, caller: &Caller) -> Markup {
    let list = versions_list(d);
    if caller.role < crate::service::http::auth::Role::Designer {
        return html! {
            section id="select" {
                h2 { "Versions on the newest balloon" }
                (list)
                p class="muted" id="reader-note" { "Selecting the table that will fly needs a designer token." }
            }
        };
    }
    let in_force = d
        .selected
        .as_ref()
        .map(|s| s.version)
        .or_else(|| d.versions.first().map(|v| v.version))
        .unwrap_or(1);
    html! {
        section id="select" {
            h2 { "Select the table that will fly" }
            form id="select-form" method="post" action={ "/launches/" (d.launch) "/selection" } {
                input type="hidden" name="csrf" value=(caller.csrf.as_deref().unwrap_or(""));
                label { "version " input id="select-version" name="version" type="number" min="1" value=(in_force) required; }
                " "
                label { "note " input id="select-note" name="note" size="40" maxlength="2000"; }
                " "
                button id="select-button" { "Select" }
            }
            p class="muted" { "A version not GO on the newest balloon asks for a confirmation and a note." }
            (list)
        }
    }
}

/// The confirmation step of a selection the guard refused (409): names
/// the failed indicators and asks for a note; its form posts the same
/// version with `confirm = no-go`.
pub fn confirm_page(
    caller: &Caller,
    launch: &str,
    version: i64,
    message: &str,
    failed: &[String],
    note: &str,
) -> Markup {
    let names: Vec<&str> = failed
        .iter()
        .map(|f| crate::service::http::api::board_data::indicator_name(f))
        .collect();
    layout(
        &format!("{launch} — confirm a selection over NO-GO"),
        Some(caller),
        html! {
            section id="confirm" data-version=(version) {
                div id="confirm-word" class="badge NO-GO" { "NOT GO" }
                p id="confirm-reason" class="err" {
                    (message.split("; to select it anyway").next().unwrap_or(message))
                }
                @if !names.is_empty() {
                    p { "Over the limit: " }
                    ul id="confirm-failed" {
                        @for (id, name) in failed.iter().zip(&names) { li data-indicator=(id) { (name) } }
                    }
                }
                form id="confirm-form" method="post" action={ "/launches/" (launch) "/selection" } {
                    input type="hidden" name="csrf" value=(caller.csrf.as_deref().unwrap_or(""));
                    input type="hidden" name="version" value=(version);
                    input type="hidden" name="confirm" value="no-go";
                    label { "why it flies anyway (required) "
                        input id="confirm-note" name="note" size="50" maxlength="2000" required value=(note);
                    }
                    " "
                    button id="confirm-button" { "Select v" (version) " over the NO-GO" }
                }
                p { a id="confirm-cancel" href={ "/launches/" (launch) } { "cancel: back to the board" } }
            }
        },
    )
}

/// The whole board: the verdict at the top, then the selection form (or
/// the reader's note) with the versions, then the rest of the live part.
pub fn page(d: &BoardData, caller: &Caller, x: &LiveExtras) -> Markup {
    let l = &d.launch;
    layout(
        &format!("{l} — launch-day board"),
        Some(caller),
        html! {
            p {
                a href="/" { "all launches" } " · "
                a href={ "/v1/launches/" (l) "/chi-tables/selected?format=csv" } { "selected table CSV" }
            }
            (verdict(d, x))
            (select_form(d, caller))
            div id="live" data-poll-s=(POLL_S) data-stale-after-s=(STALE_AFTER_S) { (live_rest(d, x)) }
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

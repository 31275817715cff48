//! SVG plots of the engine's products: a Chi Table (optionally
//! over another version), an assessment (in [`assessment`]: q·alpha_t,
//! q·|beta| and alpha_t against time for two environments, with the
//! verdict's limits, ranges and judged peaks), the design space (the MODEL.md §6 cost over
//! launch azimuth and pitch rate as a filled log contour with the Powell
//! path) and the wind profiles a design used; and, in [`montecarlo`], the
//! plots of a Monte Carlo set.
//!
//! This module sits beside the engine, not inside it: it reads engine types
//! and calls the cost function for the design-space grid, and the engine
//! knows nothing of it. Every plot is a pure function of its inputs and
//! returns the SVG text; the bytes are deterministic (see [`svg`]).
//!
//! Every plot marks its parts for machines as well as people: panels'
//! axes are `<g class="axis x|y">`, each plotted series is one
//! `<g class="series" data-series="…">`, the legend's entries are
//! `<g class="legend-entry">`, so tests (and scripts) can check a plot
//! without looking at pixels.

pub mod assessment;
pub mod montecarlo;
pub mod protection;
pub mod svg;

use std::fmt::Write as _;

use crate::engine::design::DesignCost;
use crate::engine::environment::measured::{ellipsoidal_height_m, MeasuredProfile};
use crate::engine::flight::chi_table::ChiTable;
use crate::engine::models::case::{MonthlyMeanCase, WindCase};
use crate::engine::models::model::Model;
use crate::engine::solvers::optim::INFEASIBLE;

pub use assessment::{assessment_svg, AssessmentFigure, FigureFlight, LabelledFlight};

use svg::{esc, legend, px, viridis, Axis, Key, LegendEntry, Panel, Style, Svg, SOLID_THEN_DASHED};

/// Most points drawn per time-history series.
const MAX_POINTS: usize = 1500;

/// Feet per kilofoot.
const FT_PER_KFT: f64 = 1000.0;

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi)
}

/// A Chi Table to plot, what it is and its SHA-256.
pub struct LabelledTable<'a> {
    /// What the table is, for the legend (e.g. "v3, balloon B-0412");
    /// the plot adds the head of its SHA-256.
    pub label: String,
    /// SHA-256 of the table's flight-table CSV (hex), as the design result
    /// and the version listing carry it.
    pub sha256: String,
    /// The table.
    pub table: &'a ChiTable,
}

/// Hex digits of a SHA-256 shown in a plot: enough to tell tables apart
/// and to read aloud against another copy.
pub const SHA256_HEAD: usize = 12;

/// The first [`SHA256_HEAD`] characters of a SHA-256.
pub fn sha256_head(sha256: &str) -> &str {
    sha256.get(..SHA256_HEAD).unwrap_or(sha256)
}

/// The mission, month and balloon a provenance names (a case
/// environment's, as `chango case` writes it, or a stored version's), as
/// "mission sls-block1-reference · month 5 · balloon KTBW 101209/1200"; the
/// parts it lacks are left out, and `balloon` (e.g. the service's balloon
/// id) stands in for the measured profile's own name (its station and
/// time, or its file's name).
pub fn provenance_about(provenance: Option<&serde_json::Value>, balloon: Option<&str>) -> String {
    let (mission, month, named) = provenance_parts(provenance, balloon);
    [mission.map(|m| format!("mission {m}")), month, named]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join(" · ")
}

/// What a table designed on a provenance's environment is, for a legend:
/// its balloon ("balloon KTBW 101209/1200"), else its month ("month 5
/// mean"), if the provenance says.
pub fn provenance_label(provenance: Option<&serde_json::Value>) -> Option<String> {
    let (_, month, named) = provenance_parts(provenance, None);
    named.or(month.map(|m| format!("{m} mean")))
}

/// The mission id, "month N" and "balloon …" of a provenance.
fn provenance_parts(
    p: Option<&serde_json::Value>,
    balloon: Option<&str>,
) -> (Option<String>, Option<String>, Option<String>) {
    let text = |v: Option<&serde_json::Value>| {
        v.and_then(|v| match v {
            serde_json::Value::String(s) if !s.is_empty() => Some(s.clone()),
            serde_json::Value::Number(n) => Some(n.to_string()),
            _ => None,
        })
    };
    let mission = text(p.and_then(|p| p.get("mission")));
    let month = text(p.and_then(|p| p.get("month"))).map(|m| format!("month {m}"));
    let measured = p.and_then(|p| p.get("measured"));
    let station = measured.and_then(|m| m.get("station"));
    let named = balloon.map(str::to_string).or_else(|| {
        let file = text(measured.and_then(|m| m.get("file"))).map(|f| {
            std::path::Path::new(&f)
                .file_name()
                .map_or(f.clone(), |n| n.to_string_lossy().into_owned())
        });
        let id = text(station.and_then(|s| s.get("identifier")))
            .or_else(|| text(station))
            .or(file)?;
        Some(
            match text(station.and_then(|s| s.get("observation_time"))) {
                Some(t) => format!("{id} {t}"),
                None => id,
            },
        )
    });
    (mission, month, named.map(|b| format!("balloon {b}")))
}

/// Height of a row of event labels above the top panels \[px\].
const EVENT_ROW: f64 = 12.0;

/// The Chi Table plot: roll, pitch, yaw \[deg\] and throttle \[%\] against
/// delta altitude \[kft\] in four panels, `compare` dashed over `table`.
/// The heading is `title`, then `about` (the mission, month and balloon,
/// e.g. from [`provenance_about`]) with the head of the table's SHA-256; the
/// legend says what each curve is (its label and SHA-256 head) and what
/// the dotted lines are. Events (rows with an event name) are dotted
/// vertical lines in every panel; in the top two they rise out of the
/// frame into a band of labels ([`event_label_rows`]), so that no label
/// lies over a curve, over another label or across another event's line.
pub fn chi_table_svg(
    title: &str,
    about: &str,
    table: &LabelledTable<'_>,
    compare: Option<&LabelledTable<'_>>,
) -> String {
    let mut tables = vec![table];
    if let Some(c) = compare {
        tables.push(c);
    }
    type Column = fn(&crate::engine::flight::chi_table::ChiRow) -> f64;
    let columns: [(&str, &str, Column); 4] = [
        ("Roll", "roll [deg]", |r| r.roll_deg),
        ("Pitch", "pitch [deg]", |r| r.pitch_deg),
        ("Yaw", "yaw [deg]", |r| r.yaw_deg),
        ("Throttle", "throttle [%]", |r| r.throttle_pct),
    ];
    let (xlo, xhi) = range(tables.iter().flat_map(|t| {
        t.table
            .rows
            .iter()
            .map(|r| r.delta_altitude_ft / FT_PER_KFT)
    }));
    let xa = Axis::linear("delta altitude [kft]", xlo.min(0.0), xhi);
    let (pw, ph) = (370.0, 240.0);
    let lefts = [90.0, 560.0];
    // The events inside the x axis, and their label rows (the same in
    // both top panels: they share the x axis and the width).
    let events: Vec<(f64, &str)> = table
        .table
        .rows
        .iter()
        .filter(|r| !r.event.is_empty())
        .map(|r| (r.delta_altitude_ft / FT_PER_KFT, r.event.as_str()))
        .filter(|(x, _)| *x >= xa.min && *x <= xa.max)
        .collect();
    let probe = Panel {
        x: lefts[0],
        y: 0.0,
        w: pw,
        h: ph,
        xa: xa.clone(),
        ya: Axis::exact("", 0.0, 1.0),
        id: String::new(),
    };
    let rows = event_label_rows(&event_spans(&probe, &events));
    let band = rows
        .iter()
        .max()
        .map_or(0.0, |r| (r + 1) as f64 * EVENT_ROW)
        + 4.0;
    // Heading, legend, the label band, then the panels.
    let legend_y = 70.0;
    let top = legend_y + 34.0 + band;
    let bottom = top + ph + 84.0;
    let height = bottom + ph + 52.0;
    let mut svg = Svg::page(960.0, height, title, "");
    let sha = format!("table sha256 {}", sha256_head(&table.sha256));
    let about = if about.is_empty() {
        sha
    } else {
        format!("{about} · {sha}")
    };
    svg.text(
        480.0,
        46.0,
        "middle",
        r##" class="subtitle" font-size="13" fill="#333333""##,
        &about,
    );
    let labels: Vec<String> = tables
        .iter()
        .map(|t| format!("{} · sha256 {}", t.label, sha256_head(&t.sha256)))
        .collect();
    let mut entries: Vec<LegendEntry<'_>> = labels
        .iter()
        .enumerate()
        .map(|(i, l)| LegendEntry::line(l, Style::nth(i, &SOLID_THEN_DASHED)))
        .collect();
    if !events.is_empty() {
        entries.push(LegendEntry::line(
            "event (named above the top panels)",
            EVENT_LINE_STYLE,
        ));
    }
    legend(&mut svg, svg::LEGEND_X, legend_y, &entries);
    for (k, (name, ylabel, f)) in columns.iter().enumerate() {
        let (ylo, yhi) = range(tables.iter().flat_map(|t| t.table.rows.iter().map(f)));
        let panel = Panel {
            x: lefts[k % 2],
            y: if k < 2 { top } else { bottom },
            w: pw,
            h: ph,
            xa: xa.clone(),
            ya: Axis::linear(ylabel, ylo, yhi),
            id: name.to_lowercase(),
        };
        panel.frame(&mut svg, "");
        svg.text(
            panel.x + panel.w / 2.0,
            panel.y - if k < 2 { band } else { 0.0 } - 10.0,
            "middle",
            r#" class="panel-title" font-size="13" font-weight="bold""#,
            name,
        );
        for (i, t) in tables.iter().enumerate() {
            let pts: Vec<(f64, f64)> = t
                .table
                .rows
                .iter()
                .map(|r| (r.delta_altitude_ft / FT_PER_KFT, f(r)))
                .collect();
            panel.series(&mut svg, &t.label, Style::nth(i, &SOLID_THEN_DASHED), &pts);
        }
        if k < 2 {
            // The rows were laid out on the left panel; the spans shift
            // with the panel, the rows do not change.
            let spans = event_spans(&panel, &events);
            event_marks(&mut svg, &panel, &events, &spans, &rows);
        } else {
            panel.vmarks(&mut svg, &events, false);
        }
    }
    svg.finish()
}

/// Style of an event's dotted line (and its legend key).
const EVENT_LINE_STYLE: Style = Style {
    color: "#888888",
    dash: "2,3",
    width: 1.0,
    opacity: 1.0,
};

/// Attributes of an event label above a top panel: grey, 10 px.
const EVENT_LABEL_ATTRS: &str = r##" class="event-label" font-size="10" fill="#444444""##;

/// Gap between an event's line and its label \[px\].
const EVENT_LABEL_GAP: f64 = 3.0;

/// An event's line and label across a panel: document x of the line, the
/// label's horizontal extent (the text, without margin) and its anchor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventSpan {
    /// Document x of the line \[px\].
    pub x: f64,
    /// Left end of the label \[px\].
    pub x0: f64,
    /// Right end of the label \[px\].
    pub x1: f64,
    /// The label is on the line's left (anchored at its end).
    pub left: bool,
}

/// Where each event's label goes across `panel`: on the right of its
/// line, or on its left where the right would leave the panel.
fn event_spans(panel: &Panel, events: &[(f64, &str)]) -> Vec<EventSpan> {
    events
        .iter()
        .map(|(v, name)| {
            let x = panel.map(*v, panel.ya.min).0;
            let w = svg::text_width(name, svg::EVENT_FONT);
            let left = x + EVENT_LABEL_GAP + w > panel.x + panel.w;
            let (x0, x1) = if left {
                (x - EVENT_LABEL_GAP - w, x - EVENT_LABEL_GAP)
            } else {
                (x + EVENT_LABEL_GAP, x + EVENT_LABEL_GAP + w)
            };
            EventSpan { x, x0, x1, left }
        })
        .collect()
}

/// Rows (0 nearest the panel, upward) of the event labels in the band
/// above a panel, each label at the top of its own line: a label goes
/// above every other event whose line passes under it (within
/// [`svg::LABEL_MARGIN`] of its ends), so that no line crosses a label,
/// and no two labels in a row meet (each widened by the margin). The
/// labels are placed lowest first: at each step the one whose span holds
/// no unplaced line (the rightmost such one), in the lowest row that
/// satisfies both rules; where lines hold each other's labels (two labels
/// facing across their lines), the one with the fewest unplaced lines
/// under it goes first. A pure function of the spans.
pub fn event_label_rows(spans: &[EventSpan]) -> Vec<usize> {
    let m = svg::LABEL_MARGIN;
    let under = |i: usize, j: usize| {
        i != j && spans[j].x >= spans[i].x0 - m && spans[j].x <= spans[i].x1 + m
    };
    let meet = |i: usize, j: usize| {
        !(spans[i].x1 + m <= spans[j].x0 - m || spans[j].x1 + m <= spans[i].x0 - m)
    };
    let n = spans.len();
    let mut row: Vec<Option<usize>> = vec![None; n];
    for _ in 0..n {
        let unplaced_under = |i: usize| (0..n).filter(|&j| row[j].is_none() && under(i, j)).count();
        let Some(i) = (0..n).filter(|&i| row[i].is_none()).min_by(|&a, &b| {
            unplaced_under(a)
                .cmp(&unplaced_under(b))
                .then(spans[b].x.total_cmp(&spans[a].x))
                .then(a.cmp(&b))
        }) else {
            break;
        };
        let lowest = (0..n)
            .filter(|&j| under(i, j))
            .filter_map(|j| row[j])
            .map(|r| r + 1)
            .max()
            .unwrap_or(0);
        let r = (lowest..)
            .find(|&r| (0..n).all(|j| row[j] != Some(r) || !meet(i, j)))
            .unwrap_or(lowest);
        row[i] = Some(r);
    }
    row.into_iter().map(|r| r.unwrap_or(0)).collect()
}

/// The events of a top panel: each a dotted line from the panel's bottom
/// up into the band above it, to its label's row, and the label beside
/// its top (`<g class="event" data-event data-panel data-row>`).
fn event_marks(
    svg: &mut Svg,
    panel: &Panel,
    events: &[(f64, &str)],
    spans: &[EventSpan],
    rows: &[usize],
) {
    for (((_, name), s), row) in events.iter().zip(spans).zip(rows) {
        let x = s.x;
        // Row r's text sits between these two heights, 3 px above the frame.
        let bottom = panel.y - 3.0 - EVENT_ROW * *row as f64;
        let top = bottom - EVENT_ROW;
        svg.open_g(
            "event",
            &format!(
                r#" data-event="{}" data-panel="{}" data-row="{row}""#,
                esc(name),
                esc(&panel.id)
            ),
        );
        svg.line(
            x,
            panel.y + panel.h,
            x,
            top + 2.0,
            &EVENT_LINE_STYLE.stroke_attrs(0.0),
        );
        let (tx, anchor) = if s.left {
            (x - EVENT_LABEL_GAP, "end")
        } else {
            (x + EVENT_LABEL_GAP, "start")
        };
        svg.text(tx, bottom - 2.5, anchor, EVENT_LABEL_ATTRS, name);
        svg.close_g();
    }
}

/// Where a wind profile comes from; each has its own fixed style, so a
/// series looks the same whichever others are present.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WindSource {
    /// The balloon's measured levels.
    Measured,
    /// The month's mean profile.
    MonthlyMean,
    /// The prepared wind the design flew (MODEL.md §11's blend of the two).
    Prepared,
}

impl WindSource {
    /// The style of the source's series. The prepared wind is the blend of
    /// the other two, so it lies on one or the other almost everywhere: it
    /// is drawn first (underneath), wide and translucent, and the measured
    /// (solid) and mean (dashed) profiles run thin along it.
    pub fn style(self) -> Style {
        match self {
            WindSource::Measured => Style::solid(svg::COLORS[0]),
            WindSource::MonthlyMean => Style {
                dash: "6,4",
                ..Style::solid(svg::COLORS[1])
            },
            WindSource::Prepared => Style {
                width: 6.0,
                opacity: 0.45,
                ..Style::solid(svg::COLORS[2])
            },
        }
    }

    /// Drawing order: the prepared wind first, the measured levels last.
    fn layer(self) -> u8 {
        match self {
            WindSource::Prepared => 0,
            WindSource::MonthlyMean => 1,
            WindSource::Measured => 2,
        }
    }
}

/// A wind profile to plot: north and east components against height above
/// the ellipsoid.
#[derive(Debug, Clone)]
pub struct WindProfile {
    /// Legend label.
    pub label: String,
    /// Where it comes from (its style).
    pub source: WindSource,
    /// Height above the ellipsoid \[m\].
    pub altitude_m: Vec<f64>,
    /// Wind toward north \[m/s\].
    pub north_m_s: Vec<f64>,
    /// Wind toward east \[m/s\].
    pub east_m_s: Vec<f64>,
}

impl WindProfile {
    /// A case's prepared wind table.
    pub fn prepared(label: &str, w: &WindCase) -> WindProfile {
        WindProfile {
            label: label.to_string(),
            source: WindSource::Prepared,
            altitude_m: w.altitude_m.clone(),
            north_m_s: w.north_m_s.clone(),
            east_m_s: w.east_m_s.clone(),
        }
    }

    /// A month's mean profile.
    pub fn mean(label: &str, m: &MonthlyMeanCase) -> WindProfile {
        WindProfile {
            label: label.to_string(),
            source: WindSource::MonthlyMean,
            altitude_m: m.altitude_m.clone(),
            north_m_s: m.wind_north_m_s.clone(),
            east_m_s: m.wind_east_m_s.clone(),
        }
    }

    /// The levels of a measured profile that carry wind, their heights
    /// converted to the ellipsoid as MODEL.md §11 does.
    pub fn measured(label: &str, m: &MeasuredProfile, geoid_undulation_m: f64) -> WindProfile {
        let mut p = WindProfile {
            label: label.to_string(),
            source: WindSource::Measured,
            altitude_m: vec![],
            north_m_s: vec![],
            east_m_s: vec![],
        };
        for l in &m.levels {
            if let (Some(n), Some(e)) = (l.wind_north_m_s, l.wind_east_m_s) {
                p.altitude_m.push(ellipsoidal_height_m(
                    m.height_kind,
                    l.height_m,
                    geoid_undulation_m,
                ));
                p.north_m_s.push(n);
                p.east_m_s.push(e);
            }
        }
        p
    }
}

/// The winds plot: north and east wind \[m/s\] against altitude \[km\]
/// (altitude upward), one series per profile in its source's fixed style
/// ([`WindSource::style`], drawn in [`WindSource`]'s layer order so the
/// prepared wind shows under the others), up to `top_altitude_m`; the
/// legend lists the profiles in the order given.
pub fn winds_svg(title: &str, profiles: &[WindProfile], top_altitude_m: f64) -> String {
    let mut svg = Svg::page(960.0, 720.0, title, "");
    let entries: Vec<LegendEntry<'_>> = profiles
        .iter()
        .map(|p| LegendEntry::line(&p.label, p.source.style()))
        .collect();
    legend(&mut svg, svg::LEGEND_X, svg::LEGEND_Y, &entries);
    let mut drawn: Vec<&WindProfile> = profiles.iter().collect();
    drawn.sort_by_key(|p| p.source.layer());
    let top_km = top_altitude_m / 1000.0;
    let ya = Axis::linear("altitude above the ellipsoid [km]", 0.0, top_km);
    type Comp = fn(&WindProfile) -> &Vec<f64>;
    let comps: [(&str, &str, Comp); 2] = [
        ("north", "North wind", |p| &p.north_m_s),
        ("east", "East wind", |p| &p.east_m_s),
    ];
    for (k, (id, name, comp)) in comps.iter().enumerate() {
        let (lo, hi) = range(profiles.iter().flat_map(|p| {
            p.altitude_m
                .iter()
                .zip(comp(p))
                .filter(|(a, _)| **a <= top_altitude_m)
                .map(|(_, v)| *v)
        }));
        let panel = Panel {
            x: 90.0 + 470.0 * k as f64,
            y: 100.0,
            w: 370.0,
            h: 560.0,
            xa: Axis::linear(&format!("{} (toward) [m/s]", name.to_lowercase()), lo, hi),
            ya: ya.clone(),
            id: (*id).to_string(),
        };
        panel.frame(&mut svg, name);
        for p in &drawn {
            let pts: Vec<(f64, f64)> = p
                .altitude_m
                .iter()
                .zip(comp(p))
                .map(|(a, v)| (*v, a / 1000.0))
                .collect();
            panel.series(&mut svg, &p.label, p.source.style(), &pts);
        }
    }
    svg.finish()
}

/// The section-6 cost on a grid over (launch azimuth, pitch rate), the
/// solution, and the points Powell evaluated, in order.
#[derive(Debug, Clone)]
pub struct DesignSpace {
    /// Grid azimuths \[deg\], increasing.
    pub azimuth_deg: Vec<f64>,
    /// Grid pitch rates \[deg/s\], increasing.
    pub pitch_rate_deg_s: Vec<f64>,
    /// J at `[i_pitch_rate * n_azimuth + i_azimuth]`; 1e30 where the run
    /// failed.
    pub cost: Vec<f64>,
    /// The solution (azimuth \[deg\], pitch rate \[deg/s\]).
    pub solution: [f64; 2],
    /// Every evaluated point and its J, in evaluation order.
    pub path: Vec<([f64; 2], f64)>,
}
/// What a design-space plot is drawn around, from a traced design of
/// `case`: the solution, the evaluated points in order and the window
/// ([`design_space_window`] with half-widths of at least 0.5 deg and
/// 0.02 deg/s, inside the mission's bounds). The CLI and the service both
/// plot this.
pub fn design_space_frame(
    run: crate::engine::design::DesignRun,
    case: &crate::engine::models::case::Case,
) -> DesignSpaceFrame {
    let r = &run.result;
    let sol = [r.solution.launch_azimuth_deg, r.solution.pitch_rate_deg_s];
    let path = run.trace.unwrap_or_default();
    let b = &case.mission.bounds;
    let window = design_space_window(
        sol,
        &path,
        [0.5, 0.02],
        [b.launch_azimuth_deg, b.pitch_rate_deg_s],
    );
    DesignSpaceFrame {
        solution: sol,
        path,
        window,
    }
}

/// [`design_space_frame`]'s answer.
pub struct DesignSpaceFrame {
    /// The design's solution (launch azimuth [deg], pitch rate [deg/s]).
    pub solution: [f64; 2],
    /// The evaluated points and their costs, in order.
    pub path: Vec<([f64; 2], f64)>,
    /// The window over (azimuth, pitch rate).
    pub window: [[f64; 2]; 2],
}

/// The grid window: the box holding the solution and every evaluated point
/// (so the whole Powell path shows), padded by 10% and at least
/// `min_half_width` either side of the solution, inside `bounds`.
pub fn design_space_window(
    solution: [f64; 2],
    path: &[([f64; 2], f64)],
    min_half_width: [f64; 2],
    bounds: [[f64; 2]; 2],
) -> [[f64; 2]; 2] {
    let mut win = [[0.0; 2]; 2];
    for d in 0..2 {
        let (mut lo, mut hi) = (solution[d], solution[d]);
        for (p, _) in path {
            if p[d].is_finite() {
                lo = lo.min(p[d]);
                hi = hi.max(p[d]);
            }
        }
        let pad = 0.1 * (hi - lo);
        lo = (lo - pad).min(solution[d] - min_half_width[d]);
        hi = (hi + pad).max(solution[d] + min_half_width[d]);
        win[d] = [lo.max(bounds[d][0]), hi.min(bounds[d][1])];
    }
    win
}

/// Evaluate J on an `n` x `n` grid over `window` (\[azimuth, pitch rate\]
/// ranges) using `threads` OS threads (rows split between them).
pub fn evaluate_design_space(
    model: &Model,
    window: [[f64; 2]; 2],
    n: usize,
    threads: usize,
    solution: [f64; 2],
    path: Vec<([f64; 2], f64)>,
) -> DesignSpace {
    let n = n.max(2);
    let axis = |w: [f64; 2]| -> Vec<f64> {
        (0..n)
            .map(|i| w[0] + (w[1] - w[0]) * i as f64 / (n - 1) as f64)
            .collect()
    };
    let az = axis(window[0]);
    let pr = axis(window[1]);
    let mut cost = vec![INFEASIBLE; n * n];
    let threads = threads.clamp(1, n);
    let rows_per = n.div_ceil(threads);
    std::thread::scope(|s| {
        for (chunk_i, chunk) in cost.chunks_mut(rows_per * n).enumerate() {
            let (az, pr) = (&az, &pr);
            s.spawn(move || {
                let c = DesignCost::new(model);
                for (k, slot) in chunk.iter_mut().enumerate() {
                    let iy = chunk_i * rows_per + k / n;
                    let ix = k % n;
                    *slot = c.evaluate(az[ix], pr[iy]);
                }
            });
        }
    });
    DesignSpace {
        azimuth_deg: az,
        pitch_rate_deg_s: pr,
        cost,
        solution,
        path,
    }
}

/// log10 J for the contour, infeasible points (J = 1e30) and J = 0 clamped.
fn log_cost(j: f64) -> f64 {
    if j.is_nan() || j >= INFEASIBLE {
        f64::INFINITY
    } else {
        j.max(1e-30).log10()
    }
}

/// Clip a convex polygon with a value per vertex (linear inside) to
/// `value >= level` (`keep_above`) or `value <= level`.
fn clip(poly: &[(f64, f64, f64)], level: f64, keep_above: bool) -> Vec<(f64, f64, f64)> {
    let inside = |v: f64| if keep_above { v >= level } else { v <= level };
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        let (ia, ib) = (inside(a.2), inside(b.2));
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (level - a.2) / (b.2 - a.2);
            out.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), level));
        }
    }
    out
}

/// The design-space plot: log10 J as filled contours (one decade a band;
/// grey where the run fails), the Powell path in evaluation order with its
/// start, and the solution.
pub fn design_space_svg(title: &str, ds: &DesignSpace) -> String {
    let mut svg = Svg::page(900.0, 720.0, title, "");
    let (nx, ny) = (ds.azimuth_deg.len(), ds.pitch_rate_deg_s.len());
    let f: Vec<f64> = ds.cost.iter().map(|j| log_cost(*j)).collect();
    let (flo, fhi) = range(f.iter().copied());
    let (flo, fhi) = if flo.is_finite() {
        (flo.floor(), fhi.ceil().max(flo.floor() + 1.0))
    } else {
        (0.0, 1.0)
    };
    let step = (((fhi - flo) / 12.0).ceil()).max(1.0);
    let nbands = ((fhi - flo) / step).ceil() as usize;
    // Infeasible nodes sit one band above the top so cells touching them
    // shade toward grey rather than dragging the colour scale up to 1e30.
    let f_inf = flo + step * (nbands as f64 + 1.0);
    let fv: Vec<f64> = f
        .iter()
        .map(|v| if v.is_finite() { *v } else { f_inf })
        .collect();
    let band_of = |v: f64| -> usize { (((v - flo) / step).floor().max(0.0) as usize).min(nbands) };
    let band_color = |b: usize| -> String {
        if b >= nbands {
            "#bdbdbd".to_string()
        } else {
            viridis((b as f64 + 0.5) / nbands as f64)
        }
    };
    let xa0 = ds.azimuth_deg.first().copied().unwrap_or(0.0);
    let xa1 = ds.azimuth_deg.last().copied().unwrap_or(1.0);
    let ya0 = ds.pitch_rate_deg_s.first().copied().unwrap_or(0.0);
    let ya1 = ds.pitch_rate_deg_s.last().copied().unwrap_or(1.0);
    let panel = Panel {
        x: 100.0,
        y: 90.0,
        w: 620.0,
        h: 540.0,
        xa: Axis::exact("launch azimuth [deg]", xa0, xa1),
        ya: Axis::exact("initial pitch rate [deg/s]", ya0, ya1),
        id: "design-space".to_string(),
    };
    // The contour first, the frame (grid, ticks) over it.
    svg.open_g(
        "contour",
        &format!(
            r#" data-bands="{nbands}" clip-path="url(#clip-{})" stroke-width="0.6""#,
            panel.id
        ),
    );
    let node = |ix: usize, iy: usize| -> (f64, f64, f64) {
        let (x, y) = panel.map(ds.azimuth_deg[ix], ds.pitch_rate_deg_s[iy]);
        (x, y, fv[iy * nx + ix])
    };
    for iy in 0..ny.saturating_sub(1) {
        for ix in 0..nx.saturating_sub(1) {
            let c = [
                node(ix, iy),
                node(ix + 1, iy),
                node(ix + 1, iy + 1),
                node(ix, iy + 1),
            ];
            let b0 = band_of(c[0].2);
            if c.iter().all(|p| band_of(p.2) == b0) {
                let col = band_color(b0);
                let (x0, x1) = (c[0].0.min(c[2].0), c[0].0.max(c[2].0));
                let (y0, y1) = (c[0].1.min(c[2].1), c[0].1.max(c[2].1));
                svg.rect(
                    x0,
                    y0,
                    x1 - x0,
                    y1 - y0,
                    &format!(r#"fill="{col}" stroke="{col}""#),
                );
                continue;
            }
            for tri in [[c[0], c[1], c[2]], [c[0], c[2], c[3]]] {
                let lo_b = tri.iter().map(|p| band_of(p.2)).min().unwrap_or(0);
                let hi_b = tri.iter().map(|p| band_of(p.2)).max().unwrap_or(0);
                for b in lo_b..=hi_b {
                    let mut poly = tri.to_vec();
                    if b > 0 {
                        poly = clip(&poly, flo + step * b as f64, true);
                    }
                    if b < nbands {
                        poly = clip(&poly, flo + step * (b + 1) as f64, false);
                    }
                    if poly.len() >= 3 {
                        let col = band_color(b);
                        let pts: Vec<(f64, f64)> = poly.iter().map(|p| (p.0, p.1)).collect();
                        svg.polygon(&pts, &format!(r#"fill="{col}" stroke="{col}""#));
                    }
                }
            }
        }
    }
    svg.close_g();
    panel.frame(&mut svg, "");
    // The colour bar: one box per band, labelled in decades.
    let (bx, by, bw, bh) = (760.0, 90.0, 22.0, 540.0);
    svg.open_g("colorbar", &format!(r#" data-bands="{nbands}""#));
    let bands_drawn = nbands + 1;
    for b in 0..bands_drawn {
        let y = by + bh - bh * (b + 1) as f64 / bands_drawn as f64;
        let col = band_color(b);
        svg.rect(
            bx,
            y,
            bw,
            bh / bands_drawn as f64,
            &format!(r##"fill="{col}" stroke="#333333" stroke-width="0.5""##),
        );
        let label = if b == nbands {
            "run fails".to_string()
        } else {
            format!("1e{}", (flo + step * b as f64) as i64)
        };
        svg.text(
            bx + bw + 6.0,
            if b == nbands {
                y + bh / bands_drawn as f64 / 2.0 + 4.0
            } else {
                y + bh / bands_drawn as f64 + 4.0
            },
            "start",
            r#" class="tick" font-size="11""#,
            &label,
        );
    }
    svg.text(
        bx + bw + 6.0,
        by + bh / bands_drawn as f64 + 4.0,
        "start",
        r#" class="tick" font-size="11""#,
        &format!("1e{}", (flo + step * nbands as f64) as i64),
    );
    svg.text_upward(
        bx - 10.0,
        by + bh / 2.0,
        "middle",
        r#" class="axis-label" font-size="11""#,
        "J = squared relative miss of the hdot and heading targets at separation, log scale [-]",
    );
    svg.close_g();
    svg.text(
        panel.x,
        svg.height() - 16.0,
        "start",
        r##" class="note" font-size="11" fill="#555555""##,
        "J = w_h ((hdot - hdot_d)/hdot_d)² + w_psi (heading error/psi_d)² at separation (docs/MODEL.md §6); 1e30 where the run fails",
    );
    // The Powell path, in order, then its start and the solution.
    let pts: Vec<(f64, f64)> = ds.path.iter().map(|(p, _)| (p[0], p[1])).collect();
    panel.series(&mut svg, "Powell path", Style::solid("#ffffff"), &pts);
    svg.open_g(
        "path-points",
        &format!(
            r#" data-count="{}" clip-path="url(#clip-{})""#,
            pts.len(),
            panel.id
        ),
    );
    let mut o = String::new();
    for (i, (x, y)) in pts.iter().enumerate() {
        let (cx, cy) = panel.map(*x, *y);
        let _ = write!(
            o,
            r#"<circle cx="{}" cy="{}" r="2.5" {PATH_POINT}><title>{} </title></circle>"#,
            px(cx),
            px(cy),
            i + 1
        );
        o.push('\n');
    }
    svg.raw(o.trim_end());
    svg.close_g();
    if let Some((x0, y0)) = pts.first() {
        let (cx, cy) = panel.map(*x0, *y0);
        svg.open_g("start", "");
        svg.square(
            cx,
            cy,
            5.0,
            r##"fill="none" stroke="#ffffff" stroke-width="2""##,
        );
        svg.close_g();
    }
    let (sx, sy) = panel.map(ds.solution[0], ds.solution[1]);
    svg.open_g("solution", "");
    svg.cross(sx, sy, 7.0, SOLUTION);
    svg.close_g();
    // The legend's keys are the marks as drawn; the start's square is grey
    // there, since it is white on the contour.
    let path_label = format!("Powell path ({} evaluations, in order)", pts.len());
    let solution_label = format!(
        "solution ({:.4} deg, {:.4} deg/s)",
        ds.solution[0], ds.solution[1]
    );
    legend(
        &mut svg,
        100.0,
        62.0,
        &[
            LegendEntry {
                label: &path_label,
                key: Key::Points { style: PATH_POINT },
            },
            LegendEntry {
                label: "initial guess",
                key: Key::Square {
                    style: r##"fill="none" stroke="#555555" stroke-width="2""##,
                },
            },
            LegendEntry {
                label: &solution_label,
                key: Key::Cross { style: SOLUTION },
            },
        ],
    );
    svg.finish()
}

/// Attributes of a point of the design-space plot's Powell path.
const PATH_POINT: &str = r##"fill="#d55e00" stroke="#000000" stroke-width="0.5""##;

/// Attributes of the lines of the design-space plot's solution cross.
const SOLUTION: &str = r##"stroke="#e41a1c" stroke-width="3""##;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_a_triangle_to_a_band() {
        let tri = [(0.0, 0.0, 0.0), (1.0, 0.0, 2.0), (0.0, 1.0, 2.0)];
        let above = clip(&tri, 1.0, true);
        assert_eq!(above.len(), 4);
        let below = clip(&tri, 1.0, false);
        assert_eq!(below.len(), 3);
    }

    #[test]
    fn window_covers_the_path_inside_the_bounds() {
        let w = design_space_window(
            [88.0, 0.5],
            &[([80.0, 0.4], 1.0), ([89.0, 0.9], 1.0)],
            [0.5, 0.05],
            [[85.0, 95.0], [0.0, 1.0]],
        );
        assert!((w[0][0] - 85.0).abs() < 1e-12);
        assert!(w[0][1] > 89.0 && w[1][0] < 0.4 && w[1][1] > 0.9 && w[1][1] <= 1.0);
    }
}

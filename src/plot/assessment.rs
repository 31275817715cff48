//! The assessment plot: a table's flights (the design environment, then
//! the newer balloon it is judged on) with the decision drawn over them.
//!
//! Two inputs, both stored with the assessment so that the plot is drawn
//! again from the store at any time, the same bytes:
//! - an [`AssessmentFigure`]: each flight's curves as drawn (decimated to
//!   at most 1500 samples), its max q, separation and engine-out
//!   times — made once, by [`AssessmentFigure::of`], from the flights;
//! - the flight's [`LoadVerdict`], the very value the assessment stores as
//!   its `load_verdict`. The plot draws its limits, ranges and judged peaks
//!   from it and never looks for a peak of its own, so the plot and the
//!   verdict cannot disagree.
//!
//! What it marks, for machines as well as people:
//! - the title ends with the verdict (`… — GO`, `… — NO-GO`, `… — not
//!   judged`), and `<text class="verdict" data-verdict="…">` gives every
//!   indicator's judged peak, limit and margin;
//! - in each panel (`alpha_t`, `q_alpha_t`, `q_beta`), the limit is
//!   `<g class="limit" data-indicator="…" data-value="…" data-from-s="…"
//!   data-to-s="…">`: a line at the limit from the first to the last
//!   sample the verdict judged (its `range_time_s`), over a shaded band;
//! - the judged peak is `<g class="peak" data-indicator="…" data-series="…"
//!   data-time-s="…" data-value="…" data-within="true|false">`, a circle
//!   at the verdict's own value and time;
//! - max q, separation and the engine out (when a flight has one) are
//!   `<g class="event" data-event="max_q|separation|engine_out">` lines.
//!
//! q·alpha_t and q·|beta| are drawn, and their `data-` values written, in
//! kPa·deg (the verdict's Pa·deg / 1000).

use serde::{Deserialize, Serialize};

use super::svg::{self, esc, legend, px, Key, LegendEntry, Panel, Style, Svg, SOLID_THEN_DASHED};
use super::{range, MAX_POINTS};
use crate::engine::flight::fly::{FlightReport, FlightSample};
use crate::engine::flight::verdict::{IndicatorVerdict, LoadVerdict, RangeQuantity, Verdict};

/// A flight to plot in an assessment and its legend label.
pub struct LabelledFlight<'a> {
    /// Legend label (e.g. "design environment (B-0412)").
    pub label: String,
    /// The flight.
    pub report: &'a FlightReport,
}

/// What the assessment plot draws of one flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureFlight {
    /// Legend label.
    pub label: String,
    /// Time since liftoff of each drawn sample \[s\].
    pub time_s: Vec<f32>,
    /// alpha_t \[deg\].
    pub alpha_total_deg: Vec<f32>,
    /// q·alpha_t \[kPa·deg\].
    pub q_alpha_total_kpa_deg: Vec<f32>,
    /// q·|beta| \[kPa·deg\].
    pub q_beta_kpa_deg: Vec<f32>,
    /// Time of max q \[s\].
    pub max_q_time_s: f64,
    /// Max q \[kPa\].
    pub max_q_kpa: f64,
    /// Time of separation \[s\].
    pub separation_time_s: f64,
    /// Time of the engine out, when the flight had one \[s\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine_out_time_s: Option<f64>,
}

/// What the assessment plot draws apart from the verdict (see the module
/// doc): stored with the assessment as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssessmentFigure {
    /// The plot's title (the verdict is added after it).
    pub title: String,
    /// The flights, the design environment first.
    pub flights: Vec<FigureFlight>,
    /// The flight the verdict judges (an index into `flights`).
    pub judged: usize,
}

impl AssessmentFigure {
    /// The figure of `flights`, the verdict being of `flights[judged]`.
    /// Every step boundary is thousands of samples; a stride keeps at most
    /// 1500 (and the last) without visible change: the judged
    /// peaks are drawn from the verdict, not from these curves.
    pub fn of(title: &str, flights: &[LabelledFlight<'_>], judged: usize) -> AssessmentFigure {
        let flights = flights
            .iter()
            .map(|f| {
                let hist = &f.report.history;
                let stride = hist.len().div_ceil(MAX_POINTS).max(1);
                let mut drawn: Vec<&FlightSample> = hist.iter().step_by(stride).collect();
                if let Some(last) = hist.last().filter(|_| (hist.len() - 1) % stride != 0) {
                    drawn.push(last);
                }
                // f32: 7 significant digits, far finer than a pixel, and
                // half the stored size.
                let col = |g: &dyn Fn(&FlightSample) -> f64| -> Vec<f32> {
                    drawn.iter().map(|s| g(s) as f32).collect()
                };
                let q = &f.report.peaks.dynamic_pressure_pa;
                FigureFlight {
                    label: f.label.clone(),
                    time_s: col(&|s| s.time_since_liftoff_s),
                    alpha_total_deg: col(&|s| s.alpha_total_deg),
                    q_alpha_total_kpa_deg: col(&|s| s.q_alpha_total_pa_deg / 1000.0),
                    q_beta_kpa_deg: col(&|s| s.dynamic_pressure_pa * s.beta_deg.abs() / 1000.0),
                    max_q_time_s: q.time_since_liftoff_s,
                    max_q_kpa: q.value / 1000.0,
                    separation_time_s: f.report.separation.time_since_liftoff_s,
                    engine_out_time_s: f.report.engine_out.as_ref().map(|e| e.since_liftoff_s),
                }
            })
            .collect();
        AssessmentFigure {
            title: title.to_string(),
            flights,
            judged,
        }
    }
}

/// Colour of the limits, the over-limit peaks and NO-GO.
const LIMIT_COLOR: &str = "#c0392b";
/// Colour of GO.
const GO_COLOR: &str = "#1e7b34";
/// Colour of the engine-out line.
const ENGINE_OUT_COLOR: &str = "#6a1b9a";

/// A panel of the plot: which indicator, its axis label and unit, the
/// scale from the verdict's unit to the plot's, and its curve.
struct PanelSpec {
    id: &'static str,
    indicator: &'static str,
    name: &'static str,
    title: &'static str,
    ylabel: &'static str,
    unit: &'static str,
    scale: f64,
    decimals: usize,
    curve: fn(&FigureFlight) -> &[f32],
}

fn q_alpha_curve(f: &FigureFlight) -> &[f32] {
    &f.q_alpha_total_kpa_deg
}

fn q_beta_curve(f: &FigureFlight) -> &[f32] {
    &f.q_beta_kpa_deg
}

fn alpha_curve(f: &FigureFlight) -> &[f32] {
    &f.alpha_total_deg
}

const PANELS: [PanelSpec; 3] = [
    PanelSpec {
        id: "q_alpha_t",
        indicator: "q_alpha_total_pa_deg",
        name: "q·alpha_t",
        title: "Load indicator q·alpha_t",
        ylabel: "q·alpha_t [kPa·deg]",
        unit: "kPa·deg",
        scale: 1000.0,
        decimals: 2,
        curve: q_alpha_curve,
    },
    PanelSpec {
        id: "q_beta",
        indicator: "q_beta_pa_deg",
        name: "q·|beta|",
        title: "Load indicator q·|beta|",
        ylabel: "q·|beta| [kPa·deg]",
        unit: "kPa·deg",
        scale: 1000.0,
        decimals: 2,
        curve: q_beta_curve,
    },
    PanelSpec {
        id: "alpha_t",
        indicator: "alpha_total_deg",
        name: "alpha_t",
        title: "Total angle of attack alpha_t",
        ylabel: "alpha_t [deg]",
        unit: "deg",
        scale: 1.0,
        decimals: 3,
        curve: alpha_curve,
    },
];

/// The verdict's word for the title.
fn verdict_word(verdict: Option<&LoadVerdict>) -> &'static str {
    match verdict.map(|v| v.verdict) {
        Some(Verdict::Go) => "GO",
        Some(Verdict::NoGo) => "NO-GO",
        None => "not judged",
    }
}

/// "Mach 0.8–2.0" or "Δh 8.0–15.0 km": an indicator's range.
fn range_text(i: &IndicatorVerdict) -> String {
    match i.range_quantity {
        RangeQuantity::Mach => format!("Mach {}–{}", i.range[0], i.range[1]),
        RangeQuantity::DeltaAltitudeM => format!(
            "Δh {:.1}–{:.1} km",
            i.range[0] / 1000.0,
            i.range[1] / 1000.0
        ),
    }
}

/// One indicator's judged peak, limit and margin, for the verdict line.
fn indicator_text(p: &PanelSpec, i: &IndicatorVerdict) -> String {
    let d = p.decimals;
    match (i.peak, i.margin_pct) {
        (Some(peak), Some(m)) => format!(
            "{} {:.d$} of {:.d$} {} at {:.1} s (margin {m:+.1} %)",
            p.name,
            peak.value / p.scale,
            i.limit / p.scale,
            p.unit,
            peak.time_since_liftoff_s
        ),
        _ => format!(
            "{} never in its range ({}): not checked",
            p.name,
            range_text(i)
        ),
    }
}

fn indicator_of<'v>(verdict: Option<&'v LoadVerdict>, name: &str) -> Option<&'v IndicatorVerdict> {
    verdict?.indicators.iter().find(|i| i.indicator == name)
}

/// The assessment plot of `figure` with `verdict` (the judged flight's
/// stored verdict; `None`: no limits to judge against), three panels
/// against time since liftoff: q·alpha_t, q·|beta| and alpha_t (see the
/// module doc for what each marks).
pub fn assessment_svg(figure: &AssessmentFigure, verdict: Option<&LoadVerdict>) -> String {
    let word = verdict_word(verdict);
    let mut svg = Svg::page(960.0, 1040.0, &format!("{} — {word}", figure.title), "");
    let judged = figure.flights.get(figure.judged);
    let judged_label = judged.map_or("", |f| f.label.as_str());
    // The verdict line: the word, then each indicator's judged peak.
    let color = match verdict.map(|v| v.verdict) {
        Some(Verdict::Go) => GO_COLOR,
        Some(Verdict::NoGo) => LIMIT_COLOR,
        None => "#555555",
    };
    let details: Vec<String> = match verdict {
        Some(v) => PANELS
            .iter()
            .filter_map(|p| indicator_of(Some(v), p.indicator).map(|i| indicator_text(p, i)))
            .collect(),
        None => vec!["no load limits to judge against".to_string()],
    };
    svg.text(
        480.0,
        50.0,
        "middle",
        &format!(
            r#" class="verdict" data-verdict="{word}" data-series="{}" font-size="13" font-weight="bold" fill="{color}""#,
            esc(judged_label)
        ),
        &format!("{word} on {judged_label}"),
    );
    svg.text(
        480.0,
        70.0,
        "middle",
        r##" class="verdict-detail" font-size="11" fill="#333333""##,
        &details.join(" · "),
    );
    let mut entries: Vec<LegendEntry<'_>> = figure
        .flights
        .iter()
        .enumerate()
        .map(|(i, f)| LegendEntry::line(&f.label, Style::nth(i, &SOLID_THEN_DASHED)))
        .collect();
    entries.push(LegendEntry::line(
        "limit over the range judged",
        Style::solid(LIMIT_COLOR),
    ));
    entries.push(LegendEntry {
        label: "judged peak",
        key: Key::Points {
            style: r##"fill="none" stroke="#333333" stroke-width="1.5""##,
        },
    });
    legend(&mut svg, svg::LEGEND_X, 96.0, &entries);

    let (tlo, thi) = range(
        figure
            .flights
            .iter()
            .flat_map(|f| f.time_s.iter().map(|&t| f64::from(t))),
    );
    let xa = svg::Axis::linear("time since liftoff [s]", tlo.min(0.0), thi);
    for (k, p) in PANELS.iter().enumerate() {
        let ind = indicator_of(verdict, p.indicator);
        let limit = ind.map(|i| i.limit / p.scale);
        let (_, curves_hi) = range(
            figure
                .flights
                .iter()
                .flat_map(|f| (p.curve)(f).iter().map(|&v| f64::from(v))),
        );
        let peak_hi = ind.and_then(|i| i.peak).map(|pk| pk.value / p.scale);
        let yhi = [Some(curves_hi), limit, peak_hi]
            .into_iter()
            .flatten()
            .filter(|v| v.is_finite())
            .fold(0.0_f64, f64::max);
        let panel = Panel {
            x: 90.0,
            y: 150.0 + 300.0 * k as f64,
            w: 830.0,
            h: 220.0,
            xa: xa.clone(),
            // Headroom for the labels above the limit and the peak.
            ya: svg::Axis::linear(p.ylabel, 0.0, if yhi > 0.0 { yhi * 1.3 } else { 1.0 }),
            id: p.id.to_string(),
        };
        panel.frame(&mut svg, p.title);
        if let Some(i) = ind {
            limit_line(&mut svg, &panel, p, i);
        }
        for (n, f) in figure.flights.iter().enumerate() {
            let pts: Vec<(f64, f64)> = f
                .time_s
                .iter()
                .zip((p.curve)(f))
                .map(|(&t, &v)| (f64::from(t), f64::from(v)))
                .collect();
            panel.series(&mut svg, &f.label, Style::nth(n, &SOLID_THEN_DASHED), &pts);
        }
        if let Some(i) = ind {
            judged_peak(&mut svg, &panel, p, i, judged_label);
        }
        flight_markers(&mut svg, &panel, &figure.flights, k == 0);
    }
    svg.finish()
}

/// The limit as a line over the times the verdict judged, on a shaded
/// band (see the module doc).
fn limit_line(svg: &mut Svg, panel: &Panel, p: &PanelSpec, i: &IndicatorVerdict) {
    let limit = i.limit / p.scale;
    let label = format!(
        "limit {:.d$} {} ({})",
        limit,
        p.unit,
        range_text(i),
        d = p.decimals.min(1)
    );
    let Some([t0, t1]) = i.range_time_s else {
        // Never in range (or a verdict stored before the range's times
        // were): the limit is named, not drawn over times it did not judge.
        svg.text(
            panel.x + 8.0,
            panel.y + 16.0,
            "start",
            &format!(
                r#" class="limit-note" data-indicator="{}" font-size="11" fill="{LIMIT_COLOR}""#,
                p.indicator
            ),
            &format!("{label}: no sample judged in the range"),
        );
        return;
    };
    svg.open_g(
        "limit",
        &format!(
            r#" data-indicator="{}" data-panel="{}" data-value="{}" data-from-s="{}" data-to-s="{}""#,
            p.indicator,
            esc(&panel.id),
            px(limit),
            px(t0),
            px(t1)
        ),
    );
    let (x0, y) = panel.map(t0, limit);
    let (x1, _) = panel.map(t1, limit);
    svg.rect(
        x0,
        panel.y,
        (x1 - x0).max(1.0),
        panel.h,
        &format!(r#"class="limit-range" fill="{LIMIT_COLOR}" fill-opacity="0.07" stroke="none""#),
    );
    svg.line(
        x0,
        y,
        x1,
        y,
        &format!(r#"stroke="{LIMIT_COLOR}" stroke-width="2""#),
    );
    svg.text(
        x0 + 4.0,
        y - 5.0,
        "start",
        &format!(
            r##" class="limit-label" font-size="11" fill="{LIMIT_COLOR}" stroke="#ffffff" stroke-width="3" paint-order="stroke""##
        ),
        &label,
    );
    svg.close_g();
}

/// The verdict's own peak of an indicator, on the judged flight.
fn judged_peak(svg: &mut Svg, panel: &Panel, p: &PanelSpec, i: &IndicatorVerdict, series: &str) {
    let Some(peak) = i.peak else {
        return;
    };
    let (t, v) = (peak.time_since_liftoff_s, peak.value / p.scale);
    let color = if i.within_limit {
        GO_COLOR
    } else {
        LIMIT_COLOR
    };
    svg.open_g(
        "peak",
        &format!(
            r#" data-indicator="{}" data-panel="{}" data-series="{}" data-time-s="{}" data-value="{}" data-within="{}""#,
            p.indicator,
            esc(&panel.id),
            esc(series),
            px(t),
            px(v),
            i.within_limit
        ),
    );
    let (x, y) = panel.map(t, v);
    svg.circle(
        x,
        y,
        5.0,
        &format!(r#"fill="none" stroke="{color}" stroke-width="2""#),
    );
    let text = format!(
        "judged peak {v:.d$} {} at {t:.1} s, margin {:+.1} %",
        p.unit,
        i.margin_pct.unwrap_or(f64::NAN),
        d = p.decimals
    );
    // On the left of the marker in the panel's right third, so it stays
    // inside the frame.
    let (tx, anchor) = if x > panel.x + 0.66 * panel.w {
        (x - 9.0, "end")
    } else {
        (x + 9.0, "start")
    };
    // Away from the limit line: above a peak over it, below one within.
    let ty = if i.within_limit { y + 16.0 } else { y - 9.0 };
    svg.text(
        tx,
        ty,
        anchor,
        &format!(
            r##" font-size="11" font-weight="bold" fill="{color}" stroke="#ffffff" stroke-width="3" paint-order="stroke""##
        ),
        &text,
    );
    svg.close_g();
}

/// The max-q, separation and engine-out lines of each flight in a panel,
/// labelled (`labelled`) in rows that do not overprint.
fn flight_markers(svg: &mut Svg, panel: &Panel, flights: &[FigureFlight], labelled: bool) {
    struct Mark {
        time_s: f64,
        event: &'static str,
        label: String,
        series: usize,
    }
    let mut marks: Vec<Mark> = Vec::new();
    for (i, f) in flights.iter().enumerate() {
        marks.push(Mark {
            time_s: f.max_q_time_s,
            event: "max_q",
            label: format!("max q {:.1} kPa", f.max_q_kpa),
            series: i,
        });
        marks.push(Mark {
            time_s: f.separation_time_s,
            event: "separation",
            label: "separation".to_string(),
            series: i,
        });
        if let Some(t) = f.engine_out_time_s {
            marks.push(Mark {
                time_s: t,
                event: "engine_out",
                label: format!("engine out {t:.1} s"),
                series: i,
            });
        }
    }
    marks.retain(|m| m.time_s >= panel.xa.min && m.time_s <= panel.xa.max);
    marks.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    let at: Vec<(f64, f64)> = marks
        .iter()
        .map(|m| {
            (
                panel.map(m.time_s, panel.ya.min).0,
                svg::text_width(&m.label, svg::EVENT_FONT),
            )
        })
        .collect();
    let rows = panel.label_rows(&at, 3.0);
    for ((m, (x, _)), row) in marks.iter().zip(&at).zip(rows) {
        let color = if m.event == "engine_out" {
            ENGINE_OUT_COLOR
        } else {
            Style::nth(m.series, &SOLID_THEN_DASHED).color
        };
        svg.open_g(
            "event",
            &format!(
                r#" data-event="{}" data-panel="{}" data-series="{}" data-time-s="{}""#,
                m.event,
                esc(&panel.id),
                esc(&flights[m.series].label),
                px(m.time_s)
            ),
        );
        let attrs = format!(
            r##" class="event-label" font-size="10" fill="{color}" stroke="#ffffff" stroke-width="3" paint-order="stroke""##
        );
        let label = svg::LineLabel {
            text: &m.label,
            attrs: &attrs,
            gap: 3.0,
            first_row: 12.0,
            row_height: 11.0,
            row,
        };
        let style = if m.event == "engine_out" {
            format!(r#"stroke="{color}" stroke-width="1.5" stroke-dasharray="6,3""#)
        } else {
            format!(r#"stroke="{color}" stroke-width="1" stroke-dasharray="2,3""#)
        };
        panel.vline(svg, *x, &style, labelled.then_some(&label));
        svg.close_g();
    }
}

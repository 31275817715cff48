//! SVG plots of a Monte Carlo set (docs/MODEL.md §13.2): the iteration-count histogram
//! (the CHANGO paper's Figure 6), the separation errors of every case, and
//! the distribution of the second-wind flights' peak loads.
//!
//! The conventions are those of the other plots ([`super`]): pure functions
//! of their inputs returning deterministic SVG text, axes as
//! `<g class="axis x|y">`, each series one
//! `<g class="series" data-series="…" data-panel="…">`, legend entries
//! `<g class="legend-entry">`. Colours are by convergence everywhere:
//! cases whose design converged in `COLORS[0]`, the others in `COLORS[1]`,
//! in series named `converged` and `not converged`. In addition, for
//! machines:
//! - a histogram's bars are outlined, one `<rect class="bar">` per bin in
//!   `<g class="bars">`, with `data-count` and `data-converged` (and
//!   `data-iterations`, or the bin's `data-lo`/`data-hi`); the filled,
//!   stacked segments are the series;
//! - scatter markers carry `data-case` (the case index), `data-x`/`data-y`
//!   (the errors in SI units, unscaled) and `data-pinned="true"` when drawn
//!   on the frame because they lie outside the axes;
//! - percentile markers are `<g class="percentile" data-percentile="p50"
//!   data-value="…">`;
//! - a panel with nothing to show says so in a `<text class="no-data">`.
//!
//! Outcomes are taken in case-index order whatever order they come in, so
//! a set's plots do not depend on which thread finished first.

use std::fmt::Write as _;

use super::range;
use super::svg::{
    esc, legend, px, Axis, LegendEntry, LineLabel, Panel, Style, Svg, COLORS, LEGEND_X, LEGEND_Y,
};
use crate::engine::flight::verdict::{IndicatorVerdict, RangeQuantity};
use crate::engine::montecarlo::{CaseFlight, CaseOutcome, Percentiles, Summary};

/// Series of cases whose design converged.
const CONVERGED: &str = "converged";
/// Series of cases whose design did not converge.
const NOT_CONVERGED: &str = "not converged";

/// Fewest bins of a peak histogram (fewer only with fewer values).
const MIN_BINS: usize = 5;
/// Most bins of a peak histogram.
const MAX_BINS: usize = 40;

/// A number for a `data-` attribute: shortest round-trip form, so tiny
/// design errors (1e-5) keep their digits where `px` would print 0.
fn num(v: f64) -> String {
    format!("{v:e}")
}

fn color_of(converged: bool) -> &'static str {
    if converged {
        COLORS[0]
    } else {
        COLORS[1]
    }
}

/// The legend of the convergence series actually drawn.
fn convergence_legend(svg: &mut Svg, converged: bool, not_converged: bool) {
    let mut entries = Vec::new();
    if converged {
        entries.push(LegendEntry::line(CONVERGED, Style::solid(color_of(true))));
    }
    if not_converged {
        entries.push(LegendEntry::line(
            NOT_CONVERGED,
            Style::solid(color_of(false)),
        ));
    }
    legend(svg, LEGEND_X, LEGEND_Y, &entries);
}

fn no_data(svg: &mut Svg, panel: &Panel, message: &str) {
    svg.text(
        panel.x + panel.w / 2.0,
        panel.y + panel.h / 2.0,
        "middle",
        &format!(
            r##" class="no-data" data-panel="{}" font-size="14" fill="#888888""##,
            esc(&panel.id)
        ),
        message,
    );
}

/// A histogram bar: a data range on x, stacked counts on y.
struct Bar {
    x0: f64,
    x1: f64,
    converged: u32,
    not_converged: u32,
    /// Extra attributes of the outline (with a leading space).
    attrs: String,
}

/// The stacked bars of a histogram: converged below, not converged above
/// (one series each, drawn only when not empty), then each bar's outline
/// with its data and, if `label_counts`, its total count above it.
fn stacked_bars(svg: &mut Svg, panel: &Panel, bars: &[Bar], label_counts: bool) {
    for converged in [true, false] {
        let part = |b: &Bar| -> (u32, u32) {
            if converged {
                (0, b.converged)
            } else {
                (b.converged, b.converged + b.not_converged)
            }
        };
        if bars.iter().all(|b| part(b).0 == part(b).1) {
            continue;
        }
        svg.open_g(
            "series",
            &format!(
                r#" data-series="{}" data-panel="{}" fill="{}" clip-path="url(#clip-{})""#,
                if converged { CONVERGED } else { NOT_CONVERGED },
                esc(&panel.id),
                color_of(converged),
                esc(&panel.id)
            ),
        );
        for b in bars {
            let (lo, hi) = part(b);
            if hi == lo {
                continue;
            }
            let (xa, ya) = panel.map(b.x0, f64::from(hi));
            let (xb, yb) = panel.map(b.x1, f64::from(lo));
            svg.rect(
                xa,
                ya,
                xb - xa,
                yb - ya,
                &format!(r#"data-count="{}""#, hi - lo),
            );
        }
        svg.close_g();
    }
    svg.open_g(
        "bars",
        &format!(
            r#" data-panel="{}" data-bins="{}""#,
            esc(&panel.id),
            bars.len()
        ),
    );
    for b in bars {
        let n = b.converged + b.not_converged;
        let (xa, ya) = panel.map(b.x0, f64::from(n));
        let (xb, yb) = panel.map(b.x1, 0.0);
        svg.rect(
            xa,
            ya,
            xb - xa,
            yb - ya,
            &format!(
                r##"class="bar"{} data-count="{n}" data-converged="{}" fill="none" stroke="#333333" stroke-width="0.8""##,
                b.attrs, b.converged
            ),
        );
        if label_counts {
            let label = n.to_string();
            let mid = (xa + xb) / 2.0;
            // 6 px a digit (no font metrics): turn the label upright when
            // it is wider than its bar.
            if 6.0 * label.len() as f64 > (xb - xa) + 2.0 {
                svg.text_upward(
                    mid + 3.5,
                    ya - 4.0,
                    "start",
                    r#" class="count" font-size="10""#,
                    &label,
                );
            } else {
                svg.text(
                    mid,
                    ya - 4.0,
                    "middle",
                    r#" class="count" font-size="10""#,
                    &label,
                );
            }
        }
    }
    svg.close_g();
}

/// `part` of `whole` as a percentage with one decimal, rounded down, so
/// that only all of them reads "100.0%" (1999 of 2000 is "99.9%", not the
/// "100.0%" that rounding to nearest gives); "0.0%" when `whole` is 0.
pub fn percent_floor(part: u32, whole: u32) -> String {
    let tenths = if whole == 0 {
        0
    } else {
        u64::from(part) * 1000 / u64::from(whole)
    };
    format!("{}.{}%", tenths / 10, tenths % 10)
}

/// The iteration-count histogram (the CHANGO paper's Figure 6): one bar
/// per iteration count in `summary.iteration_histogram` (Powell iterations
/// or Newton steps, designed cases only), its converged and not-converged
/// designs stacked, each bar labelled with its count; the set's totals at
/// the top right. The x axis covers at least five iteration counts so a
/// single bar does not fill the panel.
pub fn iteration_histogram_svg(title: &str, summary: &Summary) -> String {
    let mut svg = Svg::page(
        960.0,
        560.0,
        title,
        &format!(
            "{} cases recorded, {} designed, {} converged ({}), {} solver",
            summary.recorded,
            summary.designed,
            summary.converged,
            percent_floor(summary.converged, summary.recorded),
            summary.spec.solver.as_str()
        ),
    );
    let bins = &summary.iteration_histogram;
    let bars: Vec<Bar> = bins
        .iter()
        .map(|b| Bar {
            x0: f64::from(b.iterations) - 0.4,
            x1: f64::from(b.iterations) + 0.4,
            converged: b.converged.min(b.count),
            not_converged: b.count.saturating_sub(b.converged),
            attrs: format!(r#" data-iterations="{}""#, b.iterations),
        })
        .collect();
    convergence_legend(
        &mut svg,
        bars.iter().any(|b| b.converged > 0),
        bars.iter().any(|b| b.not_converged > 0),
    );
    let (lo, hi) = range(bins.iter().map(|b| f64::from(b.iterations)));
    let (lo, hi) = if lo.is_finite() {
        (lo - 0.5, hi + 0.5)
    } else {
        (-0.5, 4.5)
    };
    let top = bins.iter().map(|b| b.count).max().unwrap_or(0);
    let panel = Panel {
        x: 90.0,
        y: 100.0,
        w: 830.0,
        h: 380.0,
        xa: Axis::exact(
            "iterations (Powell iterations or Newton steps) [count]",
            lo,
            hi.max(lo + 5.0),
        ),
        ya: Axis::linear("designs [count]", 0.0, (f64::from(top) * 1.12).max(5.0)),
        id: "iterations".to_string(),
    };
    panel.frame(&mut svg, "Iterations per design");
    if bars.is_empty() {
        no_data(&mut svg, &panel, "no data: no case has a design");
    } else {
        stacked_bars(&mut svg, &panel, &bars, true);
    }
    svg.finish()
}

/// One case's separation errors.
struct ErrorPoint {
    case: u32,
    /// hdot - hdot_d \[m/s\].
    altitude_rate_m_s: f64,
    /// wrap180(psi - psi_d) \[deg\].
    heading_deg: f64,
    converged: bool,
}

/// The multiple of the unit (1, milli, micro, nano) that shows `max_abs`
/// as at least 0.1 of it (the largest such), and its prefix: 0.5 deg stays
/// in deg, 2e-5 deg is 20 µdeg.
fn prefix(max_abs: f64) -> (f64, &'static str) {
    const STEPS: [(f64, &str); 4] = [(1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n")];
    if !(max_abs.is_finite() && max_abs > 0.0) {
        return STEPS[0];
    }
    STEPS
        .iter()
        .copied()
        .find(|(f, _)| max_abs >= 0.1 * *f)
        .unwrap_or(STEPS[3])
}

/// A data range widened to hold zero (the target).
fn with_zero((lo, hi): (f64, f64)) -> (f64, f64) {
    if lo.is_finite() {
        (lo.min(0.0), hi.max(0.0))
    } else {
        (-1.0, 1.0)
    }
}

/// One scatter panel of signed separation errors; see
/// [`separation_error_scatter_svg`] for the axes' rule.
fn error_panel(svg: &mut Svg, frame: (f64, f64), id: &str, title: &str, pts: &[ErrorPoint]) {
    let fit: Vec<&ErrorPoint> = if pts.iter().any(|p| p.converged) {
        pts.iter().filter(|p| p.converged).collect()
    } else {
        pts.iter().collect()
    };
    let (xlo, xhi) = with_zero(range(fit.iter().map(|p| p.altitude_rate_m_s)));
    let (ylo, yhi) = with_zero(range(fit.iter().map(|p| p.heading_deg)));
    let (fx, ux) = prefix(xlo.abs().max(xhi.abs()));
    let (fy, uy) = prefix(ylo.abs().max(yhi.abs()));
    let panel = Panel {
        x: frame.0,
        y: frame.1,
        w: 370.0,
        h: 360.0,
        xa: Axis::linear(
            &format!("altitude-rate error [{ux}m/s]"),
            xlo / fx,
            xhi / fx,
        ),
        ya: Axis::linear(&format!("heading error [{uy}deg]"), ylo / fy, yhi / fy),
        id: id.to_string(),
    };
    panel.frame(svg, title);
    if pts.is_empty() {
        no_data(svg, &panel, "no data");
    }
    let mut pinned = 0usize;
    for converged in [true, false] {
        let mine: Vec<&ErrorPoint> = pts.iter().filter(|p| p.converged == converged).collect();
        if mine.is_empty() {
            continue;
        }
        let color = color_of(converged);
        let style = if converged {
            format!(r#" fill="{color}" fill-opacity="0.6" stroke="none""#)
        } else {
            format!(r#" fill="none" stroke="{color}" stroke-width="1.5""#)
        };
        svg.open_g(
            "series",
            &format!(
                r#" data-series="{}" data-panel="{}"{style}"#,
                if converged { CONVERGED } else { NOT_CONVERGED },
                esc(id)
            ),
        );
        let mut o = String::new();
        for p in mine {
            let (x, y) = (p.altitude_rate_m_s / fx, p.heading_deg / fy);
            let inside = (panel.xa.min..=panel.xa.max).contains(&x)
                && (panel.ya.min..=panel.ya.max).contains(&y);
            let (xc, yc) = (
                x.clamp(panel.xa.min, panel.xa.max),
                y.clamp(panel.ya.min, panel.ya.max),
            );
            let pin = if inside {
                ""
            } else {
                pinned += 1;
                r#" data-pinned="true""#
            };
            let (cx, cy) = panel.map(xc, yc);
            let data = format!(
                r#" data-case="{}" data-x="{}" data-y="{}"{pin}"#,
                p.case,
                num(p.altitude_rate_m_s),
                num(p.heading_deg)
            );
            if converged {
                let _ = writeln!(
                    o,
                    r#"<circle cx="{}" cy="{}" r="3"{data}/>"#,
                    px(cx),
                    px(cy)
                );
            } else {
                let s = 3.5;
                let _ = writeln!(
                    o,
                    r#"<path d="M{},{}L{},{}M{},{}L{},{}"{data}/>"#,
                    px(cx - s),
                    px(cy - s),
                    px(cx + s),
                    px(cy + s),
                    px(cx - s),
                    px(cy + s),
                    px(cx + s),
                    px(cy - s)
                );
            }
        }
        svg.raw(o.trim_end());
        svg.close_g();
    }
    let n_conv = pts.iter().filter(|p| p.converged).count();
    let mut note = format!("{n_conv} converged, {} not converged", pts.len() - n_conv);
    if pinned > 0 {
        let _ = write!(note, " ({pinned} outside the axes, drawn on the frame)");
    }
    svg.text(
        panel.x + panel.w / 2.0,
        panel.y + panel.h + 56.0,
        "middle",
        &format!(
            r##" class="note" data-panel="{}" font-size="11" fill="#555555""##,
            esc(id)
        ),
        &note,
    );
}

/// The separation-error scatter: the signed altitude-rate error
/// hdot - hdot_d (x) against the heading error wrap180(psi - psi_d) (y) at
/// separation, in two panels with their own axes because the two differ by
/// orders of magnitude: on the left the design runs (panel `design`, errors
/// of order 1e-5 when converged), on the right the same designed tables
/// flown on the second wind (panel `flight`, m/s and degrees).
///
/// Cases whose design converged are filled circles, the others crosses.
/// Each panel's axes hold zero (the target) and fit the converged cases'
/// points (all the panel's points when none converged), so one wild
/// non-converged case does not squash the rest; a point outside is drawn
/// on the frame at its clamped position and marked `data-pinned`. The axes'
/// unit takes an SI prefix (m/s, mm/s, µm/s, nm/s; deg, mdeg, …) so tiny
/// errors get readable ticks; the markers' `data-x`/`data-y` stay in m/s
/// and deg. Cases with no design (or no flight) are counted in the note at
/// the top right, and a panel with no point says "no data".
pub fn separation_error_scatter_svg(title: &str, outcomes: &[CaseOutcome]) -> String {
    let mut sorted: Vec<&CaseOutcome> = outcomes.iter().collect();
    sorted.sort_by_key(|o| o.index);
    let finite = |p: &ErrorPoint| p.altitude_rate_m_s.is_finite() && p.heading_deg.is_finite();
    let design: Vec<ErrorPoint> = sorted
        .iter()
        .filter_map(|o| {
            o.design.as_ref().map(|d| ErrorPoint {
                case: o.index,
                altitude_rate_m_s: d.separation_errors.altitude_rate_m_s,
                heading_deg: d.separation_errors.heading_deg,
                converged: d.converged,
            })
        })
        .filter(finite)
        .collect();
    let flight: Vec<ErrorPoint> = sorted
        .iter()
        .filter_map(|o| {
            o.flight.as_ref().map(|f| ErrorPoint {
                case: o.index,
                altitude_rate_m_s: f.separation_errors.altitude_rate_m_s,
                heading_deg: f.separation_errors.heading_deg,
                converged: o.converged(),
            })
        })
        .filter(finite)
        .collect();
    let no_design = sorted.iter().filter(|o| o.design.is_none()).count();
    let no_flight = sorted.iter().filter(|o| o.flight.is_none()).count();
    let mut svg = Svg::page(
        960.0,
        570.0,
        title,
        &format!(
            "{} cases: {no_design} without a design, {no_flight} without a flight",
            sorted.len()
        ),
    );
    let all = || design.iter().chain(&flight);
    convergence_legend(
        &mut svg,
        all().any(|p| p.converged),
        all().any(|p| !p.converged),
    );
    error_panel(
        &mut svg,
        (90.0, 100.0),
        "design",
        "Design run at separation",
        &design,
    );
    error_panel(
        &mut svg,
        (560.0, 100.0),
        "flight",
        "Flown on the second wind",
        &flight,
    );
    svg.finish()
}

/// Equal-width bins over the sorted, finite `v` (not empty): the lowest
/// edge and the width and number of bins.
///
/// The number is Freedman–Diaconis's, (max - min) / (2 IQR n^(-1/3))
/// rounded up, with nearest-rank quartiles (as [`Percentiles`]); Sturges's
/// log2(n) + 1 when the IQR is zero; then held to `MIN_BINS..=MAX_BINS`
/// (5..=40, and at most n). Equal values get one bin 10% of their
/// magnitude wide (1 wide at zero).
pub(super) fn bins(v: &[f64]) -> (f64, f64, usize) {
    let n = v.len();
    let (lo, hi) = (v[0], v[n - 1]);
    if hi - lo <= 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
        let half = if lo.abs() > 0.0 { 0.05 * lo.abs() } else { 0.5 };
        return (lo - half, 2.0 * half, 1);
    }
    let rank = |p: f64| v[(((p / 100.0) * n as f64).ceil() as usize).clamp(1, n) - 1];
    let iqr = rank(75.0) - rank(25.0);
    let k = if iqr > 0.0 {
        ((hi - lo) / (2.0 * iqr * (n as f64).powf(-1.0 / 3.0))).ceil() as usize
    } else {
        (n as f64).log2().ceil() as usize + 1
    };
    let k = k.clamp(MIN_BINS.min(n), MAX_BINS);
    (lo, (hi - lo) / k as f64, k)
}

/// A limit drawn over a peak histogram: its value (in the values' own
/// unit) and how many flights could not be judged against it (never in
/// its range), for its label.
struct PanelLimit {
    value: f64,
    not_judged: usize,
}

/// One histogram panel of a peak, with its p50/p90/p99 marked: the values
/// are binned and kept in `data-` attributes in their own unit, and drawn
/// and labelled divided by `scale` (Pa·deg shown as kPa·deg, the unit of
/// every q·alpha_t axis). With a `limit`, the x axis reaches it and it is
/// drawn as a red line, `<g class="limit" data-value="…" data-over="k"
/// data-flights="n">`, labelled with the count of values over it (> the
/// limit: the verdict's margin < 0).
fn peak_panel(
    svg: &mut Svg,
    y: f64,
    id: &str,
    title: &str,
    (label, unit, decimals, scale): (&str, &str, usize, f64),
    values: &[(f64, bool)],
    limit: Option<PanelLimit>,
) {
    let mut v: Vec<(f64, bool)> = values
        .iter()
        .copied()
        .filter(|(x, _)| x.is_finite())
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let sorted: Vec<f64> = v.iter().map(|p| p.0).collect();
    let mut bars: Vec<Bar> = Vec::new();
    if !sorted.is_empty() {
        let (lo, width, k) = bins(&sorted);
        bars = (0..k)
            .map(|i| {
                let (a, b) = (lo + width * i as f64, lo + width * (i + 1) as f64);
                Bar {
                    x0: a / scale,
                    x1: b / scale,
                    converged: 0,
                    not_converged: 0,
                    attrs: format!(r#" data-lo="{}" data-hi="{}""#, num(a), num(b)),
                }
            })
            .collect();
        for (x, converged) in &v {
            let i = (((x - lo) / width).floor().max(0.0) as usize).min(k - 1);
            if *converged {
                bars[i].converged += 1;
            } else {
                bars[i].not_converged += 1;
            }
        }
    }
    let (xlo, xhi) = match (bars.first(), bars.last()) {
        (Some(a), Some(b)) => (a.x0, b.x1),
        _ => (0.0, 1.0),
    };
    // The limit inside the axis, with a little room beyond it.
    let (xlo, xhi) = match &limit {
        Some(l) if !sorted.is_empty() => {
            let x = l.value / scale;
            let room = 0.03 * (xhi.max(x) - xlo.min(x));
            (xlo.min(x - room), xhi.max(x + room))
        }
        _ => (xlo, xhi),
    };
    let top = bars
        .iter()
        .map(|b| b.converged + b.not_converged)
        .max()
        .unwrap_or(0);
    let panel_title = if sorted.is_empty() {
        title.to_string()
    } else {
        format!("{title} (n = {}, {} bins)", sorted.len(), bars.len())
    };
    let panel = Panel {
        x: 90.0,
        y,
        w: 830.0,
        h: 260.0,
        xa: Axis::linear(label, xlo, xhi),
        ya: Axis::linear("flights [count]", 0.0, (f64::from(top) * 1.12).max(5.0)),
        id: id.to_string(),
    };
    panel.frame(svg, &panel_title);
    let Some(p) = Percentiles::of(sorted.iter().copied()) else {
        no_data(svg, &panel, "no data: no flight on the second wind");
        return;
    };
    stacked_bars(svg, &panel, &bars, false);
    if let Some(l) = &limit {
        let over = sorted.iter().filter(|&&v| v > l.value).count();
        let n = sorted.len();
        let (x, _) = panel.map(l.value / scale, panel.ya.min);
        svg.open_g(
            "limit",
            &format!(
                r#" data-value="{}" data-over="{over}" data-flights="{n}" data-not-judged="{}" data-panel="{}""#,
                num(l.value),
                l.not_judged,
                esc(id)
            ),
        );
        let mut text = format!(
            "limit {:.decimals$} {unit}: {over} of {n} flights over ({})",
            l.value / scale,
            percent_floor(over as u32, n as u32)
        );
        if l.not_judged > 0 {
            let _ = write!(text, "; {} never in its range", l.not_judged);
        }
        // Below the percentiles' three rows.
        panel.vline(
            svg,
            x,
            r##"stroke="#c0392b" stroke-width="2""##,
            Some(&LineLabel {
                text: &text,
                attrs: r##" class="limit-label" font-size="12" font-weight="bold" fill="#c0392b" stroke="#ffffff" stroke-width="3" paint-order="stroke""##,
                gap: 4.0,
                first_row: 14.0,
                row_height: 13.0,
                row: 3,
            }),
        );
        svg.close_g();
    }
    for (row, (name, value)) in [("p50", p.p50), ("p90", p.p90), ("p99", p.p99)]
        .into_iter()
        .enumerate()
    {
        let (x, _) = panel.map(value / scale, panel.ya.min);
        svg.open_g(
            "percentile",
            &format!(
                r#" data-percentile="{name}" data-value="{}" data-panel="{}""#,
                num(value),
                esc(id)
            ),
        );
        // A white halo keeps the labels legible across the other markers'
        // lines.
        let text = format!("{name} {:.decimals$} {unit}", value / scale);
        panel.vline(
            svg,
            x,
            r##"stroke="#222222" stroke-width="1.2" stroke-dasharray="5,3""##,
            Some(&LineLabel {
                text: &text,
                attrs: r##" font-size="11" fill="#222222" stroke="#ffffff" stroke-width="3" paint-order="stroke""##,
                gap: 4.0,
                first_row: 14.0,
                row_height: 13.0,
                row,
            }),
        );
        svg.close_g();
    }
}

/// The distribution of the second-wind flights' peaks: a histogram of the
/// peak alpha_t \[deg\] from the gravity-turn start on (panel `alpha_t`;
/// the phase the table flies at zero angle of attack on its own wind, so
/// the figure of the wind change; the whole flight's peak is set in the
/// first seconds at low speed and is in the outcomes) and, below it, of the peak
/// q·alpha_t, drawn in kPa·deg as in the assessment plot (panel
/// `q_alpha_t`; its `data-` values stay in Pa·deg, as in the summary), flights of converged and
/// not-converged designs stacked, the nearest-rank p50, p90 and p99 of all
/// flights (as in [`Summary`]) marked as dashed lines with their values.
/// When every flight has its load verdict (sets run since it is recorded),
/// a third panel, `q_alpha_t_judged`, is the judged q·alpha_t peak (the
/// board's: the largest over the limit's range) with the mission's limit as
/// a red line and the count of flights over it (see `peak_panel`); the
/// whole flight's peak above is not what a limit judges.
///
/// Bins are equal-width from the smallest value to the largest, their
/// number Freedman–Diaconis's held to 5..=40 (Sturges's when the
/// interquartile range is zero); see `bins`.
pub fn alpha_peak_distribution_svg(title: &str, outcomes: &[CaseOutcome]) -> String {
    let mut sorted: Vec<&CaseOutcome> = outcomes.iter().collect();
    sorted.sort_by_key(|o| o.index);
    let flown: Vec<(&CaseFlight, bool)> = sorted
        .iter()
        .filter_map(|o| o.flight.as_ref().map(|f| (f, o.converged())))
        .collect();
    let flights: Vec<(f64, f64, bool)> = flown
        .iter()
        .map(|(f, c)| {
            (
                f.gravity_turn_alpha_total_peak.value,
                f.q_alpha_total_peak.value,
                *c,
            )
        })
        .collect();
    // The judged q·alpha_t of every flight (its verdict's indicator), when
    // every flight has one (a set stored before verdicts were recorded has
    // none: no judged panel).
    let judged: Option<Vec<(&IndicatorVerdict, bool)>> = flown
        .iter()
        .map(|(f, c)| {
            f.load_verdict
                .as_ref()
                .and_then(|v| {
                    v.indicators
                        .iter()
                        .find(|i| i.indicator == "q_alpha_total_pa_deg")
                })
                .map(|i| (i, *c))
        })
        .collect::<Option<Vec<_>>>()
        .filter(|j| !j.is_empty());
    let mut svg = Svg::page(
        960.0,
        if judged.is_some() { 1140.0 } else { 780.0 },
        title,
        &format!(
            "{} flights on the second wind of {} cases",
            flights.len(),
            sorted.len()
        ),
    );
    convergence_legend(
        &mut svg,
        flights.iter().any(|f| f.2),
        flights.iter().any(|f| !f.2),
    );
    let alpha: Vec<(f64, bool)> = flights.iter().map(|f| (f.0, f.2)).collect();
    let q_alpha: Vec<(f64, bool)> = flights.iter().map(|f| (f.1, f.2)).collect();
    peak_panel(
        &mut svg,
        100.0,
        "alpha_t",
        "Peak total angle of attack from the gravity turn on",
        ("peak alpha_t [deg]", "deg", 2, 1.0),
        &alpha,
        None,
    );
    peak_panel(
        &mut svg,
        460.0,
        "q_alpha_t",
        "Peak load indicator q·alpha_t over the whole flight",
        ("peak q·alpha_t [kPa·deg]", "kPa·deg", 2, 1000.0),
        &q_alpha,
        None,
    );
    if let Some(j) = judged {
        let first = j[0].0;
        let values: Vec<(f64, bool)> = j
            .iter()
            .filter_map(|(i, c)| i.peak.map(|p| (p.value, *c)))
            .collect();
        let range = match first.range_quantity {
            RangeQuantity::Mach => format!("Mach {}–{}", first.range[0], first.range[1]),
            RangeQuantity::DeltaAltitudeM => format!(
                "Δh {:.1}–{:.1} km",
                first.range[0] / 1000.0,
                first.range[1] / 1000.0
            ),
        };
        peak_panel(
            &mut svg,
            820.0,
            "q_alpha_t_judged",
            &format!("Judged q·alpha_t: the peak over {range}, against the limit"),
            ("judged peak q·alpha_t [kPa·deg]", "kPa·deg", 2, 1000.0),
            &values,
            Some(PanelLimit {
                value: first.limit,
                not_judged: j.len() - values.len(),
            }),
        );
    }
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_keep_a_tenth() {
        assert_eq!(prefix(3.0).1, "");
        assert_eq!(prefix(0.5).1, "");
        assert_eq!(prefix(0.02).1, "m");
        assert_eq!(prefix(2.5e-5).1, "µ");
        assert_eq!(prefix(1e-12).1, "n");
        assert_eq!(prefix(0.0).1, "");
        assert_eq!(prefix(f64::NAN).1, "");
    }

    #[test]
    fn bins_follow_the_documented_rule() {
        // 1..=1000: IQR 500, FD width 2 * 500 / 10 = 100, (999 / 100) -> 10.
        let v: Vec<f64> = (1..=1000).map(f64::from).collect();
        let (lo, w, k) = bins(&v);
        assert_eq!(k, 10);
        assert!((lo - 1.0).abs() < 1e-12 && (w - 99.9).abs() < 1e-9);
        // Two values: at most two bins; a constant: one bin around it.
        assert_eq!(bins(&[1.0, 2.0]).2, 2);
        let (lo, w, k) = bins(&[4.0, 4.0, 4.0]);
        assert_eq!(k, 1);
        assert!(lo < 4.0 && lo + w > 4.0);
        // A long tail is capped.
        let mut t: Vec<f64> = vec![1.0; 50];
        t.extend((0..50).map(|i| 1.0 + 1e-3 * f64::from(i)));
        t.push(1e6);
        t.sort_by(f64::total_cmp);
        assert_eq!(bins(&t).2, MAX_BINS);
    }
}

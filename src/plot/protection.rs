//! The plot of a statistical load check (docs/MODEL.md §10, chango's
//! choices: the statistical load check): for each load indicator, the
//! distribution of its peak over the draws (a histogram), the limit, the
//! percentile the verdict judges and the peak on the balloon as measured.
//!
//! The conventions are those of the other plots ([`super`],
//! [`super::montecarlo`]): a pure function of the result returning
//! deterministic SVG text; axes `<g class="axis x|y">`; one panel per
//! indicator, `data-panel` `q_alpha_t`, `q_beta` or `alpha_t`. For
//! machines:
//! - the bars are `<g class="series bars" data-series="draws">`, one
//!   `<rect class="bar">` per bin with `data-lo`, `data-hi` (the bin's
//!   edges in the indicator's unit, Pa·deg or deg) and `data-count`;
//! - the limit is `<g class="limit" data-value="…">`, the judged
//!   percentile `<g class="percentile" data-percentile="p99.865"
//!   data-value="…">` (absent when that rank falls on a draw without a
//!   peak), the balloon's peak `<g class="balloon-peak" data-value="…">`,
//!   each holding a vertical `<line>` at the value;
//! - the region over the limit is shaded (`<rect class="over-limit">`);
//! - each panel's `<text class="panel-verdict" data-verdict="GO|NO-GO">`
//!   gives the count over the limit and whether the percentile is within
//!   it; the page's `<text class="verdict" data-verdict="…">` the check's
//!   verdict.
//!
//! q·alpha_t and q·|beta| are drawn in kPa·deg (their `data-` values stay
//! in Pa·deg, as in the result). The bins are the Monte Carlo peak
//! histograms' (equal width over the draws' peaks, Freedman–Diaconis held
//! to 5..=40); the x axis also holds the limit, the percentile and the
//! balloon's peak, so every marker is on the page.

use super::montecarlo::{bins, percent_floor};
use super::range;
use super::svg::{esc, legend, Axis, LegendEntry, LineLabel, Panel, Style, Svg, COLORS};
use crate::engine::flight::verdict::Verdict;
use crate::engine::montecarlo::protection::{IndicatorStatistics, ProtectionResult};

/// A number for a `data-` attribute: shortest round-trip form.
fn num(v: f64) -> String {
    format!("{v:e}")
}

/// Colour of the limit line and the over-limit region.
const LIMIT_COLOR: &str = "#c0392b";

/// How each indicator is shown: panel id, title, axis label, unit shown,
/// decimals, scale (value shown = value / scale).
fn presentation(indicator: &str) -> (&'static str, &'static str, &'static str, &'static str, usize, f64) {
    match indicator {
        "q_alpha_total_pa_deg" => (
            "q_alpha_t",
            "Peak q·alpha_t in its range",
            "peak q·alpha_t [kPa·deg]",
            "kPa·deg",
            2,
            1000.0,
        ),
        "q_beta_pa_deg" => (
            "q_beta",
            "Peak q·|beta| in its range",
            "peak q·|beta| [kPa·deg]",
            "kPa·deg",
            2,
            1000.0,
        ),
        _ => (
            "alpha_t",
            "Peak alpha_t in its range",
            "peak alpha_t [deg]",
            "deg",
            3,
            1.0,
        ),
    }
}

fn verdict_word(v: Verdict) -> &'static str {
    match v {
        Verdict::Go => "GO",
        Verdict::NoGo => "NO-GO",
    }
}

/// The percentile's name: `p99.865`, `p50`.
fn percentile_name(p: f64) -> String {
    format!("p{p}")
}

/// One indicator's panel at top `y`.
fn indicator_panel(
    svg: &mut Svg,
    y: f64,
    ind: &IndicatorStatistics,
    balloon_peak: Option<f64>,
    percentile: f64,
) {
    let (id, title, label, unit, decimals, scale) = presentation(&ind.indicator);
    let mut sorted: Vec<f64> = ind
        .peaks
        .iter()
        .filter_map(|p| p.filter(|v| v.is_finite()))
        .collect();
    sorted.sort_by(f64::total_cmp);
    let without = ind.peaks.len() - sorted.len();
    let (lo, width, k) = if sorted.is_empty() {
        (0.0, 0.0, 0)
    } else {
        bins(&sorted)
    };
    let mut counts = vec![0u32; k];
    for v in &sorted {
        let i = (((v - lo) / width).floor().max(0.0) as usize).min(k - 1);
        counts[i] += 1;
    }
    let edges_hi = lo + width * k as f64;
    let marks = [Some(ind.limit), ind.at_percentile, balloon_peak];
    let mut xs: Vec<f64> = marks.iter().flatten().copied().collect();
    if k > 0 {
        xs.extend([lo, edges_hi]);
    }
    let (xlo, xhi) = range(xs.iter().map(|v| v / scale));
    let top = counts.iter().copied().max().unwrap_or(0);
    let panel = Panel {
        x: 90.0,
        y,
        w: 830.0,
        h: 200.0,
        xa: Axis::linear(label, xlo, xhi),
        ya: Axis::linear("draws [count]", 0.0, (f64::from(top) * 1.15).max(5.0)),
        id: id.to_string(),
    };
    let range_text = format!(
        "{} {}–{}",
        match ind.range_quantity {
            crate::engine::flight::verdict::RangeQuantity::Mach => "Mach",
            crate::engine::flight::verdict::RangeQuantity::DeltaAltitudeM => "dh [m]",
        },
        ind.range[0],
        ind.range[1]
    );
    panel.frame(
        svg,
        &format!("{title} ({range_text}; {} draws, {k} bins)", ind.peaks.len()),
    );
    // The region over the limit, shaded (behind the bars).
    let (x_limit, _) = panel.map(ind.limit / scale, panel.ya.min);
    let right = panel.x + panel.w;
    if x_limit < right {
        let x0 = x_limit.max(panel.x);
        svg.rect(
            x0,
            panel.y,
            right - x0,
            panel.h,
            &format!(
                r#"class="over-limit" data-panel="{}" fill="{LIMIT_COLOR}" fill-opacity="0.08" stroke="none""#,
                esc(id)
            ),
        );
    }
    if k == 0 {
        svg.text(
            panel.x + panel.w / 2.0,
            panel.y + panel.h / 2.0,
            "middle",
            &format!(
                r##" class="no-data" data-panel="{}" font-size="14" fill="#888888""##,
                esc(id)
            ),
            "no data: no draw has a peak in the range",
        );
    } else {
        svg.open_g(
            "series bars",
            &format!(
                r##" data-series="draws" data-panel="{}" data-bins="{k}" fill="{}" fill-opacity="0.75" stroke="#333333" stroke-width="0.6""##,
                esc(id),
                COLORS[0]
            ),
        );
        for (i, &c) in counts.iter().enumerate() {
            let (a, b) = (lo + width * i as f64, lo + width * (i + 1) as f64);
            let (xa, ya) = panel.map(a / scale, f64::from(c));
            let (xb, yb) = panel.map(b / scale, 0.0);
            svg.rect(
                xa,
                ya,
                xb - xa,
                yb - ya,
                &format!(
                    r#"class="bar" data-lo="{}" data-hi="{}" data-count="{c}""#,
                    num(a),
                    num(b)
                ),
            );
        }
        svg.close_g();
    }
    // Markers, labelled in rows so that neighbours do not overprint.
    let halo = r##" font-size="11" stroke="#ffffff" stroke-width="3" paint-order="stroke""##;
    let mut items: Vec<(&str, String, f64, String, String)> = vec![(
        "limit",
        String::new(),
        ind.limit,
        format!("limit {:.decimals$} {unit}", ind.limit / scale),
        format!(r#"stroke="{LIMIT_COLOR}" stroke-width="2""#),
    )];
    if let Some(v) = ind.at_percentile {
        items.push((
            "percentile",
            format!(r#" data-percentile="{}""#, percentile_name(percentile)),
            v,
            format!("{} {:.decimals$} {unit}", percentile_name(percentile), v / scale),
            r##"stroke="#222222" stroke-width="1.5" stroke-dasharray="6,3""##.to_string(),
        ));
    }
    if let Some(v) = balloon_peak {
        items.push((
            "balloon-peak",
            String::new(),
            v,
            format!("balloon as measured {:.decimals$} {unit}", v / scale),
            r##"stroke="#009e73" stroke-width="1.5" stroke-dasharray="2,2""##.to_string(),
        ));
    }
    let at: Vec<(f64, f64)> = items
        .iter()
        .map(|it| {
            (
                panel.map(it.2 / scale, panel.ya.min).0,
                super::svg::text_width(&it.3, 11.0),
            )
        })
        .collect();
    let rows = panel.label_rows(&at, 4.0);
    for ((class, extra, value, text, style), ((x, _), row)) in
        items.iter().zip(at.iter().zip(&rows))
    {
        svg.open_g(
            class,
            &format!(
                r#" data-value="{}" data-panel="{}"{extra}"#,
                num(*value),
                esc(id)
            ),
        );
        let fill = if *class == "limit" {
            LIMIT_COLOR
        } else {
            "#222222"
        };
        let attrs = format!(r#" class="marker-label" fill="{fill}"{halo}"#);
        panel.vline(
            svg,
            *x,
            style,
            Some(&LineLabel {
                text,
                attrs: &attrs,
                gap: 4.0,
                first_row: 14.0,
                row_height: 13.0,
                row: *row,
            }),
        );
        svg.close_g();
    }
    let n = ind.peaks.len() as u32;
    let mut note = format!(
        "{} of {n} draws over the limit ({})",
        ind.over_limit,
        percent_floor(ind.over_limit, n)
    );
    if without > 0 {
        note.push_str(&format!(", {without} without a peak (counted over)"));
    }
    let word = if ind.within_limit { "GO" } else { "NO-GO" };
    note.push_str(&format!(
        "; {} {} the limit: {word}",
        percentile_name(percentile),
        match ind.at_percentile {
            Some(v) if v <= ind.limit => "within",
            Some(_) => "over",
            None => "falls on a draw without a peak, not within",
        }
    ));
    svg.text(
        panel.x,
        panel.y + panel.h + 54.0,
        "start",
        &format!(
            r##" class="panel-verdict" data-panel="{}" data-verdict="{word}" font-size="12" fill="{}""##,
            esc(id),
            if ind.within_limit { "#1e7b34" } else { LIMIT_COLOR }
        ),
        &note,
    );
}

/// The statistical check's plot: one histogram panel per indicator, in the
/// result's order (q·alpha_t, q·|beta|, alpha_t), with the limit, the
/// judged percentile and the balloon's peak marked; the check's verdict,
/// draws, seed, time span and rho_t at the top.
pub fn protection_svg(title: &str, result: &ProtectionResult) -> String {
    let n_panels = result.indicators.len();
    let height = 110.0 + 300.0 * n_panels as f64;
    let s = &result.spec;
    let mut svg = Svg::page(
        960.0,
        height,
        title,
        &format!(
            "{} draws, seed {}, {} h from the balloon's release to launch (rho_t {:.4}), month {}",
            s.draws, s.seed, s.hours, result.rho_t, s.month
        ),
    );
    let word = verdict_word(result.verdict);
    let mut verdict = format!(
        "statistical verdict {word} ({} of each peak within its limit)",
        percentile_name(s.percentile)
    );
    if !result.failed.is_empty() {
        verdict.push_str(&format!("; failed: {}", result.failed.join(", ")));
    }
    svg.text(
        920.0,
        76.0,
        "end",
        &format!(
            r#" class="verdict" data-verdict="{word}" font-size="13" font-weight="bold" fill="{}""#,
            if result.verdict == Verdict::Go {
                "#1e7b34"
            } else {
                LIMIT_COLOR
            }
        ),
        &verdict,
    );
    let pname = percentile_name(s.percentile);
    legend(
        &mut svg,
        90.0,
        52.0,
        &[
            LegendEntry::line("limit", Style::solid(LIMIT_COLOR)),
            LegendEntry::line(
                &pname,
                Style {
                    dash: "6,3",
                    ..Style::solid("#222222")
                },
            ),
            LegendEntry::line(
                "balloon as measured",
                Style {
                    dash: "2,2",
                    ..Style::solid("#009e73")
                },
            ),
        ],
    );
    for (i, ind) in result.indicators.iter().enumerate() {
        let balloon_peak = result
            .balloon_verdict
            .as_ref()
            .and_then(|v| v.indicators.iter().find(|b| b.indicator == ind.indicator))
            .and_then(|b| b.peak)
            .map(|p| p.value);
        indicator_panel(
            &mut svg,
            110.0 + 300.0 * i as f64,
            ind,
            balloon_peak,
            s.percentile,
        );
    }
    svg.finish()
}

//! A small, deterministic SVG writer and the chart furniture every plot
//! shares, so that no plot draws its own: the page and its heading
//! ([`Svg::page`]), panels with their frame, linear or log axes, "nice"
//! ticks and grid lines ([`Panel::frame`]), clipped series
//! ([`Panel::series`]) in the colour and dash of their index ([`Style`]),
//! vertical marker lines with their labels laid out so that they do not
//! overprint ([`Panel::vline`], [`Panel::vmarks`]), point
//! markers ([`Svg::square`], [`Svg::cross`]), the legend with a key for
//! each kind of mark ([`legend`], [`Key`]), and a colour map.
//!
//! Hand-written rather than a plotting crate so that the bytes are a pure
//! function of the data (fixed number formatting, no font metrics, no
//! random ids): the golden test compares them exactly, and text is plain
//! `<text>` that any viewer renders with its own sans-serif font.
//! `plotters`' SVG backend was considered and not taken: with its default
//! `ttf` feature it lays text out with the system's fonts (font-kit), so
//! the positions depend on the machine, and without it on a crude
//! character-count estimate; it writes integer pixel coordinates; and its
//! drawing backend has no way to put the `class` and `data-*` attributes
//! and `<g>` groups on the parts that the tests and scripts read.

use std::fmt::Write as _;

/// Format a coordinate with two decimals (enough at SVG pixel scale, and
/// fixed so the output does not depend on float-printing subtleties).
pub fn px(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    // -0.00 and 0.00 must print the same.
    let r = if r == 0.0 { 0.0 } else { r };
    let s = format!("{r:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// Escape text for XML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

/// An SVG document being written.
pub struct Svg {
    out: String,
    width: f64,
    height: f64,
}

impl Svg {
    /// A document of `width` x `height` px with a white background and a
    /// `<title>` (the accessible name).
    pub fn new(width: f64, height: f64, title: &str) -> Svg {
        let mut out = String::new();
        let _ = writeln!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#,
            w = px(width),
            h = px(height)
        );
        let _ = writeln!(out, "<title>{}</title>", esc(title));
        let _ = writeln!(
            out,
            r##"<rect x="0" y="0" width="{}" height="{}" fill="#ffffff"/>"##,
            px(width),
            px(height)
        );
        Svg { out, width, height }
    }

    /// [`Svg::new`] with the page's heading: the title centred at the top
    /// (`class="title"`) and, unless empty, a note at the top right
    /// (`class="note"`, grey) for counts and totals.
    pub fn page(width: f64, height: f64, title: &str, note: &str) -> Svg {
        let mut svg = Svg::new(width, height, title);
        svg.text(
            width / 2.0,
            26.0,
            "middle",
            r#" class="title" font-size="17" font-weight="bold""#,
            title,
        );
        if !note.is_empty() {
            svg.text(
                width - 40.0,
                52.0,
                "end",
                r##" class="note" font-size="11" fill="#555555""##,
                note,
            );
        }
        svg
    }

    /// Width \[px\].
    pub fn width(&self) -> f64 {
        self.width
    }

    /// Height \[px\].
    pub fn height(&self) -> f64 {
        self.height
    }

    /// Raw markup.
    pub fn raw(&mut self, s: &str) {
        self.out.push_str(s);
        self.out.push('\n');
    }

    /// Open a group with a class and optional extra attributes.
    pub fn open_g(&mut self, class: &str, attrs: &str) {
        let _ = writeln!(self.out, r#"<g class="{}"{}>"#, esc(class), attrs);
    }

    /// Close a group.
    pub fn close_g(&mut self) {
        self.out.push_str("</g>\n");
    }

    /// A line.
    pub fn line(&mut self, x1: f64, y1: f64, x2: f64, y2: f64, style: &str) {
        let _ = writeln!(
            self.out,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" {style}/>"#,
            px(x1),
            px(y1),
            px(x2),
            px(y2)
        );
    }

    /// A rectangle.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, style: &str) {
        let _ = writeln!(
            self.out,
            r#"<rect x="{}" y="{}" width="{}" height="{}" {style}/>"#,
            px(x),
            px(y),
            px(w),
            px(h)
        );
    }

    /// A circle.
    pub fn circle(&mut self, x: f64, y: f64, r: f64, style: &str) {
        let _ = writeln!(
            self.out,
            r#"<circle cx="{}" cy="{}" r="{}" {style}/>"#,
            px(x),
            px(y),
            px(r)
        );
    }

    /// Text at (x, y); `anchor` is start, middle or end; `extra` more attributes.
    pub fn text(&mut self, x: f64, y: f64, anchor: &str, extra: &str, s: &str) {
        let _ = writeln!(
            self.out,
            r#"<text x="{}" y="{}" text-anchor="{anchor}"{extra}>{}</text>"#,
            px(x),
            px(y),
            esc(s)
        );
    }

    /// Text reading upward: [`Svg::text`] turned -90 deg about (x, y).
    pub fn text_upward(&mut self, x: f64, y: f64, anchor: &str, extra: &str, s: &str) {
        self.text(
            x,
            y,
            anchor,
            &format!(r#"{extra} transform="rotate(-90 {} {})""#, px(x), px(y)),
            s,
        );
    }

    /// An open square of half-width `half` centred on (x, y).
    pub fn square(&mut self, x: f64, y: f64, half: f64, style: &str) {
        self.rect(x - half, y - half, 2.0 * half, 2.0 * half, style);
    }

    /// A diagonal cross of half-width `half` centred on (x, y), as two lines.
    pub fn cross(&mut self, x: f64, y: f64, half: f64, style: &str) {
        self.line(x - half, y - half, x + half, y + half, style);
        self.line(x - half, y + half, x + half, y - half, style);
    }

    /// A polygon.
    pub fn polygon(&mut self, pts: &[(f64, f64)], style: &str) {
        let _ = writeln!(self.out, r#"<polygon points="{}" {style}/>"#, points(pts));
    }

    /// A polyline.
    pub fn polyline(&mut self, pts: &[(f64, f64)], style: &str) {
        let _ = writeln!(
            self.out,
            r#"<polyline points="{}" fill="none" {style}/>"#,
            points(pts)
        );
    }

    /// The finished document.
    pub fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}

fn points(pts: &[(f64, f64)]) -> String {
    let mut s = String::with_capacity(pts.len() * 14);
    for (i, (x, y)) in pts.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        s.push_str(&px(*x));
        s.push(',');
        s.push_str(&px(*y));
    }
    s
}

/// One axis: its label (with the unit), its range and its scale.
#[derive(Debug, Clone)]
pub struct Axis {
    /// Label, unit included, e.g. "delta altitude [kft]".
    pub label: String,
    /// Lower end of the range.
    pub min: f64,
    /// Upper end of the range.
    pub max: f64,
    /// Logarithmic (base 10) scale.
    pub log: bool,
}

impl Axis {
    /// A linear axis over the data range `[lo, hi]`, widened to nice ticks.
    pub fn linear(label: &str, lo: f64, hi: f64) -> Axis {
        let (lo, hi) = if !(lo.is_finite() && hi.is_finite()) {
            (0.0, 1.0)
        } else if hi - lo < 1e-9 * (1.0 + lo.abs().max(hi.abs())) {
            let pad = if lo.abs() > 0.0 { lo.abs() * 0.05 } else { 1.0 };
            (lo - pad, hi + pad)
        } else {
            (lo, hi)
        };
        let step = nice_step((hi - lo) / 5.0);
        Axis {
            label: label.to_string(),
            min: (lo / step).floor() * step,
            max: (hi / step).ceil() * step,
            log: false,
        }
    }

    /// An axis over exactly `[lo, hi]` (no widening).
    pub fn exact(label: &str, lo: f64, hi: f64) -> Axis {
        Axis {
            label: label.to_string(),
            min: lo,
            max: hi,
            log: false,
        }
    }

    fn t(&self, v: f64) -> f64 {
        if self.log {
            v.max(1e-300).log10()
        } else {
            v
        }
    }

    /// Fraction of the way from min to max.
    pub fn frac(&self, v: f64) -> f64 {
        let (a, b) = (self.t(self.min), self.t(self.max));
        (self.t(v) - a) / (b - a)
    }

    /// Tick positions.
    pub fn ticks(&self) -> Vec<f64> {
        if self.log {
            let (a, b) = (
                self.min.log10().ceil() as i32,
                self.max.log10().floor() as i32,
            );
            let every = ((b - a) / 6 + 1).max(1);
            return (a..=b)
                .filter(|e| (e - a) % every == 0)
                .map(|e| 10f64.powi(e))
                .collect();
        }
        let step = nice_step((self.max - self.min) / 5.0);
        let first = (self.min / step - 1e-9).ceil() as i64;
        let last = (self.max / step + 1e-9).floor() as i64;
        (first..=last).map(|k| k as f64 * step).collect()
    }

    /// Tick label.
    pub fn tick_label(&self, v: f64) -> String {
        if self.log {
            return format!("1e{}", v.log10().round() as i32);
        }
        let step = nice_step((self.max - self.min) / 5.0);
        let decimals = if step >= 1.0 {
            0
        } else {
            (-step.log10()).ceil() as usize
        };
        let s = format!("{v:.decimals$}");
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            "0".to_string()
        } else {
            s
        }
    }
}

/// A 1-2-5 step at least `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let n = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    n * mag
}

/// A plotting area in the document and its two axes.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Left edge \[px\].
    pub x: f64,
    /// Top edge \[px\].
    pub y: f64,
    /// Width \[px\].
    pub w: f64,
    /// Height \[px\].
    pub h: f64,
    /// Horizontal axis.
    pub xa: Axis,
    /// Vertical axis.
    pub ya: Axis,
    /// Identifier (for the clip path and tests).
    pub id: String,
}

impl Panel {
    /// Data to document coordinates.
    pub fn map(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.x + self.xa.frac(x) * self.w,
            self.y + (1.0 - self.ya.frac(y)) * self.h,
        )
    }

    /// Draw the frame, grid, ticks, tick labels, axis labels and the
    /// panel's title; define its clip path.
    pub fn frame(&self, svg: &mut Svg, title: &str) {
        svg.raw(&format!(
            r#"<defs><clipPath id="clip-{}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath></defs>"#,
            esc(&self.id),
            px(self.x),
            px(self.y),
            px(self.w),
            px(self.h)
        ));
        svg.rect(
            self.x,
            self.y,
            self.w,
            self.h,
            r##"fill="none" stroke="#333333" stroke-width="1""##,
        );
        if !title.is_empty() {
            svg.text(
                self.x + self.w / 2.0,
                self.y - 8.0,
                "middle",
                r#" class="panel-title" font-size="13" font-weight="bold""#,
                title,
            );
        }
        svg.open_g("axis x", &format!(r#" data-panel="{}""#, esc(&self.id)));
        for t in self.xa.ticks() {
            let (x, _) = self.map(t, self.ya.min);
            svg.line(
                x,
                self.y,
                x,
                self.y + self.h,
                r##"stroke="#e0e0e0" stroke-width="1""##,
            );
            svg.line(
                x,
                self.y + self.h,
                x,
                self.y + self.h + 5.0,
                r##"stroke="#333333""##,
            );
            svg.text(
                x,
                self.y + self.h + 18.0,
                "middle",
                r#" class="tick""#,
                &self.xa.tick_label(t),
            );
        }
        svg.text(
            self.x + self.w / 2.0,
            self.y + self.h + 36.0,
            "middle",
            r#" class="axis-label""#,
            &self.xa.label,
        );
        svg.close_g();
        svg.open_g("axis y", &format!(r#" data-panel="{}""#, esc(&self.id)));
        for t in self.ya.ticks() {
            let (_, y) = self.map(self.xa.min, t);
            svg.line(
                self.x,
                y,
                self.x + self.w,
                y,
                r##"stroke="#e0e0e0" stroke-width="1""##,
            );
            svg.line(self.x - 5.0, y, self.x, y, r##"stroke="#333333""##);
            svg.text(
                self.x - 8.0,
                y + 4.0,
                "end",
                r#" class="tick""#,
                &self.ya.tick_label(t),
            );
        }
        svg.text_upward(
            self.x - 52.0,
            self.y + self.h / 2.0,
            "middle",
            r#" class="axis-label""#,
            &self.ya.label,
        );
        svg.close_g();
    }

    /// A data series as a polyline clipped to the panel; NaN points break
    /// the line. One `<g class="series">` per call.
    pub fn series(&self, svg: &mut Svg, name: &str, style: Style, pts: &[(f64, f64)]) {
        svg.open_g(
            "series",
            &format!(
                r#" data-series="{}" data-panel="{}" clip-path="url(#clip-{})""#,
                esc(name),
                esc(&self.id),
                esc(&self.id)
            ),
        );
        let style = style.stroke_attrs(0.0);
        let mut run: Vec<(f64, f64)> = Vec::new();
        for &(x, y) in pts {
            if x.is_finite() && y.is_finite() {
                run.push(self.map(x, y));
            } else if !run.is_empty() {
                svg.polyline(&run, &style);
                run.clear();
            }
        }
        if !run.is_empty() {
            svg.polyline(&run, &style);
        }
        svg.close_g();
    }

    /// A vertical line across the panel at document x `x` in `line_style`,
    /// and its label, if any: beside the line, on its right, or on its left
    /// (anchored at its end) in the panel's right quarter so that it stays
    /// inside.
    pub fn vline(&self, svg: &mut Svg, x: f64, line_style: &str, label: Option<&LineLabel<'_>>) {
        svg.line(x, self.y, x, self.y + self.h, line_style);
        if let Some(l) = label {
            let right = x > self.x + 0.75 * self.w;
            svg.text(
                if right { x - l.gap } else { x + l.gap },
                self.y + l.first_row + l.row_height * l.row as f64,
                if right { "end" } else { "start" },
                l.attrs,
                l.text,
            );
        }
    }

    /// Whether a label beside the vertical line at document x `x` goes on
    /// its left, anchored at its end ([`Panel::vline`]'s rule: in the
    /// panel's right quarter, so that it stays inside).
    pub fn label_on_left(&self, x: f64) -> bool {
        x > self.x + 0.75 * self.w
    }

    /// Rows for labels beside vertical lines, so that no two overprint:
    /// `items` are (document x of the line, estimated text width
    /// ([`text_width`])), placed as [`Panel::vline`] does at `gap` px from
    /// the line; each label takes the first row (from 0) where its box,
    /// widened by [`LABEL_MARGIN`] either side, meets no box already there
    /// (items taken in the order given).
    pub fn label_rows(&self, items: &[(f64, f64)], gap: f64) -> Vec<usize> {
        let mut rows: Vec<Vec<(f64, f64)>> = Vec::new();
        items
            .iter()
            .map(|&(x, w)| {
                let (a, b) = if self.label_on_left(x) {
                    (x - gap - w, x - gap)
                } else {
                    (x + gap, x + gap + w)
                };
                let (a, b) = (a - LABEL_MARGIN, b + LABEL_MARGIN);
                let free = |row: &Vec<(f64, f64)>| row.iter().all(|&(c, d)| b <= c || d <= a);
                let r = rows.iter().position(free).unwrap_or(rows.len());
                if r == rows.len() {
                    rows.push(Vec::new());
                }
                rows[r].push((a, b));
                r
            })
            .collect()
    }

    /// Markers at data x (`<g class="event">`, one per item, the data name
    /// in `data-event`, the panel in `data-panel`): dotted vertical lines, each labelled at the top
    /// unless `labelled` is false, in rows from [`Panel::label_rows`] so
    /// that neighbouring labels do not overprint; the labels have a white
    /// halo so they read over the data. Items outside the x axis are left
    /// out. Returns the rows used.
    pub fn vmarks(&self, svg: &mut Svg, items: &[(f64, &str)], labelled: bool) -> usize {
        let inside: Vec<(f64, &str)> = items
            .iter()
            .copied()
            .filter(|(x, _)| *x >= self.xa.min && *x <= self.xa.max)
            .collect();
        let at: Vec<(f64, f64)> = inside
            .iter()
            .map(|(x, l)| (self.map(*x, self.ya.min).0, text_width(l, EVENT_FONT)))
            .collect();
        let rows = self.label_rows(&at, EVENT_GAP);
        for ((_, label), (x, _), row) in inside
            .iter()
            .zip(&at)
            .zip(&rows)
            .map(|((a, b), c)| (a, b, c))
        {
            svg.open_g(
                "event",
                &format!(
                    r#" data-event="{}" data-panel="{}""#,
                    esc(label),
                    esc(&self.id)
                ),
            );
            let text = LineLabel {
                text: label,
                attrs: EVENT_LABEL,
                gap: EVENT_GAP,
                first_row: 12.0,
                row_height: 11.0,
                row: *row,
            };
            self.vline(
                svg,
                *x,
                r##"stroke="#888888" stroke-width="1" stroke-dasharray="2,3""##,
                labelled.then_some(&text),
            );
            svg.close_g();
        }
        if labelled {
            rows.iter().max().map_or(0, |r| r + 1)
        } else {
            0
        }
    }
}

/// Font size of an event label \[px\].
pub const EVENT_FONT: f64 = 10.0;
/// Gap between an event's line and its label \[px\].
const EVENT_GAP: f64 = 3.0;
/// Attributes of an event label: grey, with a white halo.
const EVENT_LABEL: &str = r##" class="event-label" font-size="10" fill="#444444" stroke="#ffffff" stroke-width="3" paint-order="stroke""##;

/// Clear space kept either side of a label by [`Panel::label_rows`] \[px\].
pub const LABEL_MARGIN: f64 = 3.0;

/// Estimated width of `s` in a sans-serif font of `font_size` px: 0.62 em
/// a character, more than the average advance of lowercase words, digits
/// and `_` in the usual sans-serif fonts (about 0.55 em in DejaVu Sans,
/// less in Liberation Sans and Arial), so that labels laid out with it do
/// not touch (no font metrics: the bytes stay a pure function of the
/// data).
pub fn text_width(s: &str, font_size: f64) -> f64 {
    0.62 * font_size * s.chars().count() as f64
}

/// The label of a [`Panel::vline`].
pub struct LineLabel<'a> {
    /// Text.
    pub text: &'a str,
    /// Attributes of the `<text>` (font, fill), with a leading space.
    pub attrs: &'a str,
    /// Gap between the line and the text \[px\].
    pub gap: f64,
    /// Baseline of the first row below the panel's top \[px\].
    pub first_row: f64,
    /// Height of a row \[px\].
    pub row_height: f64,
    /// Row, counted from 0.
    pub row: usize,
}

/// How the `i`-th series of a plot is drawn: colour `COLORS[i]` (cycling)
/// and dash `dashes[i]` (the last repeating; `""` is solid), 1.8 px wide
/// and opaque. With [`SOLID_THEN_DASHED`] the first series is solid and
/// every later one dashed. A plot whose series are known by name (the
/// winds) gives each its own fixed style instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Stroke colour.
    pub color: &'static str,
    /// Dash pattern, `""` for solid.
    pub dash: &'static str,
    /// Stroke width \[px\].
    pub width: f64,
    /// Stroke opacity (1 opaque).
    pub opacity: f64,
}

/// The first series solid, every other dashed: a version over an older
/// one, a later balloon over the design environment.
pub const SOLID_THEN_DASHED: [&str; 2] = ["", "6,4"];

/// Width of a plotted line unless its style says otherwise \[px\].
pub const LINE_WIDTH: f64 = 1.8;

impl Style {
    /// The style of series `i` (see [`Style`]).
    pub fn nth(i: usize, dashes: &[&'static str]) -> Style {
        Style {
            color: COLORS[i % COLORS.len()],
            dash: dashes
                .get(i.min(dashes.len().saturating_sub(1)))
                .copied()
                .unwrap_or(""),
            width: LINE_WIDTH,
            opacity: 1.0,
        }
    }

    /// A solid line in `color`.
    pub fn solid(color: &'static str) -> Style {
        Style {
            color,
            dash: "",
            width: LINE_WIDTH,
            opacity: 1.0,
        }
    }

    /// The SVG stroke attributes of a line `extra` px wider than the style
    /// (the legend's keys are drawn a little wider than the data).
    pub fn stroke_attrs(&self, extra: f64) -> String {
        let mut s = format!(
            r#"stroke="{}" stroke-width="{}""#,
            self.color,
            px(self.width + extra)
        );
        if !self.dash.is_empty() {
            let _ = write!(s, r#" stroke-dasharray="{}""#, self.dash);
        }
        if self.opacity < 1.0 {
            let _ = write!(s, r#" stroke-opacity="{}""#, px(self.opacity));
        }
        s
    }
}

/// What a legend entry shows before its label, in a 24 px wide key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Key<'a> {
    /// A plotted line in its style.
    Line(Style),
    /// Points along a path: a grey line with a dot in the points' markup
    /// (`style`, e.g. fill and stroke).
    Points {
        /// Attributes of the dot (`<circle r="2.5" …>`).
        style: &'a str,
    },
    /// A point marked by an open square ([`Svg::square`]) in `style`.
    Square {
        /// Attributes of the square.
        style: &'a str,
    },
    /// A point marked by a cross ([`Svg::cross`]) in `style`.
    Cross {
        /// Attributes of the cross's lines.
        style: &'a str,
    },
}

/// A legend entry: its key and its label.
pub struct LegendEntry<'a> {
    /// Text.
    pub label: &'a str,
    /// The key drawn before it.
    pub key: Key<'a>,
}

impl<'a> LegendEntry<'a> {
    /// The entry of a plotted line.
    pub fn line(label: &'a str, style: Style) -> Self {
        LegendEntry {
            label,
            key: Key::Line(style),
        }
    }
}

/// The legend of a plot's series, in the order they are drawn: series `i`
/// labelled `labels[i]` in [`Style::nth`]`(i, dashes)`, at the standard
/// place below the title.
pub fn series_legend<'a>(
    svg: &mut Svg,
    labels: impl IntoIterator<Item = &'a str>,
    dashes: &[&'static str],
) {
    let entries: Vec<LegendEntry<'_>> = labels
        .into_iter()
        .enumerate()
        .map(|(i, label)| LegendEntry::line(label, Style::nth(i, dashes)))
        .collect();
    legend(svg, LEGEND_X, LEGEND_Y, &entries);
}

/// Where a plot's legend starts: left edge \[px\] (the panels' left edge).
pub const LEGEND_X: f64 = 90.0;
/// Where a plot's legend starts: text baseline \[px\], between the title
/// and the first panel.
pub const LEGEND_Y: f64 = 52.0;

/// A horizontal legend starting at (x, y): `<g class="legend">`, one
/// `<g class="legend-entry" data-label="…">` per entry.
pub fn legend(svg: &mut Svg, x: f64, y: f64, entries: &[LegendEntry<'_>]) {
    svg.open_g("legend", "");
    let mut cx = x;
    for e in entries {
        svg.open_g(
            "legend-entry",
            &format!(r#" data-label="{}""#, esc(e.label)),
        );
        let (mid_x, mid_y) = (cx + 12.0, y - 4.0);
        match e.key {
            Key::Line(s) => {
                let style = s.stroke_attrs((2.5 - s.width).max(0.0));
                svg.line(cx, mid_y, cx + 24.0, mid_y, &style);
            }
            Key::Points { style } => {
                svg.line(
                    cx,
                    mid_y,
                    cx + 24.0,
                    mid_y,
                    r##"stroke="#555555" stroke-width="2""##,
                );
                svg.circle(mid_x, mid_y, 2.5, style);
            }
            Key::Square { style } => svg.square(mid_x, mid_y, 5.0, style),
            Key::Cross { style } => svg.cross(mid_x, mid_y, 5.0, style),
        }
        svg.text(cx + 30.0, y, "start", "", e.label);
        svg.close_g();
        // Width estimate: 6.5 px per character (no font metrics needed).
        cx += 30.0 + 6.5 * e.label.chars().count() as f64 + 24.0;
    }
    svg.close_g();
}

/// Series colours (colour-blind safe, Okabe–Ito).
pub const COLORS: [&str; 6] = [
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9",
];

/// Viridis at eleven stops, interpolated: a perceptually uniform map for
/// the filled contours.
pub fn viridis(t: f64) -> String {
    const STOPS: [(u8, u8, u8); 11] = [
        (68, 1, 84),
        (72, 36, 117),
        (65, 68, 135),
        (53, 95, 141),
        (42, 120, 142),
        (33, 145, 140),
        (34, 168, 132),
        (68, 191, 112),
        (122, 209, 81),
        (189, 223, 38),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let s = t * 10.0;
    let i = (s.floor() as usize).min(9);
    let f = s - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_print_fixed() {
        assert_eq!(px(1.0), "1");
        assert_eq!(px(1.234_567), "1.23");
        assert_eq!(px(-0.001), "0");
        assert_eq!(px(10.5), "10.5");
    }

    #[test]
    fn nice_steps() {
        assert!((nice_step(0.13) - 0.2).abs() < 1e-12);
        assert!((nice_step(3.0) - 5.0).abs() < 1e-12);
        assert!((nice_step(7.0) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn ticks_cover_the_range() {
        let a = Axis::linear("x", 0.3, 9.7);
        let t = a.ticks();
        assert!(t.first().is_some_and(|f| *f >= a.min - 1e-9));
        assert!(t.last().is_some_and(|l| *l <= a.max + 1e-9));
        assert!(t.len() >= 4);
    }

    #[test]
    fn series_styles_cycle_colours_and_repeat_the_last_dash() {
        let d = SOLID_THEN_DASHED;
        assert_eq!(Style::nth(0, &d), Style::solid(COLORS[0]));
        assert_eq!(Style::nth(1, &d).dash, "6,4");
        assert_eq!(Style::nth(5, &d).dash, "6,4");
        assert_eq!(Style::nth(COLORS.len(), &d).color, COLORS[0]);
        assert_eq!(Style::nth(3, &[]).dash, "");
    }

    #[test]
    fn markers_are_centred_on_their_point() {
        let mut svg = Svg::new(10.0, 10.0, "t");
        svg.square(5.0, 5.0, 2.0, "s");
        svg.cross(5.0, 5.0, 1.5, "c");
        let out = svg.finish();
        assert!(out.contains(r#"<rect x="3" y="3" width="4" height="4" s/>"#));
        assert!(out.contains(r#"<line x1="3.5" y1="3.5" x2="6.5" y2="6.5" c/>"#));
        assert!(out.contains(r#"<line x1="3.5" y1="6.5" x2="6.5" y2="3.5" c/>"#));
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("q<a&b>"), "q&lt;a&amp;b&gt;");
    }
}

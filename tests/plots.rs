//! The SVG plots, parsed as XML: titles, axes with their labels and units,
//! the number of plotted series, legends; and a golden file that catches an
//! accidental change of layout (regenerate with `CHANGO_UPDATE_GOLDEN=1
//! cargo test --test plots` after a deliberate one, and look at it).

use chango::engine::design::{NotConverged, SeparationErrors, SolverKind};
use chango::engine::flight::chi_table::{ChiRow, ChiTable};
use chango::engine::flight::fly::{
    EngineOutFlown, EngineOutTable, FlightReport, FlightSample, Peak, Peaks,
};
use chango::engine::flight::sim::SeparationState;
use chango::engine::flight::verdict::{load_verdict, IndicatorLimit, LoadLimits, LoadVerdict};
use chango::engine::models::case::DesignPoint;
use chango::engine::montecarlo::{CaseDesign, CaseFlight, CaseOutcome, Draw, SetSpec, Summary};
use chango::plot::montecarlo::{
    alpha_peak_distribution_svg, iteration_histogram_svg, separation_error_scatter_svg,
};
use chango::plot::{self, DesignSpace, LabelledFlight, LabelledTable, WindProfile, WindSource};
use roxmltree::{Document, Node};

/// A synthetic, smooth table: no engine run, so the golden file depends on
/// the plotting code alone.
fn synthetic_table(shift: f64) -> ChiTable {
    let n = 40;
    let rows = (0..n)
        .map(|i| {
            let s = i as f64 / (n - 1) as f64;
            let event = match i {
                0 => "liftoff",
                // Crowded as in a real table: four events in the first
                // 7 kft, a few px apart on a 150 kft axis.
                1 => "pitchover_start",
                6 => "ramp_start",
                9 => "gravity_turn_start",
                39 => "srb_separation",
                _ => "",
            };
            ChiRow {
                delta_altitude_ft: 150_000.0 * s * s,
                roll_deg: 180.0 * (1.0 - (-12.0 * s).exp()),
                pitch_deg: 90.0 - 60.0 * s - shift * s * (1.0 - s) * 10.0,
                yaw_deg: 90.0 + shift * s,
                throttle_pct: if (0.3..0.5).contains(&s) { 85.0 } else { 109.0 },
                time_since_liftoff_s: 125.0 * s,
                event: event.to_string(),
                mach: 4.0 * s,
                dynamic_pressure_pa: 30_000.0 * (std::f64::consts::PI * s).sin(),
                alpha_deg: 0.0,
                beta_deg: 0.0,
            }
        })
        .collect();
    ChiTable { rows }
}

fn synthetic_flight(scale: f64) -> FlightReport {
    let history: Vec<FlightSample> = (0..=250)
        .map(|i| {
            let t = i as f64 * 0.5;
            let a = scale * (-(t - 60.0).powi(2) / 400.0).exp();
            let q = 30_000.0 * (std::f64::consts::PI * t / 125.0).sin();
            FlightSample {
                time_since_liftoff_s: t,
                delta_altitude_m: 0.0,
                alpha_deg: a,
                beta_deg: 0.0,
                alpha_total_deg: a,
                dynamic_pressure_pa: q,
                q_alpha_total_pa_deg: q * a,
                mach: 0.0,
            }
        })
        .collect();
    let peak = |f: fn(&FlightSample) -> f64| {
        let s = history
            .iter()
            .max_by(|a, b| f(a).total_cmp(&f(b)))
            .expect("history is not empty");
        Peak {
            value: f(s),
            time_since_liftoff_s: s.time_since_liftoff_s,
        }
    };
    let p = peak(|s| s.alpha_total_deg);
    FlightReport {
        engine_out: None,
        peaks: Peaks {
            alpha_deg: p,
            beta_deg: p,
            alpha_total_deg: p,
            dynamic_pressure_pa: peak(|s| s.dynamic_pressure_pa),
            q_alpha_total_pa_deg: peak(|s| s.q_alpha_total_pa_deg),
        },
        separation: SeparationState {
            time_since_liftoff_s: 125.0,
            time_since_ignition_s: 125.0,
            delta_altitude_m: 0.0,
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            altitude_rate_m_s: 0.0,
            heading_deg: 0.0,
            altitude_m: 0.0,
            delta_altitude_ft: 0.0,
            earth_relative_speed_m_s: 0.0,
            inertial_speed_m_s: 0.0,
            flight_path_angle_deg: 0.0,
            mach: 0.0,
            dynamic_pressure_pa: 0.0,
            mass_kg: 0.0,
        },
        events: vec![],
        history,
    }
}

/// A quadratic bowl with an infeasible corner and a made-up Powell path.
fn synthetic_design_space() -> DesignSpace {
    let n = 21;
    let az: Vec<f64> = (0..n).map(|i| 86.0 + 3.0 * i as f64 / 20.0).collect();
    let pr: Vec<f64> = (0..n).map(|i| 0.40 + 0.14 * i as f64 / 20.0).collect();
    let mut cost = Vec::new();
    for p in &pr {
        for a in &az {
            let j = 1e-2 * ((a - 87.6) / 1.5).powi(2) + ((p - 0.47) / 0.05).powi(2) * 1e-2 + 1e-9;
            cost.push(if *a > 88.7 && *p > 0.52 { 1e30 } else { j });
        }
    }
    DesignSpace {
        azimuth_deg: az,
        pitch_rate_deg_s: pr,
        cost,
        solution: [87.6, 0.47],
        path: vec![
            ([88.5, 0.42], 1e-2),
            ([87.0, 0.42], 5e-3),
            ([87.6, 0.42], 1e-3),
            ([87.6, 0.50], 4e-3),
            ([87.6, 0.47], 1e-9),
        ],
    }
}

fn synthetic_winds() -> Vec<WindProfile> {
    let alt: Vec<f64> = (0..=60).map(|i| i as f64 * 1000.0).collect();
    let f = |k: f64| -> Vec<f64> { alt.iter().map(|a| k * (a / 12_000.0).sin()).collect() };
    vec![
        WindProfile {
            label: "measured".into(),
            source: WindSource::Measured,
            altitude_m: alt[..30].to_vec(),
            north_m_s: f(5.0)[..30].to_vec(),
            east_m_s: f(30.0)[..30].to_vec(),
        },
        WindProfile {
            label: "monthly mean".into(),
            source: WindSource::MonthlyMean,
            altitude_m: alt.clone(),
            north_m_s: f(3.0),
            east_m_s: f(20.0),
        },
        WindProfile {
            label: "prepared".into(),
            source: WindSource::Prepared,
            altitude_m: alt.clone(),
            north_m_s: f(4.0),
            east_m_s: f(25.0),
        },
    ]
}

fn has_class(n: &Node<'_, '_>, c: &str) -> bool {
    n.attribute("class")
        .is_some_and(|a| a.split_whitespace().any(|x| x == c))
}

fn text_of(n: &Node<'_, '_>) -> String {
    n.descendants()
        .filter(|d| d.has_tag_name("text"))
        .filter_map(|d| d.text())
        .collect()
}

struct Checked {
    title: String,
    axis_labels: Vec<String>,
    series: Vec<(String, String)>,
    legend: Vec<String>,
    x_axes: usize,
    y_axes: usize,
}

/// Parse and check the structure every plot shares (every series a line).
fn check(svg: &str) -> Checked {
    check_with(svg, &["polyline"])
}

/// [`check`], each series drawing at least one of the elements `marks`.
fn check_with(svg: &str, marks: &[&str]) -> Checked {
    let doc = Document::parse(svg).expect("the plot is well-formed XML");
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg");
    assert_eq!(
        root.tag_name().namespace(),
        Some("http://www.w3.org/2000/svg")
    );
    for a in ["width", "height", "viewBox"] {
        assert!(root.attribute(a).is_some(), "svg lacks {a}");
    }
    let title = root
        .descendants()
        .find(|n| n.has_tag_name("text") && has_class(n, "title"))
        .map(|n| text_of(&n))
        .expect("a visible title");
    let axes: Vec<Node<'_, '_>> = root
        .descendants()
        .filter(|n| n.has_tag_name("g") && has_class(n, "axis"))
        .collect();
    let x_axes = axes.iter().filter(|n| has_class(n, "x")).count();
    let y_axes = axes.iter().filter(|n| has_class(n, "y")).count();
    let mut axis_labels = Vec::new();
    for a in &axes {
        let ticks = a
            .descendants()
            .filter(|n| n.has_tag_name("text") && has_class(n, "tick"))
            .count();
        assert!(ticks >= 2, "an axis with {ticks} tick labels");
        let label = a
            .descendants()
            .find(|n| n.has_tag_name("text") && has_class(n, "axis-label"))
            .map(|n| text_of(&n))
            .expect("every axis has a label");
        assert!(
            label.contains('[') && label.ends_with(']'),
            "axis label {label:?} names its unit"
        );
        axis_labels.push(label);
    }
    let series = root
        .descendants()
        .filter(|n| n.has_tag_name("g") && has_class(n, "series"))
        .map(|n| {
            assert!(
                n.descendants()
                    .any(|d| marks.iter().any(|m| d.has_tag_name(*m))),
                "a series draws one of {marks:?}"
            );
            (
                n.attribute("data-panel").unwrap_or("").to_string(),
                n.attribute("data-series").unwrap_or("").to_string(),
            )
        })
        .collect();
    let legend = root
        .descendants()
        .filter(|n| n.has_tag_name("g") && has_class(n, "legend-entry"))
        .map(|n| text_of(&n))
        .collect();
    Checked {
        title,
        axis_labels,
        series,
        legend,
        x_axes,
        y_axes,
    }
}

/// The SHA-256 of a table's CSV, as a design result carries it.
fn sha_of(t: &ChiTable) -> String {
    chango::engine::flight::chi_table::sha256_hex(t.to_csv().as_bytes())
}

fn table_svg(compare: bool) -> String {
    let a = synthetic_table(0.0);
    let b = synthetic_table(1.0);
    let main = LabelledTable {
        label: "v2 (B-0412)".into(),
        sha256: sha_of(&a),
        table: &a,
    };
    let other = LabelledTable {
        label: "v1 (B-0400)".into(),
        sha256: sha_of(&b),
        table: &b,
    };
    plot::chi_table_svg(
        "Chi Table: artemis-2 v2",
        "mission sls-block1-reference · month 5 · balloon B-0412",
        &main,
        if compare { Some(&other) } else { None },
    )
}

#[test]
fn chi_table_plot_has_four_panels_events_and_one_series_per_version() {
    let one = check(&table_svg(false));
    assert_eq!(one.title, "Chi Table: artemis-2 v2");
    assert_eq!((one.x_axes, one.y_axes), (4, 4));
    for l in [
        "delta altitude [kft]",
        "roll [deg]",
        "pitch [deg]",
        "yaw [deg]",
        "throttle [%]",
    ] {
        assert!(one.axis_labels.iter().any(|a| a == l), "missing {l}");
    }
    assert_eq!(one.series.len(), 4);
    // The heading names the mission, month and balloon and the table's
    // SHA-256 head; the legend what each curve is, and the event lines.
    let sha_a = sha_of(&synthetic_table(0.0));
    let sha_b = sha_of(&synthetic_table(1.0));
    let single = table_svg(false);
    let doc = Document::parse(&single).expect("xml");
    let subtitle = doc
        .descendants()
        .find(|n| n.has_tag_name("text") && has_class(n, "subtitle"))
        .map(|n| text_of(&n))
        .expect("a subtitle");
    assert_eq!(
        subtitle,
        format!(
            "mission sls-block1-reference · month 5 · balloon B-0412 · table sha256 {}",
            &sha_a[..12]
        )
    );
    let event_entry = "event (named above the top panels)";
    assert_eq!(
        one.legend,
        vec![
            format!("v2 (B-0412) · sha256 {}", &sha_a[..12]),
            event_entry.to_string()
        ]
    );
    let two = check(&table_svg(true));
    assert_eq!(two.series.len(), 8);
    for panel in ["roll", "pitch", "yaw", "throttle"] {
        let names: Vec<&str> = two
            .series
            .iter()
            .filter(|(p, _)| p == panel)
            .map(|(_, s)| s.as_str())
            .collect();
        assert_eq!(names, vec!["v2 (B-0412)", "v1 (B-0400)"], "panel {panel}");
    }
    assert_eq!(
        two.legend,
        vec![
            format!("v2 (B-0412) · sha256 {}", &sha_a[..12]),
            format!("v1 (B-0400) · sha256 {}", &sha_b[..12]),
            event_entry.to_string()
        ]
    );
    let svg = table_svg(true);
    let doc = Document::parse(&svg).expect("xml");
    let events: Vec<&str> = doc
        .descendants()
        .filter(|n| has_class(n, "event"))
        .filter_map(|n| n.attribute("data-event"))
        .collect();
    // A line in every panel, labelled in the two top panels.
    assert_eq!(events.iter().filter(|e| **e == "srb_separation").count(), 4);
    let labels = label_boxes(&doc);
    for panel in ["roll", "pitch"] {
        let names: Vec<&str> = labels
            .iter()
            .filter(|b| b.panel == panel)
            .map(|b| b.text.as_str())
            .collect();
        assert_eq!(
            names,
            vec![
                "liftoff",
                "pitchover_start",
                "ramp_start",
                "gravity_turn_start",
                "srb_separation"
            ],
            "{panel}"
        );
    }
    assert!(labels
        .iter()
        .all(|b| b.panel == "roll" || b.panel == "pitch"));
}

/// A label's text and estimated box in the document.
struct LabelBox {
    panel: String,
    text: String,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

/// The boxes of every event label (`<text class="event-label">` in a
/// `<g class="event">`), by the plot's own estimate of text width
/// ([`plot::svg::text_width`], 0.62 em a character, more than DejaVu Sans,
/// the renderer's usual sans-serif, averages on these labels: about 0.55
/// em), ascent 0.8 em and descent 0.2 em about the baseline.
fn label_boxes(doc: &Document<'_>) -> Vec<LabelBox> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text") && has_class(n, "event-label"))
        .map(|t| {
            let g = t.parent().expect("in its event group");
            assert!(has_class(&g, "event"));
            let mut b = text_box(&t);
            b.panel = g.attribute("data-panel").unwrap_or("").to_string();
            b
        })
        .collect()
}

/// The estimated box of a `<text>` (font size 12 unless it says), as
/// [`label_boxes`] estimates it.
fn text_box(t: &Node<'_, '_>) -> LabelBox {
    let size = t
        .attribute("font-size")
        .and_then(|v| v.parse().ok())
        .unwrap_or(12.0);
    let text = text_of(t);
    let w = plot::svg::text_width(&text, size);
    let (x, y) = (attr_f64(t, "x"), attr_f64(t, "y"));
    let (x0, x1) = match t.attribute("text-anchor") {
        Some("end") => (x - w, x),
        Some("middle") => (x - w / 2.0, x + w / 2.0),
        _ => (x, x + w),
    };
    LabelBox {
        panel: String::new(),
        text,
        x0,
        x1,
        y0: y - 0.8 * size,
        y1: y + 0.2 * size,
    }
}

fn boxes_meet(a: &LabelBox, b: &LabelBox) -> bool {
    !(a.x1 <= b.x0 || b.x1 <= a.x0 || a.y1 <= b.y0 || b.y1 <= a.y0)
}

/// The points of a series' polylines in document coordinates.
fn polyline_points(series: &Node<'_, '_>) -> Vec<(f64, f64)> {
    series
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .flat_map(|p| {
            p.attribute("points")
                .unwrap_or("")
                .split_whitespace()
                .map(|xy| {
                    let (x, y) = xy.split_once(',').expect("x,y");
                    (x.parse::<f64>().unwrap(), y.parse::<f64>().unwrap())
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Every event label of `svg` clear of: the other labels, the curves of its
/// panel (above the highest point of each curve under it), every other
/// event's line in its panel (which ends below it), and every other text
/// of the page (title, subtitle, legend, panel titles, ticks).
fn assert_labels_clear(svg: &str) {
    let doc = Document::parse(svg).expect("xml");
    let labels = label_boxes(&doc);
    assert!(!labels.is_empty());
    for (i, a) in labels.iter().enumerate() {
        for b in &labels[i + 1..] {
            assert!(
                !boxes_meet(a, b),
                "{:?} meets {:?} ({})",
                a.text,
                b.text,
                a.panel
            );
        }
    }
    for l in &labels {
        for s in doc
            .descendants()
            .filter(|n| has_class(n, "series") && n.attribute("data-panel") == Some(&l.panel))
        {
            let under: Vec<(f64, f64)> = polyline_points(&s)
                .into_iter()
                .filter(|(x, _)| *x >= l.x0 && *x <= l.x1)
                .collect();
            let highest = under.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            assert!(
                l.y1 <= highest,
                "{:?} ({}) reaches y {:.1}, the curve {:?} under it y {highest:.1}",
                l.text,
                l.panel,
                l.y1,
                s.attribute("data-series")
            );
        }
        for g in doc.descendants().filter(|n| {
            has_class(n, "event")
                && n.attribute("data-panel") == Some(&l.panel)
                && n.attribute("data-event") != Some(&l.text)
        }) {
            for line in g.children().filter(|n| n.has_tag_name("line")) {
                let x = attr_f64(&line, "x1");
                let top = attr_f64(&line, "y1").min(attr_f64(&line, "y2"));
                assert!(
                    x < l.x0 || x > l.x1 || top >= l.y1,
                    "the line of {:?} crosses the label {:?} ({})",
                    g.attribute("data-event"),
                    l.text,
                    l.panel
                );
            }
        }
        for t in doc
            .descendants()
            .filter(|n| n.has_tag_name("text") && !has_class(n, "event-label"))
        {
            let b = text_box(&t);
            assert!(
                !boxes_meet(l, &b),
                "{:?} meets the text {:?}",
                l.text,
                b.text
            );
        }
    }
}

#[test]
fn event_labels_clear_each_other_the_curves_the_lines_and_the_text() {
    assert_labels_clear(&table_svg(false));
    assert_labels_clear(&table_svg(true));
    // Before: the labels stood inside the top panels in rows from the top
    // of the frame, over the roll curve's rise and the pitch curve's start.
    // A table whose curves reach the top of their panels where the events
    // crowd, and events spread over the whole axis, some near its right end.
    let mut t = synthetic_table(0.0);
    for (i, r) in t.rows.iter_mut().enumerate() {
        r.event = match i {
            0 => "liftoff",
            1 => "roll_start",
            2 => "pitchover_start",
            3 => "roll_end",
            20 => "max_q",
            36 => "throttle_up",
            38 => "srb_burnout",
            39 => "srb_separation",
            _ => "",
        }
        .to_string();
        r.roll_deg = 180.0;
        r.pitch_deg = 90.0 - 0.1 * i as f64;
    }
    let lt = LabelledTable {
        label: "spread".into(),
        sha256: sha_of(&t),
        table: &t,
    };
    assert_labels_clear(&plot::chi_table_svg("spread", "", &lt, None));
}

/// No two labels of a panel overlap.
fn assert_no_overlap(boxes: &[LabelBox]) {
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            if a.panel != b.panel {
                continue;
            }
            let apart = a.x1 <= b.x0 || b.x1 <= a.x0 || a.y1 <= b.y0 || b.y1 <= a.y0;
            assert!(
                apart,
                "panel {}: {:?} [{:.1}, {:.1}] x [{:.1}, {:.1}] overlaps {:?} [{:.1}, {:.1}] x [{:.1}, {:.1}]",
                a.panel, a.text, a.x0, a.x1, a.y0, a.y1, b.text, b.x0, b.x1, b.y0, b.y1
            );
        }
    }
}

#[test]
fn event_labels_do_not_overlap_even_when_the_events_crowd() {
    // The synthetic table's first four events lie in its first 7 kft.
    let svg = table_svg(true);
    let doc = Document::parse(&svg).expect("xml");
    let boxes = label_boxes(&doc);
    assert_eq!(boxes.len(), 10);
    assert_no_overlap(&boxes);
    // Four events within a few px at the left need several rows; every
    // label stays inside its panel's frame.
    let rows: std::collections::BTreeSet<i64> = boxes.iter().map(|b| b.y1.round() as i64).collect();
    assert!(rows.len() >= 3, "{rows:?}");
    for b in &boxes {
        assert!(
            b.x0 >= 90.0 && b.x1 <= 930.0,
            "{} at {}..{}",
            b.text,
            b.x0,
            b.x1
        );
    }
    // Ten events at the same altitude: ten rows, still no overlap.
    let mut crowded = synthetic_table(0.0);
    for (i, r) in crowded.rows.iter_mut().enumerate().take(10) {
        r.delta_altitude_ft = 10.0 * i as f64;
        r.event = format!("event_{i}");
    }
    let t = LabelledTable {
        label: "crowded".into(),
        sha256: sha_of(&crowded),
        table: &crowded,
    };
    let svg = plot::chi_table_svg("crowded", "", &t, None);
    let boxes = label_boxes(&Document::parse(&svg).expect("xml"));
    assert_eq!(boxes.len(), 2 * 11);
    assert_no_overlap(&boxes);
    assert_labels_clear(&svg);
}

/// A flight whose Mach rises 1 per 30 s and whose beta is 0.4 alpha_t, so
/// that a verdict's Mach ranges cut out a part of it.
fn judged_flight(scale: f64) -> FlightReport {
    let mut r = synthetic_flight(scale);
    for s in &mut r.history {
        s.mach = s.time_since_liftoff_s / 30.0;
        s.delta_altitude_m = 100.0 * s.time_since_liftoff_s;
        s.beta_deg = -0.4 * s.alpha_total_deg;
    }
    r
}

/// Limits over Mach 0.5-1.5 (15-45 s of [`judged_flight`]) for the load
/// indicators and over 2-5 km (20-50 s) for alpha_t.
fn judged_limits(qa: f64, qb: f64, at: f64) -> LoadLimits {
    LoadLimits {
        q_alpha_total_pa_deg: IndicatorLimit {
            limit: qa,
            mach: Some([0.5, 1.5]),
            delta_altitude_m: None,
        },
        q_beta_pa_deg: IndicatorLimit {
            limit: qb,
            mach: Some([0.5, 1.5]),
            delta_altitude_m: None,
        },
        alpha_total_deg: IndicatorLimit {
            limit: at,
            mach: None,
            delta_altitude_m: Some([2_000.0, 5_000.0]),
        },
    }
}

/// The assessment plot of the design flight and a newer balloon's,
/// judged on the newer one against `limits`: the SVG and the verdict.
fn judged_svg(limits: &LoadLimits) -> (String, LoadVerdict, FlightReport) {
    let a = judged_flight(1.0);
    let b = judged_flight(2.5);
    let verdict = load_verdict(&b.history, limits);
    let figure = plot::AssessmentFigure::of(
        "Assessment",
        &[
            LabelledFlight {
                label: "design environment".into(),
                report: &a,
            },
            LabelledFlight {
                label: "newer balloon".into(),
                report: &b,
            },
        ],
        1,
    );
    (plot::assessment_svg(&figure, Some(&verdict)), verdict, b)
}

/// A panel's data-to-document map read off its own tick marks (two
/// ticks of each axis: their values and where they are drawn), so that
/// the test does not reuse the plot's arithmetic.
struct AxesMap {
    x: (f64, f64, f64, f64),
    y: (f64, f64, f64, f64),
}

impl AxesMap {
    fn of(doc: &Document<'_>, panel: &str) -> AxesMap {
        let ticks = |class: &str, coord: &str, offset: f64| {
            let axis = doc
                .descendants()
                .find(|n| {
                    n.has_tag_name("g")
                        && has_class(n, "axis")
                        && has_class(n, class)
                        && n.attribute("data-panel") == Some(panel)
                })
                .expect("the panel's axis");
            let t: Vec<(f64, f64)> = axis
                .descendants()
                .filter(|n| n.has_tag_name("text") && has_class(n, "tick"))
                .map(|n| {
                    (
                        text_of(&n).parse::<f64>().expect("a numeric tick"),
                        attr_f64(&n, coord) - offset,
                    )
                })
                .collect();
            let (first, last) = (t[0], t[t.len() - 1]);
            (first.0, first.1, last.0, last.1)
        };
        // A y tick's label sits 4 px below the tick's line.
        AxesMap {
            x: ticks("x", "x", 0.0),
            y: ticks("y", "y", 4.0),
        }
    }

    fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let lin =
            |(v0, p0, v1, p1): (f64, f64, f64, f64), v: f64| p0 + (v - v0) / (v1 - v0) * (p1 - p0);
        (lin(self.x, x), lin(self.y, y))
    }
}

fn panel_of(indicator: &str) -> (&'static str, f64) {
    match indicator {
        "q_alpha_total_pa_deg" => ("q_alpha_t", 1000.0),
        "q_beta_pa_deg" => ("q_beta", 1000.0),
        _ => ("alpha_t", 1.0),
    }
}

#[test]
fn assessment_plot_has_three_panels_two_flights_and_the_events() {
    let (svg, _, _) = judged_svg(&judged_limits(100_000.0, 100_000.0, 5.0));
    let a = judged_flight(1.0);
    let b = judged_flight(2.5);
    let c = check(&svg);
    assert_eq!((c.x_axes, c.y_axes), (3, 3));
    assert!(c.axis_labels.iter().any(|l| l == "time since liftoff [s]"));
    assert!(c.axis_labels.iter().any(|l| l == "alpha_t [deg]"));
    assert!(c.axis_labels.iter().any(|l| l == "q·alpha_t [kPa·deg]"));
    assert!(c.axis_labels.iter().any(|l| l == "q·|beta| [kPa·deg]"));
    assert_eq!(c.series.len(), 6);
    assert_eq!(
        c.legend,
        vec![
            "design environment",
            "newer balloon",
            "limit over the range judged",
            "judged peak"
        ]
    );
    let doc = Document::parse(&svg).expect("xml");
    // Max q and separation of each flight, as lines in every panel at their
    // times, labelled in the top one without overlap.
    for (report, label) in [(&a, "design environment"), (&b, "newer balloon")] {
        for (event, time) in [
            (
                "max_q",
                report.peaks.dynamic_pressure_pa.time_since_liftoff_s,
            ),
            ("separation", report.separation.time_since_liftoff_s),
        ] {
            let marks: Vec<Node<'_, '_>> = doc
                .descendants()
                .filter(|n| {
                    has_class(n, "event")
                        && n.attribute("data-event") == Some(event)
                        && n.attribute("data-series") == Some(label)
                })
                .collect();
            let panels: Vec<&str> = marks
                .iter()
                .filter_map(|n| n.attribute("data-panel"))
                .collect();
            assert_eq!(
                panels,
                vec!["q_alpha_t", "q_beta", "alpha_t"],
                "{event} of {label}"
            );
            for m in &marks {
                // Attributes are written rounded to 0.01 (`svg::px`).
                assert!((attr_f64(m, "data-time-s") - time).abs() < 0.006);
                let line = m
                    .children()
                    .find(|n| n.has_tag_name("line"))
                    .expect("a line");
                let (x, _) = AxesMap::of(&doc, m.attribute("data-panel").unwrap()).map(time, 0.0);
                assert!((attr_f64(&line, "x1") - x).abs() < 0.02, "{event}: {x}");
            }
        }
    }
    // No engine out in these flights: no engine-out line.
    assert!(!doc
        .descendants()
        .any(|n| n.attribute("data-event") == Some("engine_out")));
    let boxes = label_boxes(&doc);
    let texts: Vec<&str> = boxes.iter().map(|b| b.text.as_str()).collect();
    // q = 30 kPa at t = 62.5 s in both synthetic flights.
    assert_eq!(
        texts,
        vec![
            "max q 30.0 kPa",
            "max q 30.0 kPa",
            "separation",
            "separation"
        ]
    );
    assert!(boxes.iter().all(|b| b.panel == "q_alpha_t"));
    assert_no_overlap(&boxes);
}

/// The judged peak of every indicator is drawn where the verdict puts it
/// (the verdict's value and time, mapped through the panel's own axes),
/// and it is not the whole flight's peak: over Mach 0.5-1.5 (15-45 s) the
/// newer flight's q·alpha_t peaks at the range's end, 45 s, while its
/// whole-flight peak is after 60 s.
#[test]
fn assessment_plot_marks_the_verdicts_peak_not_the_whole_flights() {
    let (svg, verdict, b) = judged_svg(&judged_limits(100_000.0, 100_000.0, 5.0));
    let doc = Document::parse(&svg).expect("xml");
    // Independently of the verdict: the largest q·alpha_t over the samples
    // with 0.5 <= Mach <= 1.5.
    let in_range = b
        .history
        .iter()
        .filter(|s| (0.5..=1.5).contains(&s.mach))
        .max_by(|x, y| x.q_alpha_total_pa_deg.total_cmp(&y.q_alpha_total_pa_deg))
        .unwrap();
    // Sample times are exact multiples of 0.5 s.
    assert!((in_range.time_since_liftoff_s - 45.0).abs() < 1e-12);
    assert!(b.peaks.q_alpha_total_pa_deg.time_since_liftoff_s > 60.0);
    let peaks: Vec<Node<'_, '_>> = doc.descendants().filter(|n| has_class(n, "peak")).collect();
    assert_eq!(peaks.len(), 3, "one judged peak per indicator");
    for i in &verdict.indicators {
        let p = i.peak.expect("in range");
        let (panel, scale) = panel_of(&i.indicator);
        let g = peaks
            .iter()
            .find(|n| n.attribute("data-indicator") == Some(i.indicator.as_str()))
            .expect("the indicator's judged peak");
        assert_eq!(g.attribute("data-panel"), Some(panel));
        assert_eq!(g.attribute("data-series"), Some("newer balloon"));
        assert!((attr_f64(g, "data-time-s") - p.time_since_liftoff_s).abs() < 0.006);
        assert!((attr_f64(g, "data-value") - p.value / scale).abs() < 0.006);
        let circle = g.children().find(|n| n.has_tag_name("circle")).unwrap();
        let (x, y) = AxesMap::of(&doc, panel).map(p.time_since_liftoff_s, p.value / scale);
        // Coordinates written to 0.01 px, ticks read to 0.01 px: 0.03 px.
        assert!(
            (attr_f64(&circle, "cx") - x).abs() < 0.03,
            "{}: {x}",
            i.indicator
        );
        assert!(
            (attr_f64(&circle, "cy") - y).abs() < 0.03,
            "{}: {y}",
            i.indicator
        );
    }
    let qa = peaks
        .iter()
        .find(|n| n.attribute("data-indicator") == Some("q_alpha_total_pa_deg"))
        .unwrap();
    assert!((attr_f64(qa, "data-time-s") - 45.0).abs() < 0.006);
    assert!((attr_f64(qa, "data-value") - in_range.q_alpha_total_pa_deg / 1000.0).abs() < 0.006);
}

/// Each limit is a line at the limit from the first to the last sample the
/// verdict judged: 15-45 s for Mach 0.5-1.5, 20-50 s for 2-5 km, found
/// here from the samples themselves.
#[test]
fn the_limit_line_spans_exactly_the_judged_range() {
    let limits = judged_limits(40_000.0, 30_000.0, 3.0);
    let (svg, _, b) = judged_svg(&limits);
    let doc = Document::parse(&svg).expect("xml");
    let span = |inside: &dyn Fn(&FlightSample) -> bool| {
        let t: Vec<f64> = b
            .history
            .iter()
            .filter(|s| inside(s))
            .map(|s| s.time_since_liftoff_s)
            .collect();
        (t[0], t[t.len() - 1])
    };
    let mach = span(&|s| (0.5..=1.5).contains(&s.mach));
    let dh = span(&|s| (2_000.0..=5_000.0).contains(&s.delta_altitude_m));
    for (got, want) in [(mach.0, 15.0), (mach.1, 45.0), (dh.0, 20.0), (dh.1, 50.0)] {
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }
    for (indicator, limit, (t0, t1)) in [
        ("q_alpha_total_pa_deg", 40.0, mach),
        ("q_beta_pa_deg", 30.0, mach),
        ("alpha_total_deg", 3.0, dh),
    ] {
        let (panel, _) = panel_of(indicator);
        let g = doc
            .descendants()
            .find(|n| has_class(n, "limit") && n.attribute("data-indicator") == Some(indicator))
            .expect("a limit line");
        assert_eq!(g.attribute("data-panel"), Some(panel));
        assert!((attr_f64(&g, "data-value") - limit).abs() < 1e-9);
        assert!((attr_f64(&g, "data-from-s") - t0).abs() < 1e-9);
        assert!((attr_f64(&g, "data-to-s") - t1).abs() < 1e-9);
        let line = g.children().find(|n| n.has_tag_name("line")).unwrap();
        let m = AxesMap::of(&doc, panel);
        let (x0, y) = m.map(t0, limit);
        let (x1, _) = m.map(t1, limit);
        for (attr, want) in [("x1", x0), ("x2", x1), ("y1", y), ("y2", y)] {
            assert!(
                (attr_f64(&line, attr) - want).abs() < 0.03,
                "{indicator} {attr}: {want}"
            );
        }
    }
}

fn verdict_text(svg: &str) -> (String, String, String) {
    let doc = Document::parse(svg).expect("xml");
    let find = |c: &str| {
        doc.descendants()
            .find(|n| n.has_tag_name("text") && has_class(n, c))
            .unwrap_or_else(|| panic!("a {c} text"))
    };
    let line = find("verdict");
    (
        text_of(&find("title")),
        line.attribute("data-verdict").unwrap().to_string(),
        text_of(&find("verdict-detail")),
    )
}

/// The title says the verdict and the line below it every margin, each
/// computed here from the samples: (limit − peak) / limit × 100.
#[test]
fn the_title_says_the_verdict_and_the_margins() {
    let b = judged_flight(2.5);
    let peak = |f: &dyn Fn(&FlightSample) -> f64, inside: &dyn Fn(&FlightSample) -> bool| {
        b.history
            .iter()
            .filter(|s| inside(s))
            .map(f)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mach = |s: &FlightSample| (0.5..=1.5).contains(&s.mach);
    let qa = peak(&|s| s.q_alpha_total_pa_deg, &mach);
    let qb = peak(&|s| s.dynamic_pressure_pa * s.beta_deg.abs(), &mach);
    let at = peak(&|s| s.alpha_total_deg, &|s| {
        (2_000.0..=5_000.0).contains(&s.delta_altitude_m)
    });
    // GO: every limit 20 % above its peak (margin 16.7 %).
    let (title, word, detail) =
        verdict_text(&judged_svg(&judged_limits(qa * 1.2, qb * 1.2, at * 1.2)).0);
    assert_eq!(word, "GO");
    assert!(title.ends_with("— GO"), "{title}");
    let m = (1.2 - 1.0) / 1.2 * 100.0;
    assert_eq!(
        detail.matches(&format!("(margin +{m:.1} %)")).count(),
        3,
        "{detail}"
    );
    // NO-GO: q·alpha_t's limit 10 % below its peak (margin −11.1 %).
    let (title, word, detail) =
        verdict_text(&judged_svg(&judged_limits(qa * 0.9, qb * 1.2, at * 1.2)).0);
    assert_eq!(word, "NO-GO");
    assert!(title.ends_with("— NO-GO"), "{title}");
    let m = (0.9 - 1.0) / 0.9 * 100.0;
    assert!(
        detail.starts_with(&format!(
            "q·alpha_t {:.2} of {:.2} kPa·deg at 45.0 s (margin {m:.1} %)",
            qa / 1000.0,
            qa * 0.9 / 1000.0
        )),
        "{detail}"
    );
    // No limits: not judged, no limit lines, no judged peaks.
    let a = judged_flight(1.0);
    let figure = plot::AssessmentFigure::of(
        "Assessment",
        &[LabelledFlight {
            label: "newer balloon".into(),
            report: &a,
        }],
        0,
    );
    let svg = plot::assessment_svg(&figure, None);
    let (title, word, _) = verdict_text(&svg);
    assert!(title.ends_with("— not judged"), "{title}");
    assert_eq!(word, "not judged");
    assert!(!svg.contains(r#"class="limit""#) && !svg.contains(r#"class="peak""#));
}

/// An engine out is marked in every panel at its time, and a figure read
/// back from its stored JSON draws the same bytes (the service draws
/// every stored assessment's plot from it).
#[test]
fn the_engine_out_is_marked_and_a_stored_figure_draws_the_same_plot() {
    let limits = judged_limits(40_000.0, 30_000.0, 3.0);
    let a = judged_flight(1.0);
    let mut b = judged_flight(2.5);
    b.engine_out = Some(EngineOutFlown {
        since_liftoff_s: 37.5,
        delta_altitude_ft: 12_000.0,
        table: EngineOutTable::Modified,
        coefficients: None,
    });
    let verdict = load_verdict(&b.history, &limits);
    let figure = plot::AssessmentFigure::of(
        "Engine out",
        &[
            LabelledFlight {
                label: "design environment".into(),
                report: &a,
            },
            LabelledFlight {
                label: "engine out at 37.5 s".into(),
                report: &b,
            },
        ],
        1,
    );
    let svg = plot::assessment_svg(&figure, Some(&verdict));
    let doc = Document::parse(&svg).expect("xml");
    let eo: Vec<Node<'_, '_>> = doc
        .descendants()
        .filter(|n| n.attribute("data-event") == Some("engine_out"))
        .collect();
    let panels: Vec<&str> = eo
        .iter()
        .filter_map(|n| n.attribute("data-panel"))
        .collect();
    assert_eq!(panels, vec!["q_alpha_t", "q_beta", "alpha_t"]);
    for g in &eo {
        assert_eq!(g.attribute("data-series"), Some("engine out at 37.5 s"));
        let line = g.children().find(|n| n.has_tag_name("line")).unwrap();
        let (x, _) = AxesMap::of(&doc, g.attribute("data-panel").unwrap()).map(37.5, 0.0);
        assert!((attr_f64(&line, "x1") - x).abs() < 0.03);
    }
    assert!(label_boxes(&doc)
        .iter()
        .any(|b| b.text == "engine out 37.5 s"));
    let stored = serde_json::to_string(&figure).unwrap();
    let back: plot::AssessmentFigure = serde_json::from_str(&stored).unwrap();
    let verdict_back: LoadVerdict =
        serde_json::from_str(&serde_json::to_string(&verdict).unwrap()).unwrap();
    assert_eq!(plot::assessment_svg(&back, Some(&verdict_back)), svg);
}

#[test]
fn winds_plot_has_north_and_east_panels_with_every_profile() {
    let c = check(&plot::winds_svg("Winds", &synthetic_winds(), 50_000.0));
    assert_eq!((c.x_axes, c.y_axes), (2, 2));
    assert!(c
        .axis_labels
        .iter()
        .any(|l| l == "north wind (toward) [m/s]"));
    assert!(c
        .axis_labels
        .iter()
        .any(|l| l == "east wind (toward) [m/s]"));
    assert!(c
        .axis_labels
        .iter()
        .any(|l| l == "altitude above the ellipsoid [km]"));
    assert_eq!(c.series.len(), 6);
    assert_eq!(c.legend, vec!["measured", "monthly mean", "prepared"]);
}

/// (series name, stroke colour, width, dash) of each plotted line of a
/// panel, in drawing order.
fn line_styles(svg: &str, panel: &str) -> Vec<(String, String, f64, String)> {
    let doc = Document::parse(svg).expect("xml");
    doc.descendants()
        .filter(|n| has_class(n, "series") && n.attribute("data-panel") == Some(panel))
        .map(|g| {
            let l = g
                .descendants()
                .find(|n| n.has_tag_name("polyline"))
                .expect("a line");
            (
                g.attribute("data-series").unwrap_or("").to_string(),
                l.attribute("stroke").unwrap_or("").to_string(),
                attr_f64(&l, "stroke-width"),
                l.attribute("stroke-dasharray").unwrap_or("").to_string(),
            )
        })
        .collect()
}

#[test]
fn winds_keep_one_style_per_series_and_the_prepared_line_shows() {
    let all = synthetic_winds();
    let full = plot::winds_svg("Winds", &all, 50_000.0);
    for panel in ["north", "east"] {
        let styles = line_styles(&full, panel);
        let names: Vec<&str> = styles.iter().map(|s| s.0.as_str()).collect();
        // The prepared wind (the blend, lying on the other two) underneath,
        // wider than both, so it shows on either side of them.
        assert_eq!(
            names,
            vec!["prepared", "monthly mean", "measured"],
            "{panel}"
        );
        assert!(
            styles[0].2 >= 2.5 * styles[1].2.max(styles[2].2),
            "{styles:?}"
        );
        // Three colours, three looks.
        let colours: std::collections::BTreeSet<&str> =
            styles.iter().map(|s| s.1.as_str()).collect();
        assert_eq!(colours.len(), 3, "{styles:?}");
        assert_ne!(
            styles[1].3, styles[2].3,
            "mean and measured dashed differently"
        );
    }
    // Whichever profiles are present, each keeps its style.
    let reference = line_styles(&full, "north");
    let style_of = |name: &str| reference.iter().find(|s| s.0 == name).cloned();
    for keep in [vec![1, 2], vec![0, 2], vec![2], vec![2, 1, 0]] {
        let some: Vec<WindProfile> = keep.iter().map(|i| all[*i].clone()).collect();
        let svg = plot::winds_svg("Winds", &some, 50_000.0);
        for s in line_styles(&svg, "north") {
            assert_eq!(Some(s.clone()), style_of(&s.0), "with {keep:?}");
        }
        // The legend's keys match the lines.
        let doc = Document::parse(&svg).expect("xml");
        for e in doc.descendants().filter(|n| has_class(n, "legend-entry")) {
            let name = e.attribute("data-label").expect("label");
            let key = e
                .children()
                .find(|n| n.has_tag_name("line"))
                .expect("a key");
            assert_eq!(
                key.attribute("stroke"),
                style_of(name).as_ref().map(|s| s.1.as_str()),
                "{name}"
            );
        }
    }
}

#[test]
fn every_q_alpha_axis_is_in_kpa_deg() {
    let (assessment, _, _) = judged_svg(&judged_limits(40_000.0, 30_000.0, 3.0));
    let peaks = alpha_peak_distribution_svg("P", &mc_set());
    for svg in [&assessment, &peaks] {
        let labels: Vec<String> = check_with(svg, &["polyline", "rect"])
            .axis_labels
            .into_iter()
            .filter(|l| l.contains("q·alpha_t"))
            .collect();
        assert_eq!(labels.len(), 1, "{labels:?}");
        assert!(labels[0].ends_with("[kPa·deg]"), "{labels:?}");
    }
    // The percentile labels are in kPa·deg too (30 000 + 1500 i Pa·deg).
    let doc = Document::parse(&peaks).expect("xml");
    let texts: Vec<String> = doc
        .descendants()
        .filter(|n| has_class(n, "percentile") && n.attribute("data-panel") == Some("q_alpha_t"))
        .map(|g| text_of(&g))
        .collect();
    assert_eq!(texts.len(), 3);
    for t in &texts {
        assert!(t.ends_with(" kPa·deg") && !t.contains("Pa·deg "), "{t}");
        let v: f64 = t
            .split_whitespace()
            .nth(1)
            .and_then(|v| v.parse().ok())
            .expect("value");
        assert!((30.0..=60.0).contains(&v), "{t}");
    }
}

#[test]
fn design_space_plot_has_a_filled_log_contour_the_path_and_the_solution() {
    let ds = synthetic_design_space();
    let svg = plot::design_space_svg("Design space", &ds);
    let c = check(&svg);
    assert_eq!((c.x_axes, c.y_axes), (1, 1));
    assert_eq!(
        c.axis_labels,
        vec!["launch azimuth [deg]", "initial pitch rate [deg/s]"]
    );
    // Its legend is the shared one: an entry for each kind of mark.
    assert_eq!(
        c.legend,
        vec![
            "Powell path (5 evaluations, in order)",
            "initial guess",
            "solution (87.6000 deg, 0.4700 deg/s)"
        ]
    );
    assert_eq!(
        c.series,
        vec![("design-space".into(), "Powell path".into())]
    );
    let doc = Document::parse(&svg).expect("xml");
    let contour = doc
        .descendants()
        .find(|n| has_class(n, "contour"))
        .expect("contour group");
    let fills: std::collections::BTreeSet<&str> = contour
        .descendants()
        .filter_map(|n| n.attribute("fill"))
        .collect();
    // J spans decades plus the failed corner: several bands, and grey.
    assert!(fills.len() >= 4, "{} fill colours", fills.len());
    assert!(fills.contains("#bdbdbd"), "failed runs are grey");
    let points = doc
        .descendants()
        .find(|n| has_class(n, "path-points"))
        .expect("path points");
    assert_eq!(points.attribute("data-count"), Some("5"));
    assert_eq!(
        points
            .children()
            .filter(|n| n.has_tag_name("circle"))
            .count(),
        5
    );
    assert!(doc.descendants().any(|n| has_class(&n, "solution")));
    let bar = doc
        .descendants()
        .find(|n| has_class(n, "colorbar"))
        .expect("colour bar");
    let labels: Vec<String> = bar
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| text_of(&n))
        .collect();
    assert!(labels.iter().any(|l| l == "1e-5"), "{labels:?}");
    assert!(labels.iter().any(|l| l.contains("log scale")));
}

#[test]
fn plots_are_deterministic() {
    assert_eq!(table_svg(true), table_svg(true));
    let ds = synthetic_design_space();
    assert_eq!(
        plot::design_space_svg("d", &ds),
        plot::design_space_svg("d", &ds)
    );
}

fn golden(name: &str, actual: &str) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    if std::env::var_os("CHANGO_UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        std::fs::write(&path, actual).expect("write golden");
        return;
    }
    let expected = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (CHANGO_UPDATE_GOLDEN=1 writes it)", path.display()));
    if expected != actual {
        let line = expected
            .lines()
            .zip(actual.lines())
            .position(|(a, b)| a != b)
            .map_or(expected.lines().count().min(actual.lines().count()), |i| i);
        panic!(
            "{} changed at line {}:\n  golden: {:?}\n  now:    {:?}\n(if deliberate: CHANGO_UPDATE_GOLDEN=1 cargo test --test plots, then look at it)",
            path.display(),
            line + 1,
            expected.lines().nth(line),
            actual.lines().nth(line)
        );
    }
}

#[test]
fn chi_table_layout_matches_the_golden_file() {
    golden("chi_table.svg", &table_svg(true));
}

#[test]
fn design_space_layout_matches_the_golden_file() {
    golden(
        "design_space.svg",
        &plot::design_space_svg("Design space (synthetic)", &synthetic_design_space()),
    );
}

// ---- Monte Carlo sets (docs/MODEL.md §13.2): outcomes built by hand, no simulation.

fn mc_draw() -> Draw {
    Draw {
        pmbt_f: 60.0,
        srb_thrust_factor: 1.0,
        srb_burn_rate_factor: 1.0,
        core_thrust_factor: 1.0,
        core_flow_factor: 1.0,
        ignition_mass_offset_kg: 0.0,
        wind_deviation_rms_m_s: 3.0,
        wind_change_rms_m_s: 1.5,
    }
}

/// One case: a design of `iterations` with the given separation errors, and
/// (when `flight`) its second-wind flight with peaks growing with the index.
fn mc_case(
    index: u32,
    iterations: u32,
    converged: bool,
    err: (f64, f64),
    flight: bool,
) -> CaseOutcome {
    let i = f64::from(index);
    CaseOutcome {
        index,
        draw: mc_draw(),
        design: Some(CaseDesign {
            solver: SolverKind::Newton,
            converged,
            reason: (!converged).then_some(NotConverged::MaxIterations),
            iterations,
            cost_evaluations: u64::from(iterations) * 3,
            cost: 1e-12,
            solution: DesignPoint {
                launch_azimuth_deg: 88.0,
                pitch_rate_deg_s: 0.47,
            },
            separation_errors: SeparationErrors {
                altitude_rate_m_s: err.0,
                heading_deg: err.1,
            },
            on_bound: false,
            separation_time_s: 125.0,
            chi_table_sha256: format!("{index:064x}"),
        }),
        flight: flight.then(|| CaseFlight {
            alpha_total_peak: Peak {
                value: 2.0 + 0.1 * i + 0.02 * (i * 1.3).sin(),
                time_since_liftoff_s: 60.0,
            },
            // Distinct from the whole flight's, so a plot of the wrong
            // field fails the percentile checks.
            gravity_turn_alpha_total_peak: Peak {
                value: 0.5 + 0.03 * i + 0.01 * (i * 0.9).cos(),
                time_since_liftoff_s: 62.0,
            },
            q_alpha_total_peak: Peak {
                value: 30_000.0 + 1500.0 * i,
                time_since_liftoff_s: 61.0,
            },
            load_verdict: None,
            separation_errors: SeparationErrors {
                altitude_rate_m_s: 2.0 * i.sin(),
                heading_deg: 0.5 * (0.7 * i).cos(),
            },
        }),
        error: (!flight).then(|| "flight on the second wind failed: test".to_string()),
    }
}

/// Twenty cases: 5 designs of 3 iterations, 8 of 4, 4 of 5 (two not
/// converged), 2 of 9 (neither converged), one case refused before its
/// design, one converged design whose flight failed. Converged design
/// errors are of order 1e-5; cases 15 and 17 did not converge but lie
/// among them, cases 16 and 18 lie far off.
fn mc_set() -> Vec<CaseOutcome> {
    let mut v = Vec::new();
    for index in 0..19u32 {
        let (iterations, converged) = match index {
            0..=4 => (3, true),
            5..=12 => (4, true),
            13 | 14 => (5, true),
            15 | 16 => (5, false),
            _ => (9, false),
        };
        let i = f64::from(index);
        let err = match index {
            16 => (0.8, -1.5),
            17 => (5e-6, 5e-6),
            18 => (-0.3, 0.9),
            _ => (
                1e-5 * ((i * 7.0) % 11.0 - 5.0) / 5.0,
                2e-5 * ((i * 3.0) % 7.0 - 3.0) / 3.0,
            ),
        };
        v.push(mc_case(index, iterations, converged, err, index != 7));
    }
    v.push(CaseOutcome {
        index: 19,
        draw: mc_draw(),
        design: None,
        flight: None,
        error: Some("dispersed case refused: test".into()),
    });
    v
}

fn mc_summary(outcomes: &[CaseOutcome]) -> Summary {
    Summary::of(
        &SetSpec::new(outcomes.len().max(1) as u32, 7, 4, SolverKind::Newton),
        DesignPoint {
            launch_azimuth_deg: 88.0,
            pitch_rate_deg_s: 0.47,
        },
        outcomes,
    )
}

fn attr_f64(n: &Node<'_, '_>, a: &str) -> f64 {
    n.attribute(a)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{a} on <{}>", n.tag_name().name()))
}

fn series_node<'a, 'i>(doc: &'a Document<'i>, panel: &str, name: &str) -> Option<Node<'a, 'i>> {
    doc.descendants().find(|n| {
        has_class(n, "series")
            && n.attribute("data-panel") == Some(panel)
            && n.attribute("data-series") == Some(name)
    })
}

/// The markers of a scatter series: (case index, element).
fn markers<'a, 'i>(doc: &'a Document<'i>, panel: &str, series: &str) -> Vec<(u32, Node<'a, 'i>)> {
    series_node(doc, panel, series)
        .map(|g| {
            g.children()
                .filter(|n| n.is_element())
                .map(|n| (attr_f64(&n, "data-case") as u32, n))
                .collect()
        })
        .unwrap_or_default()
}

fn idx(v: &[(u32, Node<'_, '_>)]) -> Vec<u32> {
    v.iter().map(|p| p.0).collect()
}

fn no_data_notes(doc: &Document<'_>) -> Vec<String> {
    doc.descendants()
        .filter(|n| has_class(n, "no-data"))
        .map(|n| n.attribute("data-panel").unwrap_or("").to_string())
        .collect()
}

const MARKS: [&str; 3] = ["rect", "circle", "path"];

#[test]
fn iteration_histogram_has_one_stacked_bar_per_iteration_count() {
    let outcomes = mc_set();
    let summary = mc_summary(&outcomes);
    let hist = &summary.iteration_histogram;
    assert_eq!(hist.len(), 4, "the fixture has four iteration counts");
    let svg = iteration_histogram_svg("Iterations", &summary);
    let c = check_with(&svg, &MARKS);
    assert_eq!(c.title, "Iterations");
    assert_eq!((c.x_axes, c.y_axes), (1, 1));
    assert!(c.axis_labels.iter().any(|l| l == "designs [count]"));
    assert_eq!(
        c.series,
        vec![
            ("iterations".into(), "converged".into()),
            ("iterations".into(), "not converged".into())
        ]
    );
    assert_eq!(c.legend, vec!["converged", "not converged"]);
    let doc = Document::parse(&svg).expect("xml");
    let bars: Vec<Node<'_, '_>> = doc
        .descendants()
        .filter(|n| n.has_tag_name("rect") && has_class(n, "bar"))
        .collect();
    assert_eq!(bars.len(), hist.len());
    let iters: Vec<u32> = bars
        .iter()
        .map(|b| attr_f64(b, "data-iterations") as u32)
        .collect();
    assert_eq!(iters, hist.iter().map(|b| b.iterations).collect::<Vec<_>>());
    // Left to right, heights ordered as the counts, a common baseline.
    let heights: Vec<f64> = bars.iter().map(|b| attr_f64(b, "height")).collect();
    for i in 0..hist.len() {
        assert_eq!(attr_f64(&bars[i], "data-count") as u32, hist[i].count);
        let bottom = attr_f64(&bars[i], "y") + heights[i];
        assert!((bottom - (attr_f64(&bars[0], "y") + heights[0])).abs() < 0.02);
        for j in 0..hist.len() {
            if hist[i].count < hist[j].count {
                assert!(heights[i] < heights[j], "bar {i} vs {j}: {heights:?}");
            }
            if i > 0 {
                assert!(attr_f64(&bars[i], "x") > attr_f64(&bars[i - 1], "x"));
            }
        }
    }
    // Heights proportional to the counts.
    let per = heights[1] / f64::from(hist[1].count);
    for (h, b) in heights.iter().zip(hist) {
        assert!((h - per * f64::from(b.count)).abs() < 0.05);
    }
    // Each bar's count is written on it.
    let labels: Vec<String> = doc
        .descendants()
        .filter(|n| has_class(n, "count"))
        .map(|n| text_of(&n))
        .collect();
    assert_eq!(labels, vec!["5", "8", "4", "2"]);
    // Stacked: the 5-iteration bar is half converged, half not; the
    // 9-iteration bar has no converged segment.
    let conv = series_node(&doc, "iterations", "converged").expect("converged");
    let not = series_node(&doc, "iterations", "not converged").expect("not converged");
    let seg_h = |g: &Node<'_, '_>| -> Vec<f64> {
        g.children()
            .filter(|n| n.has_tag_name("rect"))
            .map(|n| attr_f64(&n, "height"))
            .collect()
    };
    let (ch, nh) = (seg_h(&conv), seg_h(&not));
    assert_eq!((ch.len(), nh.len()), (3, 2));
    assert!((ch[2] + nh[0] - heights[2]).abs() < 0.05);
    assert!((ch[2] - nh[0]).abs() < 0.02);
    assert!((nh[1] - heights[3]).abs() < 0.02);
}

#[test]
fn scatter_has_one_marker_per_case_in_its_series_and_panel() {
    let outcomes = mc_set();
    let svg = separation_error_scatter_svg("Separation errors", &outcomes);
    let c = check_with(&svg, &MARKS);
    assert_eq!((c.x_axes, c.y_axes), (2, 2));
    // Tiny design errors get a prefixed unit; the flights' stay in SI.
    assert_eq!(
        c.axis_labels,
        vec![
            "altitude-rate error [µm/s]",
            "heading error [µdeg]",
            "altitude-rate error [m/s]",
            "heading error [deg]"
        ]
    );
    assert_eq!(c.legend, vec!["converged", "not converged"]);
    let doc = Document::parse(&svg).expect("xml");
    let cases = |panel: &str, series: &str| markers(&doc, panel, series);
    let converged: Vec<u32> = outcomes
        .iter()
        .filter(|o| o.converged())
        .map(|o| o.index)
        .collect();
    assert_eq!(converged.len(), 15);
    let design_conv = cases("design", "converged");
    let design_not = cases("design", "not converged");
    assert_eq!(idx(&design_conv), converged);
    assert_eq!(idx(&design_not), vec![15, 16, 17, 18]);
    assert!(design_conv.iter().all(|(_, n)| n.has_tag_name("circle")));
    assert!(design_not.iter().all(|(_, n)| n.has_tag_name("path")));
    // The axes fit the converged runs: the far-off cases sit on the frame,
    // those among them (15, 17) do not, and none of the converged.
    let pinned: Vec<u32> = design_conv
        .iter()
        .chain(&design_not)
        .filter(|(_, n)| n.attribute("data-pinned") == Some("true"))
        .map(|p| p.0)
        .collect();
    assert_eq!(pinned, vec![16, 18]);
    // Case 7's flight failed; case 19 has no design.
    let flight_conv = cases("flight", "converged");
    let expect: Vec<u32> = converged.iter().copied().filter(|i| *i != 7).collect();
    assert_eq!(idx(&flight_conv), expect);
    assert_eq!(idx(&cases("flight", "not converged")), vec![15, 16, 17, 18]);
    // The markers carry the errors and sit where they say: x grows with
    // the altitude-rate error, y falls as the heading error grows.
    for (i, n) in &flight_conv {
        let f = outcomes[*i as usize].flight.as_ref().expect("flight");
        // Exactly: the attributes round-trip.
        assert_eq!(
            attr_f64(n, "data-x").to_bits(),
            f.separation_errors.altitude_rate_m_s.to_bits()
        );
        assert_eq!(
            attr_f64(n, "data-y").to_bits(),
            f.separation_errors.heading_deg.to_bits()
        );
    }
    for w in [&design_conv, &flight_conv] {
        for (_, a) in w.iter() {
            for (_, b) in w.iter() {
                if attr_f64(a, "data-x") < attr_f64(b, "data-x") {
                    assert!(attr_f64(a, "cx") <= attr_f64(b, "cx"));
                }
                if attr_f64(a, "data-y") < attr_f64(b, "data-y") {
                    assert!(attr_f64(a, "cy") >= attr_f64(b, "cy"));
                }
            }
        }
    }
}

#[test]
fn peak_distribution_marks_the_percentiles_where_they_are() {
    let outcomes = mc_set();
    let summary = mc_summary(&outcomes);
    let svg = alpha_peak_distribution_svg("Peaks", &outcomes);
    let c = check_with(&svg, &MARKS);
    assert_eq!((c.x_axes, c.y_axes), (2, 2));
    for l in [
        "peak alpha_t [deg]",
        "peak q·alpha_t [kPa·deg]",
        "flights [count]",
    ] {
        assert!(c.axis_labels.iter().any(|a| a == l), "missing {l}");
    }
    let doc = Document::parse(&svg).expect("xml");
    let flights = outcomes.iter().filter(|o| o.flight.is_some()).count();
    assert_eq!(flights, 18);
    let percentiles = [
        (
            "alpha_t",
            summary.flight_gravity_turn_alpha_total_peak_deg.expect("p"),
        ),
        (
            "q_alpha_t",
            summary.flight_q_alpha_total_peak_pa_deg.expect("p"),
        ),
    ];
    for (panel, p) in percentiles {
        let bars: Vec<Node<'_, '_>> = doc
            .descendants()
            .filter(|n| has_class(n, "bars") && n.attribute("data-panel") == Some(panel))
            .flat_map(|g| g.children().filter(|n| has_class(n, "bar")))
            .collect();
        assert!(bars.len() >= 5, "{panel}: {} bins", bars.len());
        let total: f64 = bars.iter().map(|b| attr_f64(b, "data-count")).sum();
        assert_eq!(total as usize, flights, "{panel}: every flight binned");
        let marks: Vec<(String, f64, f64)> = doc
            .descendants()
            .filter(|n| has_class(n, "percentile") && n.attribute("data-panel") == Some(panel))
            .map(|g| {
                let line = g
                    .children()
                    .find(|n| n.has_tag_name("line"))
                    .expect("a line");
                (
                    g.attribute("data-percentile").unwrap_or("").to_string(),
                    attr_f64(&g, "data-value"),
                    attr_f64(&line, "x1"),
                )
            })
            .collect();
        let names: Vec<&str> = marks.iter().map(|m| m.0.as_str()).collect();
        assert_eq!(names, vec!["p50", "p90", "p99"], "{panel}");
        assert_eq!(
            (marks[0].1, marks[1].1, marks[2].1),
            (p.p50, p.p90, p.p99),
            "{panel}: the summary's nearest-rank values"
        );
        assert!(
            marks[0].2 < marks[1].2 && marks[1].2 < marks[2].2,
            "{panel}"
        );
        // Each marker lies inside the bar of its bin, in proportion.
        for (_, v, x) in &marks {
            let bar = bars
                .iter()
                .find(|b| {
                    let tol = 1e-9 * v.abs();
                    attr_f64(b, "data-lo") - tol <= *v && *v <= attr_f64(b, "data-hi") + tol
                })
                .expect("a bin holds the percentile");
            let (bx, bw) = (attr_f64(bar, "x"), attr_f64(bar, "width"));
            let f = (v - attr_f64(bar, "data-lo"))
                / (attr_f64(bar, "data-hi") - attr_f64(bar, "data-lo"));
            assert!((x - (bx + f * bw)).abs() < 0.05, "{panel}: {v} at {x}");
        }
    }
    assert!(no_data_notes(&doc).is_empty());
}

#[test]
fn monte_carlo_plots_are_deterministic_whatever_the_order() {
    let outcomes = mc_set();
    let mut reversed = outcomes.clone();
    reversed.reverse();
    let summary = mc_summary(&outcomes);
    assert_eq!(
        iteration_histogram_svg("t", &summary),
        iteration_histogram_svg("t", &summary)
    );
    assert_eq!(
        iteration_histogram_svg("t", &summary),
        iteration_histogram_svg("t", &mc_summary(&reversed))
    );
    for f in [separation_error_scatter_svg, alpha_peak_distribution_svg] {
        assert_eq!(f("t", &outcomes), f("t", &outcomes));
        assert_eq!(f("t", &outcomes), f("t", &reversed));
    }
}

#[test]
fn monte_carlo_plots_of_empty_sets_say_no_data() {
    let none: Vec<CaseOutcome> = vec![];
    let svg = iteration_histogram_svg("Empty & <odd>", &mc_summary(&none));
    let c = check_with(&svg, &MARKS);
    assert_eq!(c.title, "Empty & <odd>");
    assert!(c.series.is_empty() && c.legend.is_empty());
    let doc = Document::parse(&svg).expect("xml");
    assert_eq!(no_data_notes(&doc), vec!["iterations"]);

    let svg = separation_error_scatter_svg("Empty", &none);
    let c = check_with(&svg, &MARKS);
    assert_eq!((c.x_axes, c.y_axes), (2, 2));
    assert!(c.series.is_empty());
    assert_eq!(
        no_data_notes(&Document::parse(&svg).expect("xml")),
        vec!["design", "flight"]
    );

    let svg = alpha_peak_distribution_svg("Empty", &none);
    let c = check_with(&svg, &MARKS);
    assert_eq!((c.x_axes, c.y_axes), (2, 2));
    assert!(c.series.is_empty());
    let doc = Document::parse(&svg).expect("xml");
    assert_eq!(no_data_notes(&doc), vec!["alpha_t", "q_alpha_t"]);
    assert!(!doc.descendants().any(|n| has_class(&n, "percentile")));

    // Designs but no flight at all, none converged.
    let failed: Vec<CaseOutcome> = (0..3)
        .map(|i| mc_case(i, 50, false, (0.1 * f64::from(i), -0.2), false))
        .collect();
    let summary = mc_summary(&failed);
    let svg = iteration_histogram_svg("All failed", &summary);
    let c = check_with(&svg, &MARKS);
    assert_eq!(
        c.series,
        vec![("iterations".into(), "not converged".into())]
    );
    assert_eq!(c.legend, vec!["not converged"]);
    let svg = separation_error_scatter_svg("All failed", &failed);
    let c = check_with(&svg, &MARKS);
    assert_eq!(c.series, vec![("design".into(), "not converged".into())]);
    let doc = Document::parse(&svg).expect("xml");
    assert_eq!(no_data_notes(&doc), vec!["flight"]);
    // With nothing converged the axes fit every point: none pinned.
    assert!(!doc
        .descendants()
        .any(|n| n.attribute("data-pinned").is_some()));
    let svg = alpha_peak_distribution_svg("All failed", &failed);
    check_with(&svg, &MARKS);
    assert_eq!(
        no_data_notes(&Document::parse(&svg).expect("xml")),
        vec!["alpha_t", "q_alpha_t"]
    );
}

#[test]
fn histogram_subtitle_never_rounds_up_to_all_converged() {
    let note = |n: u32, not_converged: u32| -> String {
        let outcomes: Vec<CaseOutcome> = (0..n)
            .map(|i| mc_case(i, 4, i >= not_converged, (0.0, 0.0), false))
            .collect();
        let svg = iteration_histogram_svg("t", &mc_summary(&outcomes));
        let doc = Document::parse(&svg).expect("xml");
        let note = doc
            .descendants()
            .find(|n| n.has_tag_name("text") && has_class(n, "note"))
            .map(|n| text_of(&n))
            .expect("a note");
        note
    };
    assert!(
        note(2000, 1).contains("1999 converged (99.9%)"),
        "{}",
        note(2000, 1)
    );
    assert!(note(2000, 0).contains("2000 converged (100.0%)"));
    assert!(note(3, 1).contains("2 converged (66.6%)"));
    assert!(note(0, 0).contains("0 converged (0.0%)"));
    assert_eq!(
        chango::plot::montecarlo::percent_floor(19_999, 20_000),
        "99.9%"
    );
    assert_eq!(chango::plot::montecarlo::percent_floor(1, 2000), "0.0%");
}

/// [`mc_set`] with each flight's load verdict: the judged q·alpha_t peak
/// (over Mach 0.5-1.5) 20 000 + 1 300 i Pa·deg at Mach 1, except case 3,
/// which never reaches the range (Mach 0.3 only).
fn mc_set_judged(limit: f64) -> Vec<CaseOutcome> {
    let limits = judged_limits(limit, 1e9, 1e9);
    let mut v = mc_set();
    for o in &mut v {
        let i = f64::from(o.index);
        if let Some(f) = &mut o.flight {
            let q = 20_000.0;
            let a = (20_000.0 + 1_300.0 * i) / q;
            let s = FlightSample {
                time_since_liftoff_s: 60.0,
                delta_altitude_m: 3_000.0,
                alpha_deg: a,
                beta_deg: 0.0,
                alpha_total_deg: a,
                dynamic_pressure_pa: q,
                q_alpha_total_pa_deg: q * a,
                mach: if o.index == 3 { 0.3 } else { 1.0 },
            };
            f.load_verdict = Some(load_verdict(&[s], &limits));
        }
    }
    v
}

/// The Monte Carlo q·alpha_t plot draws the mission's limit over the
/// judged peaks and counts the flights over it: the count equals the one
/// made here from the outcomes' verdicts (margin < 0), and the limit is
/// drawn where the axis puts it.
#[test]
fn monte_carlo_q_alpha_plot_draws_the_limit_and_counts_the_flights_over_it() {
    let limit = 35_000.0;
    let outcomes = mc_set_judged(limit);
    let svg = alpha_peak_distribution_svg("Peaks", &outcomes);
    let doc = Document::parse(&svg).expect("xml");
    let judged: Vec<_> = outcomes
        .iter()
        .filter_map(|o| o.flight.as_ref())
        .map(|f| f.load_verdict.as_ref().unwrap().indicators[0].clone())
        .collect();
    let over = judged
        .iter()
        .filter(|i| i.margin_pct.is_some_and(|m| m < 0.0))
        .count();
    let never = judged.iter().filter(|i| i.peak.is_none()).count();
    let n = judged.len() - never;
    // 18 flights (case 7 has none, 19 no design), case 3 never in range;
    // 20 000 + 1 300 i > 35 000 for i >= 12: cases 12..=18.
    assert_eq!((n, never, over), (17, 1, 7));
    let g = doc
        .descendants()
        .find(|n| has_class(n, "limit") && n.attribute("data-panel") == Some("q_alpha_t_judged"))
        .expect("the limit in the judged panel");
    assert_eq!(g.attribute("data-over"), Some(over.to_string().as_str()));
    assert_eq!(g.attribute("data-flights"), Some(n.to_string().as_str()));
    assert_eq!(g.attribute("data-not-judged"), Some("1"));
    assert!((attr_f64(&g, "data-value") - limit).abs() < 1e-9);
    let label = text_of(&g);
    assert!(
        label.starts_with(&format!("limit 35.00 kPa·deg: {over} of {n} flights over")),
        "{label}"
    );
    let line = g.children().find(|n| n.has_tag_name("line")).unwrap();
    let (x, _) = AxesMap::of(&doc, "q_alpha_t_judged").map(limit / 1000.0, 0.0);
    assert!((attr_f64(&line, "x1") - x).abs() < 0.03, "{x}");
    // The whole flight's panel has no limit: it is not what a limit judges.
    assert!(!doc
        .descendants()
        .any(|n| has_class(&n, "limit") && n.attribute("data-panel") == Some("q_alpha_t")));
    // A limit above every peak: none over, and the axis reaches the limit.
    let svg = alpha_peak_distribution_svg("Peaks", &mc_set_judged(60_000.0));
    let doc = Document::parse(&svg).expect("xml");
    let g = doc
        .descendants()
        .find(|n| has_class(n, "limit") && n.attribute("data-panel") == Some("q_alpha_t_judged"))
        .unwrap();
    assert_eq!(g.attribute("data-over"), Some("0"));
    let line = g.children().find(|n| n.has_tag_name("line")).unwrap();
    let (x, _) = AxesMap::of(&doc, "q_alpha_t_judged").map(60.0, 0.0);
    assert!((attr_f64(&line, "x1") - x).abs() < 0.03, "{x}");
    assert!(x <= 90.0 + 830.0, "the limit inside the panel");
}

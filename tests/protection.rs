//! The statistical load check (docs/MODEL.md §10, chango's choices):
//! the wind change switched off reproduces the deterministic flight bit for
//! bit; the drawn winds have the stated conditional Gaussian statistics;
//! the fraction over a limit set at a known probability matches the
//! binomial expectation; the result does not depend on the thread count;
//! the plot marks what the numbers say; and the command line.

// "Bit for bit" and "the same result" are exact properties: these tests
// compare floats exactly on purpose.
#![allow(clippy::float_cmp)]

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

use roxmltree::{Document, Node};

use chango::engine::data::rra;
use chango::engine::design::{design, DesignOptions};
use chango::engine::environment;
use chango::engine::flight::chi_table::ChiTable;
use chango::engine::flight::fly::fly_table;
use chango::engine::flight::verdict::{load_verdict, LoadLimits, RangeQuantity, Verdict};
use chango::engine::models::case::Case;
use chango::engine::models::model::Model;
use chango::engine::montecarlo::protection::{
    indicator_statistics, protect, statistical_verdict, ProtectionModel, ProtectionResult,
    ProtectionSpec,
};
use chango::engine::reference::MissionData;
use chango::plot::protection::protection_svg;

const TAMPA: &str = "data/soundings/iem_raob_KTBW_1999050400Z.txt";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The reference mission's case on the Tampa balloon of 1999-05-04 00Z
/// (May), as `chango design --sounding … --month 5` builds it.
fn tampa_case() -> &'static Case {
    static CASE: OnceLock<Case> = OnceLock::new();
    CASE.get_or_init(|| {
        let text = std::fs::read_to_string(root().join(TAMPA)).expect("the Tampa sounding");
        let measured = environment::parse_profile_text(&text, None).expect("parses");
        MissionData::reference()
            .case_for_profile(5, &measured, None, None)
            .expect("case")
    })
}

fn design_table(case: &Case) -> ChiTable {
    let model = Model::from_case(case).expect("model");
    design(&model, DesignOptions::default(), |_| {
        ControlFlow::Continue(())
    })
    .expect("design")
    .result
    .chi_table
}

/// The table designed on the May mean (not on the balloon): flown on the
/// balloon its loads are set by the balloon's departure from the mean, not
/// zero by construction.
fn may_mean_table() -> &'static ChiTable {
    static TABLE: OnceLock<ChiTable> = OnceLock::new();
    TABLE.get_or_init(|| {
        design_table(
            &MissionData::reference()
                .case_for_month(5, None)
                .expect("May"),
        )
    })
}

fn limits() -> LoadLimits {
    MissionData::reference().load_limits
}

fn run(
    table: &ChiTable,
    case: &Case,
    l: &LoadLimits,
    spec: &ProtectionSpec,
    threads: usize,
) -> ProtectionResult {
    protect(table, case, l, spec, threads, |_| ControlFlow::Continue(())).expect("check runs")
}

/// (a) With rho_t = 1 (hours = 0) every draw's wind is the balloon's bit
/// for bit, so every flight is the deterministic flight of the table on
/// the balloon, bit for bit: every draw's peaks are the deterministic
/// verdict's, every fraction over a limit is 0 or 1 (1 exactly where the
/// deterministic check fails), and the statistical verdict is the
/// deterministic one. One limit is set just under the balloon's peak so
/// that both 0 and 1 occur.
#[test]
fn no_wind_change_reproduces_the_deterministic_flight_bit_for_bit() {
    let case = tampa_case();
    let table = may_mean_table();
    let model = Model::from_case(case).unwrap();
    let det = fly_table(&model, table, None).expect("flies");
    let mut l = limits();
    let base = load_verdict(&det.history, &l);
    let qb = base.indicators[1].peak.expect("q·beta in range").value;
    l.q_beta_pa_deg.limit = qb * (1.0 - 1e-9);
    let deterministic = load_verdict(&det.history, &l);
    assert!(!deterministic.indicators[1].within_limit);

    let spec = ProtectionSpec::new(12, 20261221, 5, 0.0);
    let pm = ProtectionModel::new(case, spec.clone()).unwrap();
    assert_eq!(pm.rho_t().to_bits(), 1f64.to_bits());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let want = serde_json::to_string(&det).unwrap();
    for i in [0, 5, 11] {
        let w = pm.case_of(i).environment.wind;
        let b = &case.environment.wind;
        assert_eq!(bits(&w.east_m_s), bits(&b.east_m_s), "draw {i} east");
        assert_eq!(bits(&w.north_m_s), bits(&b.north_m_s), "draw {i} north");
        // The whole flight, every sample of every history.
        let f = pm.flight_of(table, i).expect("flies");
        assert_eq!(serde_json::to_string(&f).unwrap(), want, "draw {i}");
    }

    let r = run(table, case, &l, &spec, 2);
    assert_eq!(r.balloon_verdict.as_ref(), Some(&deterministic));
    for (s, d) in r.indicators.iter().zip(&deterministic.indicators) {
        let peak = d.peak.map(|p| p.value.to_bits());
        for p in &s.peaks {
            assert_eq!(p.map(f64::to_bits), peak, "{}", s.indicator);
        }
        let f = s.fraction_over_limit;
        assert_eq!(f, if d.within_limit { 0.0 } else { 1.0 }, "{}", s.indicator);
        assert_eq!(s.p99_865.map(f64::to_bits), peak);
    }
    assert_eq!(r.verdict, deterministic.verdict);
    assert_eq!(r.failed, deterministic.failed);
    assert!(r.failed.contains(&"q_beta_pa_deg".to_string()));
}

/// Linear interpolation of the RRA rows at z (held outside): written here
/// again, independently of the engine's.
fn rra_at(rows: &[rra::RraWindRow], z: f64, f: impl Fn(&rra::RraWindRow) -> f64) -> f64 {
    if z <= rows[0].altitude_msl_m {
        return f(&rows[0]);
    }
    for w in rows.windows(2) {
        if z <= w[1].altitude_msl_m {
            let t = (z - w[0].altitude_msl_m) / (w[1].altitude_msl_m - w[0].altitude_msl_m);
            return f(&w[0]) + t * (f(&w[1]) - f(&w[0]));
        }
    }
    f(&rows[rows.len() - 1])
}

fn corr(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

/// (b, the draw) Given the balloon, W_L at a node is Gaussian with mean
/// mean + rho_t (W_b - mean) and standard deviation sqrt(1 - rho_t^2) sd,
/// mean and sd the RRA May Table I values at the node (interpolated here
/// independently). With 4 000 draws at 4 h: the fraction of draws above
/// the conditional mean + 1 sd must be 1 - Phi(1) = 0.158655 within 4
/// binomial standard errors (0.0231), for east and north at 12 km; the
/// sample correlation of east with north must be the RRA r_UV, and of east
/// at 12 km with east 2 km higher the Matérn-3/2 value of the change's
/// 2 km scale, (1 + sqrt 3) exp(-sqrt 3) = 0.4834, each within 4 standard
/// errors of a correlation, 4 (1 - r^2) / sqrt(n).
#[test]
fn drawn_winds_have_the_conditional_gaussian_statistics() {
    let case = tampa_case();
    let n = 4000u32;
    let spec = ProtectionSpec::new(n, 7, 5, 4.0);
    let pm = ProtectionModel::new(case, spec).unwrap();
    let rho = (-4.0f64 / 60.0).exp();
    assert!((pm.rho_t() - rho).abs() < 1e-15);
    let q = (1.0 - rho * rho).sqrt();
    let w = &case.environment.wind;
    let node = |h: f64| w.altitude_m.iter().position(|&a| a >= h).expect("node");
    let (j, k) = (node(12_000.0), node(14_000.0));
    let d = w.altitude_m[k] - w.altitude_m[j];
    assert!((d - 2000.0).abs() < 300.0, "nodes {d} m apart");
    let rows = rra::cape_canaveral_winds_2006_month(5).unwrap().rows();
    let z = w.altitude_m[j] - case.mission.geoid_undulation_m;
    let (mu, mv) = (
        rra_at(rows, z, |r| r.mean_u_m_s),
        rra_at(rows, z, |r| r.mean_v_m_s),
    );
    let (su, sv) = (
        rra_at(rows, z, |r| r.sd_u_m_s),
        rra_at(rows, z, |r| r.sd_v_m_s),
    );
    let r_uv = rra_at(rows, z, |r| r.r_uv);
    let ce = mu + rho * (w.east_m_s[j] - mu);
    let cn = mv + rho * (w.north_m_s[j] - mv);
    let (mut east, mut north, mut east_hi) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        let c = pm.case_of(i);
        east.push(c.environment.wind.east_m_s[j]);
        north.push(c.environment.wind.north_m_s[j]);
        east_hi.push(c.environment.wind.east_m_s[k]);
    }
    let p = 0.158_655_253_931_457;
    let tol = 4.0 * (p * (1.0 - p) / f64::from(n)).sqrt();
    let frac = |v: &[f64], thr: f64| v.iter().filter(|&&x| x > thr).count() as f64 / f64::from(n);
    let fe = frac(&east, ce + q * su);
    let fn_ = frac(&north, cn + q * sv);
    assert!((fe - p).abs() < tol, "east: {fe} vs {p} ± {tol}");
    assert!((fn_ - p).abs() < tol, "north: {fn_} vs {p} ± {tol}");
    let se = |r: f64| 4.0 * (1.0 - r * r) / f64::from(n).sqrt();
    let r = corr(&east, &north);
    assert!(
        (r - r_uv).abs() < se(r_uv),
        "U-V correlation {r} vs RRA {r_uv}"
    );
    let s3 = 3f64.sqrt() * d / 2000.0;
    let matern = (1.0 + s3) * (-s3).exp();
    let r = corr(&east, &east_hi);
    assert!(
        (r - matern).abs() < se(matern),
        "vertical correlation {r} vs {matern} at {d} m"
    );
}

/// (b, the flights) The limit set at the deterministic peak of the table on
/// the balloon: the change drawn is symmetric (e and -e equally likely), so
/// to first order in the change the peak is above the limit with
/// probability p = 1/2. With a small change (0.25 h: sqrt(1 - rho_t^2) =
/// 0.091, about 1 m/s per component where the month's sd is 10 m/s) the
/// second-order terms are far below the binomial scatter; the fraction of
/// 400 draws over the limit must be 1/2 within 4 sqrt(p (1 - p) / n) = 0.1,
/// and the median peak must be within a few tenths of a percent of the
/// limit while p99.865 is over it.
#[test]
fn fraction_over_a_limit_at_the_median_matches_the_binomial_expectation() {
    let case = tampa_case();
    let table = may_mean_table();
    let model = Model::from_case(case).unwrap();
    let det = fly_table(&model, table, None).unwrap();
    let mut l = limits();
    let v = load_verdict(&det.history, &l);
    let peak = v.indicators[0].peak.expect("q·alpha_t in range").value;
    l.q_alpha_total_pa_deg.limit = peak;
    let n = 400u32;
    let r = run(table, case, &l, &ProtectionSpec::new(n, 99, 5, 0.25), 2);
    assert!(r.failures.is_empty(), "{:?}", r.failures);
    let s = &r.indicators[0];
    let p = 0.5;
    let tol = 4.0 * (p * (1.0 - p) / f64::from(n)).sqrt();
    assert!(
        (s.fraction_over_limit - p).abs() < tol,
        "fraction over {} vs {p} ± {tol}",
        s.fraction_over_limit
    );
    let p50 = s.p50.unwrap();
    assert!((p50 - peak).abs() < 0.01 * peak, "p50 {p50} vs {peak}");
    assert!(s.p99_865.unwrap() > peak);
    assert_eq!(r.verdict, Verdict::NoGo);
    assert!(r.failed.contains(&"q_alpha_total_pa_deg".to_string()));
}

/// (c) The same seed gives the same result on 1 and 2 threads (draw i
/// depends on (seed, i) alone), byte for byte in JSON; another seed gives
/// other draws. (d) The reported percentiles are the nearest-rank ones of
/// the reported peaks, recomputed here.
#[test]
fn same_seed_same_result_on_one_and_two_threads() {
    let case = tampa_case();
    let table = may_mean_table();
    let spec = ProtectionSpec::new(24, 424242, 5, 4.0);
    let one = run(table, case, &limits(), &spec, 1);
    let two = run(table, case, &limits(), &spec, 2);
    assert_eq!(one, two);
    assert_eq!(
        serde_json::to_string(&one).unwrap(),
        serde_json::to_string(&two).unwrap()
    );
    let other = run(
        table,
        case,
        &limits(),
        &ProtectionSpec {
            seed: 424243,
            ..spec.clone()
        },
        2,
    );
    assert_ne!(one.indicators[0].peaks, other.indicators[0].peaks);
    // Stored and read back, the result is the same value.
    let back: ProtectionResult =
        serde_json::from_str(&serde_json::to_string(&one).unwrap()).unwrap();
    assert_eq!(back, one);
    for s in &one.indicators {
        let mut v: Vec<f64> = s.peaks.iter().map(|p| p.expect("a peak")).collect();
        v.sort_by(f64::total_cmp);
        // 24 draws: p50 is the 12th, p99 and p99.865 the 24th.
        assert_eq!(s.p50, Some(v[11]));
        assert_eq!(s.p99, Some(v[23]));
        assert_eq!(s.p99_865, Some(v[23]));
        let over = v.iter().filter(|&&x| x > s.limit).count() as u32;
        assert_eq!(s.over_limit, over);
    }
}

#[test]
fn a_bad_spec_or_limit_is_refused_naming_the_field() {
    let case = tampa_case();
    let table = may_mean_table();
    let e = protect(
        table,
        case,
        &limits(),
        &ProtectionSpec::new(10, 1, 5, -2.0),
        1,
        |_| ControlFlow::Continue(()),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("hours"), "{e}");
    let mut l = limits();
    l.alpha_total_deg.limit = 0.0;
    let e = protect(
        table,
        case,
        &l,
        &ProtectionSpec::new(10, 1, 5, 2.0),
        1,
        |_| ControlFlow::Continue(()),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("load_limits.alpha_total_deg.limit"), "{e}");
    // Cancelled from the progress callback: no result.
    let e = protect(
        table,
        case,
        &limits(),
        &ProtectionSpec::new(50, 1, 5, 2.0),
        2,
        |done| {
            if done >= 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "cancelled");
}

// --- the plot ---------------------------------------------------------

fn has_class(n: &Node<'_, '_>, c: &str) -> bool {
    n.attribute("class")
        .is_some_and(|a| a.split_whitespace().any(|x| x == c))
}

fn attr(n: &Node<'_, '_>, a: &str) -> f64 {
    n.attribute(a)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{a} on <{}>", n.tag_name().name()))
}

/// A result made from known peaks (no flights): q·alpha_t 1..=200 kPa·deg
/// against a limit of 150 kPa·deg (50 over), q·beta with one draw without a
/// peak, alpha_t all within.
fn synthetic_result() -> ProtectionResult {
    let spec = ProtectionSpec::new(200, 3, 5, 2.0);
    let qa: Vec<Option<f64>> = (1..=200).map(|k| Some(1000.0 * f64::from(k))).collect();
    let mut qb: Vec<Option<f64>> = (1..=200).map(|k| Some(100.0 * f64::from(k))).collect();
    qb[17] = None;
    let at: Vec<Option<f64>> = (1..=200).map(|k| Some(0.5 + 0.01 * f64::from(k))).collect();
    let ind = |name: &str, limit: f64, peaks: Vec<Option<f64>>| {
        indicator_statistics(
            name,
            limit,
            RangeQuantity::Mach,
            [0.8, 2.2],
            peaks,
            spec.percentile,
        )
    };
    let indicators = vec![
        ind("q_alpha_total_pa_deg", 150_000.0, qa),
        ind("q_beta_pa_deg", 60_000.0, qb),
        ind("alpha_total_deg", 4.0, at),
    ];
    let (verdict, failed) = statistical_verdict(&indicators);
    ProtectionResult {
        rho_t: spec.rho_t(),
        verdict,
        failed,
        indicators,
        wind_change_rms_m_s: None,
        failures: vec![],
        balloon_verdict: None,
        balloon_error: None,
        spec,
    }
}

/// The limit and the judged percentile are drawn where their values map on
/// the panel's x axis: the map from data to pixels is read off the bars
/// (each bar's `data-lo`/`data-hi` and its `x`/`width`), and each marker's
/// line must sit at the mapped value within 0.02 px (two-decimal
/// coordinates); the bars hold every draw with a peak; the verdict texts
/// say what the result says.
#[test]
fn protection_plot_marks_the_limit_and_the_percentile_where_they_are() {
    let r = synthetic_result();
    let svg = protection_svg("Statistical load check", &r);
    assert_eq!(
        svg,
        protection_svg("Statistical load check", &r),
        "deterministic bytes"
    );
    let doc = Document::parse(&svg).expect("well-formed XML");
    let verdict = doc
        .descendants()
        .find(|n| has_class(n, "verdict"))
        .expect("a verdict");
    assert_eq!(verdict.attribute("data-verdict"), Some("NO-GO"));
    for (panel, ind) in ["q_alpha_t", "q_beta", "alpha_t"].iter().zip(&r.indicators) {
        let in_panel = |n: &Node<'_, '_>| n.attribute("data-panel") == Some(panel);
        let bars: Vec<Node<'_, '_>> = doc
            .descendants()
            .filter(|n| has_class(n, "bars") && in_panel(n))
            .flat_map(|g| g.children().filter(|n| has_class(n, "bar")))
            .collect();
        assert!(bars.len() >= 5, "{panel}");
        let total: f64 = bars.iter().map(|b| attr(b, "data-count")).sum();
        let with_peak = ind.peaks.iter().filter(|p| p.is_some()).count();
        assert_eq!(total as usize, with_peak, "{panel}: every peak binned");
        // Data to pixels, from the first and last bars.
        let (a, b) = (&bars[0], &bars[bars.len() - 1]);
        let (d0, x0) = (attr(a, "data-lo"), attr(a, "x"));
        let (d1, x1) = (attr(b, "data-hi"), attr(b, "x") + attr(b, "width"));
        let to_px = |v: f64| x0 + (v - d0) / (d1 - d0) * (x1 - x0);
        let marker = |class: &str| -> Option<(f64, f64)> {
            doc.descendants()
                .find(|n| has_class(n, class) && in_panel(n))
                .map(|g| {
                    let line = g
                        .children()
                        .find(|n| n.has_tag_name("line"))
                        .expect("a line");
                    (attr(&g, "data-value"), attr(&line, "x1"))
                })
        };
        let (lv, lx) = marker("limit").expect("a limit");
        assert_eq!(lv, ind.limit, "{panel}");
        assert!(
            (lx - to_px(lv)).abs() < 0.02,
            "{panel}: limit at {lx}, {}",
            to_px(lv)
        );
        match ind.at_percentile {
            Some(p) => {
                let (pv, px) = marker("percentile").expect("a percentile");
                assert_eq!(pv, p);
                assert!(
                    (px - to_px(pv)).abs() < 0.02,
                    "{panel}: p at {px}, {}",
                    to_px(pv)
                );
                let g = doc
                    .descendants()
                    .find(|n| has_class(n, "percentile") && in_panel(n))
                    .unwrap();
                assert_eq!(g.attribute("data-percentile"), Some("p99.865"));
            }
            None => assert!(marker("percentile").is_none(), "{panel}"),
        }
        let pv = doc
            .descendants()
            .find(|n| has_class(n, "panel-verdict") && in_panel(n))
            .expect("a panel verdict");
        assert_eq!(
            pv.attribute("data-verdict"),
            Some(if ind.within_limit { "GO" } else { "NO-GO" }),
            "{panel}"
        );
    }
    // By hand: q·alpha_t p99.865 is the 200th value (ceil(199.73)), 200
    // kPa·deg, over 150; q·beta's falls on the draw without a peak; 50 and
    // 1 + 0 draws over.
    assert_eq!(r.indicators[0].at_percentile, Some(200_000.0));
    assert_eq!(r.indicators[0].over_limit, 50);
    assert_eq!(r.indicators[1].at_percentile, None);
    assert_eq!(r.indicators[1].over_limit, 1);
    assert!(r.indicators[2].within_limit);
}

// --- the command line -------------------------------------------------

fn chango() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chango"))
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("chango-protect-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `chango design --sounding` then `chango protect` on its case and
/// result: the JSON says what was asked, the text prints each indicator
/// and both verdicts, the plot is written, a bad flag names itself, and
/// `--help` ends with its example.
#[test]
fn protect_command_checks_a_designed_table_on_its_balloon() {
    let dir = tempdir("cli");
    let st = chango()
        .current_dir(root())
        .args(["design", "--sounding", TAMPA, "--month", "5", "-o"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (case, table) = (dir.join("case.json"), dir.join("result.json"));
    let svg = dir.join("p.svg");
    let out = chango()
        .arg("protect")
        .arg(&case)
        .arg(&table)
        .args([
            "--hours",
            "4",
            "--draws",
            "16",
            "--seed",
            "5",
            "--threads",
            "2",
            "--json",
            "--plot",
        ])
        .arg(&svg)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["spec"]["draws"], 16);
    assert_eq!(v["spec"]["seed"], 5);
    assert_eq!(
        v["spec"]["month"], 5,
        "the month from the case's provenance"
    );
    assert_eq!(v["spec"]["percentile"], 99.865);
    let rho = v["rho_t"].as_f64().unwrap();
    assert!((rho - (-4.0f64 / 60.0).exp()).abs() < 1e-15);
    let names: Vec<&str> = v["indicators"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["indicator"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["q_alpha_total_pa_deg", "q_beta_pa_deg", "alpha_total_deg"]
    );
    assert_eq!(v["indicators"][0]["peaks"].as_array().unwrap().len(), 16);
    let word = v["verdict"].as_str().unwrap();
    assert!(word == "GO" || word == "NO-GO");
    Document::parse(&std::fs::read_to_string(&svg).unwrap()).expect("the plot is XML");

    // The same check as text: the same verdict, both verdicts and the
    // combined one printed.
    let out = chango()
        .arg("protect")
        .arg(&case)
        .arg(&table)
        .args(["--hours", "4", "--draws", "16", "--seed", "5"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for s in [
        "q_alpha_total_pa_deg",
        "q_beta_pa_deg",
        "alpha_total_deg",
        "p99.865",
        "deterministic verdict (the balloon as measured): ",
        &format!("statistical verdict (p99.865 of each peak within its limit): {word}"),
        "verdict (both must pass): ",
    ] {
        assert!(text.contains(s), "missing {s:?} in\n{text}");
    }

    let out = chango()
        .arg("protect")
        .arg(&case)
        .arg(&table)
        .arg("--hours=-1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("hours") && err.contains("[0, 1000]"), "{err}");

    let help = chango().args(["protect", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.trim_end().ends_with("--hours 4 --plot protect.svg"),
        "{help}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

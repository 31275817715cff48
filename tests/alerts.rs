//! deploy/alerts.yml names only metrics the service exports: every rule's
//! expression is parsed for its metric names, and each must be a series
//! family of a live service's `/metrics` (its `# TYPE` lines; a histogram
//! `h` gives `h_bucket`, `h_sum` and `h_count`), or Prometheus' own `up`.
//! Every rule also has an alert name, a summary and a `for` or `increase`
//! window, and every group parses. (`promtool check rules` checks the
//! PromQL itself in CI when it installs: .ci/run.)

mod common;

use std::collections::BTreeSet;

use common::TestApp;

/// Words of PromQL that are not metric names: operators, modifiers, and
/// the aggregations (which may take `by (…)` before their parenthesis).
const KEYWORDS: &[&str] = &[
    "sum",
    "min",
    "max",
    "avg",
    "group",
    "stddev",
    "stdvar",
    "count",
    "count_values",
    "bottomk",
    "topk",
    "quantile",
    "and",
    "or",
    "unless",
    "by",
    "without",
    "on",
    "ignoring",
    "group_left",
    "group_right",
    "bool",
    "offset",
    "inf",
    "nan",
];

/// The metric names an expression reads: identifiers outside label
/// matchers `{…}`, range selectors `[…]` and strings, that are not a
/// function or aggregation (followed by `(`), not a keyword, and not in
/// the label list after `by`, `without`, `on`, `ignoring`, `group_left`
/// or `group_right`.
fn metric_names(expr: &str) -> Vec<String> {
    let chars: Vec<char> = expr.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let mut label_list = false;
    let mut depth_at_list = 0usize;
    let mut depth = 0usize;
    while i < chars.len() {
        let c = chars[i];
        match c {
            '"' | '\'' | '`' => {
                i += 1;
                while i < chars.len() && chars[i] != c {
                    if chars[i] == '\\' {
                        i += 1;
                    }
                    i += 1;
                }
                i += 1;
            }
            '{' | '[' => {
                let close = if c == '{' { '}' } else { ']' };
                while i < chars.len() && chars[i] != close {
                    i += 1;
                }
                i += 1;
            }
            '(' => {
                depth += 1;
                i += 1;
            }
            ')' => {
                if label_list && depth == depth_at_list {
                    label_list = false;
                }
                depth = depth.saturating_sub(1);
                i += 1;
            }
            c if c.is_ascii_alphabetic() || c == '_' || c == ':' => {
                let start = i;
                while i < chars.len()
                    && (chars[i].is_ascii_alphanumeric() || chars[i] == '_' || chars[i] == ':')
                {
                    i += 1;
                }
                let word: String = chars[start..i].iter().collect();
                let mut j = i;
                while j < chars.len() && chars[j].is_whitespace() {
                    j += 1;
                }
                let called = j < chars.len() && chars[j] == '(';
                let lower = word.to_ascii_lowercase();
                if [
                    "by",
                    "without",
                    "on",
                    "ignoring",
                    "group_left",
                    "group_right",
                ]
                .contains(&lower.as_str())
                {
                    if called {
                        label_list = true;
                        depth_at_list = depth + 1;
                    }
                } else if !(called || label_list || KEYWORDS.contains(&lower.as_str())) {
                    out.push(word);
                }
            }
            c if c.is_ascii_digit() || c == '.' => {
                // A number (a duration's unit letters follow only inside [...]).
                while i < chars.len()
                    && (chars[i].is_ascii_alphanumeric() || chars[i] == '.' || chars[i] == '_')
                {
                    i += 1;
                }
            }
            _ => i += 1,
        }
    }
    out
}

/// The series families a `/metrics` text exports.
fn exported(text: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    for line in text.lines() {
        let Some(rest) = line.strip_prefix("# TYPE ") else {
            continue;
        };
        let mut words = rest.split_whitespace();
        let (Some(name), Some(kind)) = (words.next(), words.next()) else {
            continue;
        };
        if kind == "histogram" {
            for suffix in ["_bucket", "_sum", "_count"] {
                names.insert(format!("{name}{suffix}"));
            }
        } else {
            names.insert(name.to_string());
        }
    }
    names
}

#[test]
fn the_expression_reader_finds_metrics_and_only_metrics() {
    assert_eq!(
        metric_names(
            "histogram_quantile(0.9, sum by (le) (rate(chango_x_bucket{a=\"b\"}[15m]))) > 120"
        ),
        vec!["chango_x_bucket"]
    );
    assert_eq!(
        metric_names("max(a_b) >= 0.8 * on() group_left(replica) min(c_d) and bool e"),
        vec!["a_b", "c_d", "e"]
    );
    assert_eq!(
        metric_names("up{job=\"chango\"} == 0 unless ignoring(x, y) z offset 5m"),
        vec!["up", "z"]
    );
    assert_eq!(
        metric_names("sum without (replica) (rate(a_total[5m])) > bogus_metric"),
        vec!["a_total", "bogus_metric"]
    );
}

#[tokio::test]
async fn every_alert_names_only_metrics_the_service_exports() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/alerts.yml");
    let text = std::fs::read_to_string(&path).expect("deploy/alerts.yml");
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).expect("alerts.yml is YAML");

    let app = TestApp::spawn().await;
    let resp = app.get("/metrics").await;
    assert_eq!(resp.status(), 200);
    let metrics = resp.text().await.unwrap();
    let mut known = exported(&metrics);
    // Prometheus' own series of every scrape target.
    known.insert("up".to_string());
    assert!(known.contains("chango_store_up"), "{known:?}");

    let groups = doc["groups"].as_sequence().expect("groups: a list");
    assert!(!groups.is_empty());
    let mut alerts = BTreeSet::new();
    for g in groups {
        let rules = g["rules"].as_sequence().expect("rules: a list");
        for r in rules {
            let name = r["alert"].as_str().expect("every rule is an alert");
            assert!(alerts.insert(name.to_string()), "alert {name} twice");
            let expr = r["expr"]
                .as_str()
                .unwrap_or_else(|| panic!("{name}: no expr"));
            let names = metric_names(expr);
            assert!(!names.is_empty(), "{name}: no metric in {expr:?}");
            for m in names {
                assert!(
                    known.contains(&m),
                    "{name}: {m} is not exported by /metrics (expr {expr:?}); exported: {known:?}"
                );
            }
            assert!(
                r["annotations"]["summary"].as_str().is_some(),
                "{name}: no summary"
            );
            assert!(
                r["for"].as_str().is_some() || expr.contains("increase("),
                "{name}: neither a `for` nor an increase window"
            );
        }
    }
    // The five: store down, readiness lost, queue near its cap,
    // design turnaround, failed-login bursts.
    for needed in [
        "ChangoStoreDown",
        "ChangoNotReady",
        "ChangoLaunchQueueNearCap",
        "ChangoDesignTurnaroundSlow",
        "ChangoFailedLoginBurst",
    ] {
        assert!(alerts.contains(needed), "{needed} missing: {alerts:?}");
    }
    app.stop().await;
}

//! `openapi.yaml` and the router describe the same routes: every mounted
//! (method, path) is documented, and the document has no route the router
//! lacks.

use std::collections::BTreeSet;

/// (METHOD, path) pairs under the document's top-level `paths:` (the file
/// keeps paths at two spaces and methods at four).
fn documented() -> BTreeSet<(String, String)> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    let mut out = BTreeSet::new();
    let mut in_paths = false;
    let mut path: Option<String> = None;
    for line in text.lines() {
        if !line.starts_with(' ') && !line.trim().is_empty() {
            in_paths = line.trim_end() == "paths:";
            path = None;
            continue;
        }
        if !in_paths {
            continue;
        }
        if let Some(p) = line.strip_prefix("  /") {
            path = Some(format!("/{}", p.trim_end().trim_end_matches(':')));
        } else if let Some(m) = line.strip_prefix("    ") {
            let m = m.trim_end();
            if let Some(method) = [
                "get:", "post:", "delete:", "put:", "patch:", "head:", "options:",
            ]
            .iter()
            .find(|x| m == **x)
            {
                let p = path.clone().expect("a method under a path");
                out.insert((method.trim_end_matches(':').to_uppercase(), p));
            }
        }
    }
    out
}

#[test]
fn router_and_document_agree() {
    let mounted: BTreeSet<(String, String)> = chango::service::http::api::routes()
        .into_iter()
        .map(|r| (r.method.to_string(), r.path.to_string()))
        .collect();
    let doc = documented();
    assert!(mounted.len() >= 13, "{mounted:?}");
    let undocumented: Vec<_> = mounted.difference(&doc).collect();
    let unmounted: Vec<_> = doc.difference(&mounted).collect();
    assert!(
        undocumented.is_empty() && unmounted.is_empty(),
        "routes not in openapi.yaml: {undocumented:?}\nopenapi.yaml routes not mounted: {unmounted:?}"
    );
}

#[test]
fn issue_contract_paths_are_mounted() {
    let mounted: BTreeSet<(String, String)> = chango::service::http::api::routes()
        .into_iter()
        .map(|r| (r.method.to_string(), r.path.to_string()))
        .collect();
    for (m, p) in [
        ("GET", "/healthz"),
        ("GET", "/readyz"),
        ("GET", "/metrics"),
        ("GET", "/v1/missions"),
        ("GET", "/v1/missions/{mission}"),
        ("POST", "/v1/launches/{launch}/designs"),
        ("GET", "/v1/jobs/{id}"),
        ("DELETE", "/v1/jobs/{id}"),
        ("GET", "/v1/launches/{launch}/chi-tables"),
        ("GET", "/v1/launches/{launch}/chi-tables/{version}"),
        ("GET", "/v1/launches/{launch}/chi-tables/{version}/adjusted"),
        (
            "POST",
            "/v1/launches/{launch}/chi-tables/{version}/assessments",
        ),
        ("GET", "/v1/launches/{launch}/chi-tables/{version}/plot.svg"),
        (
            "GET",
            "/v1/launches/{launch}/chi-tables/{version}/design-space.svg",
        ),
        (
            "GET",
            "/v1/launches/{launch}/chi-tables/{version}/winds.svg",
        ),
        ("GET", "/"),
        ("POST", "/v1/montecarlo"),
        ("GET", "/v1/montecarlo/{id}"),
        ("DELETE", "/v1/montecarlo/{id}"),
        ("GET", "/v1/montecarlo/{id}/cases"),
        ("GET", "/v1/montecarlo/{id}/plots/iterations.svg"),
        ("GET", "/v1/montecarlo/{id}/plots/separation_errors.svg"),
        ("GET", "/v1/montecarlo/{id}/plots/alpha_peaks.svg"),
    ] {
        assert!(
            mounted.contains(&(m.to_string(), p.to_string())),
            "{m} {p} is not mounted"
        );
    }
}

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

/// Issue 25 #7: the document is YAML (PyYAML and schemathesis refused it:
/// an unquoted `: ` in a description) and an OpenAPI 3 document whose paths
/// are the router's, each with at least one answer described.
#[test]
fn the_document_is_valid_yaml_and_openapi_3() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    let value: serde_json::Value =
        serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("openapi.yaml is not YAML: {e}"));
    let version = value["openapi"].as_str().unwrap_or_default();
    assert!(version.starts_with("3."), "openapi: {version:?}");
    let spec: oas3::OpenApiV3Spec = serde_json::from_value(value.clone())
        .unwrap_or_else(|e| panic!("openapi.yaml is not an OpenAPI 3 document: {e}"));
    let paths = spec.paths.as_ref().expect("paths");
    for r in chango::service::http::api::routes() {
        let item = paths
            .get(r.path)
            .unwrap_or_else(|| panic!("{} is not in paths", r.path));
        let op = match r.method {
            "GET" => item.get.as_ref(),
            "POST" => item.post.as_ref(),
            "DELETE" => item.delete.as_ref(),
            m => panic!("method {m}"),
        }
        .unwrap_or_else(|| panic!("{} {} is not in the document", r.method, r.path));
        let answers = op.responses.as_ref().map_or(0, |x| x.len());
        assert!(answers > 0, "{} {} has no responses", r.method, r.path);
    }
    // Every `$ref` names a component that exists.
    let mut refs = Vec::new();
    collect_refs(&value, &mut refs);
    for r in refs {
        let ptr = r
            .strip_prefix('#')
            .unwrap_or_else(|| panic!("external $ref {r}"));
        assert!(value.pointer(ptr).is_some(), "dangling $ref {r}");
    }
}

fn collect_refs(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                if k == "$ref" {
                    if let Some(s) = x.as_str() {
                        out.push(s.to_string());
                    }
                } else {
                    collect_refs(x, out);
                }
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| collect_refs(x, out)),
        _ => {}
    }
}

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

// ---------------------------------------------------------------------------
// Every route's answers against the document.
//
// A small validator for the JSON Schema keywords openapi.yaml uses (OpenAPI
// 3.1: `type` as a word or a list with "null", `enum` with null, `const`,
// `properties`, `required`, `additionalProperties`, `items`, `oneOf`,
// `allOf`, `anyOf`, numeric and length bounds, `format` uuid / date-time).
// A keyword it does not know fails the check instead of being skipped, so
// a document that starts using one cannot pass unchecked. Chosen over the
// `jsonschema` crate: that crate brings its own regex engine, HTTP
// resolver and some forty crates into the test build for the dozen
// keywords used here.

mod common;

use common::{design_body, TestApp, DESIGNER, READER};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::time::Duration;

/// Keywords that describe without constraining.
const ANNOTATIONS: &[&str] = &[
    "description",
    "default",
    "example",
    "examples",
    "title",
    "deprecated",
    "readOnly",
    "writeOnly",
];

struct Spec {
    root: Value,
}

/// One answer of the service, as the check needs it.
#[derive(Debug)]
struct Answer {
    status: u16,
    content_type: Option<String>,
    body: Vec<u8>,
}

impl Spec {
    fn load() -> Spec {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
        Spec {
            root: serde_yaml::from_str(&text).expect("openapi.yaml is YAML"),
        }
    }

    /// `v` with every `$ref` at its top followed.
    fn resolve<'a>(&'a self, mut v: &'a Value) -> &'a Value {
        while let Some(r) = v.get("$ref").and_then(Value::as_str) {
            let ptr = r.strip_prefix('#').expect("a local $ref");
            v = self
                .root
                .pointer(ptr)
                .unwrap_or_else(|| panic!("dangling $ref {r}"));
        }
        v
    }

    fn operation(&self, method: &str, path: &str) -> Option<&Value> {
        self.root["paths"]
            .get(path)?
            .get(method.to_ascii_lowercase())
    }

    /// Whether `answer` is one the document gives `method path`: a listed
    /// status, a listed content type, and a body valid against its schema.
    fn check(&self, method: &str, path: &str, a: &Answer) -> Result<(), String> {
        let op = self
            .operation(method, path)
            .ok_or_else(|| format!("{method} {path} is not in the document"))?;
        let responses = op["responses"].as_object().expect("responses");
        let listed: Vec<&String> = responses.keys().collect();
        let r = responses
            .get(&a.status.to_string())
            .or_else(|| responses.get("default"))
            .ok_or_else(|| format!("status {} is not listed (listed: {listed:?})", a.status))?;
        let r = self.resolve(r);
        let Some(content) = r.get("content").and_then(Value::as_object) else {
            return if a.body.is_empty() {
                Ok(())
            } else {
                Err(format!(
                    "status {} documents no body, the service sent {:?}: {}",
                    a.status,
                    a.content_type,
                    String::from_utf8_lossy(&a.body[..a.body.len().min(200)])
                ))
            };
        };
        let ct = a
            .content_type
            .as_deref()
            .ok_or("a body is documented, the answer has no Content-Type")?;
        let essence = ct.split(';').next().unwrap_or("").trim();
        let media = content.get(essence).ok_or_else(|| {
            format!(
                "content type {ct:?} is not listed for {} (listed: {:?})",
                a.status,
                content.keys().collect::<Vec<_>>()
            )
        })?;
        let schema = media.get("schema").cloned().unwrap_or(json!({}));
        let value = if essence == "application/json" {
            serde_json::from_slice(&a.body).map_err(|e| format!("the body is not JSON: {e}"))?
        } else if schema.get("format").and_then(Value::as_str) == Some("binary") {
            // A binary body (the SQLite backup): bytes, checked as present.
            if a.body.is_empty() {
                return Err(format!(
                    "an empty {essence} body where bytes are documented"
                ));
            }
            return Ok(());
        } else {
            let text = String::from_utf8(a.body.clone())
                .map_err(|_| format!("a {essence} body that is not UTF-8"))?;
            if essence == "application/x-ndjson" {
                for (i, line) in text.lines().enumerate() {
                    serde_json::from_str::<Value>(line)
                        .map_err(|e| format!("line {} is not JSON: {e}", i + 1))?;
                }
            }
            Value::String(text)
        };
        let mut errs = Vec::new();
        self.validate(&schema, &value, "body", &mut errs);
        if errs.is_empty() {
            Ok(())
        } else {
            Err(format!(
                "status {} {essence}: {}",
                a.status,
                errs[..errs.len().min(8)].join("; ")
            ))
        }
    }

    fn validate(&self, schema: &Value, v: &Value, at: &str, errs: &mut Vec<String>) {
        let schema = self.resolve(schema);
        let Some(s) = schema.as_object() else {
            if schema == &Value::Bool(false) {
                errs.push(format!("{at}: no value is allowed here"));
            }
            return;
        };
        for (k, kv) in s {
            match k.as_str() {
                "$ref" | "format" => {}
                k if ANNOTATIONS.contains(&k) => {}
                "type" => {
                    let types: Vec<&str> = match kv {
                        Value::String(t) => vec![t.as_str()],
                        Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
                        _ => panic!("{at}: type {kv}"),
                    };
                    if !types.iter().any(|t| is_type(v, t)) {
                        errs.push(format!("{at}: {} is not of type {types:?}", short(v)));
                    }
                }
                "enum" => {
                    if !kv.as_array().expect("enum list").contains(v) {
                        errs.push(format!("{at}: {} is not one of {kv}", short(v)));
                    }
                }
                "const" => {
                    if kv != v {
                        errs.push(format!("{at}: {} is not {kv}", short(v)));
                    }
                }
                "properties" => {
                    if let Some(o) = v.as_object() {
                        for (name, sub) in kv.as_object().expect("properties map") {
                            if let Some(x) = o.get(name) {
                                self.validate(sub, x, &format!("{at}.{name}"), errs);
                            }
                        }
                    }
                }
                "required" => {
                    if let Some(o) = v.as_object() {
                        for name in kv.as_array().expect("required list") {
                            let name = name.as_str().expect("a required name");
                            if !o.contains_key(name) {
                                errs.push(format!("{at}: required {name:?} is missing"));
                            }
                        }
                    }
                }
                "additionalProperties" => {
                    if let Some(o) = v.as_object() {
                        let known = s.get("properties").and_then(Value::as_object);
                        for (name, x) in o {
                            if known.is_some_and(|p| p.contains_key(name)) {
                                continue;
                            }
                            match kv {
                                Value::Bool(false) => {
                                    errs.push(format!("{at}: {name:?} is not an allowed property"))
                                }
                                Value::Bool(true) => {}
                                sub => self.validate(sub, x, &format!("{at}.{name}"), errs),
                            }
                        }
                    }
                }
                "items" => {
                    if let Some(a) = v.as_array() {
                        for (i, x) in a.iter().enumerate() {
                            self.validate(kv, x, &format!("{at}[{i}]"), errs);
                        }
                    }
                }
                "allOf" => {
                    for sub in kv.as_array().expect("allOf list") {
                        self.validate(sub, v, at, errs);
                    }
                }
                "oneOf" | "anyOf" => {
                    let subs = kv.as_array().expect("a list of schemas");
                    let passing = subs
                        .iter()
                        .filter(|sub| {
                            let mut e = Vec::new();
                            self.validate(sub, v, at, &mut e);
                            e.is_empty()
                        })
                        .count();
                    let ok = if k == "oneOf" {
                        passing == 1
                    } else {
                        passing >= 1
                    };
                    if !ok {
                        errs.push(format!(
                            "{at}: {} matches {passing} of the {k} schemas",
                            short(v)
                        ));
                    }
                }
                "minimum" | "maximum" | "exclusiveMinimum" | "exclusiveMaximum" => {
                    if let (Some(x), Some(b)) = (v.as_f64(), kv.as_f64()) {
                        let ok = match k.as_str() {
                            "minimum" => x >= b,
                            "maximum" => x <= b,
                            "exclusiveMinimum" => x > b,
                            _ => x < b,
                        };
                        if !ok {
                            errs.push(format!("{at}: {x} breaks {k} {b}"));
                        }
                    }
                }
                "minItems" | "maxItems" => {
                    if let (Some(a), Some(n)) = (v.as_array(), kv.as_u64()) {
                        let ok = if k == "minItems" {
                            a.len() as u64 >= n
                        } else {
                            a.len() as u64 <= n
                        };
                        if !ok {
                            errs.push(format!("{at}: {} items breaks {k} {n}", a.len()));
                        }
                    }
                }
                "minLength" | "maxLength" => {
                    if let (Some(t), Some(n)) = (v.as_str(), kv.as_u64()) {
                        let len = t.chars().count() as u64;
                        let ok = if k == "minLength" { len >= n } else { len <= n };
                        if !ok {
                            errs.push(format!("{at}: length {len} breaks {k} {n}"));
                        }
                    }
                }
                other => errs.push(format!(
                    "{at}: the schema keyword {other:?} is not one this check knows"
                )),
            }
        }
        if let (Some(f), Some(t)) = (s.get("format").and_then(Value::as_str), v.as_str()) {
            let ok = match f {
                "uuid" => is_uuid(t),
                "date-time" => {
                    time::OffsetDateTime::parse(t, &time::format_description::well_known::Rfc3339)
                        .is_ok()
                }
                _ => true,
            };
            if !ok {
                errs.push(format!("{at}: {t:?} is not a {f}"));
            }
        }
    }
}

fn is_type(v: &Value, t: &str) -> bool {
    match t {
        "null" => v.is_null(),
        "boolean" => v.is_boolean(),
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "number" => v.is_number(),
        "integer" => v.is_i64() || v.is_u64() || v.as_f64().is_some_and(|x| x.fract() == 0.0),
        other => panic!("type {other}"),
    }
}

fn is_uuid(t: &str) -> bool {
    t.len() == 36
        && t.char_indices().all(|(i, c)| {
            if [8, 13, 18, 23].contains(&i) {
                c == '-'
            } else {
                c.is_ascii_hexdigit()
            }
        })
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 80 {
        format!(
            "{}…",
            &s[..s.char_indices().nth(80).map_or(s.len(), |(i, _)| i)]
        )
    } else {
        s
    }
}

#[test]
fn the_validator_refuses_what_the_schemas_refuse() {
    let spec = Spec::load();
    let err = |schema: Value, v: Value| {
        let mut e = Vec::new();
        spec.validate(&schema, &v, "body", &mut e);
        e
    };
    let error = json!({ "$ref": "#/components/schemas/Error" });
    assert!(err(
        error.clone(),
        json!({"error": {"code": "x", "message": "y"}})
    )
    .is_empty());
    assert!(!err(error.clone(), json!({"error": {"code": "x"}})).is_empty());
    assert!(!err(error.clone(), json!({"error": {"code": 1, "message": "y"}})).is_empty());
    assert!(!err(error, json!([1])).is_empty());
    let nullable = json!({ "type": ["integer", "null"], "minimum": 1 });
    assert!(err(nullable.clone(), json!(null)).is_empty());
    assert!(err(nullable.clone(), json!(2)).is_empty());
    assert!(!err(nullable.clone(), json!(0)).is_empty());
    assert!(!err(nullable, json!(1.5)).is_empty());
    let one = json!({ "oneOf": [{ "type": "string" }, { "type": "null" }] });
    assert!(err(one.clone(), json!(null)).is_empty());
    assert!(!err(one, json!(3)).is_empty());
    let closed = json!({ "type": "object", "additionalProperties": false,
                         "properties": { "a": { "enum": ["x", null] } } });
    assert!(err(closed.clone(), json!({"a": null})).is_empty());
    assert!(!err(closed.clone(), json!({"a": "y"})).is_empty());
    assert!(!err(closed, json!({"b": 1})).is_empty());
    let uuid = json!({ "type": "string", "format": "uuid" });
    assert!(err(uuid.clone(), json!("6f9619ff-8b86-d011-b42d-00cf4fc964ff")).is_empty());
    assert!(!err(uuid, json!("6f9619ff")).is_empty());
    // An unknown keyword is an error, never skipped.
    assert!(!err(json!({ "patternProperties": {} }), json!({})).is_empty());
}

/// One request of the walk.
struct Call {
    method: &'static str,
    /// The route's template (the document's path).
    route: &'static str,
    /// The path sent.
    path: String,
    token: Option<&'static str>,
    headers: Vec<(&'static str, String)>,
    body: Option<Vec<u8>>,
}

fn call(method: &'static str, route: &'static str, path: impl Into<String>) -> Call {
    Call {
        method,
        route,
        path: path.into(),
        token: Some(DESIGNER),
        headers: Vec::new(),
        body: None,
    }
}

impl Call {
    fn token(mut self, t: Option<&'static str>) -> Call {
        self.token = t;
        self
    }
    fn header(mut self, k: &'static str, v: impl Into<String>) -> Call {
        self.headers.push((k, v.into()));
        self
    }
    fn json(self, v: &Value) -> Call {
        self.raw("application/json", v.to_string().into_bytes())
    }
    fn form(self, f: &str) -> Call {
        self.raw("application/x-www-form-urlencoded", f.as_bytes().to_vec())
    }
    fn raw(mut self, content_type: &str, body: Vec<u8>) -> Call {
        if !content_type.is_empty() {
            self.headers
                .push(("content-type", content_type.to_string()));
        }
        self.body = Some(body);
        self
    }
}

/// What the walk saw: per (method, route), the statuses answered, and the
/// answers the document does not describe.
#[derive(Default)]
struct Seen {
    statuses: BTreeMap<(String, String), Vec<u16>>,
    wrong: Vec<String>,
    answers: usize,
}

impl Seen {
    fn record(&mut self, spec: &Spec, c: &Call, a: &Answer) {
        self.answers += 1;
        self.statuses
            .entry((c.method.to_string(), c.route.to_string()))
            .or_default()
            .push(a.status);
        if let Err(e) = spec.check(c.method, c.route, a) {
            self.wrong
                .push(format!("{} {} ({}): {e}", c.method, c.path, c.route));
        }
    }
}

async fn send(app: &TestApp, client: &reqwest::Client, c: &Call) -> Answer {
    let method: reqwest::Method = c.method.parse().unwrap();
    let mut rb = client.request(method, app.url(&c.path));
    if let Some(t) = c.token {
        rb = rb.bearer_auth(t);
    }
    for (k, v) in &c.headers {
        rb = rb.header(*k, v);
    }
    if let Some(b) = &c.body {
        rb = rb.body(b.clone());
    }
    let r = rb.send().await.unwrap();
    let status = r.status().as_u16();
    let content_type = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .map(str::to_string);
    let body = r.bytes().await.unwrap().to_vec();
    Answer {
        status,
        content_type,
        body,
    }
}

fn json_of(a: &Answer) -> Value {
    serde_json::from_slice(&a.body).unwrap_or(Value::Null)
}

async fn poll_until(app: &TestApp, path: &str, what: &str, done: impl Fn(&Value) -> bool) -> Value {
    let start = std::time::Instant::now();
    loop {
        let (s, v) = app.get_json(path).await;
        if s == 200 && done(&v) {
            return v;
        }
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "{what} not there after 180 s: {s} {v}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

const NO_UUID: &str = "00000000-0000-4000-8000-000000000000";

/// Every route, driven with a valid request where a fresh service with one
/// design can make one and with the usual bad ones (unknown launch,
/// version or id, a malformed one, a bad body, no token, a reader's token
/// on a write, a blocked address): every answer's status, content type and
/// body are the document's for that operation.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_answers_as_the_document_says() {
    let spec = Spec::load();
    let app = TestApp::spawn_with(common::Options {
        tokens: true,
        body_limit_bytes: 256 * 1024,
        ..common::Options::default()
    })
    .await;
    let client = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap();
    let mut seen = Seen::default();

    // The launch A1 with one design (B1), one assessment, a Monte Carlo set
    // and an engine-out fit; ids from their answers.
    let (s, job) = app
        .post_json("/v1/launches/A1/designs", &design_body("B1"))
        .await;
    assert_eq!(s, 202, "{job}");
    let job_id = job["id"].as_str().unwrap().to_string();
    let done = app.wait_job(&job_id, Duration::from_secs(180)).await;
    assert_eq!(done["state"], "succeeded", "{done}");

    let mut calls: Vec<Call> = Vec::new();
    let v = "/v1/launches/A1/chi-tables/1";
    // Open routes.
    for r in [
        "/healthz",
        "/readyz",
        "/metrics",
        "/login",
        "/static/board.js",
        "/static/ops.js",
    ] {
        calls.push(call("GET", r, r).token(None));
    }
    calls.push(call("GET", "/login", "/login?next=/launches/A1").token(None));
    calls.push(
        call("POST", "/login", "/login")
            .token(None)
            .form(&format!("token={DESIGNER}&next=/launches/A1")),
    );
    calls.push(
        call("POST", "/logout", "/logout")
            .token(None)
            .form("csrf=x"),
    );
    // The wall display's link: a reader's token opens a session (303), a
    // designer's is refused (403).
    calls.push(
        call(
            "GET",
            "/kiosk",
            format!("/kiosk?token={READER}&next=/launches/A1"),
        )
        .token(None),
    );
    calls.push(call("GET", "/kiosk", format!("/kiosk?token={DESIGNER}")).token(None));
    // Pages.
    for (route, path) in [
        ("/", "/".to_string()),
        ("/launches/{launch}", "/launches/A1".to_string()),
        ("/launches/{launch}/live", "/launches/A1/live".to_string()),
    ] {
        calls.push(call("GET", route, path.clone()));
        calls.push(call("GET", route, path.clone()).token(None));
        calls.push(
            call("GET", route, path)
                .token(None)
                .header("accept", "text/html"),
        );
    }
    for bad in ["NOPE", ".bad"] {
        calls.push(call(
            "GET",
            "/launches/{launch}",
            format!("/launches/{bad}"),
        ));
        calls.push(call(
            "GET",
            "/launches/{launch}/live",
            format!("/launches/{bad}/live"),
        ));
        calls.push(
            call(
                "POST",
                "/launches/{launch}/selection",
                format!("/launches/{bad}/selection"),
            )
            .form("version=1"),
        );
    }
    let sel_form = "/launches/{launch}/selection";
    // Unconfirmed: 303, or 409 (the confirmation page) while the version's
    // statistical check on B1 is pending or NO-GO; confirmed: 303 either way.
    calls.push(call("POST", sel_form, "/launches/A1/selection").form("version=1&note=walk"));
    calls.push(
        call("POST", sel_form, "/launches/A1/selection").form("version=1&note=walk&confirm=no-go"),
    );
    calls.push(call("POST", sel_form, "/launches/A1/selection").form("version=x"));
    calls.push(call("POST", sel_form, "/launches/A1/selection").form("version=99"));
    calls.push(
        call("POST", sel_form, "/launches/A1/selection")
            .token(Some(READER))
            .form("version=1"),
    );
    calls.push(
        call("POST", sel_form, "/launches/A1/selection")
            .token(None)
            .form("version=1"),
    );
    calls.push(
        call("POST", sel_form, "/launches/A1/selection")
            .header("origin", "http://evil.example")
            .form("version=1"),
    );

    // /v1 reads of A1 and its version 1.
    let reads: Vec<(&'static str, String)> = vec![
        ("/v1/missions", "/v1/missions".into()),
        (
            "/v1/missions/{mission}",
            "/v1/missions/sls-block1-reference".into(),
        ),
        ("/v1/missions/{mission}", "/v1/missions/nope".into()),
        ("/v1/launches/{launch}/jobs", "/v1/launches/A1/jobs".into()),
        ("/v1/jobs/{id}", format!("/v1/jobs/{job_id}")),
        (
            "/v1/launches/{launch}/chi-tables",
            "/v1/launches/A1/chi-tables".into(),
        ),
        ("/v1/launches/{launch}/chi-tables/{version}", v.into()),
        (
            "/v1/launches/{launch}/chi-tables/{version}",
            format!("{v}?view=light"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}",
            format!("{v}?format=csv"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}",
            format!("{v}?view=dark"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}",
            "/v1/launches/A1/chi-tables/latest".into(),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/environment",
            format!("{v}/environment"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            format!("{v}/adjusted"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            format!("{v}/adjusted?launch_slip_min=10&format=csv"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            format!("{v}/adjusted?engine_out_s=60"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            format!("{v}/adjusted?launch_slip_min=x"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            format!("{v}/adjusted?launch_slip_min=100000"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/adjusted",
            format!("{v}/adjusted?engine_out_s=60&fit={NO_UUID}"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/plot.svg",
            format!("{v}/plot.svg"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/plot.svg",
            format!("{v}/plot.svg?compare=latest"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/plot.svg",
            format!("{v}/plot.svg?compare=9"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/winds.svg",
            format!("{v}/winds.svg"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/design-space.svg",
            format!("{v}/design-space.svg"),
        ),
        (
            "/v1/launches/{launch}/assessments",
            "/v1/launches/A1/assessments".into(),
        ),
        (
            "/v1/launches/{launch}/protections",
            "/v1/launches/A1/protections".into(),
        ),
        (
            "/v1/launches/{launch}/selection",
            "/v1/launches/A1/selection".into(),
        ),
        (
            "/v1/launches/{launch}/chi-tables/selected",
            "/v1/launches/A1/chi-tables/selected".into(),
        ),
        (
            "/v1/launches/{launch}/chi-tables/selected",
            "/v1/launches/A1/chi-tables/selected?format=csv".into(),
        ),
        (
            "/v1/launches/{launch}/chi-tables/selected",
            "/v1/launches/A1/chi-tables/selected?view=light".into(),
        ),
    ];
    for (route, path) in &reads {
        calls.push(call("GET", route, path.clone()));
    }
    // Unknown and malformed launch, version and ids on every templated read.
    for r in chango::service::http::api::routes() {
        if r.method != "GET" || !r.path.starts_with("/v1/") {
            continue;
        }
        let fill = |launch: &str, version: &str, id: &str, mission: &str| {
            r.path
                .replace("{launch}", launch)
                .replace("{version}", version)
                .replace("{id}", id)
                .replace("{mission}", mission)
        };
        if r.path.contains("{launch}") {
            calls.push(call("GET", r.path, fill("NOPE", "1", NO_UUID, "")));
            calls.push(call("GET", r.path, fill(".bad", "1", NO_UUID, "")));
        }
        if r.path.contains("{version}") {
            calls.push(call("GET", r.path, fill("A1", "99", NO_UUID, "")));
            calls.push(call("GET", r.path, fill("A1", "x", NO_UUID, "")));
        }
        if r.path.contains("{id}") {
            calls.push(call("GET", r.path, fill("A1", "1", NO_UUID, "")));
            calls.push(call("GET", r.path, fill("A1", "1", "not-a-uuid", "")));
        }
        // No token, and a token nobody has.
        let path = fill("A1", "1", NO_UUID, "sls-block1-reference");
        calls.push(call("GET", r.path, path).token(None));
    }
    for c in &calls {
        let a = send(&app, &client, c).await;
        seen.record(&spec, c, &a);
    }
    calls.clear();

    // Writes, valid and refused, each with the bad bodies.
    let assess = "/v1/launches/{launch}/chi-tables/{version}/assessments";
    let fit = "/v1/launches/{launch}/chi-tables/{version}/engine-out-fit";
    let designs = "/v1/launches/{launch}/designs";
    let sel = "/v1/launches/{launch}/selection";
    let mc = "/v1/montecarlo";
    let a = send(
        &app,
        &client,
        &call("POST", assess, format!("{v}/assessments")).json(&design_body("B1")),
    )
    .await;
    seen.record(&spec, &call("POST", assess, format!("{v}/assessments")), &a);
    let assessment = json_of(&a);
    assert_eq!(a.status, 200, "{assessment}");
    let fit_body = json!({ "engine_out_times_s": [60.0] });
    let f = send(
        &app,
        &client,
        &call("POST", fit, format!("{v}/engine-out-fit")).json(&fit_body),
    )
    .await;
    seen.record(&spec, &call("POST", fit, format!("{v}/engine-out-fit")), &f);
    let fit_view = json_of(&f);
    assert_eq!(f.status, 202, "{fit_view}");
    let mc_body = json!({ "cases": 2, "seed": 1, "month": 5, "solver": "newton" });
    let m = send(&app, &client, &call("POST", mc, mc).json(&mc_body)).await;
    seen.record(&spec, &call("POST", mc, mc), &m);
    let set = json_of(&m);
    assert_eq!(m.status, 202, "{set}");
    let set_id = set["id"].as_str().unwrap().to_string();

    for (route, path, good) in [
        (
            designs,
            "/v1/launches/A1/designs".to_string(),
            design_body("B2"),
        ),
        (
            designs,
            "/v1/launches/A1/designs".to_string(),
            design_body("B1"),
        ),
        (assess, format!("{v}/assessments"), design_body("B1")),
        (
            assess,
            format!("{v}/assessments?engine_out_s=60"),
            design_body("B1"),
        ),
        (
            assess,
            "/v1/launches/A1/chi-tables/99/assessments".to_string(),
            design_body("B1"),
        ),
        (
            assess,
            "/v1/launches/NOPE/chi-tables/1/assessments".to_string(),
            design_body("B1"),
        ),
        (
            sel,
            "/v1/launches/A1/selection".to_string(),
            json!({ "version": 1 }),
        ),
        (
            sel,
            "/v1/launches/A1/selection".to_string(),
            json!({ "version": 1, "confirm": "no-go", "note": "walk" }),
        ),
        (
            sel,
            "/v1/launches/A1/selection".to_string(),
            json!({ "version": 99 }),
        ),
        (
            sel,
            "/v1/launches/NOPE/selection".to_string(),
            json!({ "version": 1 }),
        ),
        (
            fit,
            "/v1/launches/A1/chi-tables/99/engine-out-fit".to_string(),
            json!({}),
        ),
        (
            fit,
            format!("{v}/engine-out-fit"),
            json!({ "solver": "newton" }),
        ),
        (
            mc,
            mc.to_string(),
            json!({ "cases": 0, "seed": 1, "month": 5 }),
        ),
        (
            mc,
            mc.to_string(),
            json!({ "cases": 2, "seed": 1, "month": 5, "key": "k1" }),
        ),
        (
            mc,
            mc.to_string(),
            json!({ "cases": 2, "seed": 1, "month": 5, "key": "k1" }),
        ),
        (
            mc,
            mc.to_string(),
            json!({ "cases": 3, "seed": 1, "month": 5, "key": "k1" }),
        ),
    ] {
        calls.push(call("POST", route, path.clone()).json(&good));
        calls.push(call("POST", route, path.clone()).raw("application/json", b"{".to_vec()));
        calls.push(call("POST", route, path.clone()).raw("application/json", b"[1]".to_vec()));
        calls.push(call("POST", route, path.clone()).raw("", good.to_string().into_bytes()));
        calls.push(
            call("POST", route, path.clone()).raw("text/plain", good.to_string().into_bytes()),
        );
        calls.push(call("POST", route, path.clone()).json(&good).token(None));
        calls.push(
            call("POST", route, path.clone())
                .json(&good)
                .token(Some(READER)),
        );
        calls.push(call("POST", route, path).raw("application/json", vec![b' '; 300 * 1024]));
    }
    // The form routes' 413.
    for (route, path) in [
        ("/login", "/login"),
        ("/logout", "/logout"),
        (sel_form, "/launches/A1/selection"),
    ] {
        calls.push(call("POST", route, path).form(&format!("token={}", "x".repeat(300 * 1024))));
    }
    for c in &calls {
        let a = send(&app, &client, c).await;
        seen.record(&spec, c, &a);
    }
    calls.clear();

    // Reads of what the writes made, once it is there; the deletes.
    let assessment_id = assessment["id"].as_str().unwrap().to_string();
    let plot_url = assessment["plot_url"].as_str().unwrap().to_string();
    let fit_id = fit_view["id"].as_str().unwrap().to_string();
    poll_until(&app, &format!("/v1/montecarlo/{set_id}"), "the set", |s| {
        s["state"] == "succeeded"
    })
    .await;
    let protections = poll_until(
        &app,
        "/v1/launches/A1/protections",
        "a statistical check",
        |p| p["protections"].as_array().is_some_and(|a| !a.is_empty()),
    )
    .await;
    let protection_id = protections["protections"][0]["id"]
        .as_str()
        .unwrap()
        .to_string();
    for (route, path) in [
        (
            "/v1/launches/{launch}/assessments/{id}",
            format!("/v1/launches/A1/assessments/{assessment_id}"),
        ),
        (
            "/v1/launches/{launch}/chi-tables/{version}/assessments/{id}/plot.svg",
            plot_url,
        ),
        (
            "/v1/launches/{launch}/protections/{id}",
            format!("/v1/launches/A1/protections/{protection_id}"),
        ),
        (
            "/v1/launches/{launch}/protections/{id}/plot.svg",
            format!("/v1/launches/A1/protections/{protection_id}/plot.svg"),
        ),
        (
            "/v1/engine-out-fits/{id}",
            format!("/v1/engine-out-fits/{fit_id}"),
        ),
        ("/v1/montecarlo/{id}", format!("/v1/montecarlo/{set_id}")),
        (
            "/v1/montecarlo/{id}/cases",
            format!("/v1/montecarlo/{set_id}/cases"),
        ),
        (
            "/v1/montecarlo/{id}/plots/iterations.svg",
            format!("/v1/montecarlo/{set_id}/plots/iterations.svg"),
        ),
        (
            "/v1/montecarlo/{id}/plots/separation_errors.svg",
            format!("/v1/montecarlo/{set_id}/plots/separation_errors.svg"),
        ),
        (
            "/v1/montecarlo/{id}/plots/alpha_peaks.svg",
            format!("/v1/montecarlo/{set_id}/plots/alpha_peaks.svg"),
        ),
        (
            "/v1/launches/{launch}/assessments",
            "/v1/launches/A1/assessments".to_string(),
        ),
        (
            "/v1/launches/{launch}/selection",
            "/v1/launches/A1/selection".to_string(),
        ),
    ] {
        calls.push(call("GET", route, path));
    }
    // A queued set to cancel (and then again: 409), a finished one (409).
    let m2 = send(
        &app,
        &client,
        &call("POST", mc, mc).json(&json!({ "cases": 64, "seed": 2, "month": 5 })),
    )
    .await;
    seen.record(&spec, &call("POST", mc, mc), &m2);
    let set2 = json_of(&m2)["id"].as_str().unwrap().to_string();
    let (s2, job2) = app
        .post_json("/v1/launches/A1/designs", &design_body("B3"))
        .await;
    assert_eq!(s2, 202, "{job2}");
    let job2 = job2["id"].as_str().unwrap().to_string();
    // A fit to cancel (200, then 409 once cancelled).
    let f2 = send(
        &app,
        &client,
        &call("POST", fit, format!("{v}/engine-out-fit")).json(&fit_body),
    )
    .await;
    seen.record(
        &spec,
        &call("POST", fit, format!("{v}/engine-out-fit")),
        &f2,
    );
    assert_eq!(f2.status, 202, "{}", json_of(&f2));
    let fit2 = json_of(&f2)["id"].as_str().unwrap().to_string();
    // The online backup (SQLite): a designer's copy, a reader refused.
    for token in [Some(DESIGNER), Some(READER), None] {
        calls.push(call("POST", "/v1/backup", "/v1/backup").token(token));
    }
    for (route, id) in [
        ("/v1/engine-out-fits/{id}", fit2.as_str()),
        ("/v1/engine-out-fits/{id}", fit2.as_str()),
        ("/v1/engine-out-fits/{id}", NO_UUID),
        ("/v1/engine-out-fits/{id}", "not-a-uuid"),
        ("/v1/jobs/{id}", job2.as_str()),
        ("/v1/jobs/{id}", job2.as_str()),
        ("/v1/jobs/{id}", job_id.as_str()),
        ("/v1/jobs/{id}", NO_UUID),
        ("/v1/jobs/{id}", "not-a-uuid"),
        ("/v1/montecarlo/{id}", set2.as_str()),
        ("/v1/montecarlo/{id}", set2.as_str()),
        ("/v1/montecarlo/{id}", set_id.as_str()),
        ("/v1/montecarlo/{id}", NO_UUID),
        ("/v1/montecarlo/{id}", "not-a-uuid"),
    ] {
        let path = route.replace("{id}", id);
        calls.push(call("DELETE", route, path.clone()));
        calls.push(call("DELETE", route, path.clone()).token(None));
        calls.push(call("DELETE", route, path).token(Some(READER)));
    }
    for c in &calls {
        let a = send(&app, &client, c).await;
        seen.record(&spec, c, &a);
    }
    calls.clear();

    // A blocked address: after failed tokens, every route that looks at a
    // token answers 429 (and /login too).
    for _ in 0..8 {
        let a = send(
            &app,
            &client,
            &call("GET", "/v1/missions", "/v1/missions").token(Some("wrong-token-0123456789")),
        )
        .await;
        seen.record(&spec, &call("GET", "/v1/missions", "/v1/missions"), &a);
    }
    for r in chango::service::http::api::routes() {
        let path = r
            .path
            .replace("{launch}", "A1")
            .replace("{version}", "1")
            .replace("{id}", NO_UUID)
            .replace("{mission}", "sls-block1-reference");
        let c = call(r.method, r.path, path);
        let c = match r.method {
            "POST" if r.path.starts_with("/v1/") => c.json(&json!({})),
            "POST" => c.form(&format!("token={DESIGNER}")),
            _ => c,
        };
        let a = send(&app, &client, &c).await;
        seen.record(&spec, &c, &a);
    }

    // Every route was driven; each that can be made to succeed here did.
    let mut never_ok = Vec::new();
    for r in chango::service::http::api::routes() {
        let statuses = seen
            .statuses
            .get(&(r.method.to_string(), r.path.to_string()))
            .unwrap_or_else(|| panic!("{} {} was not driven", r.method, r.path));
        if !statuses.iter().any(|s| (200..400).contains(s)) {
            never_ok.push(format!("{} {}: {statuses:?}", r.method, r.path));
        }
    }
    assert!(
        never_ok.is_empty(),
        "routes never answered 2xx/3xx: {never_ok:#?}"
    );
    assert!(
        seen.wrong.is_empty(),
        "{} of {} answers are not the document's:\n{}",
        seen.wrong.len(),
        seen.answers,
        seen.wrong.join("\n")
    );
    app.stop().await;
}

/// One request written by hand whose body never finishes arriving, and the
/// answer (status, content type, body) once the service gives up on it.
async fn stalled(
    addr: std::net::SocketAddr,
    method: &str,
    path: &str,
    content_type: &str,
) -> Answer {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {DESIGNER}\r\n\
         Content-Type: {content_type}\r\nContent-Length: 100\r\nConnection: close\r\n\r\n{{\"x"
    );
    s.write_all(head.as_bytes()).await.unwrap();
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut buf)).await;
    let text = String::from_utf8_lossy(&buf).to_string();
    let (head, body) = text
        .split_once("\r\n\r\n")
        .unwrap_or_else(|| panic!("{path}: {text:?}"));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{path}: {head}"));
    let content_type = head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.eq_ignore_ascii_case("content-type")
            .then(|| v.trim().to_string())
    });
    assert!(
        head.to_ascii_lowercase().contains("\r\nretry-after: "),
        "{path}: no Retry-After: {head}"
    );
    // The JSON bodies are small and not chunked (a Content-Length).
    Answer {
        status,
        content_type,
        body: body.as_bytes().to_vec(),
    }
}

/// Issue 25: a request past the request timeout is the JSON `timeout`
/// error with Retry-After on every route that reads a body, the form
/// routes included, and the document lists that 503 for each.
#[tokio::test]
async fn a_request_past_the_timeout_is_the_documented_json_503_on_every_write() {
    let spec = Spec::load();
    let app = TestApp::spawn_with(common::Options {
        tokens: true,
        tweak: Some(|s| s.request_timeout_s = 1),
        ..common::Options::default()
    })
    .await;
    let mut wrong = Vec::new();
    let mut posts = 0;
    for r in chango::service::http::api::routes() {
        if r.method != "POST" {
            continue;
        }
        // POST /v1/backup reads no body: nothing to stall.
        if r.path == "/v1/backup" {
            continue;
        }
        posts += 1;
        let path = r.path.replace("{launch}", "A1").replace("{version}", "1");
        let ct = if r.path.starts_with("/v1/") {
            "application/json"
        } else {
            "application/x-www-form-urlencoded"
        };
        let a = stalled(app.addr(), r.method, &path, ct).await;
        if a.status != 503 || !String::from_utf8_lossy(&a.body).contains("\"code\":\"timeout\"") {
            wrong.push(format!("POST {path}: not the timeout error: {a:?}"));
        } else if let Err(e) = spec.check(r.method, r.path, &a) {
            wrong.push(format!("POST {path}: {e}"));
        }
    }
    assert!(posts >= 8, "{posts} POST routes");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    app.stop().await;
}

//! One error type for every route: a status, a stable code, a message that
//! names the offending field, and nothing internal on a 5xx. The JSON, path
//! and query extractors here turn their rejections into the same shape.

use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::engine::error::CaseError;
use crate::service::store::StoreUnavailable;

/// An error answered to a client.
#[derive(Debug)]
pub struct AppError {
    /// HTTP status.
    pub status: StatusCode,
    /// Stable machine-readable code.
    pub code: &'static str,
    /// What went wrong, for a person (never internals on a 5xx).
    pub message: String,
    /// The request field at fault, as a dotted path.
    pub field: Option<String>,
    /// Seconds for a `Retry-After` header.
    pub retry_after_s: Option<u64>,
    /// The cause, logged but never sent.
    pub source: Option<anyhow::Error>,
    /// What failed, for an error that lists it (`selection_not_go`: the
    /// indicators that failed on the newest balloon).
    pub failed: Option<Vec<String>>,
}

#[derive(Serialize)]
struct Body<'a> {
    error: BodyInner<'a>,
}

#[derive(Serialize)]
struct BodyInner<'a> {
    code: &'a str,
    message: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    field: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    failed: Option<&'a [String]>,
}

impl AppError {
    /// A client error with a status and code.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        AppError {
            status,
            code,
            message: message.into(),
            field: None,
            retry_after_s: None,
            source: None,
            failed: None,
        }
    }

    /// List what failed (`"failed": […]` beside the code and message).
    pub fn with_failed(mut self, failed: Vec<String>) -> Self {
        self.failed = Some(failed);
        self
    }

    /// Name the field at fault.
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        let f = field.into();
        self.field = if f.is_empty() { None } else { Some(f) };
        self
    }

    /// 400: the body is not JSON (or not the JSON of any shape).
    pub fn bad_json(message: impl Into<String>) -> Self {
        AppError::new(StatusCode::BAD_REQUEST, "bad_json", message)
    }

    /// 400: a malformed parameter.
    pub fn bad_request(message: impl Into<String>) -> Self {
        AppError::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }

    /// 422: a field with a wrong type or value.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        let field = field.into();
        let message = message.into();
        let message = if field.is_empty() || message.starts_with(&field) {
            message
        } else {
            format!("{field}: {message}")
        };
        AppError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid", message).with_field(field)
    }

    /// 404.
    pub fn not_found(message: impl Into<String>) -> Self {
        AppError::new(StatusCode::NOT_FOUND, "not_found", message)
    }

    /// 409: the resource is not in a state that allows this.
    pub fn conflict(message: impl Into<String>) -> Self {
        AppError::new(StatusCode::CONFLICT, "conflict", message)
    }

    /// 503 with `Retry-After`.
    pub fn unavailable(code: &'static str, message: impl Into<String>, retry_after_s: u64) -> Self {
        let mut e = AppError::new(StatusCode::SERVICE_UNAVAILABLE, code, message);
        e.retry_after_s = Some(retry_after_s);
        e
    }

    /// 500: log the cause, tell the client nothing about it.
    pub fn internal(source: impl Into<anyhow::Error>) -> Self {
        let mut e = AppError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "internal error",
        );
        e.source = Some(source.into());
        e
    }

    /// A case error from the engine: 422 naming the case field, prefixed
    /// with where in the request that part of the case came from.
    pub fn from_case(prefix: &str, e: &CaseError) -> Self {
        let field = e.field();
        let field = match (prefix.is_empty(), field.is_empty()) {
            (true, _) => field.to_string(),
            (false, true) => prefix.to_string(),
            (false, false) => format!("{prefix}.{field}"),
        };
        let rule = match e {
            CaseError::Parse { message, .. } => message.clone(),
            CaseError::Invalid { rule, .. } => rule.clone(),
        };
        AppError::invalid(field, rule)
    }
}

impl std::fmt::Display for AppError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}: {}",
            self.status.as_u16(),
            self.code,
            self.message
        )
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        if self.status.is_server_error() {
            match &self.source {
                Some(src) if self.status == StatusCode::INTERNAL_SERVER_ERROR => {
                    tracing::error!(code = self.code, error = ?src, "request failed")
                }
                _ => {
                    tracing::warn!(code = self.code, message = %self.message, "request refused")
                }
            }
        }
        let body = Body {
            error: BodyInner {
                code: self.code,
                message: &self.message,
                field: self.field.as_deref(),
                failed: self.failed.as_deref(),
            },
        };
        let bytes = serde_json::to_vec(&body)
            .unwrap_or_else(|_| b"{\"error\":{\"code\":\"internal\"}}".to_vec());
        let mut resp = (
            self.status,
            [(header::CONTENT_TYPE, "application/json")],
            bytes,
        )
            .into_response();
        if let Some(s) = self.retry_after_s {
            if let Ok(v) = HeaderValue::from_str(&s.to_string()) {
                resp.headers_mut().insert(header::RETRY_AFTER, v);
            }
        }
        if self.status == StatusCode::UNAUTHORIZED {
            resp.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        resp
    }
}

/// Seconds a client waits before retrying after a store fault: the
/// store repairs itself within a second of each fault, and readiness
/// probes every two.
pub const STORE_RETRY_AFTER_S: u64 = 5;

impl AppError {
    /// 503 `store_unavailable` naming the backend (a fault outside the
    /// request; nothing was stored).
    pub fn store_unavailable(u: &StoreUnavailable) -> Self {
        AppError::unavailable(
            "store_unavailable",
            format!(
                "the store ({}) is unavailable: {}; nothing was stored by this request, retry later",
                u.backend.as_str(),
                u.reason
            ),
            STORE_RETRY_AFTER_S,
        )
    }
}

impl From<sqlx::Error> for AppError {
    fn from(e: sqlx::Error) -> Self {
        AppError::from(anyhow::Error::new(e))
    }
}

impl From<anyhow::Error> for AppError {
    /// A store fault anywhere in the chain is a 503; anything else a 500.
    fn from(e: anyhow::Error) -> Self {
        match e.chain().find_map(|c| c.downcast_ref::<StoreUnavailable>()) {
            Some(u) => {
                let mut out = AppError::store_unavailable(u);
                out.source = Some(e);
                out
            }
            None => AppError::internal(e),
        }
    }
}

/// Deserialize JSON bytes, naming the path of the failure: a syntax error
/// is 400, a shape or type error 422.
pub fn parse_json_body<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, AppError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let value: Result<T, _> = serde_path_to_error::deserialize(&mut *de);
    let value = value.map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." { String::new() } else { path };
        let inner = e.into_inner();
        match inner.classify() {
            serde_json::error::Category::Data => {
                let path = named_field(&path, &inner.to_string());
                AppError::invalid(path, plain_rule(&inner.to_string()))
            }
            _ => {
                let where_ = if path.is_empty() {
                    String::new()
                } else {
                    format!(" (at {path})")
                };
                AppError::bad_json(format!("body is not valid JSON{where_}: {inner}"))
                    .with_field(path)
            }
        }
    })?;
    de.end()
        .map_err(|e| AppError::bad_json(format!("body is not valid JSON: {e}")))?;
    Ok(value)
}

/// serde's type words said as the rule: `invalid type: string "3",
/// expected i64 at line 1 column 14` → `must be an integer (got string
/// "3")`; any other message as it is.
fn plain_rule(message: &str) -> String {
    const KINDS: &[(&[&str], &str)] = &[
        (
            &[
                "i8", "i16", "i32", "i64", "i128", "u8", "u16", "u32", "u64", "u128", "isize",
                "usize",
            ],
            "must be an integer",
        ),
        (&["f32", "f64"], "must be a number"),
        (&["a boolean"], "must be true or false"),
        (&["a string"], "must be a string"),
    ];
    let Some((head, expected)) = message.split_once(", expected ") else {
        return message.to_string();
    };
    let expected = expected.split(" at line ").next().unwrap_or(expected);
    let Some(rule) = KINDS
        .iter()
        .find(|(names, _)| names.contains(&expected))
        .map(|(_, rule)| *rule)
    else {
        return message.to_string();
    };
    match head.strip_prefix("invalid type: ") {
        Some(got) => format!("{rule} (got {got})"),
        None => match head.strip_prefix("invalid value: ") {
            Some(got) => format!("{rule} in range (got {got})"),
            None => rule.to_string(),
        },
    }
}

/// A JSON body must be an object: anything else is 422 naming the body
/// (serde would read a struct from an array, `[1]` or `[]`, by position).
/// Not JSON at all is left to the parser (400).
fn require_object(bytes: &[u8]) -> Result<(), AppError> {
    let first = bytes.iter().find(|b| !b.is_ascii_whitespace()).copied();
    let kind = match first {
        Some(b'{') | None => return Ok(()),
        Some(b'[') => "an array",
        Some(b'"') => "a string",
        Some(b't' | b'f') => "a boolean",
        Some(b'n') => "null",
        Some(_) => "a number",
    };
    if serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_err() {
        return Ok(());
    }
    Err(AppError::invalid(
        "body",
        format!("must be a JSON object, not {kind}"),
    ))
}

/// The field an unknown-field or missing-field error is about: serde puts
/// the object's path in `path` and the field's name in the message.
fn named_field(path: &str, message: &str) -> String {
    let name = ["unknown field `", "missing field `"]
        .iter()
        .find_map(|p| message.strip_prefix(p))
        .and_then(|rest| rest.split('`').next())
        .filter(|n| !n.is_empty());
    match name {
        Some(n) if path.is_empty() => n.to_string(),
        Some(n) if !path.ends_with(&format!(".{n}")) && path != n => format!("{path}.{n}"),
        _ => path.to_string(),
    }
}

/// A JSON body whose rejections are [`AppError`]s: 415 without a JSON
/// content type, 413 over the body limit, 400 for bad JSON, 422 for a
/// wrong shape (naming the field).
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = AppError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let is_json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .map(|v| {
                let mime = v
                    .split(';')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_ascii_lowercase();
                mime == "application/json" || mime.ends_with("+json")
            })
            .unwrap_or(false);
        if !is_json {
            return Err(AppError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported_media_type",
                "the body must be JSON (Content-Type: application/json)",
            ));
        }
        let bytes = Bytes::from_request(req, state)
            .await
            .map_err(bytes_rejection)?;
        require_object(&bytes)?;
        parse_json_body(&bytes).map(ApiJson)
    }
}

fn bytes_rejection(r: BytesRejection) -> AppError {
    if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
        AppError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "payload_too_large",
            "the request body is larger than the configured limit",
        )
    } else {
        AppError::bad_request(format!(
            "could not read the request body: {}",
            r.body_text()
        ))
    }
}

/// Path parameters whose rejection is an [`AppError`].
pub struct ApiPath<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiPath<T>
where
    S: Send + Sync,
    T: DeserializeOwned + Send,
{
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        axum::extract::Path::<T>::from_request_parts(parts, state)
            .await
            .map(|p| ApiPath(p.0))
            .map_err(|e| AppError::bad_request(format!("bad path parameter: {}", e.body_text())))
    }
}

/// A query string whose rejection is an [`AppError`] (422 naming the parameter).
pub struct ApiQuery<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiQuery<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let q = parts.uri.query().unwrap_or("");
        let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(q.as_bytes()));
        serde_path_to_error::deserialize(de)
            .map(ApiQuery)
            .map_err(|e| {
                let path = e.path().to_string();
                let path = if path == "." { String::new() } else { path };
                AppError::invalid(path, format!("bad query parameter: {}", e.into_inner()))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        a: u32,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        inner: Inner,
        b: u32,
    }

    fn field_of(body: &str) -> (u16, String) {
        let e = parse_json_body::<Outer>(body.as_bytes()).unwrap_err();
        (e.status.as_u16(), e.field.unwrap_or_default())
    }

    /// Issue 23: serde's `expected i64` is said as the rule, naming the field.
    #[test]
    fn type_errors_say_the_rule() {
        let e = parse_json_body::<Outer>(br#"{"inner":{"a":"3"},"b":1}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("inner.a"));
        assert_eq!(e.message, "inner.a: must be an integer (got string \"3\")");
        assert!(!e.message.contains("u32"), "{}", e.message);
        let e = parse_json_body::<Outer>(br#"{"inner":{"a":1},"b":-1}"#).unwrap_err();
        assert_eq!(
            e.message,
            "b: must be an integer in range (got integer `-1`)"
        );
    }

    /// Issue 25 #8: only an object is a body; valid JSON of another kind is
    /// 422 naming the body, broken JSON stays the parser's 400.
    #[test]
    fn only_objects_are_bodies() {
        for (body, kind) in [
            ("[1]", "an array"),
            (" [2,\"note\"]", "an array"),
            ("[]", "an array"),
            ("\"x\"", "a string"),
            ("3", "a number"),
            ("null", "null"),
            ("true", "a boolean"),
        ] {
            let e = require_object(body.as_bytes()).unwrap_err();
            assert_eq!(e.status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
            assert_eq!(e.field.as_deref(), Some("body"), "{body}");
            assert!(e.message.contains(kind), "{body}: {}", e.message);
        }
        assert!(require_object(b"{\"a\":1}").is_ok());
        assert!(require_object(b"[1,").is_ok(), "left to the parser");
    }

    /// Unknown and missing fields are named, at their depth.
    #[test]
    fn unknown_and_missing_fields_are_named() {
        assert_eq!(
            field_of(r#"{"inner":{"a":1},"b":1,"c":2}"#),
            (422, "c".into())
        );
        assert_eq!(
            field_of(r#"{"inner":{"a":1,"z":1},"b":1}"#),
            (422, "inner.z".into())
        );
        assert_eq!(field_of(r#"{"inner":{"a":1}}"#), (422, "b".into()));
        assert_eq!(field_of(r#"{"inner":{},"b":1}"#), (422, "inner.a".into()));
        assert_eq!(
            field_of(r#"{"inner":{"a":-1},"b":1}"#),
            (422, "inner.a".into())
        );
    }
}

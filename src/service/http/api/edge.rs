//! What every response passes on its way out, and every request on its
//! way in, around the routes (the router, [`super::router`], mounts these layers):
//!
//! - [`check_host`]: with auth off (loopback only), the `Host` must name
//!   this service (`localhost`, a loopback address or the listen address),
//!   and a write whose `Origin` is not this same origin is refused; a page
//!   of another site reached through DNS rebinding gets neither the board's
//!   CSRF token nor a write.
//! - [`browser_not_found`]: a browser (`Accept: text/html`) that mistyped a
//!   launch or a route gets an HTML 404 page with a link back, not JSON.
//! - [`finish`]: JSON bodies end with a newline; HTML and SVG carry
//!   `X-Frame-Options: DENY` and a Content-Security-Policy that allows only
//!   the page's own resources (its inline script and style, by SHA-256,
//!   inline `data:` images, fetches and forms to this origin); every
//!   response carries `X-Content-Type-Options: nosniff`.
//! - [`nearest_route`]: the hint of an unknown route's 404.

use std::net::IpAddr;

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};

use super::{AppState, RouteSpec};
use crate::service::domain::error::AppError;

/// Largest body [`finish`] and [`browser_not_found`] read to rewrite
/// (error bodies, pages and JSON views are far smaller; a larger one is
/// passed on as it is).
const REWRITE_LIMIT: u64 = 16 * 1024 * 1024;

/// The host name of a `Host` header value (`[::1]:8080` → `::1`,
/// `Localhost.:80` → `localhost`).
fn host_name(host: &str) -> String {
    let h = host.trim();
    let name = if let Some(rest) = h.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        match h.rsplit_once(':') {
            Some((n, port)) if port.chars().all(|c| c.is_ascii_digit()) => n,
            _ => h,
        }
    };
    name.trim_end_matches('.').to_ascii_lowercase()
}

/// A `Host` that names this loopback service: `localhost` (or a name
/// under it), a loopback address, or the address it listens on.
pub fn host_allowed(host: &str, listen: IpAddr) -> bool {
    let name = host_name(host);
    if name == "localhost" || name.ends_with(".localhost") {
        return true;
    }
    match name.parse::<IpAddr>() {
        Ok(ip) => ip.is_loopback() || ip == listen,
        Err(_) => false,
    }
}

/// The request's `Origin`, when it sends one, is `http(s)://` + its `Host`.
pub fn origin_matches_host(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return true;
    };
    let origin = origin.to_str().unwrap_or("").to_ascii_lowercase();
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    let bare = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"));
    !host.is_empty() && bare == Some(host.as_str())
}

fn is_write(m: &Method) -> bool {
    !(m == Method::GET || m == Method::HEAD || m == Method::OPTIONS)
}

/// Middleware: with auth off, refuse a `Host` that is not this service
/// (403 `host_not_allowed`) and a write from another origin (403
/// `origin_not_allowed`). With auth on, tokens and sessions decide.
pub async fn check_host(State(st): State<AppState>, req: Request, next: Next) -> Response {
    if st.auth.enabled() {
        return next.run(req).await;
    }
    let headers = req.headers();
    if let Some(h) = headers.get(header::HOST) {
        let host = h.to_str().unwrap_or("");
        if !host_allowed(host, st.settings.listen.ip()) {
            tracing::warn!(host = %host.escape_debug(), "request refused: Host is not this service (auth off)");
            return AppError::new(
                StatusCode::FORBIDDEN,
                "host_not_allowed",
                "with auth off this service answers only to localhost, a loopback address or its listen address in the Host header",
            )
            .into_response();
        }
    }
    if is_write(req.method()) && !origin_matches_host(headers) {
        tracing::warn!("write refused: Origin is not this service (auth off)");
        return AppError::new(
            StatusCode::FORBIDDEN,
            "origin_not_allowed",
            "a write must come from this service's own origin (the Origin header does not match the Host)",
        )
        .into_response();
    }
    next.run(req).await
}

fn content_type(h: &HeaderMap) -> &str {
    h.get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .unwrap_or("")
        .trim()
}

/// The whole body, when it is known to be at most [`REWRITE_LIMIT`].
async fn small_body(body: Body) -> Result<bytes::Bytes, Body> {
    use axum::body::HttpBody as _;
    match body.size_hint().upper() {
        Some(n) if n <= REWRITE_LIMIT => axum::body::to_bytes(body, usize::MAX)
            .await
            .map_err(|_| Body::empty()),
        _ => Err(body),
    }
}

/// A minimal page, from a template (maud escapes every value).
fn html_page(status: StatusCode, title: &str, message: &str) -> Response {
    let page = maud::html! {
        (maud::DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                title { (title) }
                style { "body{font-family:sans-serif;margin:1em 1.5em;font-size:22px}" }
            }
            body {
                h1 { (title) }
                p id="error" { (message) }
                p { a id="back" href="/" { "back to the launches" } }
            }
        }
    };
    let mut r = (status, page.into_string() + "\n").into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    r
}

/// A browser asks for HTML (and prefers it: `text/html` is named).
fn wants_html(h: &HeaderMap) -> bool {
    h.get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.contains("text/html"))
}

/// Middleware: a GET from a browser answered 404 JSON gets an HTML page
/// saying the same, with a link back to the launches.
pub async fn browser_not_found(req: Request, next: Next) -> Response {
    let html = req.method() == Method::GET && wants_html(req.headers());
    let resp = next.run(req).await;
    if !html
        || resp.status() != StatusCode::NOT_FOUND
        || content_type(resp.headers()) != "application/json"
    {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let bytes = match small_body(body).await {
        Ok(b) => b,
        Err(body) => return Response::from_parts(parts, body),
    };
    let message = serde_json::from_slice::<serde_json::Value>(&bytes)
        .ok()
        .and_then(|v| v["error"]["message"].as_str().map(str::to_string))
        .unwrap_or_else(|| "not found".to_string());
    html_page(StatusCode::NOT_FOUND, "Not found", &message)
}

/// Standard base64 (RFC 4648 §4, padded), for CSP hash sources.
fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut o = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                o.push(char::from(A[((n >> shift) & 63) as usize]));
            } else {
                o.push('=');
            }
        }
    }
    o
}

/// `'sha256-…'` sources of each `<tag>…</tag>` element's text in `html`
/// (the pages write their inline script and style elements bare).
fn inline_hashes(html: &str, tag: &str) -> Vec<String> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(i) = rest.find(&open) {
        let after = &rest[i + open.len()..];
        let Some(j) = after.find(&close) else { break };
        let src = format!(
            "'sha256-{}'",
            base64(&Sha256::digest(&after.as_bytes()[..j]))
        );
        if !out.contains(&src) {
            out.push(src);
        }
        rest = &after[j + close.len()..];
    }
    out
}

/// The policy of an HTML page: nothing but this origin's scripts (the
/// pages' `/static/*.js`) and its own inline script and style (by hash),
/// `data:` images and this origin's fetches and forms;
/// no framing, no plugins, no `<base>`.
pub fn page_policy(html: &str) -> String {
    let list = |v: Vec<String>| {
        if v.is_empty() {
            "'none'".to_string()
        } else {
            v.join(" ")
        }
    };
    format!(
        "default-src 'none'; script-src 'self'{}; style-src {}; img-src 'self' data:; \
         connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'",
        inline_hashes(html, "script")
            .iter()
            .map(|h| format!(" {h}"))
            .collect::<String>(),
        list(inline_hashes(html, "style")),
    )
}

/// The policy of an SVG document: it loads nothing, runs nothing, is
/// framed by no one.
pub const SVG_POLICY: &str =
    "default-src 'none'; style-src 'unsafe-inline'; frame-ancestors 'none'";

/// Middleware (inside the compression layer): JSON bodies end with a
/// newline; HTML and SVG get anti-framing and their policy; everything
/// `nosniff`.
pub async fn finish(req: Request, next: Next) -> Response {
    let resp = next.run(req).await;
    let (mut parts, body) = resp.into_parts();
    parts.headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    let ct = content_type(&parts.headers).to_string();
    let encoded = parts.headers.contains_key(header::CONTENT_ENCODING);
    match ct.as_str() {
        "text/html" | "image/svg+xml" => {
            parts
                .headers
                .insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
            if ct == "image/svg+xml" {
                parts.headers.insert(
                    header::CONTENT_SECURITY_POLICY,
                    HeaderValue::from_static(SVG_POLICY),
                );
                return Response::from_parts(parts, body);
            }
            if encoded {
                // Not read here: the strictest policy (no script, no style).
                parts.headers.insert(
                    header::CONTENT_SECURITY_POLICY,
                    HeaderValue::from_static(
                        "default-src 'none'; img-src 'self' data:; frame-ancestors 'none'",
                    ),
                );
                return Response::from_parts(parts, body);
            }
            match small_body(body).await {
                Ok(bytes) => {
                    let policy = page_policy(&String::from_utf8_lossy(&bytes));
                    if let Ok(v) = HeaderValue::from_str(&policy) {
                        parts.headers.insert(header::CONTENT_SECURITY_POLICY, v);
                    }
                    Response::from_parts(parts, Body::from(bytes))
                }
                Err(body) => Response::from_parts(parts, body),
            }
        }
        "application/json" if !encoded && !parts.headers.contains_key(header::ETAG) => {
            match small_body(body).await {
                Ok(bytes) if !bytes.is_empty() && !bytes.ends_with(b"\n") => {
                    let mut v = Vec::with_capacity(bytes.len() + 1);
                    v.extend_from_slice(&bytes);
                    v.push(b'\n');
                    parts.headers.remove(header::CONTENT_LENGTH);
                    Response::from_parts(parts, Body::from(v))
                }
                Ok(bytes) => Response::from_parts(parts, Body::from(bytes)),
                Err(body) => Response::from_parts(parts, body),
            }
        }
        _ => Response::from_parts(parts, body),
    }
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The route nearest to an unknown `path` (its segments against each
/// template's, `{param}` matching any one segment; a segment costs its edit
/// distance, a missing or extra one its length), as a concrete path with
/// the caller's own parameter values, when it is close (at most 3 edits,
/// and less than the path's own length). A route of the same method wins
/// a tie.
pub fn nearest_route(method: &str, path: &str, routes: &[RouteSpec]) -> Option<String> {
    let segs: Vec<&str> = path.trim_matches('/').split('/').collect();
    let mut best: Option<(usize, bool, String)> = None;
    for r in routes {
        let tpl: Vec<&str> = r.path.trim_matches('/').split('/').collect();
        let n = segs.len().max(tpl.len());
        let mut cost = 0;
        let mut concrete = Vec::with_capacity(tpl.len());
        for i in 0..n {
            match (segs.get(i), tpl.get(i)) {
                (Some(s), Some(t)) if t.starts_with('{') => concrete.push((*s).to_string()),
                (Some(s), Some(t)) => {
                    cost += edit_distance(s, t);
                    concrete.push((*t).to_string());
                }
                (Some(s), None) => cost += s.len().max(1),
                (None, Some(t)) => {
                    cost += t.len().max(1);
                    concrete.push((*t).to_string());
                }
                (None, None) => {}
            }
        }
        if cost == 0 && r.method == method {
            // The route exists: not a 404 of this kind.
            return None;
        }
        let same = r.method == method;
        let better = match &best {
            None => true,
            Some((c, s, _)) => cost < *c || (cost == *c && same && !*s),
        };
        if better {
            best = Some((cost, same, format!("/{}", concrete.join("/"))));
        }
    }
    best.filter(|(c, _, _)| *c <= 3 && *c < path.len())
        .map(|(_, _, p)| p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_of_this_service_only() {
        let listen: IpAddr = "127.0.0.1".parse().unwrap();
        for ok in [
            "localhost",
            "localhost:8080",
            "LOCALHOST.:8080",
            "app.localhost:1",
            "127.0.0.1:9000",
            "127.1.2.3",
            "[::1]:9000",
        ] {
            assert!(host_allowed(ok, listen), "{ok}");
        }
        for bad in [
            "attacker.example:8080",
            "localhost.attacker.example",
            "10.0.0.1:8080",
            "[::2]:80",
            "",
        ] {
            assert!(!host_allowed(bad, listen), "{bad}");
        }
        assert!(host_allowed("10.0.0.1:8080", "10.0.0.1".parse().unwrap()));
    }

    #[test]
    fn base64_and_script_hashes() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
        // SHA-256 of "alert(1)" (the CSP example's value).
        let p = page_policy("<p>x</p><script>alert(1)</script>");
        assert!(
            p.contains("script-src 'self' 'sha256-bhHHL3z2vDgxUt0W3dWQOrprscmda2Y5pLsLg4GF+pI='"),
            "{p}"
        );
        assert!(p.contains("style-src 'none'"), "{p}");
        assert!(p.contains("frame-ancestors 'none'"), "{p}");
    }

    #[test]
    fn the_nearest_route_is_suggested() {
        let routes = crate::service::http::api::routes();
        assert_eq!(
            nearest_route("POST", "/v1/launches/l1/design", &routes).as_deref(),
            Some("/v1/launches/l1/designs")
        );
        assert_eq!(
            nearest_route("GET", "/v1/misions", &routes).as_deref(),
            Some("/v1/missions")
        );
        assert_eq!(
            nearest_route("GET", "/v1/launches/l1/chi-table/3", &routes).as_deref(),
            Some("/v1/launches/l1/chi-tables/3")
        );
        assert_eq!(
            nearest_route("GET", "/completely/elsewhere/x/y", &routes),
            None
        );
    }
}

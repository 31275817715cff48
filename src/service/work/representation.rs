//! Responses with validators: a body, its strong ETag, and its gzip and
//! brotli encodings, negotiated here instead of in the compression layer.
//!
//! - Each content coding is its own sequence of bytes, so it gets its own
//!   strong ETag (RFC 9110 §8.8.3): the identity body's tag, then `-gzip`
//!   or `-br` inside the quotes.
//! - `If-None-Match` is compared weakly (RFC 9110 §13.1.2: `W/` ignored)
//!   with the tag of the coding this request negotiates; `*` matches.
//! - Immutable bodies (Chi Table versions, cached plots) are compressed at
//!   a high effort once, when a client first asks for that coding, and kept;
//!   bodies made per request are compressed at the on-the-fly effort of
//!   the compression layer. Compression runs off the async runtime.
//!
//! The compression layer (`api::router`) leaves every response with an
//! ETag to this module, and compresses the rest on the fly.

use std::io::Write;

use axum::http::{header, HeaderMap, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use tokio::sync::{OnceCell, Semaphore};

use super::cpu::run_cpu;
use crate::service::domain::error::AppError;

/// A content coding this service writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coding {
    /// The body as is.
    Identity,
    /// gzip (RFC 1952).
    Gzip,
    /// Brotli (RFC 7932).
    Br,
}

impl Coding {
    /// The `Content-Encoding` value (none for identity).
    pub fn header(self) -> Option<&'static str> {
        match self {
            Coding::Identity => None,
            Coding::Gzip => Some("gzip"),
            Coding::Br => Some("br"),
        }
    }

    fn suffix(self) -> &'static str {
        match self {
            Coding::Identity => "",
            Coding::Gzip => "-gzip",
            Coding::Br => "-br",
        }
    }
}

/// The coding for a request's `Accept-Encoding` (RFC 9110 §12.5.3): the
/// acceptable one of br and gzip with the higher weight, br on a tie
/// (smaller bodies); identity when neither is acceptable or the header is
/// absent.
pub fn negotiate(headers: &HeaderMap) -> Coding {
    let mut br: Option<f32> = None;
    let mut gzip: Option<f32> = None;
    let mut star: Option<f32> = None;
    for value in headers.get_all(header::ACCEPT_ENCODING) {
        let Ok(text) = value.to_str() else { continue };
        for item in text.split(',') {
            let mut parts = item.split(';');
            let name = parts.next().unwrap_or("").trim().to_ascii_lowercase();
            let mut q = 1.0_f32;
            for p in parts {
                let p = p.trim();
                if let Some(v) = p.strip_prefix("q=").or_else(|| p.strip_prefix("Q=")) {
                    q = v.trim().parse::<f32>().unwrap_or(0.0).clamp(0.0, 1.0);
                }
            }
            match name.as_str() {
                "br" => br = Some(q),
                "gzip" | "x-gzip" => gzip = Some(q),
                "*" => star = Some(q),
                _ => {}
            }
        }
    }
    let br = br.or(star).unwrap_or(0.0);
    let gzip = gzip.or(star).unwrap_or(0.0);
    if br <= 0.0 && gzip <= 0.0 {
        Coding::Identity
    } else if br >= gzip {
        Coding::Br
    } else {
        Coding::Gzip
    }
}

/// The quoted ETag of `tag`'s body in `coding`.
pub fn etag(tag: &str, coding: Coding) -> String {
    format!("\"{tag}{}\"", coding.suffix())
}

/// `If-None-Match` holds `etag` (weak comparison) or `*`.
pub fn not_modified(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(|t| {
            let t = t.trim();
            t.strip_prefix("W/").unwrap_or(t)
        })
        .any(|t| t == "*" || t == etag)
}

/// How hard to compress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effort {
    /// A body compressed once and kept: gzip 9, brotli 9.
    Kept,
    /// A body compressed per request: gzip 6, brotli 4 (the compression
    /// layer's and nginx's on-the-fly levels).
    OnTheFly,
}

/// Compress `body` in `coding`.
pub fn encode(body: &[u8], coding: Coding, effort: Effort) -> std::io::Result<Vec<u8>> {
    match coding {
        Coding::Identity => Ok(body.to_vec()),
        Coding::Gzip => {
            let level = match effort {
                Effort::Kept => 9,
                Effort::OnTheFly => 6,
            };
            let mut enc = flate2::write::GzEncoder::new(
                Vec::with_capacity(body.len() / 4),
                flate2::Compression::new(level),
            );
            enc.write_all(body)?;
            enc.finish()
        }
        Coding::Br => {
            let quality = match effort {
                Effort::Kept => 9,
                Effort::OnTheFly => 4,
            };
            let mut w = brotli::CompressorWriter::new(
                Vec::with_capacity(body.len() / 4),
                64 * 1024,
                quality,
                22,
            );
            w.write_all(body)?;
            // into_inner ends the stream (the last meta-block).
            Ok(w.into_inner())
        }
    }
}

/// A body with its validator and, once asked for, its encodings.
#[derive(Debug)]
pub struct Representation {
    content_type: &'static str,
    tag: String,
    identity: Bytes,
    effort: Effort,
    gzip: OnceCell<Bytes>,
    br: OnceCell<Bytes>,
}

/// Headers of a response besides the body's own.
#[derive(Debug, Clone, Default)]
pub struct Extra<'a> {
    /// `Vary` also names `Accept` (the route negotiates the media type).
    pub vary_accept: bool,
    /// `Cache-Control`.
    pub cache_control: Option<&'static str>,
    /// Any other header, on the 200 and the 304 alike.
    pub header: Option<(HeaderName, &'a str)>,
}

impl Representation {
    /// `body`, tagged by its SHA-256.
    pub fn hashed(content_type: &'static str, body: Bytes, effort: Effort) -> Representation {
        // JSON bodies end with a newline, as every other JSON answer does
        // (`edge::finish`); the tag is of the bytes sent.
        let body = if content_type == "application/json" && !body.ends_with(b"\n") {
            let mut v = Vec::with_capacity(body.len() + 1);
            v.extend_from_slice(&body);
            v.push(b'\n');
            Bytes::from(v)
        } else {
            body
        };
        let tag = crate::engine::flight::chi_table::sha256_hex(&body);
        Representation::tagged(content_type, tag, body, effort)
    }

    /// `body` with a tag that changes whenever the body does (the caller's
    /// promise, e.g. the SHA-256 it already has of these bytes).
    pub fn tagged(
        content_type: &'static str,
        tag: String,
        body: Bytes,
        effort: Effort,
    ) -> Representation {
        Representation {
            content_type,
            tag,
            identity: body,
            effort,
            gzip: OnceCell::new(),
            br: OnceCell::new(),
        }
    }

    /// The identity body.
    pub fn body(&self) -> &Bytes {
        &self.identity
    }

    /// The tag inside the identity body's ETag.
    pub fn tag(&self) -> &str {
        &self.tag
    }

    /// The body in `coding`, compressed off the runtime on first use.
    pub async fn encoded(&self, cpu: &Semaphore, coding: Coding) -> Result<Bytes, AppError> {
        let cell = match coding {
            Coding::Identity => return Ok(self.identity.clone()),
            Coding::Gzip => &self.gzip,
            Coding::Br => &self.br,
        };
        let body = cell
            .get_or_try_init(|| async {
                let identity = self.identity.clone();
                let effort = self.effort;
                let started = std::time::Instant::now();
                let out = run_cpu(cpu, move || encode(&identity, coding, effort))
                    .await?
                    .map_err(AppError::internal)?;
                if self.effort == Effort::Kept && self.identity.len() > 256 * 1024 {
                    tracing::info!(
                        coding = coding.header().unwrap_or("identity"),
                        bytes = self.identity.len(),
                        encoded_bytes = out.len(),
                        seconds = started.elapsed().as_secs_f64(),
                        "large body compressed and kept"
                    );
                }
                Ok::<_, AppError>(Bytes::from(out))
            })
            .await?;
        Ok(body.clone())
    }

    /// 200 with the negotiated coding, or 304 when the client's copy is
    /// current.
    pub async fn respond(
        &self,
        cpu: &Semaphore,
        request: &HeaderMap,
        extra: Extra<'_>,
    ) -> Result<Response, AppError> {
        let coding = negotiate(request);
        let tag = etag(&self.tag, coding);
        let mut resp = if not_modified(request, &tag) {
            StatusCode::NOT_MODIFIED.into_response()
        } else {
            let body = self.encoded(cpu, coding).await?;
            let mut r = (StatusCode::OK, body).into_response();
            let h = r.headers_mut();
            h.insert(
                header::CONTENT_TYPE,
                HeaderValue::from_static(self.content_type),
            );
            if let Some(c) = coding.header() {
                h.insert(header::CONTENT_ENCODING, HeaderValue::from_static(c));
            }
            r
        };
        let h = resp.headers_mut();
        h.insert(
            header::ETAG,
            HeaderValue::from_str(&tag).map_err(AppError::internal)?,
        );
        validator_headers(h, extra)?;
        Ok(resp)
    }
}

/// A 304 for `etag` with the headers its 200 would carry.
pub fn not_modified_response(etag: &str, extra: Extra<'_>) -> Result<Response, AppError> {
    let mut resp = StatusCode::NOT_MODIFIED.into_response();
    let h = resp.headers_mut();
    h.insert(
        header::ETAG,
        HeaderValue::from_str(etag).map_err(AppError::internal)?,
    );
    validator_headers(h, extra)?;
    Ok(resp)
}

fn validator_headers(h: &mut HeaderMap, extra: Extra<'_>) -> Result<(), AppError> {
    h.insert(
        header::VARY,
        HeaderValue::from_static(if extra.vary_accept {
            "accept, accept-encoding"
        } else {
            "accept-encoding"
        }),
    );
    if let Some(c) = extra.cache_control {
        h.insert(header::CACHE_CONTROL, HeaderValue::from_static(c));
    }
    if let Some((name, value)) = extra.header {
        h.insert(
            name,
            HeaderValue::from_str(value).map_err(AppError::internal)?,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn accept(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::ACCEPT_ENCODING, HeaderValue::from_str(v).unwrap());
        h
    }

    #[test]
    fn negotiation_follows_the_weights() {
        assert_eq!(negotiate(&HeaderMap::new()), Coding::Identity);
        assert_eq!(negotiate(&accept("gzip")), Coding::Gzip);
        assert_eq!(negotiate(&accept("gzip, deflate, br")), Coding::Br);
        assert_eq!(negotiate(&accept("br;q=0.5, gzip;q=1.0")), Coding::Gzip);
        assert_eq!(negotiate(&accept("br;q=0, gzip;q=0")), Coding::Identity);
        assert_eq!(negotiate(&accept("identity")), Coding::Identity);
        assert_eq!(negotiate(&accept("deflate, zstd")), Coding::Identity);
        assert_eq!(negotiate(&accept("*")), Coding::Br);
        assert_eq!(negotiate(&accept("*;q=0.3, br;q=0.2")), Coding::Gzip);
        assert_eq!(negotiate(&accept("x-gzip")), Coding::Gzip);
        assert_eq!(negotiate(&accept("GZIP; Q=0.9")), Coding::Gzip);
    }

    #[test]
    fn if_none_match_is_weak_and_per_coding() {
        let mut h = HeaderMap::new();
        h.insert(
            header::IF_NONE_MATCH,
            HeaderValue::from_static("\"other\", W/\"abc-gzip\""),
        );
        assert!(not_modified(&h, &etag("abc", Coding::Gzip)));
        assert!(!not_modified(&h, &etag("abc", Coding::Identity)));
        assert!(!not_modified(&h, &etag("abc", Coding::Br)));
        h.insert(header::IF_NONE_MATCH, HeaderValue::from_static("*"));
        assert!(not_modified(&h, &etag("anything", Coding::Br)));
        assert!(!not_modified(
            &HeaderMap::new(),
            &etag("abc", Coding::Identity)
        ));
    }

    #[test]
    fn encodings_decode_to_the_body() {
        let body: Vec<u8> = (0..20_000)
            .flat_map(|i: u32| format!("{{\"altitude_m\": {i}.5, \"x\": {}}},", i % 7).into_bytes())
            .collect();
        for effort in [Effort::Kept, Effort::OnTheFly] {
            let gz = encode(&body, Coding::Gzip, effort).unwrap();
            let mut back = Vec::new();
            flate2::read::GzDecoder::new(&gz[..])
                .read_to_end(&mut back)
                .unwrap();
            assert_eq!(back, body);
            let br = encode(&body, Coding::Br, effort).unwrap();
            let mut back = Vec::new();
            brotli::Decompressor::new(&br[..], 4096)
                .read_to_end(&mut back)
                .unwrap();
            assert_eq!(back, body);
            assert!(gz.len() < body.len() / 3 && br.len() < body.len() / 3);
        }
    }
}

//! Redirects that cannot leave this site and cannot fail.
//!
//! The login's `next` parameter is an attacker's to choose (a link to
//! `/login?next=…`), and browsers forgive a lot in a `Location`: they strip
//! tabs and newlines, read a backslash as a slash and `//host` as another
//! site. So `next` is taken only when it is a plain path of this site, and
//! a redirect's `Location` is built so that it is always a valid header.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// `next` when it is a path of this site, checked after percent-decoding
/// it once (so `%09`, `%2F%2F` or `%5C` are seen for what a browser may
/// make of them): exactly one leading `/`, no `//` anywhere, no backslash,
/// and only visible ASCII characters (no control, whitespace or non-ASCII
/// character), in the decoded and the given form alike. `None` otherwise.
pub fn same_origin_path(next: &str) -> Option<String> {
    let decoded = percent_decode(next)?;
    (plain_path(next) && plain_path(&decoded)).then(|| next.to_string())
}

fn plain_path(p: &str) -> bool {
    p.starts_with('/')
        && !p.contains("//")
        && !p.contains('\\')
        && p.chars().all(|c| c.is_ascii_graphic())
}

/// `%XX` sequences decoded once; `None` when the result is not UTF-8 or a
/// `%` starts no valid escape.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = s.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// 303 to `location`, or to `/` if `location` is not a valid header value
/// (it never is a 500, and the caller's other headers stay theirs to add).
pub fn see_other(location: &str) -> Response {
    let loc = HeaderValue::from_str(location).unwrap_or_else(|_| HeaderValue::from_static("/"));
    (StatusCode::SEE_OTHER, [(header::LOCATION, loc)]).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_paths_of_this_site_pass() {
        for ok in [
            "/",
            "/launches/l1",
            "/launches/l1?x=1&y=2",
            "/%252F%252Fevil",
        ] {
            assert_eq!(same_origin_path(ok).as_deref(), Some(ok), "{ok}");
        }
        for bad in [
            "",
            "launches",
            "//evil.example/",
            "/\t/evil.example/",
            "/%09/evil.example/",
            "/\n",
            "/\r",
            "/\x7f",
            "/\0",
            "/%0a",
            "/%2F/evil.example",
            "/%2f%2fevil.example",
            "/\\evil.example",
            "/%5Cevil.example",
            "/a b",
            "/a%20b",
            "/caf\u{e9}",
            "/%",
            "/%zz",
            "/%ff",
            "https://evil.example/",
            "/a//b",
        ] {
            assert_eq!(same_origin_path(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn a_redirect_is_never_a_500() {
        let r = see_other("/\n");
        assert_eq!(r.status(), StatusCode::SEE_OTHER);
        assert_eq!(r.headers()[header::LOCATION], "/");
    }
}

//! Figures embedded in pages: an SVG as a `data:` URI, for the board and
//! the ops page alike.

use std::fmt::Write;

/// An SVG as a `data:` URI (percent-encoded; no base64 dependency).
pub fn data_uri(svg: &str) -> String {
    let mut o = String::with_capacity(svg.len() + svg.len() / 4 + 32);
    o.push_str("data:image/svg+xml;charset=utf-8,");
    for b in svg.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b' ' => {
                if b == b' ' {
                    o.push_str("%20");
                } else {
                    o.push(b as char);
                }
            }
            _ => {
                let _ = write!(o, "%{b:02X}");
            }
        }
    }
    o
}

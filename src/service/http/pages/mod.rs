//! The pages' views: HTML from maud's `html!`, which escapes every
//! `(value)` it is given. Only `PreEscaped(..)` at the call site writes a
//! string as it is, and it is used for this service's own constant text
//! (the style sheet) and for SVG this service drew (the plots), never for
//! a value that came with a request.
//!
//! A view is a function from data to `Markup`; the handlers in
//! `http::api` gather the data (the board's in `api::board_data`) and
//! answer with [`html_response`].

pub mod board;
pub mod login;
pub mod overview;

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use maud::{html, Markup, PreEscaped, DOCTYPE};

use crate::service::http::auth::Caller;

/// The pages' style: large type, verdicts as coloured blocks.
pub const STYLE: &str = "body{font-family:sans-serif;margin:1em 1.5em;color:#111;font-size:22px;background:#fafafa}\
h1{font-size:1.6em;margin:.2em 0}h2{font-size:1.25em;margin:.8em 0 .3em}\
table{border-collapse:collapse;margin:.4em 0 1em}\
th,td{border:1px solid #bbb;padding:.3em .6em;text-align:left}th{background:#e8e8e8}\
code,.sha{font-family:monospace;font-size:.8em;word-break:break-all}\
.sha-head{font-family:monospace;font-size:1.6em;letter-spacing:.08em}\
.badge{display:inline-block;padding:.05em .45em;border-radius:.2em;font-weight:bold;color:#fff}\
.GO{background:#0a7d20}.NO-GO{background:#b00020}.PENDING{background:#1f5fa8}.none,.unknown{background:#666}\
.stale{opacity:.55}\
#verdict{padding:.4em .6em;border-radius:.3em;color:#fff;margin:.4em 0}\
#verdict.STALE{background:#777}\
#verdict .word{font-size:4.5em;font-weight:900;line-height:1.05;letter-spacing:.03em}\
#verdict .what{font-size:1.05em}#verdict .age{font-size:1.05em;font-weight:bold}\
#verdict .why{font-size:1.05em;font-weight:bold}\
#verdict .warnings{margin:.3em 0 0;padding:.3em .3em .3em 1.4em;background:#fff3cd;color:#5c4400;border-radius:.2em}\
td.warnings{background:#fff8e1;font-size:.8em}.warning{margin:.1em 0}\
header{display:flex;justify-content:space-between;align-items:center;gap:1em;flex-wrap:wrap}\
form.inline{display:inline}button,input{font-size:1em;padding:.2em .5em}\
.wide{overflow-x:auto}.wide img{max-width:none}.muted{color:#555}.err{color:#b00020;font-weight:bold}img{max-width:100%;border:1px solid #ccc;background:#fff}";

/// A verdict word as a coloured badge.
pub fn badge(verdict: &str) -> Markup {
    let class = match verdict {
        "GO" | "NO-GO" | "PENDING" | "none" => verdict,
        _ => "unknown",
    };
    html! { span class={ "badge " (class) } data-verdict=(verdict) { (verdict) } }
}

/// Who is looking, with the log-out button of a browser session.
pub fn who(caller: &Caller) -> Markup {
    html! {
        span id="who" data-role=(caller.role.name()) {
            (caller.label) " (" (caller.role.name()) ")"
            @if let (Some(_), Some(csrf)) = (&caller.session, &caller.csrf) {
                " "
                form class="inline" method="post" action="/logout" {
                    input type="hidden" name="csrf" value=(csrf);
                    button id="logout" { "Log out" }
                }
            }
        }
    }
}

/// A whole page: its title as the heading, who is looking, the body.
pub fn layout(title: &str, caller: Option<&Caller>, body: Markup) -> Markup {
    html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta name="viewport" content="width=device-width, initial-scale=1";
                title { (title) }
                style { (PreEscaped(STYLE)) }
            }
            body {
                header {
                    h1 { (title) }
                    @if let Some(c) = caller { (who(c)) }
                }
                "\n"
                (body)
                "\n"
            }
        }
    }
}

/// A refusal as a page: the message and a link back.
pub fn refused(caller: Option<&Caller>, message: &str, back: &str) -> Markup {
    layout(
        "chango",
        caller,
        html! {
            p class="err" id="error" { (message) }
            p { a href=(back) { "back" } }
        },
    )
}

/// A page as the answer: HTML, never cached.
pub fn html_response(status: StatusCode, page: Markup) -> Response {
    let mut s = page.into_string();
    if !s.ends_with('\n') {
        s.push('\n');
    }
    let mut r = (status, s).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

#[cfg(test)]
mod tests;

//! The browser login form.

use maud::{html, Markup};

use super::layout;

/// The login page: the form posting `token` and `next` to `/login`, with
/// `message` (a refusal) above it; a note instead when auth is off.
pub fn login(auth_enabled: bool, next: &str, message: Option<&str>, session_h: u64) -> Markup {
    if !auth_enabled {
        return layout(
            "chango — log in",
            None,
            html! {
                p {
                    "No tokens are configured: auth is off (the service listens on loopback only). "
                    a href="/" { "Go to the launches" } "."
                }
            },
        );
    }
    layout(
        "chango — log in",
        None,
        html! {
            @if let Some(m) = message { p class="err" id="error" { (m) } }
            form id="login-form" method="post" action="/login" {
                input type="hidden" name="next" value=(next);
                p { label { "token " input id="token" name="token" type="password" size="40"
                    autocomplete="current-password" required autofocus; } }
                p { button id="login-button" { "Log in" } }
            }
            p class="muted" {
                "A reader token shows the boards; a designer token may also select the table that will fly. "
                "The session lasts " (session_h) " h, until you log out, the service restarts or the token is removed."
            }
        },
    )
}

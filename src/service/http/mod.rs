//! The HTTP surface: the connection-limited server ([`server`]), bearer
//! tokens and sessions ([`auth`]) with the guessing throttle
//! ([`throttle`]), redirects that cannot leave the site ([`redirect`]), and the
//! router with its handlers and pages ([`api`]: one file a route family;
//! the board and the ops page; `api::edge`, what every request and
//! response passes around the routes: Host and Origin, the browser's 404
//! page, security headers).
//!
//! It is the top layer: it may use every layer below (work, domain, store,
//! base) and the service's settings; nothing below imports it.

pub mod api;
pub mod auth;
pub mod redirect;
pub mod server;
pub mod throttle;

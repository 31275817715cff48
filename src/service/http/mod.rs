//! The HTTP surface: the connection-limited server ([`server`]), bearer
//! tokens and sessions ([`auth`]) with the guessing throttle
//! ([`throttle`]), redirects that cannot leave the site ([`redirect`]), the
//! router with its handlers and the pages' routes ([`api`]: one file a
//! route family; `api::edge`, what every request and response passes
//! around the routes: Host and Origin, the browser's 404 page, security
//! headers), and the pages' views ([`pages`]: maud templates, escaped by
//! default).
//!
//! It is the top layer: it may use every layer below (work, domain, store,
//! base) and the service's settings; nothing below imports it.

pub mod api;
pub mod auth;
pub mod pages;
pub mod redirect;
pub mod server;
pub mod throttle;

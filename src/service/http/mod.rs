//! The HTTP surface: the connection-limited server ([`server`]), bearer
//! tokens and sessions ([`auth`]), and the router with its handlers and
//! pages ([`api`]: one file a route family; the board and the ops page).
//!
//! It is the top layer: it may use every layer below (work, domain, store,
//! base) and the service's settings; nothing below imports it.

pub mod api;
pub mod auth;
pub mod server;

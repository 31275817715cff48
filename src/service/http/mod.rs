//! The HTTP surface: the connection-limited server ([`server`]), bearer
//! tokens and sessions ([`auth`]), and the router with its handlers and
//! pages' routes ([`api`]: one file a route family), and the pages' views
//! ([`pages`]: maud templates, escaped by default).
//!
//! It is the top layer: it may use every layer below (work, domain, store,
//! base) and the service's settings; nothing below imports it.

pub mod api;
pub mod auth;
pub mod pages;
pub mod server;

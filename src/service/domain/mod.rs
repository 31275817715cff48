//! The domain: what a client may ask and what it names. Design requests
//! and their checks ([`request`]), measured or modelled atmospheres
//! ([`profile`]), the missions on file ([`missions`]), ids ([`ids`]) and the
//! one error every layer answers with ([`error`], with the JSON, path and
//! query extractors that turn rejections into it).
//!
//! It sits on the [`base`](super::base) and the [`store`](super::store)
//! (only to map the store's [`StoreUnavailable`](super::store::StoreUnavailable)
//! to a 503); it imports neither the work nor the HTTP layer.

pub mod error;
pub mod ids;
pub mod missions;
pub mod profile;
pub mod request;

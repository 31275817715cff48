//! The base of the service: the clock (RFC 3339 stamps) and the metric
//! counters every layer above records into. It imports nothing of the
//! service.

pub mod metrics;
pub mod time;

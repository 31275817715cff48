//! The background work: design jobs on the worker pool ([`jobs`],
//! [`worker`]), engine-out fits ([`fits`]), the fly-back checks and
//! assessments ([`checks`]), the statistical load check of the table in
//! force on each balloon ([`protection`]), Monte Carlo sets ([`montecarlo`]), and the
//! bodies a finished design is served as ([`representation`]) in the
//! version cache ([`cache`]) the workers warm. CPU-bound calls go through
//! [`cpu::run_cpu`].
//!
//! It sits on the domain, the store and the base; it never imports the HTTP
//! layer (a handler hands it what it needs: the store, the missions, the
//! CPU semaphore).

pub mod cache;
pub mod checks;
pub mod cpu;
pub mod fits;
pub mod jobs;
pub mod montecarlo;
pub mod protection;
pub mod representation;
pub mod worker;

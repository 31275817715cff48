//! Generic minimisers: Powell's method ([`optim`]), the damped Newton
//! iteration ([`newton`]) and the Levenberg–Marquardt least-squares solver
//! ([`lsq`]). They know nothing of rockets and depend on no other engine
//! module.

pub mod lsq;
pub mod newton;
pub mod optim;

//! Generic minimisers: Powell's method ([`optim`]) and the damped Newton
//! iteration ([`newton`]). They know nothing of rockets and depend on no
//! other engine module.

pub mod newton;
pub mod optim;

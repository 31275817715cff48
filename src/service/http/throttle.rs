//! Guessing tokens, slowed down: failed logins (the `/login` form) and
//! failed bearer tokens are counted per client address. The first
//! [`FREE_FAILURES`] cost nothing; each one after blocks the address for
//! twice as long as the one before, from [`FIRST_BLOCK`] up to
//! [`MAX_BLOCK`]. While blocked, no token of that address is looked at:
//! the login and every request with a bearer token answer 429 + Retry-After
//! (a guess that is not looked at cannot be right). A success clears the
//! address; so does [`FORGET_AFTER`] without a failure.
//!
//! The address is the TCP peer's: behind a reverse proxy every client is
//! the proxy's address, and the proxy should throttle instead.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Failures of an address that cost nothing.
pub const FREE_FAILURES: u32 = 5;

/// The block after the first failure beyond the free ones.
pub const FIRST_BLOCK: Duration = Duration::from_secs(1);

/// The longest block.
pub const MAX_BLOCK: Duration = Duration::from_secs(60);

/// An address with no failure for this long starts afresh.
pub const FORGET_AFTER: Duration = Duration::from_secs(15 * 60);

/// Most addresses remembered (the oldest are forgotten beyond).
const MAX_ADDRESSES: usize = 65_536;

/// Which credential failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A token typed into `/login`.
    Login,
    /// An `Authorization: Bearer` token.
    Bearer,
}

impl Kind {
    /// The label in logs and metrics.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Login => "login",
            Kind::Bearer => "bearer",
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    failures: u32,
    last: Instant,
    blocked_until: Option<Instant>,
}

/// Failure counts per address, and totals for `/metrics`.
#[derive(Debug, Default)]
pub struct Throttle {
    map: Mutex<HashMap<IpAddr, Entry>>,
    /// Addresses in `map` (read without the lock: the usual case is none).
    remembered: AtomicUsize,
    /// Failed logins, all addresses.
    pub failed_logins: AtomicU64,
    /// Failed bearer tokens, all addresses.
    pub failed_bearers: AtomicU64,
    /// Requests answered 429 because their address was blocked.
    pub throttled: AtomicU64,
}

/// The block after `failures` failures.
pub fn block_for(failures: u32) -> Option<Duration> {
    let over = failures.checked_sub(FREE_FAILURES + 1)?;
    let factor = 1u32.checked_shl(over.min(31)).unwrap_or(u32::MAX);
    Some(FIRST_BLOCK.saturating_mul(factor).min(MAX_BLOCK))
}

impl Throttle {
    fn map(&self) -> std::sync::MutexGuard<'_, HashMap<IpAddr, Entry>> {
        self.map.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// How long `addr` is still blocked, if it is (counted as a 429).
    pub fn blocked(&self, addr: IpAddr) -> Option<Duration> {
        if self.remembered.load(Ordering::Relaxed) == 0 {
            return None;
        }
        let now = Instant::now();
        let left = self
            .map()
            .get(&addr)
            .and_then(|e| e.blocked_until)
            .and_then(|t| t.checked_duration_since(now))
            .filter(|d| !d.is_zero());
        if left.is_some() {
            self.throttled.fetch_add(1, Ordering::Relaxed);
        }
        left
    }

    /// A failure of `addr`: its count, and the block it now has.
    pub fn failed(&self, addr: IpAddr, kind: Kind) -> (u32, Option<Duration>) {
        match kind {
            Kind::Login => &self.failed_logins,
            Kind::Bearer => &self.failed_bearers,
        }
        .fetch_add(1, Ordering::Relaxed);
        let now = Instant::now();
        let mut map = self.map();
        if map.len() >= MAX_ADDRESSES && !map.contains_key(&addr) {
            map.retain(|_, e| now.duration_since(e.last) < FORGET_AFTER);
            if map.len() >= MAX_ADDRESSES {
                if let Some(oldest) = map.iter().min_by_key(|(_, e)| e.last).map(|(a, _)| *a) {
                    map.remove(&oldest);
                }
            }
        }
        let e = map.entry(addr).or_insert(Entry {
            failures: 0,
            last: now,
            blocked_until: None,
        });
        if now.duration_since(e.last) >= FORGET_AFTER {
            e.failures = 0;
        }
        e.failures = e.failures.saturating_add(1);
        e.last = now;
        let block = block_for(e.failures);
        e.blocked_until = block.map(|b| now + b);
        let failures = e.failures;
        self.remembered.store(map.len(), Ordering::Relaxed);
        (failures, block)
    }

    /// A success of `addr`: it starts afresh.
    pub fn succeeded(&self, addr: IpAddr) {
        if self.remembered.load(Ordering::Relaxed) == 0 {
            return;
        }
        let mut map = self.map();
        if map.remove(&addr).is_some() {
            self.remembered.store(map.len(), Ordering::Relaxed);
        }
    }
}

/// Whole seconds for a `Retry-After` (at least 1).
pub fn retry_after_s(d: Duration) -> u64 {
    d.as_secs_f64().ceil().max(1.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_double_from_the_first_past_the_free_ones_up_to_the_cap() {
        for n in 0..=FREE_FAILURES {
            assert_eq!(block_for(n), None, "{n}");
        }
        assert_eq!(block_for(FREE_FAILURES + 1), Some(Duration::from_secs(1)));
        assert_eq!(block_for(FREE_FAILURES + 2), Some(Duration::from_secs(2)));
        assert_eq!(block_for(FREE_FAILURES + 3), Some(Duration::from_secs(4)));
        assert_eq!(block_for(FREE_FAILURES + 7), Some(MAX_BLOCK));
        assert_eq!(block_for(u32::MAX), Some(MAX_BLOCK));
    }

    #[test]
    fn an_address_is_blocked_alone_and_a_success_clears_it() {
        let t = Throttle::default();
        let a: IpAddr = "127.0.0.2".parse().unwrap();
        let b: IpAddr = "127.0.0.3".parse().unwrap();
        for _ in 0..FREE_FAILURES {
            assert_eq!(t.failed(a, Kind::Bearer).1, None);
        }
        assert!(t.blocked(a).is_none());
        assert_eq!(t.failed(a, Kind::Login).1, Some(FIRST_BLOCK));
        assert!(t.blocked(a).is_some());
        assert!(t.blocked(b).is_none(), "another address is not blocked");
        t.succeeded(a);
        assert!(t.blocked(a).is_none());
        assert_eq!(t.failed_bearers.load(Ordering::Relaxed), 5);
        assert_eq!(t.failed_logins.load(Ordering::Relaxed), 1);
        assert_eq!(retry_after_s(Duration::from_millis(1200)), 2);
    }
}

//! The reduction of a set's outcomes: convergence, the iteration-count
//! histogram (the CHANGO paper's Figure 6), and percentiles of the
//! separation errors and of the second-wind flight's peaks.
//!
//! Percentiles are nearest-rank: the p-th of n sorted values is the
//! ceil(p n / 100)-th (so p100 is the maximum and every reported value is
//! one that occurred).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{CaseOutcome, SetSpec};
use crate::models::case::DesignPoint;

/// The nearest rank of the `p`-th percentile of `n` (> 0) sorted values:
/// ceil(p n / 100), held to 1..=n (1-based: the value is the rank-th
/// smallest). The rule of every percentile chango reports (this summary,
/// the statistical load protection).
pub fn nearest_rank(n: usize, p: f64) -> usize {
    let k = ((p / 100.0) * n as f64).ceil() as usize;
    k.clamp(1, n.max(1))
}

/// Order statistics of one quantity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Values counted.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Smallest.
    pub min: f64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// Of `values` (non-finite values are not counted); `None` when none
    /// are left.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Percentiles> {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let rank = |p: f64| -> f64 { v[nearest_rank(n, p) - 1] };
        Some(Percentiles {
            count: n,
            mean: v.iter().sum::<f64>() / n as f64,
            min: v[0],
            p50: rank(50.0),
            p90: rank(90.0),
            p99: rank(99.0),
            max: v[n - 1],
        })
    }
}

/// One bar of the iteration-count histogram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct IterationBin {
    /// Iterations (Powell iterations, or Newton steps).
    pub iterations: u32,
    /// Designs that took this many.
    pub count: u32,
    /// Of which converged.
    pub converged: u32,
}

/// A case that did not converge (or produced no design or flight), and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Failure {
    /// Case index.
    pub index: u32,
    /// Why.
    pub reason: String,
}

/// The summary of a set (or of the cases of it recorded so far).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The set.
    pub spec: SetSpec,
    /// The nominal Powell solution (Newton's warm start).
    pub nominal_solution: DesignPoint,
    /// Cases with an outcome.
    pub recorded: u32,
    /// Cases whose design produced a table.
    pub designed: u32,
    /// Converged designs.
    pub converged: u32,
    /// converged / recorded.
    pub convergence_rate: f64,
    /// Designs whose solution lies on a bound (listed in `failures` when
    /// converged too: the targets are not met there).
    pub on_bound: u32,
    /// Iteration-count histogram over designed cases, by iterations.
    pub iteration_histogram: Vec<IterationBin>,
    /// Cost evaluations per design (designed cases).
    pub cost_evaluations: Option<Percentiles>,
    /// |hdot - hdot_d| at separation of the design run \[m/s\] (converged).
    pub separation_altitude_rate_error_m_s: Option<Percentiles>,
    /// |wrap180(psi - psi_d)| at separation of the design run \[deg\]
    /// (converged).
    pub separation_heading_error_deg: Option<Percentiles>,
    /// Peak alpha_t of the second-wind flight \[deg\].
    pub flight_alpha_total_peak_deg: Option<Percentiles>,
    /// Peak alpha_t of the second-wind flight from the gravity-turn start
    /// on \[deg\].
    pub flight_gravity_turn_alpha_total_peak_deg: Option<Percentiles>,
    /// Peak q alpha_t of the second-wind flight \[Pa deg\].
    pub flight_q_alpha_total_peak_pa_deg: Option<Percentiles>,
    /// |hdot error| of the second-wind flight at separation \[m/s\].
    pub flight_altitude_rate_error_m_s: Option<Percentiles>,
    /// |heading error| of the second-wind flight at separation \[deg\].
    pub flight_heading_error_deg: Option<Percentiles>,
    /// Every case that did not converge or has no flight, with its reason.
    pub failures: Vec<Failure>,
    /// Wall time of the run \[s\], when the runner measured it (not part of
    /// the set's deterministic content).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_time_s: Option<f64>,
}

impl Summary {
    /// Reduce `outcomes` (any order) of the set `spec`.
    pub fn of(spec: &SetSpec, nominal_solution: DesignPoint, outcomes: &[CaseOutcome]) -> Summary {
        let mut sorted: Vec<&CaseOutcome> = outcomes.iter().collect();
        sorted.sort_by_key(|o| o.index);
        let designs: Vec<_> = sorted.iter().filter_map(|o| o.design.as_ref()).collect();
        let converged: Vec<_> = designs.iter().filter(|d| d.converged).collect();
        let flights: Vec<_> = sorted.iter().filter_map(|o| o.flight.as_ref()).collect();
        let mut bins: BTreeMap<u32, IterationBin> = BTreeMap::new();
        for d in &designs {
            let b = bins.entry(d.iterations).or_insert(IterationBin {
                iterations: d.iterations,
                count: 0,
                converged: 0,
            });
            b.count += 1;
            b.converged += u32::from(d.converged);
        }
        let failures = sorted
            .iter()
            .filter_map(|o| {
                o.failure()
                    .or_else(|| {
                        o.design
                            .as_ref()
                            .is_some_and(|d| d.on_bound)
                            .then(|| "converged on a bound (targets not met)".to_string())
                    })
                    .or_else(|| {
                        o.flight
                            .is_none()
                            .then(|| "no flight on the second wind".to_string())
                    })
                    .map(|reason| Failure {
                        index: o.index,
                        reason,
                    })
            })
            .collect();
        let recorded = sorted.len() as u32;
        Summary {
            spec: spec.clone(),
            nominal_solution,
            recorded,
            designed: designs.len() as u32,
            converged: converged.len() as u32,
            on_bound: designs.iter().filter(|d| d.on_bound).count() as u32,
            convergence_rate: if recorded == 0 {
                0.0
            } else {
                converged.len() as f64 / recorded as f64
            },
            iteration_histogram: bins.into_values().collect(),
            cost_evaluations: Percentiles::of(designs.iter().map(|d| d.cost_evaluations as f64)),
            separation_altitude_rate_error_m_s: Percentiles::of(
                converged
                    .iter()
                    .map(|d| d.separation_errors.altitude_rate_m_s.abs()),
            ),
            separation_heading_error_deg: Percentiles::of(
                converged
                    .iter()
                    .map(|d| d.separation_errors.heading_deg.abs()),
            ),
            flight_alpha_total_peak_deg: Percentiles::of(
                flights.iter().map(|f| f.alpha_total_peak.value),
            ),
            flight_gravity_turn_alpha_total_peak_deg: Percentiles::of(
                flights
                    .iter()
                    .map(|f| f.gravity_turn_alpha_total_peak.value),
            ),
            flight_q_alpha_total_peak_pa_deg: Percentiles::of(
                flights.iter().map(|f| f.q_alpha_total_peak.value),
            ),
            flight_altitude_rate_error_m_s: Percentiles::of(
                flights
                    .iter()
                    .map(|f| f.separation_errors.altitude_rate_m_s.abs()),
            ),
            flight_heading_error_deg: Percentiles::of(
                flights
                    .iter()
                    .map(|f| f.separation_errors.heading_deg.abs()),
            ),
            failures,
            wall_time_s: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Nearest rank on 1..=100: p50 = 50, p90 = 90, p99 = 99, max 100;
    /// on one value every percentile is it; NaN is not counted.
    #[test]
    fn nearest_rank() {
        let p = Percentiles::of((1..=100).rev().map(f64::from)).unwrap();
        assert_eq!(
            (p.p50, p.p90, p.p99, p.max, p.min),
            (50.0, 90.0, 99.0, 100.0, 1.0)
        );
        assert!((p.mean - 50.5).abs() < 1e-12);
        let one = Percentiles::of([3.5, f64::NAN]).unwrap();
        assert_eq!((one.count, one.p50, one.p99), (1, 3.5, 3.5));
        assert!(Percentiles::of([f64::NAN]).is_none());
    }
}

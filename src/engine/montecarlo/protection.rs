//! Statistical load protection until T-0 (docs/MODEL.md §10, chango's
//! choices: the statistical load check): a Chi Table flown on N wind
//! changes drawn for the time from the newest balloon's release to the
//! planned launch, conditioned on the wind the balloon measured, each
//! flight judged by [`crate::flight::verdict`], and the peaks' percentiles
//! against the mission's load limits.
//!
//! **The draw.** At every node h of the balloon case's prepared wind, with
//! the month's Cape Canaveral RRA 2006 Table I statistics at Z = h - N_g
//! (the Monte Carlo's, [`super::dispersion`]: mean, standard deviations and
//! U–V correlation interpolated between rows, held beyond the table):
//!
//!   W_L = mean + rho_t (W_b - mean) + sqrt(1 - rho_t^2) e,
//!   rho_t = exp(-hours / decorrelation_time_h)
//!
//! with W_b the balloon's prepared wind and e = (sd_U e_a, sd_V (r_UV e_a +
//! sqrt(1 - r_UV^2) e_b)) from two independent unit Matérn-3/2 processes
//! e_a, e_b of vertical scale `correlation_length_m`. This is the Monte
//! Carlo's second wind (MODEL.md §13.2: a2 = rho_t a + sqrt(1 - rho_t^2)
//! e_a) with the design wind's standardised anomaly a replaced by the
//! balloon's, (W_b - mean) / sd; the defaults are the Monte Carlo's second
//! wind's: 60 h and the change's own 2 km scale (not the monthly spread's
//! 5 km), and the same factor and draw code. It is computed as W_b +
//! ((rho_t - 1)(W_b - mean) + sqrt(1 - rho_t^2) e), the same number up to
//! rounding, so that rho_t = 1 (hours = 0) gives W_b bit for bit (a node
//! whose change is exactly 0 keeps the balloon's value, sign of zero
//! included). Given W_b, W_L is Gaussian with mean mean + rho_t (W_b -
//! mean) and the RRA covariance times 1 - rho_t^2.
//!
//! **Streams.** Draw i's e_a and e_b (in that order) come from
//! [`Rng::for_case`]`(seed, i, 8)`, stream 8 being this check's own, so
//! draw i depends on (seed, i) alone: a stored result is drawn again bit
//! for bit from its seed, on any number of threads.
//!
//! **The reduction.** Per indicator (q·alpha_t, q·|beta|, alpha_t), the
//! peaks of the N flights in the indicator's range, nearest-rank
//! percentiles over all N ([`nearest_rank`], the Monte Carlo summary's
//! rule) and the count over the limit. A draw whose flight fails (a run
//! failure), or that never enters the indicator's range, is over the limit
//! and ranks above every peak: a percentile that falls on it is `None`
//! and fails. GO when, for every indicator, the `percentile`-th peak
//! (default 99.865, the one-sided 3-sigma level) is within the limit
//! (peak <= limit, as the deterministic verdict's margin >= 0).

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::dispersion::{self, stream, Cholesky, WindChange, WindStats};
use super::rng::Rng;
use super::summary::{nearest_rank, Percentiles};
use crate::data::rra;
use crate::error::CaseError;
use crate::flight::chi_table::{ChiTable, TableFileError};
use crate::flight::fly::{fly_table, FlightReport, FlyError};
use crate::flight::verdict::{load_verdict, LoadLimits, LoadVerdict, RangeQuantity, Verdict};
use crate::models::case::{Case, WindCase};
use crate::models::model::Model;
use crate::reference::check_month;

/// The percentile that must be within the limits by default: 99.865, the
/// one-sided 3-sigma level of a normal distribution (Phi(3) = 0.998650).
pub const DEFAULT_PERCENTILE: f64 = 99.865;

/// Draws of a check by default (docs/MODEL.md §10, chango's choices: why
/// this many).
pub const DEFAULT_DRAWS: u32 = 2_000;

/// Most draws in one check.
pub const MAX_DRAWS: u32 = 100_000;

/// Longest time span a check accepts \[h\] (the Monte Carlo's limit on its
/// second wind's hours).
pub const MAX_HOURS: f64 = 1_000.0;

fn default_percentile() -> f64 {
    DEFAULT_PERCENTILE
}
fn default_decorrelation_time_h() -> f64 {
    WindChange::default().decorrelation_time_h
}
fn default_correlation_length_m() -> f64 {
    WindChange::default().correlation_length_m
}

/// What a statistical check is: everything its draws depend on, besides
/// the table, the balloon case and the limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtectionSpec {
    /// Number of draws N, 1..=[`MAX_DRAWS`].
    pub draws: u32,
    /// Seed: draw i is drawn from (seed, i) alone.
    pub seed: u64,
    /// Month 1..12 of the RRA statistics (the balloon's month).
    pub month: u8,
    /// Time span from the balloon's release to the planned launch \[h\],
    /// 0..=[`MAX_HOURS`].
    pub hours: f64,
    /// The percentile of each indicator's peak that must be within its
    /// limit, in (0, 100] (default [`DEFAULT_PERCENTILE`]).
    #[serde(default = "default_percentile")]
    pub percentile: f64,
    /// e-folding time of the wind's temporal correlation \[h\] (default the
    /// Monte Carlo second wind's, 60 h).
    #[serde(default = "default_decorrelation_time_h")]
    pub decorrelation_time_h: f64,
    /// Matérn-3/2 vertical scale of the wind change \[m\] (default the Monte
    /// Carlo second wind's, 2 km).
    #[serde(default = "default_correlation_length_m")]
    pub correlation_length_m: f64,
}

impl ProtectionSpec {
    /// A check of `draws` draws from `seed` over `hours`, on `month`'s
    /// statistics, at the default percentile and wind-change model.
    pub fn new(draws: u32, seed: u64, month: u8, hours: f64) -> ProtectionSpec {
        ProtectionSpec {
            draws,
            seed,
            month,
            hours,
            percentile: DEFAULT_PERCENTILE,
            decorrelation_time_h: default_decorrelation_time_h(),
            correlation_length_m: default_correlation_length_m(),
        }
    }

    /// Check every field, naming the first that breaks a rule.
    pub fn validate(&self) -> Result<(), CaseError> {
        if self.draws == 0 || self.draws > MAX_DRAWS {
            return Err(CaseError::invalid(
                "draws",
                format!("must be 1..={MAX_DRAWS} (got {})", self.draws),
            ));
        }
        check_month(self.month)?;
        if !(self.hours.is_finite() && (0.0..=MAX_HOURS).contains(&self.hours)) {
            return Err(CaseError::invalid(
                "hours",
                format!(
                    "must be finite and in [0, {MAX_HOURS}] (got {})",
                    self.hours
                ),
            ));
        }
        if !(self.percentile.is_finite() && self.percentile > 0.0 && self.percentile <= 100.0) {
            return Err(CaseError::invalid(
                "percentile",
                format!("must be in (0, 100] (got {})", self.percentile),
            ));
        }
        for (field, v) in [
            ("decorrelation_time_h", self.decorrelation_time_h),
            ("correlation_length_m", self.correlation_length_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CaseError::invalid(
                    field,
                    format!("must be finite and > 0 (got {v})"),
                ));
            }
        }
        Ok(())
    }

    /// rho_t = exp(-hours / decorrelation_time_h), as the Monte Carlo's
    /// second wind ([`WindChange::correlation`]).
    pub fn rho_t(&self) -> f64 {
        WindChange {
            enabled: true,
            hours: self.hours,
            decorrelation_time_h: self.decorrelation_time_h,
            correlation_length_m: self.correlation_length_m,
        }
        .correlation()
    }
}

/// A prepared check: the spec, the balloon case, the statistics on its
/// wind nodes and the change's correlation factor.
#[derive(Debug, Clone)]
pub struct ProtectionModel {
    spec: ProtectionSpec,
    balloon: Case,
    stats: Vec<WindStats>,
    factor: Cholesky,
    rho_t: f64,
}

impl ProtectionModel {
    /// Check the spec and precompute on `balloon`'s wind nodes.
    pub fn new(balloon: &Case, spec: ProtectionSpec) -> Result<ProtectionModel, CaseError> {
        spec.validate()?;
        let winds =
            rra::cape_canaveral_winds_2006_month(spec.month).map_err(dispersion::rra_error)?;
        let n_g = balloon.mission.geoid_undulation_m;
        let h = &balloon.environment.wind.altitude_m;
        let stats = h
            .iter()
            .map(|&h| dispersion::wind_stats(winds.rows(), h - n_g))
            .collect();
        let factor = Cholesky::matern32(h, spec.correlation_length_m)?;
        Ok(ProtectionModel {
            rho_t: spec.rho_t(),
            spec,
            balloon: balloon.clone(),
            stats,
            factor,
        })
    }

    /// The spec.
    pub fn spec(&self) -> &ProtectionSpec {
        &self.spec
    }

    /// rho_t.
    pub fn rho_t(&self) -> f64 {
        self.rho_t
    }

    /// The month's RRA mean wind on the balloon's wind nodes.
    pub fn mean_wind(&self) -> WindCase {
        WindCase {
            altitude_m: self.balloon.environment.wind.altitude_m.clone(),
            north_m_s: self.stats.iter().map(|s| s.mean_v).collect(),
            east_m_s: self.stats.iter().map(|s| s.mean_u).collect(),
        }
    }

    /// Draw `index`'s case: the balloon case with its wind replaced by
    /// W_L (module docs).
    pub fn case_of(&self, index: u32) -> Case {
        let mut rng = Rng::for_case(
            self.spec.seed,
            u64::from(index),
            stream::PROTECTION_WIND_CHANGE,
        );
        let ea = self.factor.draw(&mut rng);
        let eb = self.factor.draw(&mut rng);
        let rho = self.rho_t;
        let q = (1.0 - rho * rho).sqrt();
        let mut case = self.balloon.clone();
        let wind = &mut case.environment.wind;
        let shifted = |w: f64, delta: f64| if delta == 0.0 { w } else { w + delta };
        for (i, s) in self.stats.iter().enumerate() {
            let (de, dn) = s.deviation(ea[i], eb[i]);
            let (we, wn) = (wind.east_m_s[i], wind.north_m_s[i]);
            wind.east_m_s[i] = shifted(we, (rho - 1.0) * (we - s.mean_u) + q * de);
            wind.north_m_s[i] = shifted(wn, (rho - 1.0) * (wn - s.mean_v) + q * dn);
        }
        case.environment.provenance = Some(serde_json::json!({
            "source": "statistical load protection",
            "seed": self.spec.seed,
            "index": index,
            "month": self.spec.month,
            "hours": self.spec.hours,
            "balloon": self.balloon.environment.provenance,
        }));
        case
    }

    /// Draw `index`'s flight of `table` (no engine out).
    pub fn flight_of(&self, table: &ChiTable, index: u32) -> Result<FlightReport, FlyError> {
        let model = Model::from_case(&self.case_of(index))?;
        fly_table(&model, table, None)
    }

    /// Draw `index`: its flight judged against `limits`, or why it has no
    /// flight.
    pub fn run_draw(&self, table: &ChiTable, limits: &LoadLimits, index: u32) -> DrawOutcome {
        let case = self.case_of(index);
        let wind_change_rms_m_s =
            dispersion::rms_difference(&self.balloon.environment.wind, &case.environment.wind);
        let flight = Model::from_case(&case)
            .map_err(FlyError::from)
            .and_then(|m| fly_table(&m, table, None));
        match flight {
            Ok(report) => {
                let v = load_verdict(&report.history, limits);
                DrawOutcome {
                    index,
                    wind_change_rms_m_s,
                    peaks: v
                        .indicators
                        .iter()
                        .map(|i| i.peak.map(|p| p.value))
                        .collect(),
                    error: None,
                }
            }
            Err(e) => DrawOutcome {
                index,
                wind_change_rms_m_s,
                peaks: vec![None; 3],
                error: Some(e.to_string()),
            },
        }
    }
}

/// One draw's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrawOutcome {
    /// Draw index.
    pub index: u32,
    /// R.m.s. vector change from the balloon's wind, 0–50 km \[m/s\].
    pub wind_change_rms_m_s: f64,
    /// Each indicator's peak in its range, in the verdict's order
    /// (q·alpha_t, q·|beta|, alpha_t); `None` when the flight failed or
    /// never entered the range.
    pub peaks: Vec<Option<f64>>,
    /// Why the draw has no flight, when it has not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A draw that has no flight, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DrawFailure {
    /// Draw index.
    pub index: u32,
    /// Why.
    pub reason: String,
}

/// One indicator over the draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndicatorStatistics {
    /// `q_alpha_total_pa_deg`, `q_beta_pa_deg` or `alpha_total_deg`.
    pub indicator: String,
    /// The limit.
    pub limit: f64,
    /// The range's quantity.
    pub range_quantity: RangeQuantity,
    /// The range \[from, to\].
    pub range: [f64; 2],
    /// Median peak (`None`: the rank falls on a draw without a peak).
    pub p50: Option<f64>,
    /// 99th-percentile peak.
    pub p99: Option<f64>,
    /// 99.865th-percentile peak (one-sided 3 sigma).
    pub p99_865: Option<f64>,
    /// The spec's percentile of the peak: what the verdict judges.
    pub at_percentile: Option<f64>,
    /// Draws over the limit (peak > limit, or no peak).
    pub over_limit: u32,
    /// over_limit / draws.
    pub fraction_over_limit: f64,
    /// `at_percentile` <= limit.
    pub within_limit: bool,
    /// Every draw's peak, in draw order.
    pub peaks: Vec<Option<f64>>,
}

/// The statistical check's result: deterministic in (table, balloon case,
/// limits, spec).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProtectionResult {
    /// The check (N, seed, month, time span, percentile, wind-change model).
    pub spec: ProtectionSpec,
    /// rho_t = exp(-hours / decorrelation_time_h).
    pub rho_t: f64,
    /// GO when every indicator's `at_percentile` is within its limit.
    pub verdict: Verdict,
    /// The indicators that failed (empty for GO).
    pub failed: Vec<String>,
    /// Every indicator, in the order q·alpha_t, q·|beta|, alpha_t.
    pub indicators: Vec<IndicatorStatistics>,
    /// The r.m.s. vector change drawn, 0–50 km \[m/s\].
    pub wind_change_rms_m_s: Option<Percentiles>,
    /// Draws without a flight, and why.
    pub failures: Vec<DrawFailure>,
    /// The deterministic verdict of the table on the balloon as measured
    /// (`None` when that flight failed: see `balloon_error`).
    pub balloon_verdict: Option<LoadVerdict>,
    /// Why the table could not be flown on the balloon as measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub balloon_error: Option<String>,
}

/// Why a check could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtectionError {
    /// A field of the spec, the limits or the balloon case broke a rule.
    #[error("{0}")]
    Case(#[from] CaseError),
    /// The table is not flyable.
    #[error("{0}")]
    Table(#[from] TableFileError),
    /// The progress callback asked to stop.
    #[error("cancelled")]
    Cancelled,
}

/// One indicator's statistics over `peaks` (every draw's, `None` or
/// non-finite for none): nearest-rank percentiles over all draws with the
/// draws without a peak ranked above every peak, the count over `limit`.
pub fn indicator_statistics(
    indicator: &str,
    limit: f64,
    range_quantity: RangeQuantity,
    range: [f64; 2],
    peaks: Vec<Option<f64>>,
    percentile: f64,
) -> IndicatorStatistics {
    let n = peaks.len();
    let mut sorted: Vec<f64> = peaks
        .iter()
        .filter_map(|p| p.filter(|v| v.is_finite()))
        .collect();
    sorted.sort_by(f64::total_cmp);
    let at = |p: f64| -> Option<f64> {
        if n == 0 {
            return None;
        }
        sorted.get(nearest_rank(n, p) - 1).copied()
    };
    let over_limit = (n - sorted.len() + sorted.iter().filter(|&&v| v > limit).count()) as u32;
    let at_percentile = at(percentile);
    IndicatorStatistics {
        indicator: indicator.to_string(),
        limit,
        range_quantity,
        range,
        p50: at(50.0),
        p99: at(99.0),
        p99_865: at(99.865),
        at_percentile,
        over_limit,
        fraction_over_limit: if n == 0 {
            0.0
        } else {
            f64::from(over_limit) / n as f64
        },
        within_limit: at_percentile.is_some_and(|v| v <= limit),
        peaks,
    }
}
/// The statistical verdict of per-indicator statistics: GO when every
/// indicator's chosen percentile is within its limit, else NO-GO with the
/// indicators that are not (MODEL.md §10, chango's choices).
pub fn statistical_verdict(indicators: &[IndicatorStatistics]) -> (Verdict, Vec<String>) {
    let failed: Vec<String> = indicators
        .iter()
        .filter(|i| !i.within_limit)
        .map(|i| i.indicator.clone())
        .collect();
    let verdict = if failed.is_empty() {
        Verdict::Go
    } else {
        Verdict::NoGo
    };
    (verdict, failed)
}

/// The board's verdict (docs/MODEL.md §10, chango's choices): GO only when
/// the deterministic check on the balloon and the statistical check both
/// pass.
pub fn combined_verdict(deterministic: &LoadVerdict, statistical: &ProtectionResult) -> Verdict {
    if deterministic.verdict == Verdict::Go && statistical.verdict == Verdict::Go {
        Verdict::Go
    } else {
        Verdict::NoGo
    }
}

/// The statistical load check (module docs): `table` flown on
/// `spec.draws` wind changes from `balloon`'s measured wind over
/// `spec.hours`, judged against `limits`, on `threads` OS threads (at least
/// one). `progress` is called (from the thread that ran it) after each
/// draw with the number done so far; `ControlFlow::Break` stops the
/// threads after their current draw and the check returns
/// [`ProtectionError::Cancelled`]. The result does not depend on
/// `threads`.
pub fn protect<F>(
    table: &ChiTable,
    balloon: &Case,
    limits: &LoadLimits,
    spec: &ProtectionSpec,
    threads: usize,
    progress: F,
) -> Result<ProtectionResult, ProtectionError>
where
    F: Fn(u32) -> ControlFlow<()> + Sync,
{
    limits.check()?;
    table.guidance()?;
    let model = ProtectionModel::new(balloon, spec.clone())?;
    let (balloon_verdict, balloon_error) = match Model::from_case(balloon)
        .map_err(FlyError::from)
        .and_then(|m| fly_table(&m, table, None))
    {
        Ok(report) => (Some(load_verdict(&report.history, limits)), None),
        Err(e) => (None, Some(e.to_string())),
    };

    let total = spec.draws;
    let next = AtomicU32::new(0);
    let done = AtomicU32::new(0);
    let cancel = AtomicBool::new(false);
    let results = Mutex::new(Vec::with_capacity(total as usize));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                if cancel.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= total {
                    break;
                }
                let outcome = model.run_draw(table, limits, i);
                results
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push(outcome);
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                if progress(d).is_break() {
                    cancel.store(true, Ordering::Relaxed);
                }
            });
        }
    });
    if cancel.load(Ordering::Relaxed) {
        return Err(ProtectionError::Cancelled);
    }
    let mut outcomes = results
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    outcomes.sort_by_key(|o| o.index);
    Ok(reduce(
        &model,
        limits,
        &outcomes,
        balloon_verdict,
        balloon_error,
    ))
}

/// The result of `outcomes` (in draw order, one per draw).
fn reduce(
    model: &ProtectionModel,
    limits: &LoadLimits,
    outcomes: &[DrawOutcome],
    balloon_verdict: Option<LoadVerdict>,
    balloon_error: Option<String>,
) -> ProtectionResult {
    let spec = model.spec().clone();
    // The verdict of no samples names each indicator with its limit and
    // range in the verdict's order (and no peak).
    let shape = load_verdict(&[], limits);
    let indicators: Vec<IndicatorStatistics> = shape
        .indicators
        .iter()
        .enumerate()
        .map(|(k, iv)| {
            indicator_statistics(
                &iv.indicator,
                iv.limit,
                iv.range_quantity,
                iv.range,
                outcomes
                    .iter()
                    .map(|o| o.peaks.get(k).copied().flatten())
                    .collect(),
                spec.percentile,
            )
        })
        .collect();
    let (verdict, failed) = statistical_verdict(&indicators);
    ProtectionResult {
        rho_t: model.rho_t(),
        verdict,
        failed,
        indicators,
        wind_change_rms_m_s: Percentiles::of(outcomes.iter().map(|o| o.wind_change_rms_m_s)),
        failures: outcomes
            .iter()
            .filter_map(|o| {
                o.error.as_ref().map(|e| DrawFailure {
                    index: o.index,
                    reason: e.clone(),
                })
            })
            .collect(),
        balloon_verdict,
        balloon_error,
        spec,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(peaks: Vec<Option<f64>>, limit: f64, percentile: f64) -> IndicatorStatistics {
        indicator_statistics(
            "synthetic",
            limit,
            RangeQuantity::Mach,
            [0.0, 1.0],
            peaks,
            percentile,
        )
    }

    /// Nearest rank by hand: of 1..=10 (shuffled), p50 is the 5th value
    /// (ceil(5.0) = 5), p99 and p99.865 the 10th (ceil(9.9) = 10); p85 is
    /// the 9th (ceil(8.5)); over a limit of 7.5 are 8, 9, 10.
    #[test]
    fn nearest_rank_percentiles_of_a_small_sample() {
        let v: Vec<Option<f64>> = [7.0, 2.0, 10.0, 1.0, 5.0, 9.0, 3.0, 6.0, 8.0, 4.0]
            .into_iter()
            .map(Some)
            .collect();
        let s = stats(v.clone(), 7.5, 85.0);
        assert_eq!(s.p50, Some(5.0));
        assert_eq!(s.p99, Some(10.0));
        assert_eq!(s.p99_865, Some(10.0));
        assert_eq!(s.at_percentile, Some(9.0));
        assert_eq!(s.over_limit, 3);
        assert!((s.fraction_over_limit - 0.3).abs() < 1e-15);
        assert!(!s.within_limit);
        // p70 is the 7th value, 7.0 <= 7.5: within.
        assert!(stats(v.clone(), 7.5, 70.0).within_limit);
        // A peak equal to the limit is within (as the deterministic margin 0).
        assert!(stats(v.clone(), 7.0, 70.0).within_limit);
        // The peaks are kept in draw order.
        assert_eq!(stats(v.clone(), 7.5, 70.0).peaks, v);
    }

    /// A draw without a peak ranks above every peak and is over the limit:
    /// of 1..=9 and one failure, p90 is the 9th value (9.0), p99 the 10th
    /// (the failure: None, which fails).
    #[test]
    fn a_draw_without_a_peak_ranks_last_and_counts_over() {
        let mut v: Vec<Option<f64>> = (1..=9).map(|k| Some(f64::from(k))).collect();
        v.insert(3, None);
        let s = stats(v.clone(), 100.0, 90.0);
        assert_eq!(s.at_percentile, Some(9.0));
        assert!(s.within_limit);
        assert_eq!(s.over_limit, 1);
        let s = stats(v, 100.0, 99.0);
        assert_eq!(s.at_percentile, None);
        assert_eq!(s.p99_865, None);
        assert!(!s.within_limit);
    }

    /// The counting against a known distribution: 20 000 standard normal
    /// peaks from the Monte Carlo's generator with the limit at 1.0, so the
    /// probability over is 1 - Phi(1) = 0.158655; the fraction must lie
    /// within 4 binomial standard errors (4 sqrt(p (1 - p) / n) = 0.0103).
    /// (`tests/protection.rs` does the same through the flights.)
    #[test]
    fn fraction_over_matches_the_binomial_expectation() {
        let n = 20_000;
        let mut r = Rng::for_case(5, 0, 99);
        let v: Vec<Option<f64>> = (0..n).map(|_| Some(r.normal())).collect();
        let s = stats(v, 1.0, DEFAULT_PERCENTILE);
        let p = 0.158_655_253_931_457;
        let tol = 4.0 * (p * (1.0 - p) / f64::from(n)).sqrt();
        assert!(
            (s.fraction_over_limit - p).abs() < tol,
            "{} vs {p} ± {tol}",
            s.fraction_over_limit
        );
    }

    #[test]
    fn bad_specs_name_the_field() {
        let ok = ProtectionSpec::new(10, 1, 5, 2.0);
        assert!(ok.validate().is_ok());
        let cases: [(&str, ProtectionSpec); 6] = [
            (
                "draws",
                ProtectionSpec {
                    draws: 0,
                    ..ok.clone()
                },
            ),
            (
                "month",
                ProtectionSpec {
                    month: 13,
                    ..ok.clone()
                },
            ),
            (
                "hours",
                ProtectionSpec {
                    hours: -1.0,
                    ..ok.clone()
                },
            ),
            (
                "hours",
                ProtectionSpec {
                    hours: f64::NAN,
                    ..ok.clone()
                },
            ),
            (
                "percentile",
                ProtectionSpec {
                    percentile: 0.0,
                    ..ok.clone()
                },
            ),
            (
                "correlation_length_m",
                ProtectionSpec {
                    correlation_length_m: 0.0,
                    ..ok.clone()
                },
            ),
        ];
        for (field, spec) in cases {
            let e = spec.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
        // rho_t at 0 h is exactly 1; at 60 h exp(-1).
        assert_eq!(
            ProtectionSpec::new(1, 1, 1, 0.0).rho_t().to_bits(),
            1f64.to_bits()
        );
        let r = ProtectionSpec::new(1, 1, 1, 60.0).rho_t();
        assert!((r - (-1f64).exp()).abs() < 1e-15);
    }
}

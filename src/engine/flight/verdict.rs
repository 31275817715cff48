//! The load-indicator verdict of a flight (the launch-day board): each indicator's peak
//! inside its region of the flight against the mission's limit, its margin,
//! and one GO / NO-GO.
//!
//! A pure function of a flight's step-boundary samples and the limits; the
//! service stores what it returns with the version or assessment it belongs
//! to, so a verdict is never recomputed differently later.
//!
//! The rule (docs/MODEL.md, "chango's choices"):
//! - an indicator's peak is its largest value over the samples whose Mach
//!   (or delta altitude) lies in the indicator's closed range; q·beta is
//!   q·|beta|;
//! - margin = (limit − peak) / limit × 100 %;
//! - GO when every indicator has a sample in its range and a margin ≥ 0;
//!   otherwise NO-GO, naming the indicators that failed (an indicator whose
//!   range the flight never entered fails: it could not be checked).

use serde::{Deserialize, Serialize};

use super::fly::FlightSample;
use crate::error::CaseError;

/// The flight region an indicator is checked over: exactly one of a Mach
/// range or a delta-altitude range (above the launch site, as the Chi
/// Table's axis), both closed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndicatorLimit {
    /// The limit: the indicator's largest allowed value in the range.
    pub limit: f64,
    /// Mach range \[from, to\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mach: Option<[f64; 2]>,
    /// Delta-altitude range \[from, to\] \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta_altitude_m: Option<[f64; 2]>,
}

/// The mission's load-indicator limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadLimits {
    /// q·alpha_t \[Pa·deg\].
    pub q_alpha_total_pa_deg: IndicatorLimit,
    /// q·|beta| \[Pa·deg\].
    pub q_beta_pa_deg: IndicatorLimit,
    /// alpha_t in the max-q region \[deg\].
    pub alpha_total_deg: IndicatorLimit,
}

/// Which quantity bounds an indicator's region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RangeQuantity {
    /// Mach.
    Mach,
    /// Delta altitude \[m\].
    DeltaAltitudeM,
}

impl IndicatorLimit {
    /// The range's quantity and bounds (after [`LoadLimits::check`]).
    fn range(&self) -> (RangeQuantity, [f64; 2]) {
        match (self.mach, self.delta_altitude_m) {
            (Some(r), _) => (RangeQuantity::Mach, r),
            (None, Some(r)) => (RangeQuantity::DeltaAltitudeM, r),
            (None, None) => (RangeQuantity::Mach, [f64::NAN, f64::NAN]),
        }
    }

    fn check(&self, field: &str) -> Result<(), CaseError> {
        if !(self.limit.is_finite() && self.limit > 0.0) {
            return Err(CaseError::invalid(
                format!("{field}.limit"),
                format!("must be finite and > 0 (got {})", self.limit),
            ));
        }
        let (name, r, min) = match (self.mach, self.delta_altitude_m) {
            (Some(r), None) => ("mach", r, 0.0),
            (None, Some(r)) => ("delta_altitude_m", r, f64::NEG_INFINITY),
            _ => {
                return Err(CaseError::invalid(
                    field,
                    "give exactly one range: `mach` or `delta_altitude_m`",
                ))
            }
        };
        let f = format!("{field}.{name}");
        if !(r[0].is_finite() && r[1].is_finite()) {
            return Err(CaseError::invalid(f, "the range's bounds must be finite"));
        }
        if r[0] < min {
            return Err(CaseError::invalid(
                f,
                format!("the range must start at >= 0 (got {})", r[0]),
            ));
        }
        if r[0] >= r[1] {
            return Err(CaseError::invalid(
                f,
                format!(
                    "must be [from, to] with from < to (got [{}, {}])",
                    r[0], r[1]
                ),
            ));
        }
        Ok(())
    }
}

impl LoadLimits {
    /// Check every limit, naming the field (under `load_limits`) and rule.
    pub fn check(&self) -> Result<(), CaseError> {
        self.q_alpha_total_pa_deg
            .check("load_limits.q_alpha_total_pa_deg")?;
        self.q_beta_pa_deg.check("load_limits.q_beta_pa_deg")?;
        self.alpha_total_deg.check("load_limits.alpha_total_deg")
    }
}

/// GO or NO-GO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    /// Every margin ≥ 0.
    #[serde(rename = "GO")]
    Go,
    /// Some indicator failed.
    #[serde(rename = "NO-GO")]
    NoGo,
}

/// Where a peak occurs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PeakAt {
    /// The peak value.
    pub value: f64,
    /// Time since liftoff \[s\].
    pub time_since_liftoff_s: f64,
    /// Delta altitude \[m\].
    pub delta_altitude_m: f64,
    /// Mach.
    pub mach: f64,
}

/// One indicator's check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndicatorVerdict {
    /// `q_alpha_total_pa_deg`, `q_beta_pa_deg` or `alpha_total_deg`.
    pub indicator: String,
    /// The limit.
    pub limit: f64,
    /// The range's quantity.
    pub range_quantity: RangeQuantity,
    /// The range \[from, to\].
    pub range: [f64; 2],
    /// The times since liftoff \[s\] of the first and the last sample in
    /// the range (`None`: the flight never entered it): where a plot draws
    /// the limit, so that its line spans exactly the samples judged. A
    /// verdict stored before this field existed reads as `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_time_s: Option<[f64; 2]>,
    /// The peak in the range (`None`: the flight never entered it).
    pub peak: Option<PeakAt>,
    /// (limit − peak) / limit × 100 (`None` with no peak).
    pub margin_pct: Option<f64>,
    /// Margin ≥ 0.
    pub within_limit: bool,
}

/// A flight's verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadVerdict {
    /// GO or NO-GO.
    pub verdict: Verdict,
    /// The indicators that failed (empty for GO).
    pub failed: Vec<String>,
    /// Every indicator's check, in the order q·alpha_t, q·beta, alpha_t.
    pub indicators: Vec<IndicatorVerdict>,
}

fn indicator(
    name: &str,
    lim: &IndicatorLimit,
    samples: &[FlightSample],
    value: impl Fn(&FlightSample) -> f64,
) -> IndicatorVerdict {
    let (quantity, range) = lim.range();
    let mut peak: Option<PeakAt> = None;
    let mut range_time_s: Option<[f64; 2]> = None;
    for s in samples {
        let x = match quantity {
            RangeQuantity::Mach => s.mach,
            RangeQuantity::DeltaAltitudeM => s.delta_altitude_m,
        };
        if !(range[0] <= x && x <= range[1]) {
            continue;
        }
        let t = s.time_since_liftoff_s;
        range_time_s = Some(range_time_s.map_or([t, t], |[a, b]| [a.min(t), b.max(t)]));
        let v = value(s);
        // First occurrence wins on ties, as for the flight's peaks.
        if peak.is_none_or(|p| v > p.value) {
            peak = Some(PeakAt {
                value: v,
                time_since_liftoff_s: s.time_since_liftoff_s,
                delta_altitude_m: s.delta_altitude_m,
                mach: s.mach,
            });
        }
    }
    let margin_pct = peak.map(|p| (lim.limit - p.value) / lim.limit * 100.0);
    IndicatorVerdict {
        indicator: name.to_string(),
        limit: lim.limit,
        range_quantity: quantity,
        range,
        range_time_s,
        peak,
        margin_pct,
        within_limit: margin_pct.is_some_and(|m| m >= 0.0),
    }
}

/// The verdict of a flight (its step-boundary samples) against `limits`.
pub fn load_verdict(samples: &[FlightSample], limits: &LoadLimits) -> LoadVerdict {
    let indicators = vec![
        indicator(
            "q_alpha_total_pa_deg",
            &limits.q_alpha_total_pa_deg,
            samples,
            |s| s.q_alpha_total_pa_deg,
        ),
        indicator("q_beta_pa_deg", &limits.q_beta_pa_deg, samples, |s| {
            s.dynamic_pressure_pa * s.beta_deg.abs()
        }),
        indicator("alpha_total_deg", &limits.alpha_total_deg, samples, |s| {
            s.alpha_total_deg
        }),
    ];
    let failed: Vec<String> = indicators
        .iter()
        .filter(|i| !i.within_limit)
        .map(|i| i.indicator.clone())
        .collect();
    LoadVerdict {
        verdict: if failed.is_empty() {
            Verdict::Go
        } else {
            Verdict::NoGo
        },
        failed,
        indicators,
    }
}

// Exact comparisons where a value is copied from a sample, not computed.
#[cfg(test)]
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    fn sample(t: f64, mach: f64, dh: f64, q: f64, alpha_t: f64, beta: f64) -> FlightSample {
        FlightSample {
            time_since_liftoff_s: t,
            delta_altitude_m: dh,
            alpha_deg: 0.0,
            beta_deg: beta,
            alpha_total_deg: alpha_t,
            dynamic_pressure_pa: q,
            q_alpha_total_pa_deg: q * alpha_t,
            mach,
        }
    }

    fn samples() -> Vec<FlightSample> {
        vec![
            // Outside every range: the largest values of all, ignored.
            sample(5.0, 0.1, 500.0, 30_000.0, 20.0, -10.0),
            sample(50.0, 1.0, 9_000.0, 20_000.0, 2.0, 1.0),
            sample(60.0, 1.5, 13_000.0, 30_000.0, 1.5, -2.0),
            sample(70.0, 2.0, 18_000.0, 25_000.0, 3.0, 0.5),
        ]
    }

    fn limits(qa: f64, qb: f64, at: f64) -> LoadLimits {
        LoadLimits {
            q_alpha_total_pa_deg: IndicatorLimit {
                limit: qa,
                mach: Some([0.5, 2.5]),
                delta_altitude_m: None,
            },
            q_beta_pa_deg: IndicatorLimit {
                limit: qb,
                mach: Some([0.5, 2.5]),
                delta_altitude_m: None,
            },
            alpha_total_deg: IndicatorLimit {
                limit: at,
                mach: None,
                delta_altitude_m: Some([8_000.0, 15_000.0]),
            },
        }
    }

    // Hand-computed: in Mach 0.5-2.5, q·alpha_t is 40 000, 45 000, 75 000
    // Pa·deg (peak 75 000 at 70 s); q·|beta| is 20 000, 60 000, 12 500
    // (peak 60 000 at 60 s); alpha_t in 8-15 km is 2.0, 1.5 (peak 2.0 at
    // 50 s). Margins: (100 000 − 75 000)/100 000 = 25 %, (80 000 −
    // 60 000)/80 000 = 25 %, (2.5 − 2)/2.5 = 20 %. Tolerance 1e-12
    // relative: a few roundings of numbers of this size.
    #[test]
    fn go_with_hand_computed_peaks_and_margins() {
        let v = load_verdict(&samples(), &limits(100_000.0, 80_000.0, 2.5));
        assert_eq!(v.verdict, Verdict::Go);
        assert!(v.failed.is_empty());
        let want = [
            ("q_alpha_total_pa_deg", 75_000.0, 70.0, 25.0),
            ("q_beta_pa_deg", 60_000.0, 60.0, 25.0),
            ("alpha_total_deg", 2.0, 50.0, 20.0),
        ];
        for (i, (name, peak, t, margin)) in v.indicators.iter().zip(want) {
            assert_eq!(i.indicator, name);
            let p = i.peak.expect("a sample in range");
            assert!(
                (p.value - peak).abs() <= 1e-12 * peak,
                "{name}: {}",
                p.value
            );
            assert_eq!(p.time_since_liftoff_s, t);
            let m = i.margin_pct.unwrap();
            assert!((m - margin).abs() <= 1e-12 * 100.0, "{name}: {m}");
            assert!(i.within_limit);
        }
        let qa = v.indicators[0].peak.unwrap();
        assert_eq!((qa.mach, qa.delta_altitude_m), (2.0, 18_000.0));
    }

    // q·beta peak 60 000 against 50 000: margin (50 000 − 60 000)/50 000
    // = −20 %; a limit equal to the peak is 0 % and still within.
    #[test]
    fn no_go_names_the_failed_indicator_and_zero_margin_is_go() {
        let v = load_verdict(&samples(), &limits(75_000.0, 50_000.0, 2.5));
        assert_eq!(v.verdict, Verdict::NoGo);
        assert_eq!(v.failed, vec!["q_beta_pa_deg".to_string()]);
        assert!((v.indicators[1].margin_pct.unwrap() + 20.0).abs() <= 1e-10);
        assert_eq!(v.indicators[0].margin_pct, Some(0.0));
        assert!(v.indicators[0].within_limit);
        let json = serde_json::to_value(&v).unwrap();
        assert_eq!(json["verdict"], "NO-GO");
    }

    #[test]
    fn a_range_never_entered_fails() {
        let mut l = limits(1e6, 1e6, 10.0);
        l.alpha_total_deg.delta_altitude_m = Some([60_000.0, 70_000.0]);
        let v = load_verdict(&samples(), &l);
        assert_eq!(v.verdict, Verdict::NoGo);
        assert_eq!(v.failed, vec!["alpha_total_deg".to_string()]);
        assert_eq!(v.indicators[2].peak, None);
        assert_eq!(v.indicators[2].range_time_s, None);
    }

    // The judged samples' times, by hand: Mach 0.5-2.5 holds the samples
    // at 50, 60 and 70 s (not 5 s, Mach 0.1); 8-15 km those at 50 and 60 s
    // (not 70 s, 18 km). A verdict stored without the field reads as None.
    #[test]
    fn the_range_times_are_the_first_and_last_judged_samples() {
        let v = load_verdict(&samples(), &limits(1e6, 1e6, 10.0));
        let times: Vec<Option<[f64; 2]>> = v.indicators.iter().map(|i| i.range_time_s).collect();
        assert_eq!(
            times,
            vec![Some([50.0, 70.0]), Some([50.0, 70.0]), Some([50.0, 60.0])]
        );
        let mut json = serde_json::to_value(&v).unwrap();
        json["indicators"][0]
            .as_object_mut()
            .unwrap()
            .remove("range_time_s");
        let old: LoadVerdict = serde_json::from_value(json).unwrap();
        assert_eq!(old.indicators[0].range_time_s, None);
    }

    #[test]
    fn bad_limits_name_the_field_and_rule() {
        let mut l = limits(1.0, 1.0, 1.0);
        l.q_beta_pa_deg.limit = -3.0;
        let e = l.check().unwrap_err().to_string();
        assert!(
            e.contains("load_limits.q_beta_pa_deg.limit") && e.contains("> 0"),
            "{e}"
        );
        let mut l = limits(1.0, 1.0, 1.0);
        l.q_alpha_total_pa_deg.mach = Some([2.0, 1.0]);
        let e = l.check().unwrap_err().to_string();
        assert!(
            e.contains("load_limits.q_alpha_total_pa_deg.mach") && e.contains("from < to"),
            "{e}"
        );
        let mut l = limits(1.0, 1.0, 1.0);
        l.alpha_total_deg.mach = Some([0.5, 1.0]);
        let e = l.check().unwrap_err().to_string();
        assert!(
            e.contains("load_limits.alpha_total_deg") && e.contains("exactly one"),
            "{e}"
        );
        assert!(limits(1.0, 1.0, 1.0).check().is_ok());
    }
}

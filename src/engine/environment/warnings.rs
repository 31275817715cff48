//! Warnings about a measured profile: things a launch-day operator must
//! see but that do not make the profile wrong (unlike
//! [`super::plausible`]'s refusals). The service stores them with the job
//! and the version; the CLI prints them.

use serde::{Deserialize, Serialize};

use super::measured::{ground_height_m, origin_of, MeasuredProfile};
use crate::models::case::WindCase;

/// Largest height gap between consecutive levels with wind before a
/// warning, m. Radiosonde significant wind levels are chosen so that linear
/// interpolation between them errs by less than about 5 m/s, which in
/// practice puts them a few hundred metres apart; across more than 1.5 km a
/// jet core (Tampa's 46 m/s near 11.8 km has a half-width of about 2 km)
/// can hide between two levels. Real reports do have such gaps (Charleston,
/// 16.4 to 18.3 km), hence a warning, not a refusal.
pub const MAX_WIND_GAP_M: f64 = 1_500.0;

/// Altitude of maximum dynamic pressure on the reference flight, above the
/// pad, m: the lowest of the reference mission's January (15 183 m at
/// 77.4 s) and July (13 682 m at 71.6 s) designs on their monthly means
/// (`chango design --month N -o d && chango fly d/case.json d/result.json
/// --json`, the q peak's sample). A balloon whose top is below it leaves
/// max-q, where the wind loads the vehicle most, to the monthly mean.
pub const REFERENCE_MAX_Q_ALTITUDE_M: f64 = 13_682.0;

/// Lower and upper altitude of the band over which the r.m.s. wind change
/// from the previous version is taken, m (5–20 km: the high-q, high-wind
/// part of the boost phase).
pub const WIND_CHANGE_BAND_M: (f64, f64) = (5_000.0, 20_000.0);

/// Step of the grid on which the r.m.s. wind change is taken, m.
pub const WIND_CHANGE_STEP_M: f64 = 250.0;

/// R.m.s. vector wind change over [`WIND_CHANGE_BAND_M`] from the previous
/// version above which a warning is given, m/s. Balloons a few hours apart
/// differ by about 3–5 m/s r.m.s. there (the RRA's hourly wind-change
/// statistics; the Monte Carlo's 3 h second wind draws about that); 10 m/s
/// is twice the upper end and suggests another site, a stale or a bad
/// balloon.
pub const MAX_RMS_WIND_CHANGE_M_S: f64 = 10.0;

/// One warning: a code for machines and a message for people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileWarning {
    /// `wind_gap`, `balloon_top_below_max_q`, `release_time_far_from_planned`,
    /// `wind_change_from_previous_version`, (a wind profiler's post)
    /// `atmosphere_far_from_winds`, or a reader's: `dropped_below_surface`,
    /// `dropped_surface_row`, `duplicate_rows_merged`, `half_missing_wind`.
    pub code: String,
    /// What and where, in the units given.
    pub message: String,
}

/// The profile's own warnings: what its reader did to it (the provenance's
/// `reader_warnings`: rows dropped below the surface or at an inconsistent
/// surface, duplicated rows merged, half-missing winds), wind gaps above
/// [`MAX_WIND_GAP_M`] and a top complete level less than
/// [`REFERENCE_MAX_Q_ALTITUDE_M`] above the surface (the lowest level with a
/// temperature and a pressure).
pub fn profile_warnings(p: &MeasuredProfile) -> Vec<ProfileWarning> {
    let mut out: Vec<ProfileWarning> = p
        .provenance
        .get("reader_warnings")
        .and_then(serde_json::Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|w| {
                    Some(ProfileWarning {
                        code: w.get("code")?.as_str()?.to_owned(),
                        message: w.get("message")?.as_str()?.to_owned(),
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    let levels = &p.levels;
    let wind: Vec<usize> = (0..levels.len())
        .filter(|&i| levels[i].has_wind())
        .collect();
    for w in wind.windows(2) {
        let (a, b) = (w[0], w[1]);
        let gap = levels[b].height_m - levels[a].height_m;
        if gap > MAX_WIND_GAP_M {
            let (oa, ob) = (origin_of(&p.origin, a), origin_of(&p.origin, b));
            out.push(ProfileWarning {
                code: "wind_gap".into(),
                message: format!(
                    "no wind between levels[{}] at {} and levels[{}] at {}: a gap of {} (more than {}); \
                     the wind is interpolated linearly across it",
                    oa.index,
                    oa.units.height(levels[a].height_m),
                    ob.index,
                    ob.units.height(levels[b].height_m),
                    ob.units.length(gap),
                    ob.units.length(MAX_WIND_GAP_M)
                ),
            });
        }
    }
    let ground = ground_height_m(levels);
    let top = levels.iter().rposition(|l| l.is_complete());
    if let (Some(g), Some(t)) = (ground, top) {
        let above = levels[t].height_m - g;
        if above < REFERENCE_MAX_Q_ALTITUDE_M {
            let u = origin_of(&p.origin, t).units;
            out.push(ProfileWarning {
                code: "balloon_top_below_max_q".into(),
                message: format!(
                    "the highest complete level is {} above the surface, below the reference flight's \
                     maximum dynamic pressure at {}: the monthly mean supplies the air above",
                    u.length(above),
                    u.length(REFERENCE_MAX_Q_ALTITUDE_M)
                ),
            });
        }
    }
    out
}

fn wind_at(w: &WindCase, h: f64) -> Option<(f64, f64)> {
    let x = &w.altitude_m;
    if x.is_empty() || h < x[0] || h > x[x.len() - 1] {
        return None;
    }
    let j = x.partition_point(|&v| v <= h).clamp(1, x.len().max(2) - 1);
    if x.len() == 1 {
        return Some((w.north_m_s[0], w.east_m_s[0]));
    }
    let (x0, x1) = (x[j - 1], x[j]);
    let f = if x1 > x0 { (h - x0) / (x1 - x0) } else { 0.0 };
    Some((
        w.north_m_s[j - 1] + f * (w.north_m_s[j] - w.north_m_s[j - 1]),
        w.east_m_s[j - 1] + f * (w.east_m_s[j] - w.east_m_s[j - 1]),
    ))
}

/// R.m.s. vector difference of two prepared wind tables over
/// [`WIND_CHANGE_BAND_M`], on a [`WIND_CHANGE_STEP_M`] grid (linear
/// interpolation in each), m/s; `None` if either does not cover the band.
pub fn rms_wind_change_m_s(a: &WindCase, b: &WindCase) -> Option<f64> {
    let (lo, hi) = WIND_CHANGE_BAND_M;
    let n = ((hi - lo) / WIND_CHANGE_STEP_M).round() as usize;
    let mut sum = 0.0;
    for k in 0..=n {
        let h = lo + k as f64 * WIND_CHANGE_STEP_M;
        let (na, ea) = wind_at(a, h)?;
        let (nb, eb) = wind_at(b, h)?;
        sum += (na - nb).powi(2) + (ea - eb).powi(2);
    }
    Some((sum / (n + 1) as f64).sqrt())
}

/// The warning for an r.m.s. change above [`MAX_RMS_WIND_CHANGE_M_S`].
pub fn wind_change_warning(rms_m_s: f64, previous_version: i64) -> Option<ProfileWarning> {
    (rms_m_s > MAX_RMS_WIND_CHANGE_M_S).then(|| ProfileWarning {
        code: "wind_change_from_previous_version".into(),
        message: format!(
            "the r.m.s. wind change from version {previous_version} over 5-20 km is {:.1} m/s \
             (more than {MAX_RMS_WIND_CHANGE_M_S} m/s)",
            rms_m_s
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(alt: &[f64], n: &[f64], e: &[f64]) -> WindCase {
        WindCase {
            altitude_m: alt.to_vec(),
            north_m_s: n.to_vec(),
            east_m_s: e.to_vec(),
        }
    }

    #[test]
    fn rms_of_a_uniform_offset_is_the_offset() {
        // b = a + (3, 4) m/s everywhere: |Δw| = 5 m/s at every node, so the
        // r.m.s. is 5 up to round-off.
        let a = table(&[0.0, 30_000.0], &[1.0, 7.0], &[2.0, -8.0]);
        let b = table(&[0.0, 30_000.0], &[4.0, 10.0], &[6.0, -4.0]);
        assert!((rms_wind_change_m_s(&a, &b).unwrap() - 5.0).abs() < 1e-12);
        assert!(wind_change_warning(5.0, 1).is_none());
        assert!(wind_change_warning(10.5, 3)
            .unwrap()
            .message
            .contains("version 3"));
        // A table that stops at 15 km does not cover the band.
        let c = table(&[0.0, 15_000.0], &[0.0, 0.0], &[0.0, 0.0]);
        assert_eq!(rms_wind_change_m_s(&a, &c), None);
    }

    #[test]
    fn rms_of_a_linear_difference_matches_the_hand_value() {
        // Δw_east = (h - 5 km) / 15 km * 10 m/s over 61 nodes k = 0..60:
        // mean of (10 k / 60)^2 = 100 * (60 * 61 * 121 / 6) / 60^2 / 61.
        let a = table(
            &[0.0, 5_000.0, 20_000.0, 30_000.0],
            &[0.0; 4],
            &[0.0, 0.0, 10.0, 10.0],
        );
        let b = table(&[0.0, 30_000.0], &[0.0; 2], &[0.0; 2]);
        let hand = (100.0 * (60.0 * 61.0 * 121.0 / 6.0) / 3600.0 / 61.0_f64).sqrt();
        assert!((rms_wind_change_m_s(&a, &b).unwrap() - hand).abs() < 1e-12);
    }
}

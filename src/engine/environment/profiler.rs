//! A Doppler radar wind profiler's winds on a balloon's atmosphere
//! (docs/MODEL.md §11, chango's choices: the wind profiler).
//!
//! KSC's 50 MHz wind profiler measures the wind from about 2 to 18.5 km
//! every 5 minutes, and nothing else: no pressure, no temperature. Its
//! report is a [`MeasuredProfile`] that gives winds only
//! ([`MeasuredProfile::is_wind_only`]), and [`prepare_profiler_environment`]
//! puts it on the prepared environment of a balloon (in the service, the
//! stored environment of a version: the exact tables that version was
//! designed on):
//! - **the atmosphere** is the balloon environment's, unchanged (the
//!   profiler measures no thermodynamics; the balloon's passed the checks
//!   of [`super::plausible`] when it was posted, and the profiler brings
//!   nothing the hydrostatic checks could test);
//! - **inside the profiler's range** [h_p0, h_ptop] (its lowest and highest
//!   levels with wind, as ellipsoidal heights by §11's conversion) the wind
//!   is the profiler's at its levels, blended toward the mean like any
//!   measured wind: w = (1 - b) w_prof(h) + b w_mean(h);
//! - **outside it** the balloon environment's wind (the balloon's measured
//!   winds to its top, then §11's band to the monthly mean), reached over
//!   the mission's band thickness H with §11's fraction: above the top
//!   s = min(1, (h - h_ptop)/H), below the bottom s = min(1, (h_p0 - h)/H)
//!   (s = 1 when H = 0), w = (1 - s) w(end) + s w_balloon(h), w(end) the
//!   design wind at the profiler's nearer end. The rows are the balloon
//!   table's rows outside the range, plus the band's ends h_ptop + H and
//!   h_p0 - H where the balloon table reaches past them, so that the join
//!   ends exactly there.
//!
//! Why a band and not a step: the profiler is minutes old and the balloon
//! hours, so at the profiler's top (18 km, still high dynamic pressure) the
//! two can differ by several m/s; a step there is a shear the vehicle would
//! never meet, flown straight into the design. §11 joins the balloon's own
//! top to the mean over H for the same reason, and H is the same mission
//! setting. Below the profiler's lowest gate the balloon is the only
//! measurement of the surface layer, and is joined the same way.
//!
//! The merged wind table must pass the shear rule of [`super::plausible`]
//! (rule 6, [`MAX_WIND_SHEAR_PER_S`] Δz + [`SHEAR_WIND_TOLERANCE_M_S`])
//! between every two consecutive rows, so a profiler that disagrees wildly
//! with the balloon across a thin band (small H) is refused rather than
//! designed on, and then docs/MODEL.md §4's table rules.

use serde_json::json;

use super::measured::{ellipsoidal_height_m, origin_of, MeasuredError, MeasuredProfile};
use super::plausible::{shear_too_large, MAX_WIND_SHEAR_PER_S, SHEAR_WIND_TOLERANCE_M_S};
use super::prepare::{MeanEval, MeanSource, PrepareError, PrepareParams};
use crate::models::atmosphere::{Atmosphere, Wind};
use crate::models::case::{EnvironmentCase, WindCase};
use crate::table::Table;

/// The highest level a wind profiler's report may give \[m, in its own
/// height kind\]: a Doppler radar profiler's winds reach about 20 km (KSC's
/// 50 MHz profiler 18.5 km, the tallest stratosphere-troposphere radars
/// some 25 km); a wind above this is no profiler measurement (a unit
/// blunder, or another instrument's data) and is refused, not designed on.
/// The margin over 20 km keeps every real report; the 60–78 km winds of
/// issue 25 are far above it.
pub const MAX_PROFILER_HEIGHT_M: f64 = 30_000.0;

/// The join fraction at `distance_m` beyond the profiler's end: §11's
/// s = min(1, d/H), 1 when H = 0.
fn join_fraction(distance_m: f64, band_m: f64) -> f64 {
    if band_m > 0.0 {
        (distance_m / band_m).min(1.0)
    } else {
        1.0
    }
}

/// Prepare the environment of a wind profiler's report on a balloon's
/// prepared environment: the balloon's atmosphere, the profiler's winds
/// over its range, the balloon's winds outside it, joined over the band H
/// (module docs). `params` are the mission's (N_g converts the profiler's
/// heights, b blends its winds toward `mean`, H is the join's band);
/// `pmbt_f` is stored with the result. The provenance records both
/// sources: the profiler's measured provenance and range, and the balloon
/// environment's own provenance under `atmosphere`.
///
/// # Errors
/// An invalid setting or PMBT; a profile that is not wind-only or breaks
/// the profile rules (naming the level); a balloon environment whose tables
/// are invalid; a mean that does not cover a profiler level when b > 0; a
/// merged wind that breaks the shear rule or the table rules.
pub fn prepare_profiler_environment(
    winds: &MeasuredProfile,
    balloon: &EnvironmentCase,
    mean: &MeanSource,
    params: &PrepareParams,
    pmbt_f: f64,
) -> Result<EnvironmentCase, PrepareError> {
    params.validate()?;
    if !pmbt_f.is_finite() {
        return Err(PrepareError::Param {
            field: "pmbt_f",
            rule: format!("must be finite (got {pmbt_f})"),
        });
    }
    winds.validate()?;
    if let Some((i, field)) = winds.first_thermodynamic_level() {
        let o = origin_of(&winds.origin, i);
        return Err(PrepareError::Measured(MeasuredError::level(
            o.index,
            o.line,
            field,
            "a wind profiler's report gives winds only: this level gives thermodynamics, so the \
             profile is a balloon's (post it without an atmosphere source)",
        )));
    }
    if let Some(i) = winds
        .levels
        .iter()
        .position(|l| l.has_wind() && l.height_m > MAX_PROFILER_HEIGHT_M)
    {
        let o = origin_of(&winds.origin, i);
        return Err(PrepareError::Measured(MeasuredError::level(
            o.index,
            o.line,
            "height_m",
            format!(
                "a wind profiler's winds reach about 20 km (KSC's 50 MHz profiler 18.5 km): a wind \
                 at {} m is above the {MAX_PROFILER_HEIGHT_M} m any profiler report may give",
                winds.levels[i].height_m
            ),
        )));
    }
    let bw = &balloon.wind;
    let balloon_wind = Table::new(
        &bw.altitude_m,
        [&bw.north_m_s, &bw.east_m_s],
        "altitude_m",
        ["north_m_s", "east_m_s"],
    )
    .map_err(|e| PrepareError::BalloonEnvironment(format!("wind: {e}")))?;
    let ba = &balloon.atmosphere;
    Atmosphere::new(
        "atmosphere",
        &ba.altitude_m,
        &ba.pressure_pa,
        &ba.density_kg_m3,
        &ba.temperature_k,
    )
    .map_err(|e| PrepareError::BalloonEnvironment(e.to_string()))?;

    let kind = winds.height_kind;
    let n_g = params.geoid_undulation_m;
    let b = params.blend_fraction;
    let band_m = params.blend_band_m;
    let mean_eval = if b > 0.0 {
        Some(MeanEval::new(mean, params.geoid_undulation_m)?)
    } else {
        None
    };

    // The profiler's design wind at its levels (heights increase strictly,
    // and the conversion to h is increasing).
    let mut profiler_rows: Vec<(f64, (f64, f64))> = Vec::new();
    for l in &winds.levels {
        let (Some(n), Some(e)) = (l.wind_north_m_s, l.wind_east_m_s) else {
            continue;
        };
        let h = ellipsoidal_height_m(kind, l.height_m, n_g);
        let w = match &mean_eval {
            Some(m) => {
                let m = m.at(h, "the wind blend at a profiler level (b > 0)")?;
                (
                    (1.0 - b) * n + b * m.wind_north_m_s,
                    (1.0 - b) * e + b * m.wind_east_m_s,
                )
            }
            None => (n, e),
        };
        profiler_rows.push((h, w));
    }
    let (Some(&(h_p0_m, w_p0)), Some(&(h_ptop_m, w_ptop))) =
        (profiler_rows.first(), profiler_rows.last())
    else {
        // validate() has required MIN_WIND_ONLY_LEVELS levels with wind.
        return Err(PrepareError::Measured(MeasuredError::TooFewWindLevels {
            found: profiler_rows.len(),
            required: super::measured::MIN_WIND_ONLY_LEVELS,
        }));
    };

    // The balloon's rows outside the range, and the band's ends where the
    // balloon's table reaches past them.
    let (b_min_m, b_max_m) = (balloon_wind.x_min(), balloon_wind.x_max());
    let outside = |h: f64| h < h_p0_m || h > h_ptop_m;
    let mut outer_m: Vec<f64> = balloon_wind
        .axis()
        .iter()
        .copied()
        .filter(|&h| outside(h))
        .collect();
    let replaced = balloon_wind.axis().len() - outer_m.len();
    let band_ends_m = [h_p0_m - band_m, h_ptop_m + band_m];
    for h in band_ends_m {
        if band_m > 0.0 && h > b_min_m && h < b_max_m {
            outer_m.push(h);
        }
    }
    outer_m.sort_by(f64::total_cmp);
    // Sorted: a later value not above the earlier one is the same altitude.
    outer_m.dedup_by(|later, earlier| *later <= *earlier);

    let mut rows: Vec<(f64, (f64, f64))> = Vec::with_capacity(outer_m.len() + profiler_rows.len());
    for &h in &outer_m {
        // Every outer altitude is a balloon row or inside its range.
        let [n, e] = balloon_wind
            .eval_covering(h)
            .unwrap_or_else(|| balloon_wind.eval(h));
        let (s, end) = if h < h_p0_m {
            (join_fraction(h_p0_m - h, band_m), w_p0)
        } else {
            (join_fraction(h - h_ptop_m, band_m), w_ptop)
        };
        rows.push((h, ((1.0 - s) * end.0 + s * n, (1.0 - s) * end.1 + s * e)));
    }
    rows.extend(profiler_rows.iter().copied());
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));

    // Rule 6 of the plausibility checks between every two consecutive rows
    // of the merged table (the profiler's own levels passed it already).
    for pair in rows.windows(2) {
        let ((h_a, (n_a, e_a)), (h_b, (n_b, e_b))) = (pair[0], pair[1]);
        let dw = (n_b - n_a).hypot(e_b - e_a);
        let dz = h_b - h_a;
        if shear_too_large(dw, dz) {
            return Err(PrepareError::Merged(format!(
                "wind shear where the profiler's winds join the balloon's: between {} m and {} m \
                 (ellipsoidal) the merged wind changes by {:.1} m/s, more than {} m/s per km \
                 (tolerance {} m/s); the profiler ({:.1} m/s at its {}) and the balloon disagree \
                 across a band H of {} m (the mission's wind_blend_band_m)",
                h_a.round(),
                h_b.round(),
                dw,
                MAX_WIND_SHEAR_PER_S * 1000.0,
                SHEAR_WIND_TOLERANCE_M_S,
                if h_b <= h_p0_m {
                    w_p0.0.hypot(w_p0.1)
                } else {
                    w_ptop.0.hypot(w_ptop.1)
                },
                if h_b <= h_p0_m { "bottom" } else { "top" },
                band_m
            )));
        }
    }

    let wind = WindCase {
        altitude_m: rows.iter().map(|r| r.0).collect(),
        north_m_s: rows.iter().map(|r| r.1 .0).collect(),
        east_m_s: rows.iter().map(|r| r.1 .1).collect(),
    };
    Wind::new(
        "environment.wind",
        &wind.altitude_m,
        &wind.north_m_s,
        &wind.east_m_s,
        0.0,
    )?;
    let provenance = json!({
        "rule": "docs/MODEL.md §11 (chango's choices: the wind profiler)",
        "kind": "wind_profiler",
        "winds": {
            "measured": winds.provenance,
            "height_kind": kind.name(),
            "height_conversion": kind.conversion(),
            "geoid_undulation_m": n_g,
            "wind_blend_fraction": b,
            "mean": if b > 0.0 { Some(mean.name()) } else { None },
            "h_p0_m": h_p0_m,
            "h_ptop_m": h_ptop_m,
            "levels": {
                "measured": winds.levels.len(),
                "wind_used": profiler_rows.len(),
            },
        },
        "join": {
            "band_m": band_m,
            "below_m": [band_ends_m[0].max(b_min_m).min(h_p0_m), h_p0_m],
            "above_m": [h_ptop_m, band_ends_m[1].min(b_max_m).max(h_ptop_m)],
            "balloon_wind_rows_replaced": replaced,
            "balloon_wind_rows_kept": balloon_wind.axis().len() - replaced,
        },
        "atmosphere": balloon.provenance,
    });
    Ok(EnvironmentCase {
        pmbt_f,
        atmosphere: balloon.atmosphere.clone(),
        wind,
        provenance: Some(provenance),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::environment::measured::{HeightKind, MeasuredLevel};
    use crate::environment::prepare::tests::{params, wind_at as at};
    use crate::models::case::{AtmosphereCase, MonthlyMeanCase};
    use approx::assert_abs_diff_eq;

    /// The balloon's wind: w_n = 2 + h/1000, w_e = -3 + h/4000 (linear, so
    /// the expected values below are this formula, not the code's tables).
    fn bn(h: f64) -> f64 {
        2.0 + h / 1000.0
    }
    fn be(h: f64) -> f64 {
        -3.0 + h / 4000.0
    }

    /// A balloon environment with wind rows every 500 m from -1 km to 40 km
    /// and then at 100 km (w stays linear), and a two-row atmosphere.
    fn balloon() -> EnvironmentCase {
        let mut alt: Vec<f64> = (0..=82).map(|k| -1000.0 + 500.0 * f64::from(k)).collect();
        alt.push(100_000.0);
        EnvironmentCase {
            pmbt_f: 70.0,
            atmosphere: AtmosphereCase {
                altitude_m: vec![-1000.0, 100_000.0],
                pressure_pa: vec![112_000.0, 0.03],
                density_kg_m3: vec![1.35, 5e-7],
                temperature_k: vec![290.0, 190.0],
            },
            wind: WindCase {
                north_m_s: alt.iter().map(|&h| bn(h)).collect(),
                east_m_s: alt.iter().map(|&h| be(h)).collect(),
                altitude_m: alt,
            },
            provenance: Some(json!({"balloon": "B1"})),
        }
    }

    fn wind_level(h: f64, n: f64, e: f64) -> MeasuredLevel {
        MeasuredLevel {
            height_m: h,
            wind_north_m_s: Some(n),
            wind_east_m_s: Some(e),
            ..MeasuredLevel::default()
        }
    }

    /// A profiler from 2 km to 18 km every 250 m (ellipsoidal heights),
    /// with the constant wind (10, -5) m/s.
    /// Why `p` on the standard balloon (USSA-76 calm mean, a 3 km blend)
    /// is refused; panics when it is prepared.
    fn refused(p: &MeasuredProfile) -> PrepareError {
        prepare_profiler_environment(
            p,
            &balloon(),
            &MeanSource::Ussa76Calm,
            &params(0.0, 3000.0),
            70.0,
        )
        .unwrap_err()
    }

    fn profiler() -> MeasuredProfile {
        MeasuredProfile {
            height_kind: HeightKind::Ellipsoidal,
            levels: (0..=64)
                .map(|k| wind_level(2000.0 + 250.0 * f64::from(k), 10.0, -5.0))
                .collect(),
            provenance: json!({"profiler": "P1"}),
            origin: vec![],
        }
    }

    // Tolerance of the comparisons: each value is a few multiplications and
    // additions of numbers below 1e5, so round-off is below 1e-10 m/s.
    const TOL: f64 = 1e-9;

    #[test]
    fn the_profiler_replaces_the_balloon_wind_over_its_range_and_joins_over_the_band() {
        let env = prepare_profiler_environment(
            &profiler(),
            &balloon(),
            &MeanSource::Ussa76Calm,
            &params(0.0, 3000.0),
            71.0,
        )
        .unwrap();
        // The atmosphere is the balloon's, table for table.
        assert_eq!(env.atmosphere, balloon().atmosphere);
        assert_abs_diff_eq!(env.pmbt_f, 71.0);
        // Inside [2, 18] km: the profiler's wind at its levels, and no
        // balloon row left between them.
        for k in 0..=64 {
            let h = 2000.0 + 250.0 * f64::from(k);
            let (n, e) = at(&env, h);
            assert_abs_diff_eq!(n, 10.0, epsilon = TOL);
            assert_abs_diff_eq!(e, -5.0, epsilon = TOL);
        }
        let inside = env
            .wind
            .altitude_m
            .iter()
            .filter(|&&h| (2000.0..=18_000.0).contains(&h))
            .count();
        assert_eq!(inside, 65);
        // Above: s = (h - 18 km)/3 km to the balloon's linear wind, which
        // it reaches at 21 km (a node) and keeps above.
        for (h, s) in [(18_500.0, 1.0 / 6.0), (19_500.0, 0.5), (21_000.0, 1.0)] {
            let (n, e) = at(&env, h);
            assert_abs_diff_eq!(n, (1.0 - s) * 10.0 + s * bn(h), epsilon = TOL);
            assert_abs_diff_eq!(e, (1.0 - s) * -5.0 + s * be(h), epsilon = TOL);
        }
        for h in [25_000.0, 40_000.0, 100_000.0] {
            let (n, e) = at(&env, h);
            assert_abs_diff_eq!(n, bn(h), epsilon = TOL);
            assert_abs_diff_eq!(e, be(h), epsilon = TOL);
        }
        // Below: s = (2 km - h)/3 km; the band's end, -1 km, is the
        // balloon's first row, so no node is added there.
        for (h, s) in [(1500.0, 1.0 / 6.0), (500.0, 0.5), (-1000.0, 1.0)] {
            let (n, e) = at(&env, h);
            assert_abs_diff_eq!(n, (1.0 - s) * 10.0 + s * bn(h), epsilon = TOL);
            assert_abs_diff_eq!(e, (1.0 - s) * -5.0 + s * be(h), epsilon = TOL);
        }
        assert_abs_diff_eq!(env.wind.altitude_m[0], -1000.0);
        let p = env.provenance.unwrap();
        assert_eq!(p["kind"], "wind_profiler");
        assert_eq!(p["atmosphere"], json!({"balloon": "B1"}));
        assert_eq!(p["winds"]["measured"], json!({"profiler": "P1"}));
        assert_eq!(p["join"]["balloon_wind_rows_replaced"], 33);
    }

    #[test]
    fn a_band_end_between_balloon_rows_becomes_a_node() {
        // H = 2800 m: the join ends at 20.8 km and at -0.8 km, between
        // balloon rows; both become rows where s = 1.
        let env = prepare_profiler_environment(
            &profiler(),
            &balloon(),
            &MeanSource::Ussa76Calm,
            &params(0.0, 2800.0),
            70.0,
        )
        .unwrap();
        for h in [20_800.0, -800.0] {
            let (n, e) = at(&env, h);
            assert_abs_diff_eq!(n, bn(h), epsilon = TOL);
            assert_abs_diff_eq!(e, be(h), epsilon = TOL);
        }
        let a = &env.wind.altitude_m;
        assert!(a.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn with_no_band_the_balloon_rows_outside_are_kept_as_they_are() {
        let mut p = profiler();
        // A profiler that agrees with the balloon at its ends, so no step.
        for l in &mut p.levels {
            l.wind_north_m_s = Some(bn(l.height_m));
            l.wind_east_m_s = Some(be(l.height_m));
        }
        let env = prepare_profiler_environment(
            &p,
            &balloon(),
            &MeanSource::Ussa76Calm,
            &params(0.0, 0.0),
            70.0,
        )
        .unwrap();
        let b = balloon();
        for (i, &h) in b.wind.altitude_m.iter().enumerate() {
            if !(2000.0..=18_000.0).contains(&h) {
                assert_eq!(at(&env, h), (b.wind.north_m_s[i], b.wind.east_m_s[i]));
            }
        }
    }

    #[test]
    fn the_blend_fraction_applies_to_the_profiler_winds() {
        // A linear mean: w_mean = (1 + h/2000, 4 - h/1000) m/s.
        let hs = [-2000.0, 120_000.0];
        let mean = MeanSource::Profile(MonthlyMeanCase {
            altitude_m: hs.to_vec(),
            wind_north_m_s: hs.iter().map(|h| 1.0 + h / 2000.0).collect(),
            wind_east_m_s: hs.iter().map(|h| 4.0 - h / 1000.0).collect(),
            pressure_pa: vec![125_000.0, 0.02],
            temperature_k: vec![300.0, 200.0],
        });
        let env = prepare_profiler_environment(
            &profiler(),
            &balloon(),
            &mean,
            &params(0.25, 3000.0),
            70.0,
        )
        .unwrap();
        for h in [2000.0, 9000.0, 18_000.0] {
            let (n, e) = at(&env, h);
            assert_abs_diff_eq!(n, 0.75 * 10.0 + 0.25 * (1.0 + h / 2000.0), epsilon = TOL);
            assert_abs_diff_eq!(e, 0.75 * -5.0 + 0.25 * (4.0 - h / 1000.0), epsilon = TOL);
        }
    }

    #[test]
    fn geopotential_profiler_heights_are_converted() {
        // H = 11 000 m geopotential is z = 11 019.067 832 m (measured.rs's
        // hand value); with N_g = -30 m, h = 10 989.067 832 m.
        let mut p = profiler();
        p.height_kind = HeightKind::Geopotential;
        let mut pr = params(0.0, 3000.0);
        pr.geoid_undulation_m = -30.0;
        let env = prepare_profiler_environment(&p, &balloon(), &MeanSource::Ussa76Calm, &pr, 70.0)
            .unwrap();
        let (n, _) = at(&env, 11_019.067_832 - 30.0);
        assert_abs_diff_eq!(n, 10.0, epsilon = TOL);
    }

    #[test]
    fn a_profile_with_thermodynamics_is_refused_naming_the_level() {
        // Two complete levels (USSA-76's p and T at 2000 and 2250 m, so
        // every plausibility check passes): a balloon's profile, not a
        // profiler's, refused naming the first level with a pressure.
        let mut p = profiler();
        for i in [0, 1] {
            let air = crate::data::ussa76::ussa76(p.levels[i].height_m).unwrap();
            p.levels[i].pressure_pa = Some(air.pressure_pa);
            p.levels[i].temperature_k = Some(air.temperature_k);
        }
        let e = refused(&p);
        match &e {
            PrepareError::Measured(MeasuredError::Level { level, field, .. }) => {
                assert_eq!((*level, field.as_str()), (0, "pressure_pa"), "{e}");
            }
            other => panic!("unexpected {other}"),
        }
        // One level with a pressure and none complete: the profile rules
        // refuse it first (it is neither a balloon's nor a profiler's).
        let mut q = profiler();
        q.levels[3].pressure_pa = Some(80_000.0);
        let e = refused(&q);
        assert!(
            matches!(
                e,
                PrepareError::Measured(MeasuredError::TooFewCompleteLevels { found: 0, .. })
            ),
            "{e}"
        );
    }

    #[test]
    fn a_step_across_a_thin_band_is_refused_by_the_shear_rule() {
        // A balloon with 100 m/s east above 18 km against the profiler's
        // (10, -5) m/s at its 18 km top: with H = 0 the next row, 500 m up,
        // is a change of |(10.5, 105)| = 105.5 m/s, more than
        // 0.1 1/s * 500 m + 5 m/s = 55 m/s.
        let mut b = balloon();
        for (i, &h) in b.wind.altitude_m.clone().iter().enumerate() {
            if h > 18_000.0 {
                b.wind.east_m_s[i] = 100.0;
            }
        }
        let e = prepare_profiler_environment(
            &profiler(),
            &b,
            &MeanSource::Ussa76Calm,
            &params(0.0, 0.0),
            70.0,
        )
        .unwrap_err();
        match &e {
            PrepareError::Merged(m) => {
                assert!(m.contains("between 18000 m and 18500 m"), "{m}");
                assert!(m.contains("top"), "{m}");
            }
            other => panic!("unexpected {other}"),
        }
        // The mission's 3 km band spreads the same disagreement: accepted.
        prepare_profiler_environment(
            &profiler(),
            &b,
            &MeanSource::Ussa76Calm,
            &params(0.0, 3000.0),
            70.0,
        )
        .unwrap();
    }

    /// Winds at 60–78 km (the report) are not a wind profiler's:
    /// refused naming the first such level and the rule, not designed on.
    #[test]
    fn profiler_levels_above_a_profilers_reach_are_refused() {
        let mut p = profiler();
        let first_high = p.levels.len();
        p.levels
            .extend((0..10).map(|k| wind_level(60_000.0 + 2000.0 * f64::from(k), 10.0, -5.0)));
        let e = refused(&p);
        match &e {
            PrepareError::Measured(MeasuredError::Level {
                level, field, rule, ..
            }) => {
                assert_eq!((*level, field.as_str()), (first_high, "height_m"), "{e}");
                assert!(rule.contains("60000 m"), "{rule}");
                assert!(rule.contains("30000 m"), "{rule}");
            }
            other => panic!("unexpected {other}"),
        }
        // At the limit itself: accepted.
        let mut p = profiler();
        p.levels.push(wind_level(MAX_PROFILER_HEIGHT_M, 10.0, -5.0));
        prepare_profiler_environment(
            &p,
            &balloon(),
            &MeanSource::Ussa76Calm,
            &params(0.0, 3000.0),
            70.0,
        )
        .unwrap();
    }

    #[test]
    fn too_few_profiler_levels_are_refused() {
        let mut p = profiler();
        p.levels.truncate(1);
        let e = refused(&p);
        assert_eq!(
            e,
            PrepareError::Measured(MeasuredError::TooFewWindLevels {
                found: 1,
                required: 2
            })
        );
    }
}

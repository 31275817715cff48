//! Physical plausibility of a measured profile: the checks a meteorologist
//! makes before trusting a sounding, applied wherever a measured profile
//! enters (every parser's [`MeasuredProfile::from_parsed`],
//! [`MeasuredProfile::validate`], and [`super::prepare_environment`]).
//!
//! They exist to catch unit mistakes and corrupt levels that pass the
//! per-value rules of [`super::measured`]: heights in km or ft sent as m,
//! pressures in Pa sent as hPa, kelvin sent as °C, a stray 1e6 °C, a
//! density of 1e6 kg/m³. Each limit is a constant below with the physics it
//! comes from; every tolerance was checked against the real soundings
//! shipped in this repository (`tests/data/soundings/` and
//! `data/soundings/`: none is refused) and against 125 real
//! soundings gathered from the MetPy, siphon and SHARPpy test fixtures
//! (no false refusal; the one refusal is a surface report at a wrong
//! station elevation; the table is in `tests/data/soundings/README.md`).
//!
//! Rules (a failure names the level as given, its height in the unit given,
//! and the rule):
//! 1. **Temperature envelope**: [`MIN_TEMPERATURE_K`] ≤ T ≤
//!    [`MAX_TEMPERATURE_K`].
//! 2. **Pressure envelope**: p / p_USSA76(z) within
//!    [[`MIN_PRESSURE_RATIO`], [`MAX_PRESSURE_RATIO`]] at the level's
//!    geometric height z.
//! 3. **Hydrostatic consistency**: between consecutive levels that both
//!    have p and T, the hypsometric thickness ΔH = (R T̄ / g0) ln(p1/p2)
//!    (geopotential metres, T̄ the mean of the two temperatures) matches the
//!    reported height difference within
//!    [`HYPSOMETRIC_RELATIVE_TOLERANCE`] ΔH plus what the printed precision
//!    allows: (R T̄ / g0)(δp1/p1 + δp2/p2) with δp the pressure rounding of
//!    radiosonde reports ([`pressure_rounding_pa`]) and
//!    2 [`HEIGHT_ROUNDING_M`].
//! 4. **Lapse rate**: between consecutive levels with T, the cooling
//!    -ΔT is at most Γ Δz + [`LAPSE_TEMPERATURE_TOLERANCE_K`], with Γ the
//!    dry-adiabatic lapse rate g0/c_p ([`DRY_ADIABATIC_LAPSE_K_PER_M`])
//!    above [`NEAR_GROUND_DEPTH_M`] over the lowest level, and the
//!    autoconvective lapse rate g0/R ([`AUTOCONVECTIVE_LAPSE_K_PER_M`])
//!    below it; the warming ΔT is at most [`MAX_INVERSION_K_PER_M`] Δz +
//!    [`LAPSE_TEMPERATURE_TOLERANCE_K`] above the near-ground layer (surface
//!    radiation inversions below it are unbounded).
//! 5. **Density**: a given density agrees with p / (R T) within
//!    [`DENSITY_RELATIVE_TOLERANCE`] (at a level with p and T).
//! 6. **Wind shear**: between consecutive levels with wind, the vector
//!    change |Δw| is at most [`MAX_WIND_SHEAR_PER_S`] Δz +
//!    [`SHEAR_WIND_TOLERANCE_M_S`].

use super::measured::{
    origin_of, short_number, validate_levels, GivenUnits, HeightKind, MeasuredError,
    MeasuredProfile,
};
use crate::constants::{G0_M_S2, GAMMA_AIR, R_AIR_J_KG_K};
use crate::data::ussa76::{ussa76, GEOPOTENTIAL_EARTH_RADIUS_M};

/// Lowest plausible air temperature, K: the coldest air measured anywhere
/// in the atmosphere below 100 km is the summer polar mesopause (about
/// 100–130 K near 88 km). Catches °C sent as K (a stratospheric -60 °C
/// becomes -60 K, a surface 20 °C becomes 20 K).
pub const MIN_TEMPERATURE_K: f64 = 100.0;

/// Highest plausible air temperature, K: the highest surface air
/// temperature on record is 56.7 °C (329.9 K, Death Valley, 1913); 340 K
/// leaves 10 K. Catches K sent as °C (15 °C sent as 288.15 becomes 561 K)
/// and stray values.
pub const MAX_TEMPERATURE_K: f64 = 340.0;

/// Lowest plausible ratio of a level's pressure to USSA-76's at its
/// height. Real departures are far smaller: record sea-level pressures are
/// 870 and 1084 hPa (0.86 and 1.07 of 1013.25), the polar-winter
/// stratosphere sits near 0.6–0.7, the seasonal mesosphere within about
/// 0.6–1.6; the real soundings in the tests span 0.93–1.12. The bounds sit
/// an order of magnitude inside a factor-10 (hPa as kPa) or factor-100 (Pa
/// as hPa) unit error.
pub const MIN_PRESSURE_RATIO: f64 = 0.4;

/// Highest plausible ratio of a level's pressure to USSA-76's at its
/// height (see [`MIN_PRESSURE_RATIO`]).
pub const MAX_PRESSURE_RATIO: f64 = 2.5;

/// Relative tolerance of the hypsometric check, beyond the printed
/// precision. What the arithmetic mean of two temperatures and the
/// neglected humidity (virtual temperature, at most about 2.5 % in tropical
/// surface air) leave: the real soundings in the tests depart by at most
/// 1.7 % beyond the rounding allowance (Santarém 60.1 → 50.0 hPa), the
/// 125 gathered from public fixtures by at most 1.25 % (Huntington 500 →
/// 300 hPa, MetPy's `UPA_obs.csv`); 5 % is about three times that. Heights
/// in ft (x 3.28) or km (/ 1000) depart by 70 % or more.
pub const HYPSOMETRIC_RELATIVE_TOLERANCE: f64 = 0.05;

/// Pressure at and above which reports round pressure to whole hPa, Pa:
/// WMO FM 35 TEMP codes pressure in whole hPa in Parts A and B (up to
/// 100 hPa) and in tenths of hPa in Parts C and D (above 100 hPa).
pub const WHOLE_HPA_ABOVE_PA: f64 = 10_000.0;

/// Half the coarsest rounding step of a real report's height, m (whole
/// metres).
pub const HEIGHT_ROUNDING_M: f64 = 0.5;

/// Half the rounding step of a report's pressure, Pa: 0.5 hPa at and above
/// [`WHOLE_HPA_ABOVE_PA`], 0.05 hPa below.
pub fn pressure_rounding_pa(pressure_pa: f64) -> f64 {
    if pressure_pa >= WHOLE_HPA_ABOVE_PA {
        50.0
    } else {
        5.0
    }
}

/// Dry-adiabatic lapse rate g0 / c_p, K/m, with c_p = R γ / (γ - 1)
/// (9.76 K/km): the steepest cooling with height that a layer can keep
/// without overturning; steeper (superadiabatic) layers last only in the
/// sun-heated surface layer.
pub const DRY_ADIABATIC_LAPSE_K_PER_M: f64 =
    G0_M_S2 * (GAMMA_AIR - 1.0) / (GAMMA_AIR * R_AIR_J_KG_K);

/// Autoconvective lapse rate g0 / R, K/m (34.2 K/km): beyond it density
/// increases with height. Bounds the cooling in the near-ground layer,
/// where superadiabatic lapse rates are real.
pub const AUTOCONVECTIVE_LAPSE_K_PER_M: f64 = G0_M_S2 / R_AIR_J_KG_K;

/// Depth above the lowest level within which superadiabatic layers and
/// unbounded surface inversions are accepted, m. The superadiabatic
/// surface layer is tens to a few hundred metres deep; the real soundings
/// in the tests show cooling beyond dry-adiabatic by more than the
/// tolerance only below 130 m.
pub const NEAR_GROUND_DEPTH_M: f64 = 1_000.0;

/// Strongest warming with height accepted above the near-ground layer,
/// K/m (100 K/km): the strongest free-atmosphere inversions (subsidence,
/// frontal, tropopause) reach about 10 K over 100–200 m; the real
/// soundings in the tests show at most 33 K/km (1.8 K over 54 m, Boise
/// near 15 km).
pub const MAX_INVERSION_K_PER_M: f64 = 0.1;

/// Temperature tolerance of the lapse-rate checks, K: report rounding
/// (0.1 K), sensor time lag and wet-bulb cooling after a cloud exit; the
/// largest excess over dry-adiabatic in the real soundings above the
/// near-ground layer is 0.9 K (Jackson, 2.4 K over 153 m near 4 km).
pub const LAPSE_TEMPERATURE_TOLERANCE_K: f64 = 2.0;

/// Relative tolerance between a given density and p / (R T): humidity
/// lowers the density of moist air by at most about 2.5 % (virtual
/// temperature); 5 % is twice that. A density in g/m³ sent as kg/m³ is off
/// by 1000.
pub const DENSITY_RELATIVE_TOLERANCE: f64 = 0.05;

/// Largest mean vertical wind shear between two levels, 1/s: shear above
/// about 0.05 1/s over more than a few hundred metres is rare even at a
/// jet's edge (it would need an unusually stable layer to survive
/// Kelvin-Helmholtz overturning, Ri = N²/S² ≥ 1/4), and the
/// real soundings in the tests reach 0.04 1/s (24 m/s over 610 m,
/// Santarém near 18 km). Twice that catches a knots-as-m/s spike.
pub const MAX_WIND_SHEAR_PER_S: f64 = 0.1;

/// Wind-change tolerance of the shear check, m/s: speed rounded to 1 kt
/// (0.5 m/s) and direction to 5° (4.4 m/s at 50 m/s) per level.
pub const SHEAR_WIND_TOLERANCE_M_S: f64 = 5.0;

/// Rule 6: a wind change of `dw_m_s` over `dz_m` is more shear than a real
/// profile has ([`MAX_WIND_SHEAR_PER_S`] Δz + [`SHEAR_WIND_TOLERANCE_M_S`]).
pub fn shear_too_large(dw_m_s: f64, dz_m: f64) -> bool {
    dw_m_s > MAX_WIND_SHEAR_PER_S * dz_m + SHEAR_WIND_TOLERANCE_M_S
}

/// Geopotential height of a height of `kind` (ellipsoidal treated as
/// geometric: the geoid undulation, at most 200 m, moves g by 6e-5).
fn geopotential_m(kind: HeightKind, height_m: f64) -> f64 {
    match kind {
        HeightKind::Geopotential => height_m,
        HeightKind::Geometric | HeightKind::Ellipsoidal => {
            GEOPOTENTIAL_EARTH_RADIUS_M * height_m / (GEOPOTENTIAL_EARTH_RADIUS_M + height_m)
        }
    }
}

/// Geometric height of a height of `kind`.
fn geometric_m(kind: HeightKind, height_m: f64) -> f64 {
    match kind {
        HeightKind::Geopotential => super::measured::geopotential_to_geometric_m(height_m),
        HeightKind::Geometric | HeightKind::Ellipsoidal => height_m,
    }
}

impl MeasuredProfile {
    /// Check the per-value rules of [`super::measured`]'s documentation,
    /// then the physical plausibility checks of this module. (Here rather
    /// than beside the type so that the measured profile does not import
    /// its own checks: this module depends on [`super::measured`], never
    /// the reverse.)
    ///
    /// # Errors
    /// The first rule broken, in level order, naming `levels[i].field`.
    pub fn validate(&self) -> Result<(), MeasuredError> {
        validate_levels(&self.levels, &self.origin)?;
        check_plausible(self)
    }
}

/// Check rules 1–6 of the module docs.
///
/// # Errors
/// [`MeasuredError::Level`] naming the first level (as given) that breaks
/// a rule, at its height in the unit given.
pub fn check_plausible(profile: &MeasuredProfile) -> Result<(), MeasuredError> {
    let levels = &profile.levels;
    let kind = profile.height_kind;
    let origin = &profile.origin;
    let Some(ground_m) = levels.first().map(|l| l.height_m) else {
        return Ok(());
    };
    let at = |i: usize| -> (GivenUnits, String) {
        let o = origin_of(origin, i);
        let u = o.units;
        (
            u,
            format!("levels[{}] at {}", o.index, u.height(levels[i].height_m)),
        )
    };
    let fail = |i: usize, field: &str, rule: String| {
        let o = origin_of(origin, i);
        let here = o.units.height(levels[i].height_m);
        MeasuredError::level(o.index, o.line, field, format!("at {here}: {rule}"))
    };

    // 1: the temperature envelope (first, so that one wild temperature is
    // named as such rather than as a hydrostatic mismatch).
    for (i, l) in levels.iter().enumerate() {
        let (u, _) = at(i);
        if let Some(t) = l.temperature_k {
            if !(MIN_TEMPERATURE_K..=MAX_TEMPERATURE_K).contains(&t) {
                return Err(fail(
                    i,
                    "temperature_k",
                    format!(
                        "temperature envelope: {} lies outside [{}, {}] (the coldest mesopause to the hottest surface air; \
                         kelvin sent as °C, or the reverse?)",
                        u.temperature(t),
                        u.temperature(MIN_TEMPERATURE_K),
                        u.temperature(MAX_TEMPERATURE_K)
                    ),
                ));
            }
        }
    }

    // 3: consecutive levels with p and T.
    let thermo: Vec<usize> = (0..levels.len())
        .filter(|&i| levels[i].has_thermodynamics())
        .collect();
    for w in thermo.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (la, lb) = (&levels[a], &levels[b]);
        let (Some(pa), Some(pb), Some(ta), Some(tb)) = (
            la.pressure_pa,
            lb.pressure_pa,
            la.temperature_k,
            lb.temperature_k,
        ) else {
            continue;
        };
        let scale_m = R_AIR_J_KG_K * 0.5 * (ta + tb) / G0_M_S2;
        let hyp_m = scale_m * (pa / pb).ln();
        let reported_m = geopotential_m(kind, lb.height_m) - geopotential_m(kind, la.height_m);
        let tol_m = HYPSOMETRIC_RELATIVE_TOLERANCE * hyp_m.abs()
            + scale_m * (pressure_rounding_pa(pa) / pa + pressure_rounding_pa(pb) / pb)
            + 2.0 * HEIGHT_ROUNDING_M;
        if (reported_m - hyp_m).abs() > tol_m {
            let (u, _) = at(b);
            let (ua, from) = at(a);
            return Err(fail(
                b,
                "height_m",
                format!(
                    "hydrostatic consistency: from {from} ({}, {}) to here ({}, {}) the hypsometric thickness \
                     (R T_mean / g) ln(p1/p2) is {}, but the heights differ by {} (tolerance {}); \
                     heights in another unit (ft, km) or pressures misread?",
                    ua.pressure(pa),
                    ua.temperature(ta),
                    u.pressure(pb),
                    u.temperature(tb),
                    u.length(hyp_m),
                    u.length(reported_m),
                    u.length(tol_m)
                ),
            ));
        }
    }

    // 2, 5: pressure envelope and density, one level at a time.
    for (i, l) in levels.iter().enumerate() {
        let (u, _) = at(i);
        if let Some(p) = l.pressure_pa {
            if let Ok(std) = ussa76(geometric_m(kind, l.height_m)) {
                let ratio = p / std.pressure_pa;
                if !(MIN_PRESSURE_RATIO..=MAX_PRESSURE_RATIO).contains(&ratio) {
                    return Err(fail(
                        i,
                        "pressure_pa",
                        format!(
                            "pressure envelope: {} is {} times the standard atmosphere's {} at this height \
                             (accepted {MIN_PRESSURE_RATIO}..{MAX_PRESSURE_RATIO}; pressure or height in another unit?)",
                            u.pressure(p),
                            short_number(ratio),
                            u.pressure(std.pressure_pa)
                        ),
                    ));
                }
            }
        }
        if let (Some(rho), Some(p), Some(t)) = (l.density_kg_m3, l.pressure_pa, l.temperature_k) {
            let ideal = p / (R_AIR_J_KG_K * t);
            if ((rho - ideal) / ideal).abs() > DENSITY_RELATIVE_TOLERANCE {
                return Err(fail(
                    i,
                    "density_kg_m3",
                    format!(
                        "density {} kg/m^3 disagrees with p / (R T) = {} kg/m^3 by more than {} %",
                        short_number(rho),
                        short_number(ideal),
                        short_number(DENSITY_RELATIVE_TOLERANCE * 100.0)
                    ),
                ));
            }
        }
    }

    // 4: consecutive levels with T.
    let with_t: Vec<usize> = (0..levels.len())
        .filter(|&i| levels[i].temperature_k.is_some())
        .collect();
    for w in with_t.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (Some(ta), Some(tb)) = (levels[a].temperature_k, levels[b].temperature_k) else {
            continue;
        };
        let dz = levels[b].height_m - levels[a].height_m;
        let near_ground = levels[a].height_m - ground_m < NEAR_GROUND_DEPTH_M;
        let lapse = if near_ground {
            AUTOCONVECTIVE_LAPSE_K_PER_M
        } else {
            DRY_ADIABATIC_LAPSE_K_PER_M
        };
        let (u, _) = at(b);
        let (_, from) = at(a);
        let cooling = ta - tb;
        if cooling > lapse * dz + LAPSE_TEMPERATURE_TOLERANCE_K {
            let what = if near_ground {
                "steeper than the autoconvective lapse rate g/R (34.2 K/km) near the ground"
            } else {
                "superadiabatic (steeper than g/c_p = 9.76 K/km) above the near-ground layer"
            };
            return Err(fail(
                b,
                "temperature_k",
                format!(
                    "lapse rate: from {from} the temperature falls by {} over {}, {what} (tolerance {})",
                    u.temperature_difference(cooling),
                    u.length(dz),
                    u.temperature_difference(LAPSE_TEMPERATURE_TOLERANCE_K)
                ),
            ));
        }
        if !near_ground && -cooling > MAX_INVERSION_K_PER_M * dz + LAPSE_TEMPERATURE_TOLERANCE_K {
            return Err(fail(
                b,
                "temperature_k",
                format!(
                    "lapse rate: from {from} the temperature rises by {} over {}, an inversion stronger than \
                     100 K/km (tolerance {})",
                    u.temperature_difference(-cooling),
                    u.length(dz),
                    u.temperature_difference(LAPSE_TEMPERATURE_TOLERANCE_K)
                ),
            ));
        }
    }

    // 6: consecutive levels with wind.
    let with_wind: Vec<usize> = (0..levels.len())
        .filter(|&i| levels[i].has_wind())
        .collect();
    for w in with_wind.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (la, lb) = (&levels[a], &levels[b]);
        let (Some(na), Some(ea), Some(nb), Some(eb)) = (
            la.wind_north_m_s,
            la.wind_east_m_s,
            lb.wind_north_m_s,
            lb.wind_east_m_s,
        ) else {
            continue;
        };
        let dw = (nb - na).hypot(eb - ea);
        let dz = lb.height_m - la.height_m;
        if shear_too_large(dw, dz) {
            let (u, _) = at(b);
            let (_, from) = at(a);
            return Err(fail(
                b,
                "wind_north_m_s",
                format!(
                    "wind shear: from {from} the wind changes by {} over {}, more than {} per km \
                     (tolerance {})",
                    u.speed(dw),
                    u.length(dz),
                    u.speed(MAX_WIND_SHEAR_PER_S * 1000.0),
                    u.speed(SHEAR_WIND_TOLERANCE_M_S)
                ),
            ));
        }
    }
    Ok(())
}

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
//! `data/soundings/`: none is refused) and against 129 real soundings
//! from public test fixtures (the whole IEM cassette of siphon's tests fed
//! as IEM JSON, siphon's other IEM and Wyoming files, SHARPpy's BNA): no
//! false refusal; the three refusals and why each is fair are in
//! `tests/data/soundings/README.md`.
//!
//! Every rule is run over every level; a refusal lists every failure,
//! most likely cause first: each value a failure could be explained by
//! (a hypsometric layer: both levels' heights, temperatures and pressures;
//! a lapse rate: both temperatures; an envelope or density: that value,
//! weighted as three) scores the failures it explains, and the failures of
//! the best-scoring value come first (KSIC's -84.3 °C at 250 hPa before
//! the 200 hPa height it makes inconsistent). Before the checks,
//! [`lone_surface_mismatch`] lets a reader drop a lone inconsistent surface
//! row.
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
//!    allows, (R T̄ / g0)(δp1/p1 + δp2/p2) + δz1 + δz2, and never less than
//!    [`HYPSOMETRIC_FLOOR_M`] ([`hypsometric_tolerance_m`]). δp is per
//!    level: the WMO coding rounding ([`pressure_rounding_pa`]), or half
//!    the step of the digits the report printed if that is larger (a file
//!    printing whole hPa at 30 hPa), except at a mandatory level
//!    ([`MANDATORY_LEVELS_HPA`], exact by definition); δz is
//!    [`HEIGHT_ROUNDING_M`] or half the printed step if larger. The
//!    derivation is in docs/MODEL.md §11 (chango's choices).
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
    ground_height_m, level_name, origin_of, push_reader_warning, short_number, surface_index,
    validate_levels, GivenUnits, HeightKind, HeightUnit, LevelOrigin, MeasuredError, MeasuredLevel,
    MeasuredProfile, PressureUnit,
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

/// Accuracy of a radiosonde's (or a station barometer's) pressure near the
/// ground, Pa: about 1 hPa (WMO CIMO Guide, radiosonde pressure
/// uncertainty in the lower troposphere; Vaisala RS92 1 hPa from 1080 to
/// 100 hPa). A sounding's surface row takes its pressure from the station
/// barometer and its height from the station elevation, the level above
/// from the sonde's sensor: two independent errors of that size.
pub const NEAR_GROUND_PRESSURE_ACCURACY_PA: f64 = 100.0;

/// Floor of the hypsometric tolerance, m: the thickness that two
/// independent [`NEAR_GROUND_PRESSURE_ACCURACY_PA`] errors make at sea
/// level in the standard atmosphere, 2 (R T0 / g0) δp / p0 with
/// T0 = 288.15 K, p0 = 1013.25 hPa (16.65 m; 8.3 m per hPa). In thin
/// layers (a surface row 2 hPa under the next level) the relative term and
/// the rounding allow only a few metres, less than a sensor's accuracy;
/// aloft the sonde's levels share one sensor and one integration, so their
/// errors do not add and the floor need not grow with height. Height
/// blunders and unit errors are hundreds of metres or tens of per cent.
pub const HYPSOMETRIC_FLOOR_M: f64 =
    2.0 * R_AIR_J_KG_K * 288.15 / G0_M_S2 * NEAR_GROUND_PRESSURE_ACCURACY_PA / 101_325.0;

/// WMO mandatory pressure levels, hPa: a level at one of these is at that
/// pressure exactly (the report's digits carry no rounding), so only the
/// coding rounding of [`pressure_rounding_pa`] applies to it.
pub const MANDATORY_LEVELS_HPA: [f64; 21] = [
    1000.0, 925.0, 850.0, 700.0, 500.0, 400.0, 300.0, 250.0, 200.0, 150.0, 100.0, 70.0, 50.0, 30.0,
    20.0, 10.0, 7.0, 5.0, 3.0, 2.0, 1.0,
];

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

/// What a failure points at: a quantity of one level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Quantity {
    // The order breaks ties between quantities of one level: a height is
    // derived from the others (the hypsometric integration), so it is the
    // likeliest to be wrong when only hydrostatics fail.
    Height,
    Temperature,
    Pressure,
    Density,
    Wind,
}

impl Quantity {
    fn name(self) -> &'static str {
        match self {
            Quantity::Height => "height",
            Quantity::Temperature => "temperature",
            Quantity::Pressure => "pressure",
            Quantity::Density => "density",
            Quantity::Wind => "wind",
        }
    }
}

/// Fewest failures of one rule that, when they are more than half the
/// levels with a temperature, make a refusal systematic (a unit error)
/// rather than one bad value.
const SYSTEMATIC_MIN_FAILURES: usize = 5;

/// Weight of a failure that one value explains alone (an envelope, a
/// density off p / (R T)): it counts as much as the three failures a bad
/// value can cause between levels (two hypsometric layers and a lapse
/// rate), so an impossible value is named before its knock-ons.
const SINGLE_VALUE_WEIGHT: f64 = 3.0;

/// One broken rule.
#[derive(Debug, Clone)]
struct Failure {
    /// The level the message names (index into `levels`).
    at: usize,
    /// Its field.
    field: &'static str,
    /// The message, "at {height}: {rule}".
    text: String,
    /// The values that could explain it, with their weight.
    implicates: Vec<(usize, Quantity, f64)>,
    /// Departure over tolerance (how far beyond the limit).
    excess: f64,
    /// A hypsometric layer (lower, upper level).
    layer: Option<(usize, usize)>,
    /// The rule's name.
    rule: &'static str,
}

/// Half the printing step of level `i`'s pressure `p`, Pa: the WMO coding
/// rounding [`pressure_rounding_pa`], enlarged to half the step of the
/// digits the report printed (its `pressure_decimals`) unless `p` is a
/// mandatory level (exact by definition).
fn pressure_half_step_pa(origin: &LevelOrigin, p: f64) -> f64 {
    let wmo = pressure_rounding_pa(p);
    let hpa = p / 100.0;
    if MANDATORY_LEVELS_HPA
        .iter()
        .any(|m| (hpa - m).abs() <= 1e-9 * m)
    {
        return wmo;
    }
    let Some(d) = origin.pressure_decimals else {
        return wmo;
    };
    let unit_pa = match origin.units.pressure {
        PressureUnit::Pa => 1.0,
        PressureUnit::HPa => 100.0,
    };
    wmo.max(0.5 * unit_pa * 10f64.powi(-i32::from(d)))
}

/// Half the printing step of level `i`'s height, m: [`HEIGHT_ROUNDING_M`],
/// enlarged to half the step of the digits printed (`height_decimals`).
fn height_half_step_m(origin: &LevelOrigin) -> f64 {
    let Some(d) = origin.height_decimals else {
        return HEIGHT_ROUNDING_M;
    };
    let unit_m = match origin.units.height {
        HeightUnit::M => 1.0,
        HeightUnit::Ft => crate::constants::M_PER_FT,
        HeightUnit::Km => 1000.0,
    };
    HEIGHT_ROUNDING_M.max(0.5 * unit_m * 10f64.powi(-i32::from(d)))
}

/// The hypsometric tolerance of a layer (module docs, rule 3): with
/// `scale_m` = R T̄ / g0 and `hyp_m` the hypsometric thickness,
/// max(rel |ΔH| + scale (δp1/p1 + δp2/p2) + δz1 + δz2, floor).
pub fn hypsometric_tolerance_m(
    scale_m: f64,
    hyp_m: f64,
    (p1_pa, dp1_pa): (f64, f64),
    (p2_pa, dp2_pa): (f64, f64),
    dz1_m: f64,
    dz2_m: f64,
) -> f64 {
    (HYPSOMETRIC_RELATIVE_TOLERANCE * hyp_m.abs()
        + scale_m * (dp1_pa / p1_pa + dp2_pa / p2_pa)
        + dz1_m
        + dz2_m)
        .max(HYPSOMETRIC_FLOOR_M)
}

/// Every rule of the module docs, run over every level and layer.
fn failures(profile: &MeasuredProfile) -> Vec<Failure> {
    let levels = &profile.levels;
    let kind = profile.height_kind;
    let origin = &profile.origin;
    let mut out = Vec::new();
    let Some(ground_m) = ground_height_m(levels) else {
        return out;
    };
    let at = |i: usize| -> (GivenUnits, String) {
        let o = origin_of(origin, i);
        let u = o.units;
        (
            u,
            format!("levels[{}] at {}", o.index, u.height(levels[i].height_m)),
        )
    };
    let here = |i: usize, rule: String| {
        let o = origin_of(origin, i);
        format!("at {}: {rule}", o.units.height(levels[i].height_m))
    };

    // 1: the temperature envelope.
    for (i, l) in levels.iter().enumerate() {
        let (u, _) = at(i);
        if let Some(t) = l.temperature_k {
            if !(MIN_TEMPERATURE_K..=MAX_TEMPERATURE_K).contains(&t) {
                let excess = if t < MIN_TEMPERATURE_K {
                    MIN_TEMPERATURE_K / t.max(1e-9)
                } else {
                    t / MAX_TEMPERATURE_K
                };
                out.push(Failure {
                    at: i,
                    field: "temperature_k",
                    text: here(
                        i,
                        format!(
                            "temperature envelope: {} lies outside [{}, {}] (the coldest mesopause to the hottest surface air; \
                             kelvin sent as °C, or the reverse?)",
                            u.temperature(t),
                            u.temperature(MIN_TEMPERATURE_K),
                            u.temperature(MAX_TEMPERATURE_K)
                        ),
                    ),
                    implicates: vec![(i, Quantity::Temperature, SINGLE_VALUE_WEIGHT)],
                    excess,
                    layer: None,
                    rule: "temperature envelope",
                });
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
        let (oa, ob) = (origin_of(origin, a), origin_of(origin, b));
        let scale_m = R_AIR_J_KG_K * 0.5 * (ta + tb) / G0_M_S2;
        let hyp_m = scale_m * (pa / pb).ln();
        let reported_m = geopotential_m(kind, lb.height_m) - geopotential_m(kind, la.height_m);
        let tol_m = hypsometric_tolerance_m(
            scale_m,
            hyp_m,
            (pa, pressure_half_step_pa(&oa, pa)),
            (pb, pressure_half_step_pa(&ob, pb)),
            height_half_step_m(&oa),
            height_half_step_m(&ob),
        );
        let departure_m = (reported_m - hyp_m).abs();
        if departure_m > tol_m {
            let (u, _) = at(b);
            let (ua, from) = at(a);
            out.push(Failure {
                at: b,
                field: "height_m",
                text: here(
                    b,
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
                ),
                implicates: [a, b]
                    .iter()
                    .flat_map(|&k| {
                        [
                            (k, Quantity::Height, 1.0),
                            (k, Quantity::Temperature, 1.0),
                            (k, Quantity::Pressure, 1.0),
                        ]
                    })
                    .collect(),
                excess: departure_m / tol_m,
                layer: Some((a, b)),
                rule: "hydrostatic consistency",
            });
        }
    }

    // 2, 5: pressure envelope and density, one level at a time.
    for (i, l) in levels.iter().enumerate() {
        let (u, _) = at(i);
        if let Some(p) = l.pressure_pa {
            if let Ok(std) = ussa76(geometric_m(kind, l.height_m)) {
                let ratio = p / std.pressure_pa;
                if !(MIN_PRESSURE_RATIO..=MAX_PRESSURE_RATIO).contains(&ratio) {
                    out.push(Failure {
                        at: i,
                        field: "pressure_pa",
                        text: here(
                            i,
                            format!(
                                "pressure envelope: {} is {} times the standard atmosphere's {} at this height \
                                 (accepted {MIN_PRESSURE_RATIO}..{MAX_PRESSURE_RATIO}; pressure or height in another unit?)",
                                u.pressure(p),
                                short_number(ratio),
                                u.pressure(std.pressure_pa)
                            ),
                        ),
                        implicates: vec![(i, Quantity::Pressure, SINGLE_VALUE_WEIGHT)],
                        excess: (ratio / MAX_PRESSURE_RATIO).max(MIN_PRESSURE_RATIO / ratio),
                        layer: None,
                        rule: "pressure envelope",
                    });
                }
            }
        }
        if let (Some(rho), Some(p), Some(t)) = (l.density_kg_m3, l.pressure_pa, l.temperature_k) {
            let ideal = p / (R_AIR_J_KG_K * t);
            let rel = ((rho - ideal) / ideal).abs();
            if rel > DENSITY_RELATIVE_TOLERANCE {
                out.push(Failure {
                    at: i,
                    field: "density_kg_m3",
                    text: here(
                        i,
                        format!(
                            "density {} kg/m^3 disagrees with p / (R T) = {} kg/m^3 by more than {} %",
                            short_number(rho),
                            short_number(ideal),
                            short_number(DENSITY_RELATIVE_TOLERANCE * 100.0)
                        ),
                    ),
                    implicates: vec![(i, Quantity::Density, SINGLE_VALUE_WEIGHT)],
                    excess: rel / DENSITY_RELATIVE_TOLERANCE,
                    layer: None,
                    rule: "density",
                });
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
        // A temperature colder or warmer than both its neighbours (a spike)
        // explains a lapse failure better than its sound neighbour.
        let spike = |k: usize| -> bool {
            let Some(pos) = with_t.iter().position(|&x| x == k) else {
                return false;
            };
            let (Some(&lo), Some(&hi)) = (
                pos.checked_sub(1).and_then(|q| with_t.get(q)),
                with_t.get(pos + 1),
            ) else {
                return false;
            };
            let (Some(t), Some(t_lo), Some(t_hi)) = (
                levels[k].temperature_k,
                levels[lo].temperature_k,
                levels[hi].temperature_k,
            ) else {
                return false;
            };
            (t < t_lo && t < t_hi) || (t > t_lo && t > t_hi)
        };
        let weight = |k: usize, other: usize| if spike(k) && !spike(other) { 1.5 } else { 1.0 };
        let implicates = vec![
            (a, Quantity::Temperature, weight(a, b)),
            (b, Quantity::Temperature, weight(b, a)),
        ];
        let cooling_limit = lapse * dz + LAPSE_TEMPERATURE_TOLERANCE_K;
        if cooling > cooling_limit {
            let what = if near_ground {
                "steeper than the autoconvective lapse rate g/R (34.2 K/km) near the ground"
            } else {
                "superadiabatic (steeper than g/c_p = 9.76 K/km) above the near-ground layer"
            };
            out.push(Failure {
                at: b,
                field: "temperature_k",
                text: here(
                    b,
                    format!(
                        "lapse rate: from {from} the temperature falls by {} over {}, {what} (tolerance {})",
                        u.temperature_difference(cooling),
                        u.length(dz),
                        u.temperature_difference(LAPSE_TEMPERATURE_TOLERANCE_K)
                    ),
                ),
                implicates: implicates.clone(),
                excess: cooling / cooling_limit,
                layer: None,
                rule: "lapse rate",
            });
        }
        let warming_limit = MAX_INVERSION_K_PER_M * dz + LAPSE_TEMPERATURE_TOLERANCE_K;
        if !near_ground && -cooling > warming_limit {
            out.push(Failure {
                at: b,
                field: "temperature_k",
                text: here(
                    b,
                    format!(
                        "lapse rate: from {from} the temperature rises by {} over {}, an inversion stronger than \
                         100 K/km (tolerance {})",
                        u.temperature_difference(-cooling),
                        u.length(dz),
                        u.temperature_difference(LAPSE_TEMPERATURE_TOLERANCE_K)
                    ),
                ),
                implicates,
                excess: -cooling / warming_limit,
                layer: None,
                rule: "inversion",
            });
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
            out.push(Failure {
                at: b,
                field: "wind_north_m_s",
                text: here(
                    b,
                    format!(
                        "wind shear: from {from} the wind changes by {} over {}, more than {} per km \
                         (tolerance {})",
                        u.speed(dw),
                        u.length(dz),
                        u.speed(MAX_WIND_SHEAR_PER_S * 1000.0),
                        u.speed(SHEAR_WIND_TOLERANCE_M_S)
                    ),
                ),
                implicates: vec![(a, Quantity::Wind, 1.0), (b, Quantity::Wind, 1.0)],
                excess: dw / (MAX_WIND_SHEAR_PER_S * dz + SHEAR_WIND_TOLERANCE_M_S),
                layer: None,
                rule: "wind shear",
            });
        }
    }
    out
}

/// The value of `q` at level `i`, in the unit given, for messages.
fn value_of(profile: &MeasuredProfile, i: usize, q: Quantity) -> String {
    let l = &profile.levels[i];
    let u = origin_of(&profile.origin, i).units;
    match q {
        Quantity::Height => u.height(l.height_m),
        Quantity::Temperature => l
            .temperature_k
            .map(|t| u.temperature(t))
            .unwrap_or_default(),
        Quantity::Pressure => l.pressure_pa.map(|p| u.pressure(p)).unwrap_or_default(),
        Quantity::Density => l
            .density_kg_m3
            .map(|r| format!("{} kg/m^3", short_number(r)))
            .unwrap_or_default(),
        Quantity::Wind => match (l.wind_north_m_s, l.wind_east_m_s) {
            (Some(n), Some(e)) => u.speed(n.hypot(e)),
            _ => String::new(),
        },
    }
}

/// Order failures by likely cause and make the refusal: each (level,
/// quantity) scores the weights of the failures it could explain; the
/// highest score (ties: the larger excess, then [`Quantity`]'s order, then
/// the lower level) is the likely cause. Failures it explains come first
/// (the one naming it first of all), then the others by their own best
/// score. The error names the first failure's level and field; with more
/// than one, its rule names the likely cause and lists every other failure
/// with its line, level, rule and values.
fn refusal(profile: &MeasuredProfile, failures: Vec<Failure>) -> MeasuredError {
    use std::collections::BTreeMap;
    let mut score: BTreeMap<(usize, Quantity), (f64, f64)> = BTreeMap::new();
    for f in &failures {
        for &(i, q, w) in &f.implicates {
            let e = score.entry((i, q)).or_insert((0.0, 0.0));
            e.0 += w;
            e.1 = e.1.max(f.excess);
        }
    }
    let better = |a: &((usize, Quantity), (f64, f64)), b: &((usize, Quantity), (f64, f64))| {
        (b.1 .0)
            .total_cmp(&a.1 .0)
            .then((b.1 .1).total_cmp(&a.1 .1))
            .then(a.0 .1.cmp(&b.0 .1))
            .then(a.0 .0.cmp(&b.0 .0))
    };
    let mut ranked: Vec<((usize, Quantity), (f64, f64))> = score.into_iter().collect();
    ranked.sort_by(better);
    let rank_of = |f: &Failure| {
        f.implicates
            .iter()
            .filter_map(|&(i, q, _)| ranked.iter().position(|r| r.0 == (i, q)))
            .min()
            .unwrap_or(usize::MAX)
    };
    let field_quantity = |field: &str| match field {
        "height_m" => Quantity::Height,
        "temperature_k" => Quantity::Temperature,
        "pressure_pa" => Quantity::Pressure,
        "density_kg_m3" => Quantity::Density,
        _ => Quantity::Wind,
    };
    let cause = ranked.first().map(|r| r.0);
    let names_cause = |f: &Failure| cause == Some((f.at, field_quantity(f.field)));
    // A rule broken at most levels is a systematic error (a unit), not one
    // bad value: its failures come first, in level order.
    let thermo_levels = profile
        .levels
        .iter()
        .filter(|l| l.has_thermodynamics() || l.temperature_k.is_some())
        .count();
    let mut by_rule: BTreeMap<&'static str, usize> = BTreeMap::new();
    for f in &failures {
        *by_rule.entry(f.rule).or_insert(0) += 1;
    }
    let systematic = by_rule
        .iter()
        .max_by_key(|(_, &c)| c)
        .filter(|(_, &c)| c >= SYSTEMATIC_MIN_FAILURES && 2 * c > thermo_levels)
        .map(|(&r, &c)| (r, c));
    let mut ordered = failures;
    ordered.sort_by(|x, y| {
        let sys = |f: &Failure| systematic.is_some_and(|(r, _)| r == f.rule);
        sys(y)
            .cmp(&sys(x))
            .then_with(|| {
                if sys(x) && sys(y) {
                    x.at.cmp(&y.at)
                } else {
                    std::cmp::Ordering::Equal
                }
            })
            .then(rank_of(x).cmp(&rank_of(y)))
            .then(names_cause(y).cmp(&names_cause(x)))
            .then(y.excess.total_cmp(&x.excess))
            .then(x.at.cmp(&y.at))
    });
    let as_error = |f: &Failure, rule: String| {
        let o = origin_of(&profile.origin, f.at);
        MeasuredError::level(o.index, o.line, f.field, rule)
    };
    let first = &ordered[0];
    if ordered.len() == 1 {
        return as_error(first, first.text.clone());
    }
    let mut rule = first.text.clone();
    if let Some((r, c)) = systematic {
        rule.push_str(&format!(
            "\nlikely cause: a systematic error, not one bad value: the {r} rule fails {c} times over \
             {thermo_levels} levels (a quantity in another unit?); every failure, in level order:"
        ));
    } else if let Some((i, q)) = cause {
        let in_failures = ordered
            .iter()
            .filter(|f| f.implicates.iter().any(|&(k, p, _)| (k, p) == (i, q)))
            .count();
        rule.push_str(&format!(
            "\nlikely cause: the {} of {} ({}), in {in_failures} of the {} failures; every other failure, \
             most likely cause first:",
            q.name(),
            super::measured::level_name(&profile.levels, &profile.origin, i),
            value_of(profile, i, q),
            ordered.len()
        ));
    }
    for f in &ordered[1..] {
        rule.push_str(&format!("\n  - {}", as_error(f, f.text.clone())));
    }
    as_error(first, rule)
}

impl MeasuredProfile {
    /// A profile from parsed levels, in this order:
    /// - rows that are one report printed twice merged
    ///   ([`DUPLICATE_HEIGHT_M`]; provenance `duplicate_rows_merged`, a
    ///   warning);
    /// - the same-pressure merge ([`merge_same_pressure`], provenance
    ///   `same_pressure_merged`);
    /// - levels below the surface ([`surface_index`]) with neither a
    ///   temperature nor a wind dropped (mandatory levels extrapolated
    ///   below the station; provenance `dropped_below_surface`, a warning);
    /// - the profile rules;
    /// - a lone hydrostatically inconsistent surface row dropped when the
    ///   rest is consistent without it
    ///   ([`lone_surface_mismatch`]; provenance
    ///   `dropped_surface_row`, a warning);
    /// - the physical plausibility checks (this module).
    ///
    /// # Errors
    /// The first profile rule broken, or every plausibility failure
    /// (most likely cause first), naming the level as given.
    pub fn from_parsed(
        height_kind: HeightKind,
        levels: Vec<MeasuredLevel>,
        origin: Vec<LevelOrigin>,
        provenance: serde_json::Value,
    ) -> Result<MeasuredProfile, MeasuredError> {
        let mut profile = MeasuredProfile::cleaned(height_kind, levels, origin, provenance)?;
        if let Some((i, why)) = lone_surface_mismatch(&profile) {
            let name = level_name(&profile.levels, &profile.origin, i);
            let o = origin_of(&profile.origin, i);
            let h = profile.levels[i].height_m;
            profile.levels.remove(i);
            if i < profile.origin.len() {
                profile.origin.remove(i);
            }
            if let serde_json::Value::Object(m) = &mut profile.provenance {
                m.insert(
                    "dropped_surface_row".into(),
                    serde_json::json!({"index": o.index, "line": o.line, "height_m": h}),
                );
            }
            push_reader_warning(
                &mut profile.provenance,
                "dropped_surface_row",
                format!(
                    "dropped the surface row {name}: it is hydrostatically inconsistent with the level \
                     above ({why}) while the rest of the profile is consistent without it (a station \
                     barometer or elevation offset)"
                ),
            );
        }
        profile.validate()?;
        Ok(profile)
    }

    /// Check the per-value rules of [`super::measured`]'s documentation,
    /// then the physical plausibility checks of this module. (Here rather
    /// than beside the type so that the measured profile does not import
    /// its own checks: this module depends on [`super::measured`], never
    /// the reverse.)
    ///
    /// # Errors
    /// The first profile rule broken, or every plausibility failure (most
    /// likely cause first), naming the level as given.
    pub fn validate(&self) -> Result<(), MeasuredError> {
        validate_levels(&self.levels, &self.origin)?;
        check_plausible(self)
    }
}

/// Check rules 1–6 of the module docs, every rule over every level.
///
/// # Errors
/// [`MeasuredError::Level`] naming the failure of the likeliest cause (a
/// single bad value that explains its neighbours' failures comes first;
/// see the refusal's ordering in the module docs), at its height in the
/// unit given, with every other failure listed after it.
pub fn check_plausible(profile: &MeasuredProfile) -> Result<(), MeasuredError> {
    let found = failures(profile);
    if found.is_empty() {
        Ok(())
    } else {
        Err(refusal(profile, found))
    }
}

/// A lone inconsistent surface row: when the only failures are the
/// hypsometric layer from the surface (the lowest level with p and T) to
/// the next level with both, and the profile without the surface row
/// passes every rule, the surface row's index and the layer's numbers (for
/// the warning). A barometer or sonde offset at the surface, or a station
/// elevation off the hypsometric one, is common in real reports (CYZS,
/// KLKN); two inconsistent rows or more are refused.
pub fn lone_surface_mismatch(profile: &MeasuredProfile) -> Option<(usize, String)> {
    let found = failures(profile);
    let s = surface_index(&profile.levels)?;
    let [only] = found.as_slice() else {
        return None;
    };
    if only.layer.map(|(a, _)| a) != Some(s) {
        return None;
    }
    let mut rest = profile.clone();
    rest.levels.remove(s);
    if s < rest.origin.len() {
        rest.origin.remove(s);
    }
    if super::measured::validate_levels(&rest.levels, &rest.origin).is_err()
        || !failures(&rest).is_empty()
    {
        return None;
    }
    let why = only
        .text
        .split_once("hydrostatic consistency: ")
        .map_or(only.text.as_str(), |(_, r)| r)
        .split("; heights in another unit")
        .next()
        .unwrap_or_default()
        .to_string();
    Some((s, why))
}

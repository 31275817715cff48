//! The US Standard Atmosphere 1976 (USSA-76) below 86 km, with the
//! isothermal continuation above it that MODEL.md section 11 asks for.
//!
//! This module owns one function of altitude, [`ussa76`], giving pressure,
//! density and temperature. It is the reference atmosphere "where no monthly
//! mean is given" (MODEL.md section 11) and the continuation of the RRA
//! monthly means above their tops (see `rra`). The standard's geometric
//! altitude is height above mean sea level: MODEL.md section 11 (as revised)
//! evaluates it at z = h - N_g, so callers holding an ellipsoidal height h
//! pass h minus the mission's geoid undulation ([`ussa76_at_ellipsoidal`]).
//!
//! Implemented from the standard's definition (NOAA/NASA/USAF, *U.S.
//! Standard Atmosphere, 1976*, Part 1, the defining equations below 86 km):
//! - geopotential altitude H = r0 z / (r0 + z), r0 = 6 356 766 m;
//! - seven layers in H with linear molecular-scale temperature T_M
//!   (bases 0, 11, 20, 32, 47, 51, 71 km', lapse rates -6.5, 0, +1, +2.8, 0,
//!   -2.8, -2.0 K/km'), T_M = 288.15 K and p = 101 325 Pa at H = 0;
//! - hydrostatic pressure: p = p_b (T_b / T_M)^(g0 M0 / (R* L)) in a layer with
//!   lapse rate L, p = p_b exp(-g0 M0 (H - H_b) / (R* T_b)) where L = 0,
//!   g0 = 9.80665 m/s^2, M0 = 28.9644 kg/kmol, R* = 8314.32 J/(kmol K);
//! - density rho = p M0 / (R* T_M).
//!
//! Choices where the standard or MODEL.md leaves room, all deliberate:
//! - **Temperature is the kinetic temperature T** (MODEL.md section 11, as
//!   revised): T = T_M M/M0, equal to T_M below 80 km; between 80 and 86 km
//!   M/M0 is the standard's Table 8 (every 500 m of geometric altitude, from
//!   1 at 80 km to 0.999579 at 86 km), interpolated linearly in z between
//!   its entries, as the standard's tables are read. At 86 km this returns
//!   186.867 K (the standard's kinetic-temperature table prints 186.87 K;
//!   T_M is 186.946 K, 0.079 K higher). Pressure and density do not depend
//!   on it: the standard computes both from T_M and M0 (p from the
//!   hydrostatic equation in T_M, rho = p M0 / (R* T_M), which is
//!   p M / (R* T)), and so does this module.
//! - **Gas constant.** R*/M0 = 287.053 07 J/(kg K), the standard's value;
//!   MODEL.md section 1's R = 287.052 87 J/(kg K) is ICAO's rounding of it and
//!   differs by 0.7 ppm. This module uses R* and M0 so that its layer-base
//!   pressures reproduce the standard's published ones (22 632.06 Pa at
//!   11 km', 0.373 383 6 Pa at 84.852 km') to all printed digits; the
//!   environment preparation recomputes rho = p / (R T) with MODEL.md's R.
//! - **Above 86 km** (H above 84 852 m', the standard's top at Z = 86 km):
//!   isothermal at the 86 km kinetic temperature T = 186.867 K (M/M0 held at
//!   0.999579, so T_M = 186.946 K) with the hydrostatic pressure of the
//!   geopotential form, p = p_86 exp(-g0 M0 (H - H_86) / (R* T_M,86)), the
//!   same as p_86 exp(-g0 M (H - H_86) / (R* T_86)). That is
//!   gravity falling off as g0 (r0 / (r0 + z))^2, the standard's own gravity
//!   model below 86 km, so pressure and its slope are continuous at the
//!   joint. It is not the standard's upper atmosphere (which warms above
//!   91 km and changes composition): at 100 km it gives 0.0311 Pa against
//!   the standard's 0.0320 Pa.
//! - **Below sea level** the first layer (lapse -6.5 K/km') is extended down,
//!   as the standard's own tables are, to -5 km. Ellipsoidal heights of
//!   sea-level points at Cape Canaveral are near -30 m, so this matters.
//! - **Domain** is the standard's tabulated range, -5 km to 1000 km; outside
//!   it, and for non-finite altitudes, [`ussa76`] returns an error.

use std::sync::OnceLock;

use thiserror::Error;

/// Earth radius r0 of the USSA-76 geopotential relation
/// H = r0 z / (r0 + z), in metres (the standard's value, also MODEL.md
/// section 11's R_p).
pub const GEOPOTENTIAL_EARTH_RADIUS_M: f64 = 6_356_766.0;

/// Lowest geometric altitude [`ussa76`] accepts, in metres (the bottom of
/// the standard's tables).
pub const MIN_ALTITUDE_M: f64 = -5_000.0;

/// Highest geometric altitude [`ussa76`] accepts, in metres (the top of the
/// standard's tables; above 86 km the values are the isothermal
/// continuation, not the standard's upper atmosphere).
pub const MAX_ALTITUDE_M: f64 = 1_000_000.0;

/// Standard gravity g0, m/s^2 (USSA-76 and MODEL.md section 1).
const STANDARD_GRAVITY_M_S2: f64 = 9.80665;
/// Sea-level mean molecular weight M0, kg/kmol.
const SEA_LEVEL_MOLAR_MASS_KG_KMOL: f64 = 28.9644;
/// Universal gas constant R* as the standard fixes it, J/(kmol K).
const UNIVERSAL_GAS_CONSTANT_J_KMOL_K: f64 = 8314.32;
/// Specific gas constant R*/M0 of USSA-76, J/(kg K).
const GAS_CONSTANT_J_KG_K: f64 = UNIVERSAL_GAS_CONSTANT_J_KMOL_K / SEA_LEVEL_MOLAR_MASS_KG_KMOL;
/// g0 M0 / R*, K per geopotential metre: the hydrostatic constant.
const HYDROSTATIC_K_PER_M: f64 = STANDARD_GRAVITY_M_S2 / GAS_CONSTANT_J_KG_K;

const SEA_LEVEL_TEMPERATURE_K: f64 = 288.15;
const SEA_LEVEL_PRESSURE_PA: f64 = 101_325.0;

/// Layer bases (geopotential metres) and molecular-scale temperature lapse
/// rates (K per geopotential metre). The first seven are the standard's; the
/// eighth, from its 86 km top at H = 84 852 m', is the isothermal
/// continuation of MODEL.md section 11.
const LAYERS: [(f64, f64); 8] = [
    (0.0, -0.0065),
    (11_000.0, 0.0),
    (20_000.0, 0.001),
    (32_000.0, 0.0028),
    (47_000.0, 0.0),
    (51_000.0, -0.0028),
    (71_000.0, -0.002),
    (84_852.0, 0.0),
];

/// First geometric altitude of the standard's Table 8 (M/M0), m.
const TABLE_8_START_M: f64 = 80_000.0;
/// Spacing of Table 8, m.
const TABLE_8_STEP_M: f64 = 500.0;
/// The standard's Table 8: M/M0 at geometric altitudes 80.0, 80.5, ...,
/// 86.0 km (U.S. Standard Atmosphere, 1976, Part 1, p. 9). Below 80 km the
/// ratio is 1; above 86 km it is held at its 86 km value (the isothermal
/// continuation).
const TABLE_8_MOLAR_MASS_RATIO: [f64; 13] = [
    1.000_000, 0.999_996, 0.999_989, 0.999_971, 0.999_941, 0.999_909, 0.999_870, 0.999_829,
    0.999_786, 0.999_741, 0.999_694, 0.999_641, 0.999_579,
];

/// M/M0 at geometric altitude `altitude_m` (Table 8, linear between its
/// entries; 1 below 80 km, the 86 km value above 86 km).
pub fn molar_mass_ratio(altitude_m: f64) -> f64 {
    if altitude_m <= TABLE_8_START_M {
        return 1.0;
    }
    let last = TABLE_8_MOLAR_MASS_RATIO.len() - 1;
    let position = (altitude_m - TABLE_8_START_M) / TABLE_8_STEP_M;
    if position >= last as f64 {
        return TABLE_8_MOLAR_MASS_RATIO[last];
    }
    // 0 <= position < 12 here, so the cast cannot truncate out of range.
    let j = position.floor() as usize;
    let f = position - j as f64;
    TABLE_8_MOLAR_MASS_RATIO[j]
        + f * (TABLE_8_MOLAR_MASS_RATIO[j + 1] - TABLE_8_MOLAR_MASS_RATIO[j])
}

/// Pressure, density and temperature at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtmospherePoint {
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Density, kg/m^3 (rho = p M0 / (R* T_M)).
    pub density_kg_m3: f64,
    /// Kinetic temperature T = T_M M/M0, K (equal to the molecular-scale
    /// temperature T_M below 80 km; see the module docs for 80-86 km).
    pub temperature_k: f64,
    /// Molecular-scale temperature T_M, K (the standard's defining
    /// temperature; pressure and density follow from it).
    pub molecular_temperature_k: f64,
}

/// Why [`ussa76`] refused an altitude.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Ussa76Error {
    /// The altitude is NaN or infinite.
    #[error("altitude_m: must be finite, got {altitude_m}")]
    NonFiniteAltitude {
        /// The value passed.
        altitude_m: f64,
    },
    /// The altitude lies outside [`MIN_ALTITUDE_M`], [`MAX_ALTITUDE_M`].
    #[error("altitude_m: {altitude_m} m is outside the USSA-76 domain [{min_m} m, {max_m} m]")]
    AltitudeOutOfRange {
        /// The value passed.
        altitude_m: f64,
        /// Lowest accepted altitude, m.
        min_m: f64,
        /// Highest accepted altitude, m.
        max_m: f64,
    },
}

/// Base of one layer: geopotential altitude, lapse rate, and the
/// temperature and pressure there (derived by chaining from sea level).
#[derive(Debug, Clone, Copy)]
struct LayerBase {
    geopotential_m: f64,
    lapse_k_per_m: f64,
    temperature_k: f64,
    pressure_pa: f64,
}

/// Layer-base temperatures and pressures, computed once from the sea-level
/// values and the lapse rates (the standard derives its Table 4 the same
/// way).
fn layer_bases() -> &'static [LayerBase; 8] {
    static BASES: OnceLock<[LayerBase; 8]> = OnceLock::new();
    BASES.get_or_init(|| {
        let mut bases = [LayerBase {
            geopotential_m: LAYERS[0].0,
            lapse_k_per_m: LAYERS[0].1,
            temperature_k: SEA_LEVEL_TEMPERATURE_K,
            pressure_pa: SEA_LEVEL_PRESSURE_PA,
        }; 8];
        for i in 1..LAYERS.len() {
            let below = bases[i - 1];
            let (temperature_k, pressure_pa) = within_layer(&below, LAYERS[i].0);
            bases[i] = LayerBase {
                geopotential_m: LAYERS[i].0,
                lapse_k_per_m: LAYERS[i].1,
                temperature_k,
                pressure_pa,
            };
        }
        bases
    })
}

/// Temperature and pressure at geopotential altitude `geopotential_m` in
/// the layer starting at `base` (hydrostatic equation integrated exactly for
/// a linear temperature profile).
fn within_layer(base: &LayerBase, geopotential_m: f64) -> (f64, f64) {
    let dh_m = geopotential_m - base.geopotential_m;
    // Exactly zero is how an isothermal layer is written in LAYERS.
    if base.lapse_k_per_m == 0.0 {
        let pressure_pa =
            base.pressure_pa * (-HYDROSTATIC_K_PER_M * dh_m / base.temperature_k).exp();
        (base.temperature_k, pressure_pa)
    } else {
        let temperature_k = base.temperature_k + base.lapse_k_per_m * dh_m;
        let pressure_pa = base.pressure_pa
            * (base.temperature_k / temperature_k).powf(HYDROSTATIC_K_PER_M / base.lapse_k_per_m);
        (temperature_k, pressure_pa)
    }
}

/// Geopotential altitude H (m') of a geometric altitude z (m):
/// H = r0 z / (r0 + z). Callers keep z inside the module's domain, far from
/// the pole at z = -r0.
fn geopotential_altitude_m(geometric_altitude_m: f64) -> f64 {
    GEOPOTENTIAL_EARTH_RADIUS_M * geometric_altitude_m
        / (GEOPOTENTIAL_EARTH_RADIUS_M + geometric_altitude_m)
}

/// The US Standard Atmosphere 1976 at geometric altitude `altitude_m`
/// (metres above mean sea level, the standard's Z),
/// continued isothermally above 86 km and extended below sea level to -5 km
/// as the module docs describe.
///
/// # Errors
/// [`Ussa76Error::NonFiniteAltitude`] for NaN or infinite input;
/// [`Ussa76Error::AltitudeOutOfRange`] outside -5 km .. 1000 km.
pub fn ussa76(altitude_m: f64) -> Result<AtmospherePoint, Ussa76Error> {
    if !altitude_m.is_finite() {
        return Err(Ussa76Error::NonFiniteAltitude { altitude_m });
    }
    if !(MIN_ALTITUDE_M..=MAX_ALTITUDE_M).contains(&altitude_m) {
        return Err(Ussa76Error::AltitudeOutOfRange {
            altitude_m,
            min_m: MIN_ALTITUDE_M,
            max_m: MAX_ALTITUDE_M,
        });
    }
    let geopotential_m = geopotential_altitude_m(altitude_m);
    let bases = layer_bases();
    // The layer whose base is the highest at or below H; below sea level the
    // first layer is extended downwards.
    let layer = bases
        .iter()
        .rev()
        .find(|b| b.geopotential_m <= geopotential_m)
        .unwrap_or(&bases[0]);
    let (molecular_temperature_k, pressure_pa) = within_layer(layer, geopotential_m);
    Ok(AtmospherePoint {
        pressure_pa,
        density_kg_m3: pressure_pa / (GAS_CONSTANT_J_KG_K * molecular_temperature_k),
        temperature_k: molecular_temperature_k * molar_mass_ratio(altitude_m),
        molecular_temperature_k,
    })
}

/// USSA-76 at ellipsoidal height `height_m` for a site whose geoid lies
/// `geoid_undulation_m` above the ellipsoid (N_g): the standard at
/// z = h - N_g, its altitude above mean sea level (MODEL.md section 11).
///
/// # Errors
/// As [`ussa76`], for z outside its domain.
pub fn ussa76_at_ellipsoidal(
    height_m: f64,
    geoid_undulation_m: f64,
) -> Result<AtmospherePoint, Ussa76Error> {
    ussa76(height_m - geoid_undulation_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use rstest::rstest;

    /// Geometric altitude of a geopotential altitude, z = r0 H / (r0 - H).
    fn geometric_m(geopotential_m: f64) -> f64 {
        GEOPOTENTIAL_EARTH_RADIUS_M * geopotential_m
            / (GEOPOTENTIAL_EARTH_RADIUS_M - geopotential_m)
    }

    /// Published USSA-76 values at geometric altitudes (the standard's
    /// Table I, SI units, five significant digits for p and rho, three
    /// decimals for T). Sources: -5, 0, 5, 11 and 20 km as widely reproduced
    /// from Table I; 80 and 86 km checked against a transcription of Table I
    /// (80-101 km at 500 m) found in a public repository. For 32, 47, 51 and
    /// 71 km no stored copy of the table was at hand: those rows are the
    /// values as recalled from Table I and agree with the standard's
    /// equations; the layer-base test below anchors those layers to
    /// published numbers independently.
    ///
    /// Tolerance: 1e-4 relative on p and rho — the printed five digits carry
    /// a rounding error of at most 5e-5 relative, and the implementation is
    /// the standard's own arithmetic, so anything above that is a bug. T is
    /// compared to 1.5e-3 K (printed to 1e-3 K), except at 86 km where the
    /// table prints the kinetic temperature to 0.01 K (186.87 K; this module
    /// gives 186.946 K x 0.999579 = 186.867 K), compared to 5e-3 K.
    #[rstest]
    #[case(-5_000.0, 320.676, 1.7776e5, 1.9311)]
    #[case(0.0, 288.150, 1.01325e5, 1.2250)]
    #[case(5_000.0, 255.676, 5.4048e4, 7.3643e-1)]
    #[case(11_000.0, 216.774, 2.2700e4, 3.6480e-1)]
    #[case(20_000.0, 216.650, 5.5293e3, 8.8910e-2)]
    #[case(32_000.0, 228.490, 8.8906e2, 1.3555e-2)]
    #[case(47_000.0, 269.684, 1.1585e2, 1.4965e-3)]
    #[case(51_000.0, 270.650, 7.0458e1, 9.0690e-4)]
    #[case(71_000.0, 216.846, 4.4796, 7.1965e-5)]
    #[case(80_000.0, 198.639, 1.0524, 1.8458e-5)]
    #[case(86_000.0, 186.87, 3.7338e-1, 6.958e-6)]
    fn matches_published_geometric_table(
        #[case] altitude_m: f64,
        #[case] temperature_k: f64,
        #[case] pressure_pa: f64,
        #[case] density_kg_m3: f64,
    ) {
        let point = ussa76(altitude_m).expect("inside domain");
        let tolerance_k = if altitude_m > 85_000.0 { 5e-3 } else { 1.5e-3 };
        assert!(
            (point.temperature_k - temperature_k).abs() < tolerance_k,
            "T at {altitude_m} m: {} vs {temperature_k}",
            point.temperature_k
        );
        assert_relative_eq!(point.pressure_pa, pressure_pa, max_relative = 1e-4);
        assert_relative_eq!(point.density_kg_m3, density_kg_m3, max_relative = 1e-4);
    }

    /// Layer-base values at the geopotential bases (the standard's Table 4:
    /// 22632.06, 5474.889, 868.0187, 110.9063, 66.93887, 3.956420 Pa and
    /// 0.3733836 Pa at the 84.852 km' top; the same to six digits in the
    /// av8n.com ISA table). These are the numbers sometimes quoted "at 32,
    /// 47, 51, 71 km": they belong to geopotential, not geometric, heights.
    /// Tolerance 2e-6 relative: seven printed digits.
    #[rstest]
    #[case(11_000.0, 216.65, 22_632.06)]
    #[case(20_000.0, 216.65, 5_474.889)]
    #[case(32_000.0, 228.65, 868.0187)]
    #[case(47_000.0, 270.65, 110.9063)]
    #[case(51_000.0, 270.65, 66.93887)]
    #[case(71_000.0, 214.65, 3.956420)]
    #[case(84_852.0, 186.946, 0.3733836)]
    fn matches_published_layer_bases(
        #[case] geopotential_m: f64,
        #[case] temperature_k: f64,
        #[case] pressure_pa: f64,
    ) {
        let point = ussa76(geometric_m(geopotential_m)).expect("inside domain");
        assert!((point.molecular_temperature_k - temperature_k).abs() < 1e-6);
        assert_relative_eq!(point.pressure_pa, pressure_pa, max_relative = 2e-6);
    }

    #[rstest]
    #[case(11_000.0)]
    #[case(20_000.0)]
    #[case(32_000.0)]
    #[case(47_000.0)]
    #[case(51_000.0)]
    #[case(71_000.0)]
    #[case(84_852.0)]
    fn continuous_at_layer_boundaries(#[case] geopotential_m: f64) {
        let z_m = geometric_m(geopotential_m);
        let below = ussa76(z_m - 1e-6).expect("inside domain");
        let above = ussa76(z_m + 1e-6).expect("inside domain");
        assert!((below.temperature_k - above.temperature_k).abs() < 1e-8);
        assert_relative_eq!(below.pressure_pa, above.pressure_pa, max_relative = 1e-9);
        assert_relative_eq!(
            below.density_kg_m3,
            above.density_kg_m3,
            max_relative = 1e-9
        );
    }

    #[test]
    fn isothermal_above_86_km_with_geopotential_hydrostatics() {
        let top = ussa76(geometric_m(84_852.0)).expect("inside domain");
        for altitude_m in [90_000.0, 100_000.0, 150_000.0, 1_000_000.0] {
            let point = ussa76(altitude_m).expect("inside domain");
            assert_relative_eq!(point.molecular_temperature_k, 186.946, max_relative = 1e-12);
            assert_relative_eq!(
                point.temperature_k,
                186.946 * 0.999_579,
                max_relative = 1e-12
            );
            let expected_pa = top.pressure_pa
                * (-HYDROSTATIC_K_PER_M * (geopotential_altitude_m(altitude_m) - 84_852.0)
                    / 186.946)
                    .exp();
            assert_relative_eq!(point.pressure_pa, expected_pa, max_relative = 1e-12);
            assert!(point.pressure_pa > 0.0 && point.density_kg_m3 > 0.0);
        }
        // Not the standard above 91 km, but close at 100 km (0.032011 Pa).
        let p100 = ussa76(100_000.0).expect("inside domain").pressure_pa;
        assert!((p100 / 0.032011 - 1.0).abs() < 0.05, "p(100 km) = {p100}");
    }

    /// The kinetic temperature between 80 and 86 km: T / T_M is Table 8's
    /// M/M0 at its 500 m nodes (to 1e-12, round-off of one product), linear
    /// between them, 1 at and below 80 km; so T_M - T grows from 0 at 80 km
    /// to 186.946 K x 4.21e-4 = 0.0787 K at 86 km (the "up to 0.079 K" the
    /// revised MODEL.md section 11 removes).
    #[rstest]
    #[case(79_000.0, 1.0)]
    #[case(80_000.0, 1.0)]
    #[case(81_000.0, 0.999_989)]
    #[case(82_250.0, 0.5 * (0.999_941 + 0.999_909))]
    #[case(84_000.0, 0.999_786)]
    #[case(85_500.0, 0.999_641)]
    #[case(86_000.0, 0.999_579)]
    #[case(90_000.0, 0.999_579)]
    fn kinetic_temperature_follows_table_8(#[case] altitude_m: f64, #[case] ratio: f64) {
        let point = ussa76(altitude_m).expect("inside domain");
        assert_relative_eq!(
            point.temperature_k / point.molecular_temperature_k,
            ratio,
            max_relative = 1e-12
        );
    }

    #[test]
    fn kinetic_and_molecular_temperatures_differ_by_0_079_k_at_86_km() {
        let point = ussa76(86_000.0).expect("inside domain");
        let gap_k = point.molecular_temperature_k - point.temperature_k;
        // 186.946 * (1 - 0.999579) = 0.07870 K; 1e-4 K covers T_M's own
        // last printed digit.
        assert!((gap_k - 0.0787).abs() < 1e-4, "gap {gap_k} K");
        let below = ussa76(79_999.0).expect("inside domain");
        assert_eq!(
            below.temperature_k.to_bits(),
            below.molecular_temperature_k.to_bits()
        );
    }

    /// USSA-76 at an ellipsoidal height is the standard at z = h - N_g: at
    /// the Cape (N_g = -28 m) h = 0 is 28 m above mean sea level.
    #[test]
    fn ellipsoidal_height_is_shifted_by_the_geoid() {
        let at_h = ussa76_at_ellipsoidal(0.0, -28.0).expect("inside domain");
        let at_z = ussa76(28.0).expect("inside domain");
        assert_eq!(at_h, at_z);
        // -6.5 K/km' over 28 m (27.9999 m') is -0.182 K.
        assert!((at_h.temperature_k - (288.15 - 0.182)).abs() < 1e-3);
    }

    #[test]
    fn sea_level_density_uses_the_standards_gas_constant() {
        // rho0 = 101325 / (287.05307 * 288.15) = 1.2249991 kg/m^3; the
        // standard prints 1.2250.
        let point = ussa76(0.0).expect("inside domain");
        assert_relative_eq!(point.density_kg_m3, 1.224_999_1, max_relative = 1e-7);
    }

    #[rstest]
    #[case(f64::NAN)]
    #[case(f64::INFINITY)]
    #[case(f64::NEG_INFINITY)]
    fn non_finite_altitude_is_refused(#[case] altitude_m: f64) {
        assert!(matches!(
            ussa76(altitude_m),
            Err(Ussa76Error::NonFiniteAltitude { .. })
        ));
    }

    #[rstest]
    #[case(-5_000.001)]
    #[case(1_000_000.001)]
    #[case(-7.0e6)]
    fn altitude_outside_domain_is_refused(#[case] altitude_m: f64) {
        let err = ussa76(altitude_m).expect_err("outside domain");
        assert!(matches!(err, Ussa76Error::AltitudeOutOfRange { .. }));
        assert!(err.to_string().starts_with("altitude_m:"));
    }

    #[test]
    fn domain_ends_are_accepted() {
        assert!(ussa76(MIN_ALTITUDE_M).is_ok());
        assert!(ussa76(MAX_ALTITUDE_M).is_ok());
    }

    proptest! {
        #[test]
        fn pressure_strictly_decreases_with_altitude(
            altitude_m in MIN_ALTITUDE_M..(MAX_ALTITUDE_M - 10_000.0),
            step_m in 0.01f64..10_000.0,
        ) {
            let low = ussa76(altitude_m).expect("inside domain");
            let high = ussa76(altitude_m + step_m).expect("inside domain");
            prop_assert!(high.pressure_pa < low.pressure_pa);
        }

        #[test]
        fn every_value_is_finite_and_positive(altitude_m in MIN_ALTITUDE_M..MAX_ALTITUDE_M) {
            let point = ussa76(altitude_m).expect("inside domain");
            for value in [point.pressure_pa, point.density_kg_m3, point.temperature_k] {
                prop_assert!(value.is_finite() && value > 0.0);
            }
        }
    }
}

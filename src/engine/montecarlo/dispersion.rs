//! The dispersion models of a Monte Carlo set, each documented with its
//! default, each switchable (`enabled: false` leaves its part of the case
//! bit-for-bit nominal).
//!
//! **Winds** (`wind`). At every node h of the nominal wind profile (the
//! month's RRA mean, [`crate::data::rra::cape_canaveral_monthly_mean`]),
//! with the Cape Canaveral RRA 2006 Table I statistics of the month at
//! Z = h - N_g (interpolated linearly between rows, held beyond the table):
//!
//!   east  = mean_U + sd_U a(h)
//!   north = mean_V + sd_V (r_UV a(h) + sqrt(1 - r_UV^2) b(h))
//!
//! where a and b are independent zero-mean, unit-variance Gaussian
//! processes in altitude. So each altitude has exactly the RRA mean,
//! standard deviations and U–V correlation. The vertical correlation of a
//! and b is Matérn-3/2, rho(d) = (1 + sqrt(3) d / L) exp(-sqrt(3) d / L),
//! with L = `correlation_length_m` (default 5 km: rho = 0.95 at 1 km, 0.48
//! at 5 km, 0.14 at 10 km). Matérn-3/2 profiles are continuous with
//! continuous first derivative (shear is finite, unlike the exponential
//! model's), and their correlation matrix is well conditioned, unlike the
//! Gaussian kernel's. The processes are drawn as C n with C the Cholesky
//! factor of the correlation matrix over the nodes (plus 1e-9 on the
//! diagonal) and n independent standard normals.
//!
//! **The second wind** (`wind_change`), a plausible profile `hours` later
//! (default 3 h, the balloon-to-launch interval of a day-of-launch update):
//!
//!   a2 = rho_t a + sqrt(1 - rho_t^2) e_a,  b2 likewise,
//!
//! with rho_t = exp(-hours / `decorrelation_time_h`) (default 60 h, so
//! rho_t = 0.951 at 3 h) and e_a, e_b fresh processes with the shorter
//! vertical scale `correlation_length_m` (default 2 km: wind changes over
//! hours are dominated by smaller-scale features than the monthly
//! spread). The second profile has the same RRA marginal statistics, and
//! the r.m.s. change at each altitude is sd sqrt(2 (1 - rho_t)) = 0.31 sd:
//! 3–5 m/s per component where the month's sd is 10–15 m/s, the order of
//! the changes seen between day-of-launch balloons hours apart. With the
//! wind dispersion off the design is on the mean wind and the second wind
//! is the mean plus the change (a = b = 0).
//!
//! **Atmosphere** (`atmosphere`). From the RRA 2019 Table II statistics at
//! each node (relative standard deviations s_T = sd_T / mean_T and
//! s_rho = sd_rho / mean_rho; above the table's top, 30 km, the top row's
//! relative values are held):
//!
//!   T'   = T (1 + s_T t(h)),   rho' = rho (1 + s_rho d(h)),  p' = rho' R T'
//!
//! with t, u independent Matérn-3/2 processes of scale
//! `correlation_length_m` (default 10 km; temperature and density
//! anomalies are deep) and d = c t + sqrt(1 - c^2) u. Table II gives no
//! temperature–density correlation c; it is the one that makes the gas
//! law reproduce the table's pressure spread, c = (s_p^2 - s_rho^2 -
//! s_T^2) / (2 s_rho s_T) (to first order in the relative deviations),
//! limited to [-1, 1] where the table's rounding takes it outside.
//!
//! **PMBT** (`pmbt`): normal about the month's PMBT (the mission's default)
//! with sd `sd_f` (default 5 °F), truncated to [`min_f`, `max_f`] (default
//! the 40–90 °F qualification range) by redrawing.
//!
//! **Boosters** (`srb`): one thrust factor f_F and one burn-rate factor
//! f_b for the pair (a 3-DOF model has no thrust imbalance): thrust values
//! times f_b f_F, flow values times f_b, table times divided by f_b (the
//! burn-rate factor acts like MODEL.md §4's k: same propellant, delivered
//! faster; f_F is a specific-impulse scatter). Defaults: sd 1 % each.
//!
//! **Core** (`core`): factors on every engine's vacuum-thrust and
//! mass-flow tables, independent. Defaults: sd 0.5 % each.
//!
//! **Liftoff mass** (`liftoff_mass`): `sd_kg` (default 2 000 kg, about
//! 0.08 % of the reference's 2 610 t) added to the ignition mass (so to the
//! liftoff mass, the pre-liftoff burn being unchanged).
//!
//! Every factor and the mass offset are normals truncated at ±4 sd by
//! redrawing (the rule keeps a factor positive for any allowed sd, and the
//! tails beyond 4 sd, 6e-5 of draws, are not credible hardware).

use serde::{Deserialize, Serialize};

use crate::constants::R_AIR_J_KG_K;
use crate::data::rra::{self, RraThermoRow, RraWindRow};
use crate::error::CaseError;
use crate::models::case::Case;
use crate::montecarlo::rng::Rng;

use super::SetSpec;

/// Stream ids of [`Rng::for_case`], one per dispersion (and one for the
/// statistical load protection's wind change, `super::protection`).
pub(super) mod stream {
    pub const WIND: u64 = 1;
    pub const ATMOSPHERE: u64 = 2;
    pub const PMBT: u64 = 3;
    pub const SRB: u64 = 4;
    pub const CORE: u64 = 5;
    pub const MASS: u64 = 6;
    pub const WIND_CHANGE: u64 = 7;
    pub const PROTECTION_WIND_CHANGE: u64 = 8;
}

/// Factor and offset draws are truncated at this many standard deviations.
const TRUNCATE_SD: f64 = 4.0;

/// Largest relative standard deviation of a factor.
const MAX_FACTOR_SD: f64 = 0.1;

/// Added to the correlation matrices' diagonal before factoring.
const NUGGET: f64 = 1e-9;

/// Wind profile dispersion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindDispersion {
    /// Draw it.
    pub enabled: bool,
    /// Matérn-3/2 vertical correlation length \[m\].
    pub correlation_length_m: f64,
}

impl Default for WindDispersion {
    fn default() -> Self {
        WindDispersion {
            enabled: true,
            correlation_length_m: 5_000.0,
        }
    }
}

/// The second wind of each case's flight check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindChange {
    /// Draw it (off: the table is flown on the wind it was designed on).
    pub enabled: bool,
    /// Hours between the design's balloon and the flight.
    pub hours: f64,
    /// e-folding time of the temporal correlation \[h\].
    pub decorrelation_time_h: f64,
    /// Vertical correlation length of the change \[m\].
    pub correlation_length_m: f64,
}

impl Default for WindChange {
    fn default() -> Self {
        WindChange {
            enabled: true,
            hours: 3.0,
            decorrelation_time_h: 60.0,
            correlation_length_m: 2_000.0,
        }
    }
}

impl WindChange {
    /// rho_t = exp(-hours / decorrelation_time_h).
    pub fn correlation(&self) -> f64 {
        (-self.hours / self.decorrelation_time_h).exp()
    }
}

/// Temperature and density dispersion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AtmosphereDispersion {
    /// Draw it.
    pub enabled: bool,
    /// Matérn-3/2 vertical correlation length \[m\].
    pub correlation_length_m: f64,
}

impl Default for AtmosphereDispersion {
    fn default() -> Self {
        AtmosphereDispersion {
            enabled: true,
            correlation_length_m: 10_000.0,
        }
    }
}

/// PMBT dispersion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PmbtDispersion {
    /// Draw it.
    pub enabled: bool,
    /// Standard deviation \[deg F\].
    pub sd_f: f64,
    /// Lower truncation \[deg F\].
    pub min_f: f64,
    /// Upper truncation \[deg F\].
    pub max_f: f64,
}

impl Default for PmbtDispersion {
    fn default() -> Self {
        PmbtDispersion {
            enabled: true,
            sd_f: 5.0,
            min_f: 40.0,
            max_f: 90.0,
        }
    }
}

/// Booster thrust and burn-rate scatter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SrbDispersion {
    /// Draw it.
    pub enabled: bool,
    /// Relative sd of the thrust (specific impulse) factor.
    pub thrust_sd_fraction: f64,
    /// Relative sd of the burn-rate factor.
    pub burn_rate_sd_fraction: f64,
}

impl Default for SrbDispersion {
    fn default() -> Self {
        SrbDispersion {
            enabled: true,
            thrust_sd_fraction: 0.01,
            burn_rate_sd_fraction: 0.01,
        }
    }
}

/// Core engine thrust and flow scatter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoreDispersion {
    /// Draw it.
    pub enabled: bool,
    /// Relative sd of the vacuum-thrust factor.
    pub thrust_sd_fraction: f64,
    /// Relative sd of the mass-flow factor.
    pub flow_sd_fraction: f64,
}

impl Default for CoreDispersion {
    fn default() -> Self {
        CoreDispersion {
            enabled: true,
            thrust_sd_fraction: 0.005,
            flow_sd_fraction: 0.005,
        }
    }
}

/// Liftoff mass dispersion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassDispersion {
    /// Draw it.
    pub enabled: bool,
    /// Standard deviation of the offset \[kg\].
    pub sd_kg: f64,
}

impl Default for MassDispersion {
    fn default() -> Self {
        MassDispersion {
            enabled: true,
            sd_kg: 2_000.0,
        }
    }
}

/// All the dispersions of a set.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dispersions {
    /// Wind profile.
    pub wind: WindDispersion,
    /// The second wind of the flight check.
    pub wind_change: WindChange,
    /// Temperature and density.
    pub atmosphere: AtmosphereDispersion,
    /// PMBT.
    pub pmbt: PmbtDispersion,
    /// Boosters.
    pub srb: SrbDispersion,
    /// Core engines.
    pub core: CoreDispersion,
    /// Liftoff mass.
    pub liftoff_mass: MassDispersion,
}

impl Dispersions {
    /// Every dispersion off (the second wind too): every case is the
    /// nominal case.
    pub fn none() -> Dispersions {
        let mut d = Dispersions::default();
        d.wind.enabled = false;
        d.wind_change.enabled = false;
        d.atmosphere.enabled = false;
        d.pmbt.enabled = false;
        d.srb.enabled = false;
        d.core.enabled = false;
        d.liftoff_mass.enabled = false;
        d
    }

    /// Check every parameter; `prefix` names the object in errors.
    pub fn validate(&self, prefix: &str) -> Result<(), CaseError> {
        let positive = |field: &str, v: f64| -> Result<(), CaseError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CaseError::invalid(
                    format!("{prefix}.{field}"),
                    format!("must be finite and > 0 (got {v})"),
                ))
            }
        };
        let sd = |field: &str, v: f64, max: f64| -> Result<(), CaseError> {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(CaseError::invalid(
                    format!("{prefix}.{field}"),
                    format!("must be finite and in [0, {max}] (got {v})"),
                ))
            }
        };
        positive("wind.correlation_length_m", self.wind.correlation_length_m)?;
        positive(
            "atmosphere.correlation_length_m",
            self.atmosphere.correlation_length_m,
        )?;
        positive(
            "wind_change.correlation_length_m",
            self.wind_change.correlation_length_m,
        )?;
        positive(
            "wind_change.decorrelation_time_h",
            self.wind_change.decorrelation_time_h,
        )?;
        sd("wind_change.hours", self.wind_change.hours, 1_000.0)?;
        sd("pmbt.sd_f", self.pmbt.sd_f, 50.0)?;
        let p = &self.pmbt;
        if !(p.min_f.is_finite() && p.max_f.is_finite() && p.min_f < p.max_f) {
            return Err(CaseError::invalid(
                format!("{prefix}.pmbt.max_f"),
                format!(
                    "the truncation range must be finite with min_f < max_f (got {} .. {})",
                    p.min_f, p.max_f
                ),
            ));
        }
        sd(
            "srb.thrust_sd_fraction",
            self.srb.thrust_sd_fraction,
            MAX_FACTOR_SD,
        )?;
        sd(
            "srb.burn_rate_sd_fraction",
            self.srb.burn_rate_sd_fraction,
            MAX_FACTOR_SD,
        )?;
        sd(
            "core.thrust_sd_fraction",
            self.core.thrust_sd_fraction,
            MAX_FACTOR_SD,
        )?;
        sd(
            "core.flow_sd_fraction",
            self.core.flow_sd_fraction,
            MAX_FACTOR_SD,
        )?;
        sd("liftoff_mass.sd_kg", self.liftoff_mass.sd_kg, 1e6)?;
        Ok(())
    }
}

/// What one case drew (the profiles are re-drawn from the index).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Draw {
    /// PMBT \[deg F\].
    pub pmbt_f: f64,
    /// Booster thrust (specific impulse) factor.
    pub srb_thrust_factor: f64,
    /// Booster burn-rate factor.
    pub srb_burn_rate_factor: f64,
    /// Core vacuum-thrust factor.
    pub core_thrust_factor: f64,
    /// Core mass-flow factor.
    pub core_flow_factor: f64,
    /// Ignition (and liftoff) mass offset \[kg\].
    pub ignition_mass_offset_kg: f64,
    /// R.m.s. vector deviation of the design wind from the mean, 0–50 km
    /// \[m/s\].
    pub wind_deviation_rms_m_s: f64,
    /// R.m.s. vector change from the design wind to the second wind,
    /// 0–50 km \[m/s\].
    pub wind_change_rms_m_s: f64,
}

/// The top of the band the draw's r.m.s. wind figures cover \[m\].
const RMS_TOP_M: f64 = 50_000.0;

/// A lower-triangular Cholesky factor, row-major packed.
#[derive(Debug, Clone)]
pub(super) struct Cholesky {
    n: usize,
    l: Vec<f64>,
}

impl Cholesky {
    fn row_start(i: usize) -> usize {
        i * (i + 1) / 2
    }

    /// Factor the Matérn-3/2 correlation matrix over `x` with length `len`.
    pub(super) fn matern32(x: &[f64], len: f64) -> Result<Cholesky, CaseError> {
        let n = x.len();
        let k = 3f64.sqrt() / len;
        let corr = |i: usize, j: usize| {
            let d = (x[i] - x[j]).abs() * k;
            (1.0 + d) * (-d).exp() + if i == j { NUGGET } else { 0.0 }
        };
        let mut l = vec![0.0; n * (n + 1) / 2];
        for i in 0..n {
            let ri = Self::row_start(i);
            for j in 0..=i {
                let rj = Self::row_start(j);
                let mut s = corr(i, j);
                for m in 0..j {
                    s -= l[ri + m] * l[rj + m];
                }
                if i == j {
                    if s <= 0.0 || !s.is_finite() {
                        return Err(CaseError::invalid(
                            "dispersions",
                            "the vertical correlation matrix is not positive definite \
                             (correlation length too long for the profile's node spacing)",
                        ));
                    }
                    l[ri + i] = s.sqrt();
                } else {
                    l[ri + j] = s / l[rj + j];
                }
            }
        }
        Ok(Cholesky { n, l })
    }

    /// C n for n drawn from `rng`: a unit-variance correlated profile.
    pub(super) fn draw(&self, rng: &mut Rng) -> Vec<f64> {
        let z: Vec<f64> = (0..self.n).map(|_| rng.normal()).collect();
        (0..self.n)
            .map(|i| {
                let r = &self.l[Self::row_start(i)..Self::row_start(i) + i + 1];
                r.iter().zip(&z).map(|(a, b)| a * b).sum()
            })
            .collect()
    }
}

/// Wind statistics at one node.
#[derive(Debug, Clone, Copy)]
pub(super) struct WindStats {
    /// RRA mean U (east) \[m/s\].
    pub(super) mean_u: f64,
    /// RRA mean V (north) \[m/s\].
    pub(super) mean_v: f64,
    sd_u: f64,
    sd_v: f64,
    r_uv: f64,
}

impl WindStats {
    /// The (east, north) wind deviation \[m/s\] of standardised processes
    /// a, b at this node: (sd_U a, sd_V (r_UV a + sqrt(1 - r_UV^2) b)), so
    /// that it has the node's RRA standard deviations and U–V correlation.
    pub(super) fn deviation(&self, a: f64, b: f64) -> (f64, f64) {
        (
            self.sd_u * a,
            self.sd_v * (self.r_uv * a + (1.0 - self.r_uv * self.r_uv).sqrt() * b),
        )
    }
}

/// Thermodynamic statistics at one node.
#[derive(Debug, Clone, Copy)]
struct ThermoStats {
    s_t: f64,
    s_rho: f64,
    c: f64,
}

/// The per-set precomputation: node statistics and correlation factors.
#[derive(Debug, Clone)]
pub struct DispersionModel {
    wind: Vec<WindStats>,
    thermo: Vec<ThermoStats>,
    wind_factor: Option<Cholesky>,
    change_factor: Option<Cholesky>,
    thermo_factor: Option<Cholesky>,
}

/// Linear interpolation of `f` of the rows bracketing `z` (held outside).
fn interp_rows<R>(rows: &[R], z: f64, alt: impl Fn(&R) -> f64, f: impl Fn(&R) -> f64) -> f64 {
    let upper = rows.partition_point(|r| alt(r) <= z);
    match (
        upper.checked_sub(1).and_then(|i| rows.get(i)),
        rows.get(upper),
    ) {
        (Some(a), Some(b)) => {
            let w = (z - alt(a)) / (alt(b) - alt(a));
            f(a) + w * (f(b) - f(a))
        }
        (Some(a), None) => f(a),
        (None, Some(b)) => f(b),
        (None, None) => f64::NAN,
    }
}

/// The RRA Table I statistics at height `z` above mean sea level
/// (interpolated linearly between rows, held beyond the table).
pub(super) fn wind_stats(rows: &[RraWindRow], z: f64) -> WindStats {
    let alt = |r: &RraWindRow| r.altitude_msl_m;
    WindStats {
        mean_u: interp_rows(rows, z, alt, |r| r.mean_u_m_s),
        mean_v: interp_rows(rows, z, alt, |r| r.mean_v_m_s),
        sd_u: interp_rows(rows, z, alt, |r| r.sd_u_m_s),
        sd_v: interp_rows(rows, z, alt, |r| r.sd_v_m_s),
        r_uv: interp_rows(rows, z, alt, |r| r.r_uv).clamp(-1.0, 1.0),
    }
}

fn thermo_stats(rows: &[RraThermoRow], z: f64) -> ThermoStats {
    let alt = |r: &RraThermoRow| r.altitude_msl_m;
    let s_t = interp_rows(rows, z, alt, |r| r.sd_temperature_k / r.mean_temperature_k);
    let s_rho = interp_rows(rows, z, alt, |r| r.sd_density_kg_m3 / r.mean_density_kg_m3);
    let s_p = interp_rows(rows, z, alt, |r| r.sd_pressure_pa / r.mean_pressure_pa);
    let c = if s_t > 0.0 && s_rho > 0.0 {
        ((s_p * s_p - s_rho * s_rho - s_t * s_t) / (2.0 * s_rho * s_t)).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    ThermoStats { s_t, s_rho, c }
}

pub(super) fn rra_error(e: rra::RraError) -> CaseError {
    CaseError::invalid("month", e.to_string())
}

impl DispersionModel {
    /// Precompute for a set on its nominal case.
    pub fn new(nominal: &Case, spec: &SetSpec) -> Result<DispersionModel, CaseError> {
        let n_g = nominal.mission.geoid_undulation_m;
        let winds = rra::cape_canaveral_winds_2006()
            .and_then(|f| f.month(spec.month))
            .map_err(rra_error)?;
        let thermo = rra::cape_canaveral_thermo_2019()
            .and_then(|f| f.month(spec.month))
            .map_err(rra_error)?;
        let wind_h = &nominal.environment.wind.altitude_m;
        let atm_h = &nominal.environment.atmosphere.altitude_m;
        let d = &spec.dispersions;
        let wind_z: Vec<f64> = wind_h.iter().map(|h| h - n_g).collect();
        let atm_z: Vec<f64> = atm_h.iter().map(|h| h - n_g).collect();
        Ok(DispersionModel {
            wind: wind_z
                .iter()
                .map(|&z| wind_stats(winds.rows(), z))
                .collect(),
            thermo: atm_z
                .iter()
                .map(|&z| thermo_stats(thermo.rows(), z))
                .collect(),
            wind_factor: if d.wind.enabled {
                Some(Cholesky::matern32(wind_h, d.wind.correlation_length_m)?)
            } else {
                None
            },
            change_factor: if d.wind_change.enabled {
                Some(Cholesky::matern32(
                    wind_h,
                    d.wind_change.correlation_length_m,
                )?)
            } else {
                None
            },
            thermo_factor: if d.atmosphere.enabled {
                Some(Cholesky::matern32(
                    atm_h,
                    d.atmosphere.correlation_length_m,
                )?)
            } else {
                None
            },
        })
    }

    /// The design case, the flight case and the draw of case `index`.
    pub fn sample(&self, nominal: &Case, spec: &SetSpec, index: u32) -> (Case, Case, Draw) {
        let d = &spec.dispersions;
        let rng = |s: u64| Rng::for_case(spec.seed, u64::from(index), s);
        let factor = |r: &mut Rng, sd: f64| {
            r.truncated_normal(1.0, sd, 1.0 - TRUNCATE_SD * sd, 1.0 + TRUNCATE_SD * sd)
        };
        let mut case = nominal.clone();
        let mut draw = Draw {
            pmbt_f: nominal.environment.pmbt_f,
            srb_thrust_factor: 1.0,
            srb_burn_rate_factor: 1.0,
            core_thrust_factor: 1.0,
            core_flow_factor: 1.0,
            ignition_mass_offset_kg: 0.0,
            wind_deviation_rms_m_s: 0.0,
            wind_change_rms_m_s: 0.0,
        };

        if d.pmbt.enabled {
            let mut r = rng(stream::PMBT);
            draw.pmbt_f = r.truncated_normal(
                nominal.environment.pmbt_f,
                d.pmbt.sd_f,
                d.pmbt.min_f,
                d.pmbt.max_f,
            );
            case.environment.pmbt_f = draw.pmbt_f;
        }
        if d.srb.enabled {
            let mut r = rng(stream::SRB);
            draw.srb_thrust_factor = factor(&mut r, d.srb.thrust_sd_fraction);
            draw.srb_burn_rate_factor = factor(&mut r, d.srb.burn_rate_sd_fraction);
            let (ff, fb) = (draw.srb_thrust_factor, draw.srb_burn_rate_factor);
            let srb = &mut case.vehicle.srb;
            for t in srb
                .thrust_vac_n
                .time_s
                .iter_mut()
                .chain(srb.mass_flow_kg_s.time_s.iter_mut())
            {
                *t /= fb;
            }
            srb.thrust_vac_n
                .value
                .iter_mut()
                .for_each(|v| *v *= fb * ff);
            srb.mass_flow_kg_s.value.iter_mut().for_each(|v| *v *= fb);
        }
        if d.core.enabled {
            let mut r = rng(stream::CORE);
            draw.core_thrust_factor = factor(&mut r, d.core.thrust_sd_fraction);
            draw.core_flow_factor = factor(&mut r, d.core.flow_sd_fraction);
            let core = &mut case.vehicle.core;
            let (ft, fm) = (draw.core_thrust_factor, draw.core_flow_factor);
            core.thrust_vac_n.value.iter_mut().for_each(|v| *v *= ft);
            core.mass_flow_kg_s.value.iter_mut().for_each(|v| *v *= fm);
        }
        if d.liftoff_mass.enabled {
            let mut r = rng(stream::MASS);
            let sd = d.liftoff_mass.sd_kg;
            draw.ignition_mass_offset_kg =
                r.truncated_normal(0.0, sd, -TRUNCATE_SD * sd, TRUNCATE_SD * sd);
            case.vehicle.ignition_mass_kg += draw.ignition_mass_offset_kg;
        }
        if let Some(c) = &self.thermo_factor {
            let mut r = rng(stream::ATMOSPHERE);
            let t = c.draw(&mut r);
            let u = c.draw(&mut r);
            let atm = &mut case.environment.atmosphere;
            for (i, s) in self.thermo.iter().enumerate() {
                let dd = s.c * t[i] + (1.0 - s.c * s.c).sqrt() * u[i];
                let temperature = atm.temperature_k[i] * (1.0 + s.s_t * t[i]);
                let density = atm.density_kg_m3[i] * (1.0 + s.s_rho * dd);
                atm.temperature_k[i] = temperature;
                atm.density_kg_m3[i] = density;
                atm.pressure_pa[i] = density * R_AIR_J_KG_K * temperature;
            }
        }

        // Standardised wind processes of the design and of the later wind.
        let n = self.wind.len();
        let (a, b) = match &self.wind_factor {
            Some(c) => {
                let mut r = rng(stream::WIND);
                (c.draw(&mut r), c.draw(&mut r))
            }
            None => (vec![0.0; n], vec![0.0; n]),
        };
        let later = self.change_factor.as_ref().map(|c| {
            let mut r = rng(stream::WIND_CHANGE);
            let (ea, eb) = (c.draw(&mut r), c.draw(&mut r));
            let rho = d.wind_change.correlation();
            let q = (1.0 - rho * rho).sqrt();
            let a2: Vec<f64> = a.iter().zip(&ea).map(|(x, e)| rho * x + q * e).collect();
            let b2: Vec<f64> = b.iter().zip(&eb).map(|(x, e)| rho * x + q * e).collect();
            (a2, b2)
        });
        let mean = nominal.environment.wind.clone();
        let apply = |wind: &mut crate::models::case::WindCase, a: &[f64], b: &[f64]| {
            for (i, s) in self.wind.iter().enumerate() {
                let (east, north) = s.deviation(a[i], b[i]);
                wind.east_m_s[i] = mean.east_m_s[i] + east;
                wind.north_m_s[i] = mean.north_m_s[i] + north;
            }
        };
        if self.wind_factor.is_some() {
            apply(&mut case.environment.wind, &a, &b);
        }
        let mut flight = case.clone();
        if let Some((a2, b2)) = &later {
            apply(&mut flight.environment.wind, a2, b2);
        }
        draw.wind_deviation_rms_m_s = rms_difference(&mean, &case.environment.wind);
        draw.wind_change_rms_m_s = rms_difference(&case.environment.wind, &flight.environment.wind);

        let provenance = |which: &str| {
            serde_json::json!({
                "source": "monte carlo",
                "seed": spec.seed,
                "index": index,
                "month": spec.month,
                "wind": which,
            })
        };
        case.environment.provenance = Some(provenance("design"));
        flight.environment.provenance = Some(provenance(if later.is_some() {
            "second draw, the design wind's change over wind_change.hours"
        } else {
            "design (no change drawn)"
        }));
        (case, flight, draw)
    }
}

/// R.m.s. vector difference of two winds on the same axis, over nodes up
/// to [`RMS_TOP_M`].
pub(super) fn rms_difference(
    a: &crate::models::case::WindCase,
    b: &crate::models::case::WindCase,
) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for i in 0..a.altitude_m.len() {
        if a.altitude_m[i] > RMS_TOP_M {
            break;
        }
        let de = a.east_m_s[i] - b.east_m_s[i];
        let dn = a.north_m_s[i] - b.north_m_s[i];
        sum += de * de + dn * dn;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

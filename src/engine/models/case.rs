//! The case file (MODEL.md §12): one JSON document holding the vehicle, the
//! mission and the prepared environment. Every tool reads and writes this
//! shape. Readers refuse unknown fields (except inside `provenance`), so a
//! misspelt optional field never falls back to its default in silence.
//!
//! These are the wire types; [`crate::models::model::Model::from_case`]
//! validates them into the engine's typed model.

use serde::{Deserialize, Serialize};

use crate::error::CaseError;

/// A table over time since SRB ignition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeTable {
    /// Time since SRB ignition \[s\].
    pub time_s: Vec<f64>,
    /// Values.
    pub value: Vec<f64>,
}

/// A table over core throttle \[% of rated power level\].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrottleTable {
    /// Throttle \[%\].
    pub throttle_pct: Vec<f64>,
    /// Values.
    pub value: Vec<f64>,
}

/// A table over Mach number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MachTable {
    /// Mach number.
    pub mach: Vec<f64>,
    /// Values.
    pub value: Vec<f64>,
}

/// A table over altitude (ellipsoidal height) \[m\].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AltitudeTable {
    /// Height above the ellipsoid \[m\].
    pub altitude_m: Vec<f64>,
    /// Values.
    pub value: Vec<f64>,
}

/// Solid rocket boosters (per-booster quantities).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SrbCase {
    /// Number of boosters n_srb.
    pub count: u32,
    /// Nozzle exit area per booster \[m^2\].
    pub nozzle_exit_area_m2: f64,
    /// PMBT at which the thrust and flow tables are given \[deg F\].
    pub reference_pmbt_f: f64,
    /// Burn-rate sensitivity s in k = exp(s (T - T_ref)) \[1/deg F\].
    pub burn_rate_sensitivity_per_f: f64,
    /// Per-booster vacuum thrust at which the boosters separate \[N\].
    pub separation_thrust_n: f64,
    /// Per-booster vacuum thrust over time since ignition \[N\].
    pub thrust_vac_n: TimeTable,
    /// Per-booster mass flow over time since ignition \[kg/s\].
    pub mass_flow_kg_s: TimeTable,
}

/// Core stage engines (per-engine quantities).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoreCase {
    /// Number of engines n_eng.
    pub engine_count: u32,
    /// Nozzle exit area per engine \[m^2\].
    pub nozzle_exit_area_m2: f64,
    /// Maximum power level \[%\] (the engine-out throttle cap).
    pub max_throttle_pct: f64,
    /// Per-engine vacuum thrust over throttle \[N\].
    pub thrust_vac_n: ThrottleTable,
    /// Per-engine mass flow over throttle \[kg/s\].
    pub mass_flow_kg_s: ThrottleTable,
}

/// Aerodynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroCase {
    /// Axial force coefficient C_A over Mach.
    pub axial_force_coefficient: MachTable,
    /// Base force over altitude \[N\], positive = drag.
    pub base_force_n: AltitudeTable,
    /// Normal force slope C_N_alpha \[1/rad\], positive.
    pub normal_force_slope_per_rad: f64,
    /// Side force slope C_Y_beta \[1/rad\], positive.
    pub side_force_slope_per_rad: f64,
}

/// The vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleCase {
    /// Vehicle name.
    pub name: String,
    /// Mass at SRB ignition \[kg\].
    pub ignition_mass_kg: f64,
    /// Aerodynamic reference area S \[m^2\].
    pub reference_area_m2: f64,
    /// Boosters.
    pub srb: SrbCase,
    /// Core stage.
    pub core: CoreCase,
    /// Aerodynamics.
    pub aero: AeroCase,
}

/// Launch site (geodetic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchSiteCase {
    /// Geodetic latitude \[deg\].
    pub latitude_deg: f64,
    /// Longitude \[deg east\].
    pub longitude_deg: f64,
    /// Height of the vehicle reference point above the ellipsoid at liftoff \[m\].
    pub height_m: f64,
}

/// Targets at SRB separation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetsCase {
    /// Desired altitude rate hdot_d \[m/s\] (non-zero).
    pub altitude_rate_m_s: f64,
    /// Desired heading psi_d \[deg\] (non-zero).
    pub heading_deg: f64,
}

/// Cost weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsCase {
    /// Weight of the altitude-rate term.
    pub altitude_rate: f64,
    /// Weight of the heading term.
    pub heading: f64,
}

impl Default for WeightsCase {
    fn default() -> Self {
        WeightsCase {
            altitude_rate: 0.25,
            heading: 0.75,
        }
    }
}

/// A point (or step) in the design space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignPoint {
    /// Launch azimuth psi_L \[deg\].
    pub launch_azimuth_deg: f64,
    /// Initial pitchover rate thetadot \[deg/s\].
    pub pitch_rate_deg_s: f64,
}

/// Box bounds of the design space (a point on a bound is inside).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsCase {
    /// [lo, hi] of the launch azimuth \[deg\].
    pub launch_azimuth_deg: [f64; 2],
    /// [lo, hi] of the pitch rate \[deg/s\].
    pub pitch_rate_deg_s: [f64; 2],
}

/// Powell settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverCase {
    /// Relative function tolerance.
    pub ftol: f64,
    /// Absolute cost floor.
    pub cost_tolerance: f64,
    /// Iteration limit.
    pub max_iterations: u32,
}

impl Default for SolverCase {
    fn default() -> Self {
        SolverCase {
            ftol: 1e-10,
            cost_tolerance: 1e-14,
            max_iterations: 200,
        }
    }
}

/// Launch-slip yaw bias table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlipBiasCase {
    /// Launch slip \[min\], positive = after the reference time.
    pub slip_min: Vec<f64>,
    /// Yaw bias \[deg\].
    pub bias_deg: Vec<f64>,
}

/// Engine-out pitch I-Load coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineOutCase {
    /// c1 \[deg/ft\].
    pub c1_deg_per_ft: f64,
    /// c2 \[deg/ft^2\].
    pub c2_deg_per_ft2: f64,
}

/// Mean monthly profile (wind components and atmosphere) over ellipsoidal height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonthlyMeanCase {
    /// Height above the ellipsoid \[m\].
    pub altitude_m: Vec<f64>,
    /// Wind toward north \[m/s\].
    pub wind_north_m_s: Vec<f64>,
    /// Wind toward east \[m/s\].
    pub wind_east_m_s: Vec<f64>,
    /// Pressure \[Pa\].
    pub pressure_pa: Vec<f64>,
    /// Temperature \[K\].
    pub temperature_k: Vec<f64>,
}

fn default_step() -> f64 {
    0.02
}
fn default_blend_band() -> f64 {
    3000.0
}
fn is_default_weights(w: &WeightsCase) -> bool {
    *w == WeightsCase::default()
}

/// The mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionCase {
    /// Launch site.
    pub launch_site: LaunchSiteCase,
    /// Delta altitude at which the vehicle clears the tower \[m\].
    pub tower_clear_height_m: f64,
    /// Yaw during vertical rise psi_0 \[deg\].
    pub liftoff_yaw_deg: f64,
    /// Roll during vertical rise phi_0 \[deg\].
    pub liftoff_roll_deg: f64,
    /// Final roll command phi_cmd \[deg\].
    pub roll_command_deg: f64,
    /// Roll program time constant tau \[s\].
    pub roll_time_constant_s: f64,
    /// Ramp start t_1, since liftoff \[s\].
    pub ramp_start_s: f64,
    /// Gravity turn start t_2, since liftoff \[s\].
    pub gravity_turn_start_s: f64,
    /// Commanded core throttle over time since SRB ignition \[%\].
    pub throttle_pct: TimeTable,
    /// Targets at separation.
    pub targets: TargetsCase,
    /// Cost weights (default 0.25 / 0.75).
    #[serde(default, skip_serializing_if = "is_default_weights")]
    pub weights: WeightsCase,
    /// Initial guess of the design.
    pub initial_guess: DesignPoint,
    /// Initial Powell steps.
    pub initial_step: DesignPoint,
    /// Design-space bounds.
    pub bounds: BoundsCase,
    /// Powell settings (defaults as MODEL.md §6).
    #[serde(default)]
    pub solver: SolverCase,
    /// RK4 step h \[s\] (default 0.02; 1/h a whole number).
    #[serde(default = "default_step")]
    pub integration_step_s: f64,
    /// Wind ground-ramp height \[m\] (0 = off).
    #[serde(default)]
    pub wind_ground_ramp_m: f64,
    /// Launch-slip yaw bias (absent: every slip is refused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub launch_slip_yaw_bias: Option<SlipBiasCase>,
    /// Engine-out pitch I-Loads (default 0, 0).
    #[serde(default)]
    pub engine_out: EngineOutCase,
    /// Monthly mean profile (absent: USSA-76 with calm wind).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monthly_mean: Option<MonthlyMeanCase>,
    /// Blend fraction b toward the monthly mean below the balloon top.
    #[serde(default)]
    pub wind_blend_fraction: f64,
    /// Band thickness H above the balloon top \[m\].
    #[serde(default = "default_blend_band")]
    pub wind_blend_band_m: f64,
    /// Geoid undulation N_g at the site \[m\].
    #[serde(default)]
    pub geoid_undulation_m: f64,
}

/// Prepared atmosphere over ellipsoidal height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereCase {
    /// Height above the ellipsoid \[m\].
    pub altitude_m: Vec<f64>,
    /// Pressure \[Pa\].
    pub pressure_pa: Vec<f64>,
    /// Density \[kg/m^3\].
    pub density_kg_m3: Vec<f64>,
    /// Temperature \[K\].
    pub temperature_k: Vec<f64>,
}

/// Prepared wind over ellipsoidal height (direction the air moves toward).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindCase {
    /// Height above the ellipsoid \[m\].
    pub altitude_m: Vec<f64>,
    /// Toward north \[m/s\].
    pub north_m_s: Vec<f64>,
    /// Toward east \[m/s\].
    pub east_m_s: Vec<f64>,
}

/// The day's prepared environment (MODEL.md §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentCase {
    /// SRB propellant mean bulk temperature \[deg F\].
    pub pmbt_f: f64,
    /// Atmosphere.
    pub atmosphere: AtmosphereCase,
    /// Wind.
    pub wind: WindCase,
    /// Free-form record of where the data came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<serde_json::Value>,
}

/// A complete case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// The vehicle.
    pub vehicle: VehicleCase,
    /// The mission.
    pub mission: MissionCase,
    /// The prepared environment.
    pub environment: EnvironmentCase,
}

impl Case {
    /// Parse a case from JSON, naming the path of any bad or unknown field.
    pub fn from_json(text: &str) -> Result<Case, CaseError> {
        parse_json(text)
    }

    /// Pretty JSON.
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).expect("case types always serialize")
    }
}

/// Deserialize any engine JSON document, reporting the field path on error.
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, CaseError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        CaseError::Parse {
            path: if path == "." { String::new() } else { path },
            message: e.into_inner().to_string(),
        }
    })
}

//! The validated engine model built from a [`Case`] (MODEL.md §4, §5, §12).
//!
//! `Model::from_case` checks every case rule (field and rule named in the
//! error) and precomputes what depends on the case alone: the burn-rate
//! factor, liftoff time and mass, and the SRB separation time.

use super::aero::Aero;
use super::atmosphere::{Atmosphere, Wind};
use super::case::{Case, DesignPoint};
use super::propulsion::{Core, Liftoff, Pad, PreLiftoffThrottle, Srb};
use crate::error::CaseError;
use crate::geometry::frames::{Ecef, Eci, Launch, Rotation, Vector};
use crate::geometry::geodesy::{ned_rows, Geodetic};
use crate::table::Table1D;

/// Mission parameters the simulation uses, in engine units.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    /// Launch site.
    pub site: Geodetic,
    /// Tower clear height (delta altitude) \[m\].
    pub tower_clear_height_m: f64,
    /// psi_0 \[rad\].
    pub liftoff_yaw_rad: f64,
    /// phi_0 \[rad\].
    pub liftoff_roll_rad: f64,
    /// phi_cmd \[rad\].
    pub roll_command_rad: f64,
    /// Roll time constant \[s\].
    pub roll_time_constant_s: f64,
    /// t_1 since liftoff \[s\].
    pub ramp_start_s: f64,
    /// t_2 since liftoff \[s\].
    pub gravity_turn_start_s: f64,
    /// Throttle schedule over time since ignition \[%\].
    pub throttle_schedule: Table1D,
    /// RK4 step \[s\].
    pub step_s: f64,
    /// Steps per second (1/h, a whole number).
    pub steps_per_s: u32,
}

/// The validated model.
#[derive(Debug, Clone)]
pub struct Model {
    /// The case it was built from (kept for reports and adjustments).
    pub case: Case,
    /// Ignition mass \[kg\].
    pub ignition_mass_kg: f64,
    /// Boosters at the day's PMBT.
    pub srb: Srb,
    /// Core engines.
    pub core: Core,
    /// Aerodynamics.
    pub aero: Aero,
    /// Mission.
    pub mission: Mission,
    /// Atmosphere.
    pub atmosphere: Atmosphere,
    /// Wind.
    pub wind: Wind,
    /// Launch site position in ECEF (= ECI at liftoff) \[m\].
    pub site_ecef: Vector<Ecef>,
    /// ECI → L (L is the site NED at liftoff, when ECI = ECEF).
    pub eci_to_launch: Rotation<Eci, Launch>,
    /// Liftoff under the mission's throttle schedule.
    pub liftoff: Liftoff,
    /// SRB separation \[s since ignition\].
    pub separation_time_s: f64,
    /// Atmospheric pressure at the pad \[Pa\].
    pub pad_pressure_pa: f64,
}

fn finite(field: &str, v: f64) -> Result<f64, CaseError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CaseError::invalid(
            field,
            format!("must be finite (got {v})"),
        ))
    }
}

fn positive(field: &str, v: f64) -> Result<f64, CaseError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(CaseError::invalid(
            field,
            format!("must be finite and > 0 (got {v})"),
        ))
    }
}

fn non_negative(field: &str, v: f64) -> Result<f64, CaseError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(CaseError::invalid(
            field,
            format!("must be finite and >= 0 (got {v})"),
        ))
    }
}

fn table(field: &str, x: &[f64], y: &[f64], axis: &str) -> Result<Table1D, CaseError> {
    Table1D::new1(x, y, axis, "value").map_err(|e| CaseError::table(field, e))
}

fn non_negative_values(field: &str, t: &Table1D) -> Result<(), CaseError> {
    if let Some((i, v)) = t.values().iter().enumerate().find(|(_, v)| **v < 0.0) {
        return Err(CaseError::invalid(
            format!("{field}.value[{i}]"),
            format!("must be >= 0 (got {v})"),
        ));
    }
    Ok(())
}

/// Validate a monthly mean profile (MODEL.md §4 table rules: one finite,
/// strictly increasing axis, finite winds, positive pressure and
/// temperature) — the rules [`MonthlyMeanCase::validate`] states.
///
/// [`MonthlyMeanCase::validate`]: super::case::MonthlyMeanCase::validate
pub fn check_monthly_mean(mm: &super::case::MonthlyMeanCase) -> Result<(), CaseError> {
    mm.validate()
        .map_err(|e| CaseError::invalid("mission.monthly_mean", e.to_string()))
}

/// Check a design point's fields are finite.
pub fn check_design_point(field: &str, p: &DesignPoint) -> Result<(), CaseError> {
    finite(&format!("{field}.launch_azimuth_deg"), p.launch_azimuth_deg)?;
    finite(&format!("{field}.pitch_rate_deg_s"), p.pitch_rate_deg_s)?;
    Ok(())
}

/// 1/h as a whole number, to within 1e-9 relative (MODEL.md §5.4).
pub fn steps_per_second(step_s: f64) -> Result<u32, CaseError> {
    let field = "mission.integration_step_s";
    positive(field, step_s)?;
    let inv = 1.0 / step_s;
    let n = inv.round();
    if !(1.0..=1.0e6).contains(&n) || ((inv - n) / n).abs() > 1e-9 {
        return Err(CaseError::invalid(
            field,
            format!("1/h must be a whole number between 1 and 1e6 (got h = {step_s}, 1/h = {inv})"),
        ));
    }
    Ok(n as u32)
}

impl Model {
    /// Validate a case and build the model.
    pub fn from_case(case: &Case) -> Result<Model, CaseError> {
        let v = &case.vehicle;
        let m = &case.mission;
        let env = &case.environment;

        let ignition_mass_kg = positive("vehicle.ignition_mass_kg", v.ignition_mass_kg)?;
        let s_ref = positive("vehicle.reference_area_m2", v.reference_area_m2)?;

        // Boosters.
        let s = &v.srb;
        if s.count == 0 {
            return Err(CaseError::invalid("vehicle.srb.count", "must be >= 1"));
        }
        non_negative("vehicle.srb.nozzle_exit_area_m2", s.nozzle_exit_area_m2)?;
        finite("vehicle.srb.reference_pmbt_f", s.reference_pmbt_f)?;
        finite(
            "vehicle.srb.burn_rate_sensitivity_per_f",
            s.burn_rate_sensitivity_per_f,
        )?;
        positive("vehicle.srb.separation_thrust_n", s.separation_thrust_n)?;
        let thrust_ref = table(
            "vehicle.srb.thrust_vac_n",
            &s.thrust_vac_n.time_s,
            &s.thrust_vac_n.value,
            "time_s",
        )?;
        non_negative_values("vehicle.srb.thrust_vac_n", &thrust_ref)?;
        let flow_ref = table(
            "vehicle.srb.mass_flow_kg_s",
            &s.mass_flow_kg_s.time_s,
            &s.mass_flow_kg_s.value,
            "time_s",
        )?;
        non_negative_values("vehicle.srb.mass_flow_kg_s", &flow_ref)?;
        let pmbt_f = finite("environment.pmbt_f", env.pmbt_f)?;
        let k =
            Srb::burn_rate_factor_for(pmbt_f, s.reference_pmbt_f, s.burn_rate_sensitivity_per_f);
        if !(k.is_finite() && k > 0.0) {
            return Err(CaseError::invalid(
                "environment.pmbt_f",
                format!("burn-rate factor exp(s (T - T_ref)) = {k} is not usable"),
            ));
        }
        let srb = Srb::new(
            s.count,
            s.nozzle_exit_area_m2,
            s.separation_thrust_n,
            k,
            thrust_ref,
            flow_ref,
        );

        // Core.
        let c = &v.core;
        if c.engine_count == 0 {
            return Err(CaseError::invalid(
                "vehicle.core.engine_count",
                "must be >= 1",
            ));
        }
        non_negative("vehicle.core.nozzle_exit_area_m2", c.nozzle_exit_area_m2)?;
        positive("vehicle.core.max_throttle_pct", c.max_throttle_pct)?;
        let ct = table(
            "vehicle.core.thrust_vac_n",
            &c.thrust_vac_n.throttle_pct,
            &c.thrust_vac_n.value,
            "throttle_pct",
        )?;
        non_negative_values("vehicle.core.thrust_vac_n", &ct)?;
        let cf = table(
            "vehicle.core.mass_flow_kg_s",
            &c.mass_flow_kg_s.throttle_pct,
            &c.mass_flow_kg_s.value,
            "throttle_pct",
        )?;
        non_negative_values("vehicle.core.mass_flow_kg_s", &cf)?;
        let core = Core::new(
            c.engine_count,
            c.nozzle_exit_area_m2,
            c.max_throttle_pct,
            ct,
            cf,
        );

        // Aero.
        let a = &v.aero;
        let ca = table(
            "vehicle.aero.axial_force_coefficient",
            &a.axial_force_coefficient.mach,
            &a.axial_force_coefficient.value,
            "mach",
        )?;
        let base = table(
            "vehicle.aero.base_force_n",
            &a.base_force_n.altitude_m,
            &a.base_force_n.value,
            "altitude_m",
        )?;
        let cna = non_negative(
            "vehicle.aero.normal_force_slope_per_rad",
            a.normal_force_slope_per_rad,
        )?;
        let cyb = non_negative(
            "vehicle.aero.side_force_slope_per_rad",
            a.side_force_slope_per_rad,
        )?;
        let aero = Aero::new(s_ref, ca, base, cna, cyb);

        // Mission.
        let ls = &m.launch_site;
        let lat = finite("mission.launch_site.latitude_deg", ls.latitude_deg)?;
        if lat.abs() > 90.0 {
            return Err(CaseError::invalid(
                "mission.launch_site.latitude_deg",
                "must lie in [-90, 90]",
            ));
        }
        let lon = finite("mission.launch_site.longitude_deg", ls.longitude_deg)?;
        let h_lo = finite("mission.launch_site.height_m", ls.height_m)?;
        let site = Geodetic::from_degrees(lat, lon, h_lo);
        finite("mission.tower_clear_height_m", m.tower_clear_height_m)?;
        finite("mission.liftoff_yaw_deg", m.liftoff_yaw_deg)?;
        finite("mission.liftoff_roll_deg", m.liftoff_roll_deg)?;
        finite("mission.roll_command_deg", m.roll_command_deg)?;
        positive("mission.roll_time_constant_s", m.roll_time_constant_s)?;
        finite("mission.ramp_start_s", m.ramp_start_s)?;
        finite("mission.gravity_turn_start_s", m.gravity_turn_start_s)?;
        if m.gravity_turn_start_s <= m.ramp_start_s {
            return Err(CaseError::invalid(
                "mission.gravity_turn_start_s",
                format!(
                    "must exceed ramp_start_s (t_2 = {} s <= t_1 = {} s)",
                    m.gravity_turn_start_s, m.ramp_start_s
                ),
            ));
        }
        let throttle_schedule = table(
            "mission.throttle_pct",
            &m.throttle_pct.time_s,
            &m.throttle_pct.value,
            "time_s",
        )?;
        let hd = finite(
            "mission.targets.altitude_rate_m_s",
            m.targets.altitude_rate_m_s,
        )?;
        if hd == 0.0 {
            return Err(CaseError::invalid(
                "mission.targets.altitude_rate_m_s",
                "must be non-zero (it divides the cost)",
            ));
        }
        let pd = finite("mission.targets.heading_deg", m.targets.heading_deg)?;
        if pd == 0.0 {
            return Err(CaseError::invalid(
                "mission.targets.heading_deg",
                "must be non-zero (it divides the cost)",
            ));
        }
        non_negative("mission.weights.altitude_rate", m.weights.altitude_rate)?;
        non_negative("mission.weights.heading", m.weights.heading)?;
        check_design_point("mission.initial_guess", &m.initial_guess)?;
        check_design_point("mission.initial_step", &m.initial_step)?;
        if m.initial_step.launch_azimuth_deg == 0.0 {
            return Err(CaseError::invalid(
                "mission.initial_step.launch_azimuth_deg",
                "must be non-zero",
            ));
        }
        if m.initial_step.pitch_rate_deg_s == 0.0 {
            return Err(CaseError::invalid(
                "mission.initial_step.pitch_rate_deg_s",
                "must be non-zero",
            ));
        }
        for (name, b) in [
            (
                "mission.bounds.launch_azimuth_deg",
                m.bounds.launch_azimuth_deg,
            ),
            ("mission.bounds.pitch_rate_deg_s", m.bounds.pitch_rate_deg_s),
        ] {
            if !(b[0].is_finite() && b[1].is_finite() && b[0] <= b[1]) {
                return Err(CaseError::invalid(
                    name,
                    format!("must be finite [lo, hi] with lo <= hi (got {b:?})"),
                ));
            }
        }
        non_negative("mission.solver.ftol", m.solver.ftol)?;
        non_negative("mission.solver.cost_tolerance", m.solver.cost_tolerance)?;
        if m.solver.max_iterations == 0 {
            return Err(CaseError::invalid(
                "mission.solver.max_iterations",
                "must be >= 1",
            ));
        }
        let steps_per_s = steps_per_second(m.integration_step_s)?;
        if let Some(b) = &m.launch_slip_yaw_bias {
            Table1D::new1(&b.slip_min, &b.bias_deg, "slip_min", "bias_deg")
                .map_err(|e| CaseError::table("mission.launch_slip_yaw_bias", e))?;
        }
        finite(
            "mission.engine_out.c1_deg_per_ft",
            m.engine_out.c1_deg_per_ft,
        )?;
        finite(
            "mission.engine_out.c2_deg_per_ft2",
            m.engine_out.c2_deg_per_ft2,
        )?;
        if let Some(mm) = &m.monthly_mean {
            check_monthly_mean(mm)?;
        }
        let b = m.wind_blend_fraction;
        if !(b.is_finite() && (0.0..=1.0).contains(&b)) {
            return Err(CaseError::invalid(
                "mission.wind_blend_fraction",
                format!("must lie in [0, 1] (got {b})"),
            ));
        }
        non_negative("mission.wind_blend_band_m", m.wind_blend_band_m)?;
        finite("mission.geoid_undulation_m", m.geoid_undulation_m)?;

        let mission = Mission {
            site,
            tower_clear_height_m: m.tower_clear_height_m,
            liftoff_yaw_rad: m.liftoff_yaw_deg.to_radians(),
            liftoff_roll_rad: m.liftoff_roll_deg.to_radians(),
            roll_command_rad: m.roll_command_deg.to_radians(),
            roll_time_constant_s: m.roll_time_constant_s,
            ramp_start_s: m.ramp_start_s,
            gravity_turn_start_s: m.gravity_turn_start_s,
            throttle_schedule,
            step_s: m.integration_step_s,
            steps_per_s,
        };

        // Environment.
        let at = &env.atmosphere;
        let atmosphere = Atmosphere::new(
            "environment.atmosphere",
            &at.altitude_m,
            &at.pressure_pa,
            &at.density_kg_m3,
            &at.temperature_k,
        )?;
        let w = &env.wind;
        let wind = Wind::new(
            "environment.wind",
            &w.altitude_m,
            &w.north_m_s,
            &w.east_m_s,
            m.wind_ground_ramp_m,
        )?;

        // Derived: liftoff and separation.
        let pad_air = atmosphere.at(h_lo).map_err(|_| {
            CaseError::invalid(
                "environment.atmosphere.altitude_m",
                format!("must cover the launch site height {h_lo} m"),
            )
        })?;
        let pad = Pad::new(
            &srb,
            &core,
            PreLiftoffThrottle::Schedule(&mission.throttle_schedule),
            pad_air.pressure_pa,
            ignition_mass_kg,
        );
        let liftoff = pad.liftoff()?;
        let separation_time_s = srb.separation_time_s(liftoff.time_s)?;
        if liftoff.time_s + m.gravity_turn_start_s >= separation_time_s {
            return Err(CaseError::invalid(
                "mission.gravity_turn_start_s",
                format!(
                    "gravity turn start must come before SRB separation (t_lo + t_2 = {:.3} s >= t_sep = {:.3} s)",
                    liftoff.time_s + m.gravity_turn_start_s,
                    separation_time_s
                ),
            ));
        }

        let site_ecef = site.to_ecef();
        let eci_to_launch = ned_rows::<Launch>(site.latitude_rad, site.longitude_rad);
        Ok(Model {
            case: case.clone(),
            ignition_mass_kg,
            srb,
            core,
            aero,
            mission,
            atmosphere,
            wind,
            site_ecef,
            eci_to_launch: eci_to_launch.retag(),
            liftoff,
            separation_time_s,
            pad_pressure_pa: pad_air.pressure_pa,
        })
    }
}

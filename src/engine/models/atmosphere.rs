//! The prepared atmosphere and wind tables (MODEL.md §4). Both must cover
//! the whole flight: a query outside them is a run failure.

use std::cell::Cell;

use crate::constants::{GAMMA_AIR, R_AIR_J_KG_K};
use crate::error::{CaseError, FailureCause};
use crate::table::Table;

/// Air properties at one altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirState {
    /// Pressure \[Pa\].
    pub pressure_pa: f64,
    /// Density \[kg/m^3\].
    pub density_kg_m3: f64,
    /// Temperature \[K\].
    pub temperature_k: f64,
}

impl AirState {
    /// Speed of sound a_s = sqrt(gamma R T) \[m/s\].
    pub fn speed_of_sound_m_s(&self) -> f64 {
        (GAMMA_AIR * R_AIR_J_KG_K * self.temperature_k).sqrt()
    }
}

/// Pressure, density and temperature over ellipsoidal height.
#[derive(Debug, Clone, PartialEq)]
pub struct Atmosphere {
    table: Table<3>,
}

impl Atmosphere {
    /// Validate: finite, strictly increasing altitudes, positive p, rho, T.
    /// `field` is the case path used in errors (e.g. `environment.atmosphere`).
    pub fn new(
        field: &str,
        altitude_m: &[f64],
        pressure_pa: &[f64],
        density_kg_m3: &[f64],
        temperature_k: &[f64],
    ) -> Result<Self, CaseError> {
        let table = Table::new(
            altitude_m,
            [pressure_pa, density_kg_m3, temperature_k],
            "altitude_m",
            ["pressure_pa", "density_kg_m3", "temperature_k"],
        )
        .map_err(|e| CaseError::table(field, e))?;
        for (name, col) in [
            ("pressure_pa", pressure_pa),
            ("density_kg_m3", density_kg_m3),
            ("temperature_k", temperature_k),
        ] {
            if let Some(i) = col.iter().position(|&v| v <= 0.0) {
                return Err(CaseError::invalid(
                    format!("{field}.{name}[{i}]"),
                    format!("must be positive (got {})", col[i]),
                ));
            }
        }
        Ok(Atmosphere { table })
    }

    /// Air at `altitude_m`, or the run failure for leaving the table.
    #[inline]
    pub fn at(&self, altitude_m: f64) -> Result<AirState, FailureCause> {
        self.at_hinted(altitude_m, &Cell::new(0))
    }

    /// [`Atmosphere::at`] with a caller-held table hint.
    #[inline(always)]
    pub fn at_hinted(&self, altitude_m: f64, hint: &Cell<usize>) -> Result<AirState, FailureCause> {
        match self.table.eval_covering_hinted(altitude_m, hint) {
            Some([p, rho, t]) => Ok(AirState {
                pressure_pa: p,
                density_kg_m3: rho,
                temperature_k: t,
            }),
            None => Err(FailureCause::LeftAtmosphere {
                altitude_m,
                min_m: self.table.x_min(),
                max_m: self.table.x_max(),
            }),
        }
    }

    /// The underlying table (altitude; p, rho, T).
    pub fn table(&self) -> &Table<3> {
        &self.table
    }
}

/// Horizontal wind over ellipsoidal height, toward north and east \[m/s\],
/// with the optional ground ramp.
#[derive(Debug, Clone, PartialEq)]
pub struct Wind {
    table: Table<2>,
    ground_ramp_m: f64,
}

impl Wind {
    /// Validate the table. `ground_ramp_m` must be >= 0 (0 disables the ramp).
    pub fn new(
        field: &str,
        altitude_m: &[f64],
        north_m_s: &[f64],
        east_m_s: &[f64],
        ground_ramp_m: f64,
    ) -> Result<Self, CaseError> {
        let table = Table::new(
            altitude_m,
            [north_m_s, east_m_s],
            "altitude_m",
            ["north_m_s", "east_m_s"],
        )
        .map_err(|e| CaseError::table(field, e))?;
        if !(ground_ramp_m.is_finite() && ground_ramp_m >= 0.0) {
            return Err(CaseError::invalid(
                "mission.wind_ground_ramp_m",
                format!("must be finite and >= 0 (got {ground_ramp_m})"),
            ));
        }
        Ok(Wind {
            table,
            ground_ramp_m,
        })
    }

    /// (north, east) wind at `altitude_m`; below the ramp top (`dh_m` <
    /// ground_ramp_m) scaled by max(0, dh)/ground_ramp_m.
    #[inline]
    pub fn at(&self, altitude_m: f64, dh_m: f64) -> Result<[f64; 2], FailureCause> {
        self.at_hinted(altitude_m, dh_m, &Cell::new(0))
    }

    /// [`Wind::at`] with a caller-held table hint.
    #[inline(always)]
    pub fn at_hinted(
        &self,
        altitude_m: f64,
        dh_m: f64,
        hint: &Cell<usize>,
    ) -> Result<[f64; 2], FailureCause> {
        let Some([n, e]) = self.table.eval_covering_hinted(altitude_m, hint) else {
            return Err(FailureCause::LeftWind {
                altitude_m,
                min_m: self.table.x_min(),
                max_m: self.table.x_max(),
            });
        };
        if self.ground_ramp_m > 0.0 && dh_m < self.ground_ramp_m {
            let s = dh_m.max(0.0) / self.ground_ramp_m;
            Ok([n * s, e * s])
        } else {
            Ok([n, e])
        }
    }

    /// The underlying table (altitude; north, east).
    pub fn table(&self) -> &Table<2> {
        &self.table
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn speed_of_sound_at_sea_level() {
        // USSA-76 sea level: 288.15 K -> 340.294 m/s (published).
        let a = AirState {
            pressure_pa: 101325.0,
            density_kg_m3: 1.225,
            temperature_k: 288.15,
        };
        assert_abs_diff_eq!(a.speed_of_sound_m_s(), 340.294, epsilon = 1e-3);
    }

    #[test]
    #[allow(clippy::float_cmp)] // exact zeros and pass-through values
    fn wind_ground_ramp() {
        let w = Wind::new("w", &[0.0, 1000.0], &[10.0, 10.0], &[-4.0, -4.0], 100.0).unwrap();
        assert_eq!(w.at(10.0, 0.0).unwrap(), [0.0, 0.0]);
        assert_eq!(w.at(10.0, -3.0).unwrap(), [0.0, 0.0]);
        let [n, e] = w.at(60.0, 50.0).unwrap();
        assert_abs_diff_eq!(n, 5.0, epsilon = 1e-12);
        assert_abs_diff_eq!(e, -2.0, epsilon = 1e-12);
        assert_eq!(w.at(500.0, 100.0).unwrap(), [10.0, -4.0]);
        let off = Wind::new("w", &[0.0, 1000.0], &[10.0, 10.0], &[0.0, 0.0], 0.0).unwrap();
        assert_eq!(off.at(1.0, 0.0).unwrap(), [10.0, 0.0]);
    }

    #[test]
    fn leaving_the_tables_is_a_run_failure() {
        let a = Atmosphere::new("a", &[0.0, 10.0], &[1.0, 1.0], &[1.0, 1.0], &[1.0, 1.0]).unwrap();
        assert!(matches!(
            a.at(10.5),
            Err(FailureCause::LeftAtmosphere { .. })
        ));
        let w = Wind::new("w", &[0.0, 10.0], &[1.0, 1.0], &[1.0, 1.0], 0.0).unwrap();
        assert!(matches!(
            w.at(-0.5, 0.0),
            Err(FailureCause::LeftWind { .. })
        ));
    }

    #[test]
    fn non_positive_air_is_refused() {
        let e = Atmosphere::new(
            "environment.atmosphere",
            &[0.0, 10.0],
            &[1.0, 0.0],
            &[1.0, 1.0],
            &[1.0, 1.0],
        )
        .unwrap_err();
        assert_eq!(e.field(), "environment.atmosphere.pressure_pa[1]");
    }
}

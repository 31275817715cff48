//! Axial and lateral aerodynamics (MODEL.md §4).

use std::cell::Cell;

use crate::table::Table1D;

/// Aerodynamic model: C_A(M), base force F_base(h), C_N_alpha, C_Y_beta.
#[derive(Debug, Clone, PartialEq)]
pub struct Aero {
    /// Reference area S \[m^2\].
    pub reference_area_m2: f64,
    axial: Table1D,
    base: Table1D,
    /// C_N_alpha \[1/rad\].
    pub normal_force_slope_per_rad: f64,
    /// C_Y_beta \[1/rad\].
    pub side_force_slope_per_rad: f64,
}

impl Aero {
    /// Build from validated tables.
    pub fn new(
        reference_area_m2: f64,
        axial: Table1D,
        base: Table1D,
        cn_alpha: f64,
        cy_beta: f64,
    ) -> Self {
        Aero {
            reference_area_m2,
            axial,
            base,
            normal_force_slope_per_rad: cn_alpha,
            side_force_slope_per_rad: cy_beta,
        }
    }

    /// Body-axis aerodynamic force \[N\]:
    /// F_x = -(q S C_A(M) + F_base(h)), F_y = -q S C_Ybeta beta, F_z = -q S C_Nalpha alpha.
    #[inline]
    pub fn body_force_n(
        &self,
        q_pa: f64,
        mach: f64,
        alpha_rad: f64,
        beta_rad: f64,
        altitude_m: f64,
    ) -> [f64; 3] {
        self.body_force_hinted(
            q_pa,
            mach,
            alpha_rad,
            beta_rad,
            altitude_m,
            &[Cell::new(0), Cell::new(0)],
        )
    }

    /// [`Aero::body_force_n`] with caller-held hints for the C_A and base tables.
    #[inline]
    pub fn body_force_hinted(
        &self,
        q_pa: f64,
        mach: f64,
        alpha_rad: f64,
        beta_rad: f64,
        altitude_m: f64,
        hints: &[Cell<usize>; 2],
    ) -> [f64; 3] {
        let base_n = self.base_force_hinted(altitude_m, &hints[1]);
        self.body_force_with_base(q_pa, mach, alpha_rad, beta_rad, base_n, &hints[0])
    }

    /// The base force F_base(h) \[N\] with a caller-held table hint: the
    /// part of [`Aero::body_force_n`] that depends on altitude alone.
    #[inline(always)]
    pub fn base_force_hinted(&self, altitude_m: f64, hint: &Cell<usize>) -> f64 {
        self.base.eval_hinted(altitude_m, hint)[0]
    }

    /// [`Aero::body_force_n`] given the base force already looked up
    /// ([`Aero::base_force_hinted`]); `hint` is the C_A table's.
    #[inline(always)]
    pub fn body_force_with_base(
        &self,
        q_pa: f64,
        mach: f64,
        alpha_rad: f64,
        beta_rad: f64,
        base_n: f64,
        hint: &Cell<usize>,
    ) -> [f64; 3] {
        let qs = q_pa * self.reference_area_m2;
        [
            -(qs * self.axial.eval_hinted(mach, hint)[0] + base_n),
            -qs * self.side_force_slope_per_rad * beta_rad,
            -qs * self.normal_force_slope_per_rad * alpha_rad,
        ]
    }
}

/// Air-relative angles from the body-axis air velocity (u, v, w):
/// alpha = atan2(w, u), beta = asin(v / V), alpha_t = acos(u / V), all zero at V = 0.
#[inline]
pub fn air_angles(u: f64, v: f64, w: f64) -> (f64, f64, f64, f64) {
    let speed = (u * u + v * v + w * w).sqrt();
    if speed == 0.0 {
        return (0.0, 0.0, 0.0, 0.0);
    }
    let alpha = w.atan2(u);
    let beta = (v / speed).clamp(-1.0, 1.0).asin();
    let alpha_t = (u / speed).clamp(-1.0, 1.0).acos();
    (speed, alpha, beta, alpha_t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn angles_of_simple_flows() {
        let (v, a, b, at) = air_angles(1.0, 0.0, 1.0);
        assert_abs_diff_eq!(v, 2f64.sqrt(), epsilon = 1e-15);
        assert_abs_diff_eq!(a, std::f64::consts::FRAC_PI_4, epsilon = 1e-15);
        assert_abs_diff_eq!(b, 0.0);
        assert_abs_diff_eq!(at, std::f64::consts::FRAC_PI_4, epsilon = 1e-15);
        let (_, a, b, at) = air_angles(1.0, 1.0, 0.0);
        assert_abs_diff_eq!(a, 0.0);
        assert_abs_diff_eq!(b, std::f64::consts::FRAC_PI_4, epsilon = 1e-15);
        assert_abs_diff_eq!(at, std::f64::consts::FRAC_PI_4, epsilon = 1e-15);
        assert_eq!(air_angles(0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn forces_oppose_the_angles() {
        let t = |v: f64| Table1D::new1(&[0.0], &[v], "x", "y").unwrap();
        let aero = Aero::new(10.0, t(0.5), t(100.0), 2.0, 3.0);
        let f = aero.body_force_n(1000.0, 1.2, 0.1, -0.2, 5000.0);
        assert_abs_diff_eq!(f[0], -(1000.0 * 10.0 * 0.5 + 100.0), epsilon = 1e-9);
        assert_abs_diff_eq!(f[1], 1000.0 * 10.0 * 3.0 * 0.2, epsilon = 1e-9);
        assert_abs_diff_eq!(f[2], -1000.0 * 10.0 * 2.0 * 0.1, epsilon = 1e-9);
    }
}

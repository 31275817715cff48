//! J2 gravity in ECI (MODEL.md §3).

use super::frames::{Eci, Vector};
use crate::constants::{J2, MU_M3_S2, WGS84_A_M};

/// Gravitational acceleration with the J2 term, reference radius a.
///
/// g_x = -mu x / r^3 [1 + 1.5 J2 (R/r)^2 (1 - 5 z^2/r^2)], g_y alike,
/// g_z = -mu z / r^3 [1 + 1.5 J2 (R/r)^2 (3 - 5 z^2/r^2)].
pub fn j2_gravity(r: &Vector<Eci>) -> Vector<Eci> {
    gravity_with_j2(r, J2)
}

/// The same field with an arbitrary J2 (0 gives two-body gravity); used by
/// the tests to check the integrator against two-body invariants.
pub fn gravity_with_j2(r: &Vector<Eci>, j2: f64) -> Vector<Eci> {
    let (x, y, z) = (r.c(0), r.c(1), r.c(2));
    let r2 = x * x + y * y + z * z;
    let rn = r2.sqrt();
    let mu_r3 = MU_M3_S2 / (r2 * rn);
    let k = 1.5 * j2 * WGS84_A_M * WGS84_A_M / r2;
    let z2r2 = z * z / r2;
    let fxy = -mu_r3 * (1.0 + k * (1.0 - 5.0 * z2r2));
    let fz = -mu_r3 * (1.0 + k * (3.0 - 5.0 * z2r2));
    Vector::new(fxy * x, fxy * y, fz * z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    // Hand computation: at the equator (z = 0, r = a)
    //   |g| = mu/a^2 (1 + 1.5 J2) = 9.798284 * 1.001623940 = 9.814196 m/s^2.
    // At the pole (r = b = 6356752.3142 m, z = r)
    //   |g| = mu/b^2 (1 + 1.5 J2 (a/b)^2 (3 - 5)) = 9.864258 * (1 - 3 J2 (a/b)^2)
    //       = 9.864258 * 0.996729... = 9.832 m/s^2.
    // These are attraction only (no centrifugal term), so they differ from
    // the normal gravity formula's 9.780/9.832 by the rotation part at the equator.
    #[test]
    fn equator_magnitude() {
        let a = WGS84_A_M;
        let g = j2_gravity(&Vector::new(a, 0.0, 0.0));
        let expected = MU_M3_S2 / (a * a) * (1.0 + 1.5 * J2);
        assert_relative_eq!(g.norm(), expected, max_relative = 1e-14);
        assert_relative_eq!(g.norm(), 9.814_196, max_relative = 1e-6);
        assert!(g.c(0) < 0.0);
    }

    #[test]
    fn pole_magnitude() {
        let a = WGS84_A_M;
        let b = a * (1.0 - crate::constants::WGS84_F);
        let g = j2_gravity(&Vector::new(0.0, 0.0, b));
        let expected = MU_M3_S2 / (b * b) * (1.0 - 3.0 * J2 * (a / b).powi(2));
        assert_relative_eq!(g.norm(), expected, max_relative = 1e-14);
        assert_relative_eq!(g.norm(), 9.832_1, max_relative = 2e-5);
        assert_relative_eq!(g.c(0), 0.0);
    }

    #[test]
    fn j2_off_is_inverse_square() {
        let r = Vector::<Eci>::new(3.0e6, -4.0e6, 5.0e6);
        let g = gravity_with_j2(&r, 0.0);
        let rn = r.norm();
        assert_relative_eq!(g.norm(), MU_M3_S2 / (rn * rn), max_relative = 1e-14);
    }
}

//! WGS-84 geodesy (MODEL.md §3): geodetic ↔ ECEF and the local NED triad.

use super::frames::{Ecef, Rotation, Vector};
use crate::constants::{WGS84_A_M, WGS84_E2, WGS84_F};

/// A geodetic position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude phi \[rad\].
    pub latitude_rad: f64,
    /// Longitude lambda \[rad\].
    pub longitude_rad: f64,
    /// Height above the WGS-84 ellipsoid \[m\].
    pub height_m: f64,
}

impl Geodetic {
    /// Build from degrees and metres.
    pub fn from_degrees(latitude_deg: f64, longitude_deg: f64, height_m: f64) -> Self {
        Geodetic {
            latitude_rad: latitude_deg.to_radians(),
            longitude_rad: longitude_deg.to_radians(),
            height_m,
        }
    }

    /// Geodetic → ECEF with N(phi) = a / sqrt(1 - e^2 sin^2 phi).
    pub fn to_ecef(&self) -> Vector<Ecef> {
        let (sl, cl) = self.latitude_rad.sin_cos();
        let (so, co) = self.longitude_rad.sin_cos();
        let n = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
        Vector::new(
            (n + self.height_m) * cl * co,
            (n + self.height_m) * cl * so,
            (n * (1.0 - WGS84_E2) + self.height_m) * sl,
        )
    }

    /// ECEF → geodetic by Bowring's parametric-latitude iteration (see
    /// [`GeodeticTrig::from_ecef`]).
    pub fn from_ecef(r: &Vector<Ecef>) -> Geodetic {
        let g = GeodeticTrig::from_ecef(r);
        Geodetic {
            latitude_rad: g.sin_lat.atan2(g.cos_lat),
            longitude_rad: r.c(1).atan2(r.c(0)),
            height_m: g.height_m,
        }
    }

    /// The rotation ECEF → local NED at this point. Its rows are the N, E, D
    /// unit vectors of MODEL.md §2 expressed in ECEF.
    pub fn ecef_to_ned(&self) -> Rotation<Ecef, super::frames::Ned> {
        ned_rows(self.latitude_rad, self.longitude_rad)
    }
}

/// A geodetic position held as the sines and cosines of latitude and
/// longitude: what the simulation needs (height, and the NED triad for the
/// wind), computed without any trigonometric call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeodeticTrig {
    /// sin(phi).
    pub sin_lat: f64,
    /// cos(phi).
    pub cos_lat: f64,
    /// sin(lambda).
    pub sin_lon: f64,
    /// cos(lambda).
    pub cos_lon: f64,
    /// Height above the ellipsoid \[m\].
    pub height_m: f64,
}

impl GeodeticTrig {
    /// ECEF → geodetic by Bowring's method: start from the parametric
    /// latitude beta (tan beta = a z / (b p)), then twice
    /// tan phi = (z + e'^2 b sin^3 beta) / (p - e^2 a cos^3 beta) and
    /// tan beta = (1 - f) tan phi, carrying (sin, cos) pairs normalised
    /// algebraically. Two iterations give height errors far below 1 mm and
    /// latitude errors below 1e-11 rad from -10 km to 1000 km (checked
    /// against the forward formula in the tests; MODEL.md §3 asks 1 mm and
    /// 1e-9 rad). Height along the normal h = p cos phi + z sin phi - a^2/N
    /// is well-conditioned at every latitude.
    #[inline]
    pub fn from_ecef(r: &Vector<Ecef>) -> GeodeticTrig {
        let (x, y, z) = (r.c(0), r.c(1), r.c(2));
        let a = WGS84_A_M;
        let b = a * (1.0 - WGS84_F);
        let ep2 = WGS84_E2 / (1.0 - WGS84_E2);
        let p = (x * x + y * y).sqrt();
        let (sin_lon, cos_lon) = if p > 0.0 { (y / p, x / p) } else { (0.0, 1.0) };
        let norm = |s: f64, c: f64| {
            let n = (s * s + c * c).sqrt();
            (s / n, c / n)
        };
        let (mut sb, mut cb) = norm(a * z, b * p);
        let (mut sl, mut cl) = (sb, cb);
        for _ in 0..2 {
            (sl, cl) = norm(z + ep2 * b * sb * sb * sb, p - WGS84_E2 * a * cb * cb * cb);
            (sb, cb) = norm((1.0 - WGS84_F) * sl, cl);
        }
        let n = a / (1.0 - WGS84_E2 * sl * sl).sqrt();
        GeodeticTrig {
            sin_lat: sl,
            cos_lat: cl,
            sin_lon,
            cos_lon,
            height_m: p * cl + z * sl - a * a / n,
        }
    }

    /// Rows N, E, D (MODEL.md §2) of the local NED triad in ECEF.
    #[inline]
    pub fn ned_rows<T>(&self) -> Rotation<Ecef, T> {
        let (sl, cl, so, co) = (self.sin_lat, self.cos_lat, self.sin_lon, self.cos_lon);
        Rotation::from_rows([
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ])
    }

    /// The horizontal vector N w_n + E w_e of the local NED triad, in ECEF
    /// (the wind of MODEL.md §4); the same sums as `ned_rows` rows 0 and 1
    /// scaled and added.
    #[inline(always)]
    pub fn horizontal_in_ecef(&self, north: f64, east: f64) -> Vector<Ecef> {
        let (sl, cl, so, co) = (self.sin_lat, self.cos_lat, self.sin_lon, self.cos_lon);
        Vector::new(
            -sl * co * north + -so * east,
            -sl * so * north + co * east,
            cl * north + 0.0 * east,
        )
    }
}

/// Rows N, E, D of MODEL.md §2 for any NED-like target frame.
pub fn ned_rows<T>(latitude_rad: f64, longitude_rad: f64) -> Rotation<Ecef, T> {
    let (sl, cl) = latitude_rad.sin_cos();
    let (so, co) = longitude_rad.sin_cos();
    Rotation::from_rows([
        [-sl * co, -sl * so, cl],
        [-so, co, 0.0],
        [-cl * co, -cl * so, -sl],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;
    use rstest::rstest;

    /// Known points: the equator/prime meridian sits at (a, 0, 0); the pole
    /// at z = b = a (1 - f) = 6356752.314245 m (WGS-84 defining values).
    #[rstest]
    #[case(0.0, 0.0, 0.0, [6378137.0, 0.0, 0.0])]
    #[case(0.0, 90.0, 0.0, [0.0, 6378137.0, 0.0])]
    #[case(90.0, 0.0, 0.0, [0.0, 0.0, 6356752.314245179])]
    #[case(-90.0, 0.0, 1000.0, [0.0, 0.0, -6357752.314245179])]
    #[case(0.0, 180.0, 100.0, [-6378237.0, 0.0, 0.0])]
    fn known_points(#[case] lat: f64, #[case] lon: f64, #[case] h: f64, #[case] xyz: [f64; 3]) {
        let r = Geodetic::from_degrees(lat, lon, h).to_ecef();
        for (i, &expected) in xyz.iter().enumerate() {
            assert_abs_diff_eq!(r.c(i), expected, epsilon = 1e-6);
        }
    }

    #[test]
    fn launch_site_published_radius() {
        // LC-39B at 28.62722 N: the WGS-84 geocentric radius at that geodetic
        // latitude, from r^2 = ((a^2 cos)^2 + (b^2 sin)^2)/((a cos)^2 + (b sin)^2),
        // a second formula independent of the N(phi) one.
        let lat = 28.62722f64.to_radians();
        let a = WGS84_A_M;
        let b = a * (1.0 - WGS84_F);
        let (s, c) = lat.sin_cos();
        let r2 = ((a * a * c).powi(2) + (b * b * s).powi(2)) / ((a * c).powi(2) + (b * s).powi(2));
        let r = Geodetic::from_degrees(28.62722, -80.62083, 0.0).to_ecef();
        assert_abs_diff_eq!(r.norm(), r2.sqrt(), epsilon = 1e-6);
    }

    proptest! {
        /// Geodetic -> ECEF -> geodetic to 0.1 mm and 1e-11 rad (the model
        /// asks for 1 mm and 1e-9 rad) from -10 km to 1000 km.
        #[test]
        fn round_trip(lat in -89.999f64..89.999, lon in -180.0f64..180.0, h in -10_000.0f64..1.0e6) {
            let g = Geodetic::from_degrees(lat, lon, h);
            let back = Geodetic::from_ecef(&g.to_ecef());
            prop_assert!((back.height_m - h).abs() < 1e-4, "dh {}", back.height_m - h);
            prop_assert!((back.latitude_rad - g.latitude_rad).abs() < 1e-11);
            let dlon = (back.longitude_rad - g.longitude_rad + std::f64::consts::PI)
                .rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            prop_assert!(dlon.abs() < 1e-11);
        }

        /// NED rows are orthonormal and D points toward decreasing height.
        #[test]
        fn ned_is_orthonormal_and_down_is_down(lat in -89.0f64..89.0, lon in -180.0f64..180.0) {
            let g = Geodetic::from_degrees(lat, lon, 0.0);
            let m = g.ecef_to_ned();
            let p = m.inverse().then(&m);
            for i in 0..3 { for j in 0..3 {
                let e = if i == j { 1.0 } else { 0.0 };
                prop_assert!((p.at(i, j) - e).abs() < 1e-14);
            }}
            let step = m.row(2) * 10.0;
            let lower = Geodetic::from_ecef(&(g.to_ecef() + step));
            prop_assert!((lower.height_m + 10.0).abs() < 1e-6);
        }
    }
}

//! Reference frames of MODEL.md §2, carried in the type of every vector and
//! rotation so that a frame mix-up does not compile.
//!
//! - [`Eci`]: inertial, coincident with ECEF at liftoff.
//! - [`Ecef`]: WGS-84 Earth-fixed.
//! - [`Launch`] (L): geodetic NED of the launch site at liftoff, frozen in
//!   inertial space; Chi Table attitudes are Euler angles from L.
//! - [`Ned`]: geodetic NED at the vehicle's current position.
//! - [`Body`]: x forward along the core, y toward the right booster.
//!
//! `Rotation<A, B>` maps coordinates in A to coordinates in B (a direction
//! cosine matrix C_BA); `Rotation<A, B> * Vector<A> = Vector<B>`.

use std::marker::PhantomData;
use std::ops::{Add, Mul, Neg, Sub};

use super::linalg::{Mat3, Vec3};

macro_rules! frame {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub struct $name;
    };
}
frame!(
    /// Earth-centred inertial, coincident with ECEF at liftoff.
    Eci
);
frame!(
    /// WGS-84 Earth-centred Earth-fixed.
    Ecef
);
frame!(
    /// Launch frame L: launch-site NED at liftoff, frozen inertially.
    Launch
);
frame!(
    /// Local geodetic north-east-down at the vehicle.
    Ned
);
frame!(
    /// Vehicle body axes.
    Body
);

/// A 3-vector resolved in frame `F`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vector<F> {
    /// The components in frame `F`.
    pub v: Vec3,
    _f: PhantomData<F>,
}

impl<F> Vector<F> {
    /// Wrap components known to be in frame `F`.
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Vector {
            v: Vec3::new(x, y, z),
            _f: PhantomData,
        }
    }
    /// Wrap a raw vector known to be in frame `F`.
    pub const fn from_vec3(v: Vec3) -> Self {
        Vector { v, _f: PhantomData }
    }
    /// Euclidean norm.
    pub fn norm(&self) -> f64 {
        self.v.norm()
    }
    /// Dot product with a vector of the same frame.
    pub fn dot(&self, o: &Vector<F>) -> f64 {
        self.v.dot(&o.v)
    }
    /// Cross product with a vector of the same frame.
    pub fn cross(&self, o: &Vector<F>) -> Vector<F> {
        Vector::from_vec3(self.v.cross(&o.v))
    }
    /// Component i.
    pub fn c(&self, i: usize) -> f64 {
        self.v.0[i]
    }
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.v.is_finite()
    }
}

impl<F> Add for Vector<F> {
    type Output = Vector<F>;
    fn add(self, o: Self) -> Self {
        Vector::from_vec3(self.v + o.v)
    }
}
impl<F> Sub for Vector<F> {
    type Output = Vector<F>;
    fn sub(self, o: Self) -> Self {
        Vector::from_vec3(self.v - o.v)
    }
}
impl<F> Neg for Vector<F> {
    type Output = Vector<F>;
    fn neg(self) -> Self {
        Vector::from_vec3(-self.v)
    }
}
impl<F> Mul<f64> for Vector<F> {
    type Output = Vector<F>;
    fn mul(self, s: f64) -> Self {
        Vector::from_vec3(self.v * s)
    }
}

/// A rotation taking coordinates in frame `A` to coordinates in frame `B`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation<A, B> {
    /// The direction cosine matrix C_BA.
    pub m: Mat3,
    _f: PhantomData<(A, B)>,
}

impl<A, B> Rotation<A, B> {
    /// Wrap a matrix known to be C_BA.
    pub const fn from_mat3(m: Mat3) -> Self {
        Rotation { m, _f: PhantomData }
    }
    /// The inverse rotation (transpose).
    pub fn inverse(&self) -> Rotation<B, A> {
        Rotation::from_mat3(self.m.transpose())
    }
    /// Apply the inverse rotation to a vector of frame `B`.
    pub fn inverse_apply(&self, v: &Vector<B>) -> Vector<A> {
        Vector::from_vec3(self.m.tmul_vec(&v.v))
    }
    /// Compose: `self` (A→B) then `next` (B→C).
    pub fn then<C>(&self, next: &Rotation<B, C>) -> Rotation<A, C> {
        Rotation::from_mat3(next.m.mul_mat(&self.m))
    }
}

impl<A, B> Mul<Vector<A>> for Rotation<A, B> {
    type Output = Vector<B>;
    fn mul(self, v: Vector<A>) -> Vector<B> {
        Vector::from_vec3(self.m.mul_vec(&v.v))
    }
}
impl<A, B> Mul<Vector<A>> for &Rotation<A, B> {
    type Output = Vector<B>;
    fn mul(self, v: Vector<A>) -> Vector<B> {
        Vector::from_vec3(self.m.mul_vec(&v.v))
    }
}

/// ECEF → ECI at `dt_s` seconds after liftoff: R3(-omega_E dt) (MODEL.md §2).
pub fn ecef_to_eci(dt_s: f64) -> Rotation<Ecef, Eci> {
    Rotation::from_mat3(Mat3::r3(-crate::engine::constants::OMEGA_E_RAD_S * dt_s))
}

/// C_BL = R1(phi) R2(theta) R3(psi) from the (sin, cos) pairs of yaw,
/// pitch and roll.
#[inline]
pub fn rotation_from_trig(
    yaw: [f64; 2],
    pitch: [f64; 2],
    roll: [f64; 2],
) -> Rotation<Launch, Body> {
    let [sp, cp] = yaw;
    let [st, ct] = pitch;
    let [sr, cr] = roll;
    Rotation::from_mat3(Mat3([
        [ct * cp, ct * sp, -st],
        [sr * st * cp - cr * sp, sr * st * sp + cr * cp, sr * ct],
        [cr * st * cp + sr * sp, cr * st * sp - sr * cp, cr * ct],
    ]))
}

/// A 3-2-1 (yaw, pitch, roll) attitude from L to body, in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Euler321 {
    /// Yaw psi \[rad\].
    pub yaw_rad: f64,
    /// Pitch theta \[rad\].
    pub pitch_rad: f64,
    /// Roll phi \[rad\].
    pub roll_rad: f64,
}

impl Euler321 {
    /// C_BL = R1(phi) R2(theta) R3(psi) (MODEL.md §2), expanded in closed form.
    pub fn to_rotation(&self) -> Rotation<Launch, Body> {
        let (sp, cp) = self.yaw_rad.sin_cos();
        let (st, ct) = self.pitch_rad.sin_cos();
        let (sr, cr) = self.roll_rad.sin_cos();
        rotation_from_trig([sp, cp], [st, ct], [sr, cr])
    }

    /// Extract the angles from C_BL. At gimbal lock (|pitch| = 90 deg) yaw
    /// and roll are not separable: yaw is set to 0 and the whole rotation
    /// about the vertical is carried by roll.
    pub fn from_rotation(r: &Rotation<Launch, Body>) -> Euler321 {
        let m = &r.m.0;
        let s_theta = (-m[0][2]).clamp(-1.0, 1.0);
        let pitch = s_theta.asin();
        let cos_theta = (m[0][0] * m[0][0] + m[0][1] * m[0][1]).sqrt();
        if cos_theta > 1e-12 {
            Euler321 {
                yaw_rad: m[0][1].atan2(m[0][0]),
                pitch_rad: pitch,
                roll_rad: m[1][2].atan2(m[2][2]),
            }
        } else {
            // With theta = +90 deg row 1 of C_BL is (sin(phi - psi), cos(phi - psi), 0);
            // with theta = -90 deg it is (-sin(phi + psi), cos(phi + psi), 0).
            // Setting yaw to 0 puts the whole angle in roll.
            Euler321 {
                yaw_rad: 0.0,
                pitch_rad: pitch,
                roll_rad: (m[1][0] * s_theta).atan2(m[1][1]),
            }
        }
    }

    /// Body x axis expressed in L: (cos th cos psi, cos th sin psi, -sin th).
    pub fn body_x_in_launch(&self) -> Vector<Launch> {
        let (sp, cp) = self.yaw_rad.sin_cos();
        let (st, ct) = self.pitch_rad.sin_cos();
        Vector::new(ct * cp, ct * sp, -st)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    fn mat_close(a: &Mat3, b: &Mat3, tol: f64) -> bool {
        (0..3).all(|i| (0..3).all(|j| (a.0[i][j] - b.0[i][j]).abs() <= tol))
    }

    proptest! {
        /// The closed form equals the product R1(phi) R2(theta) R3(psi).
        #[test]
        fn closed_form_matches_product(y in -3.2f64..3.2, p in -1.6f64..1.6, r in -3.2f64..3.2) {
            let e = Euler321 { yaw_rad: y, pitch_rad: p, roll_rad: r };
            let prod = Mat3::r1(r).mul_mat(&Mat3::r2(p)).mul_mat(&Mat3::r3(y));
            prop_assert!(mat_close(&e.to_rotation().m, &prod, 1e-14));
        }

        /// Euler -> matrix -> Euler is the identity away from gimbal lock
        /// (pitch kept 1e-3 rad from +-90 deg; round-off there grows like 1/cos).
        #[test]
        fn euler_round_trip(y in -3.1f64..3.1, p in -1.569f64..1.569, r in -3.1f64..3.1) {
            let e = Euler321 { yaw_rad: y, pitch_rad: p, roll_rad: r };
            let back = Euler321::from_rotation(&e.to_rotation());
            prop_assert!((back.yaw_rad - y).abs() < 1e-9);
            prop_assert!((back.pitch_rad - p).abs() < 1e-9);
            prop_assert!((back.roll_rad - r).abs() < 1e-9);
        }

        /// Every attitude matrix is orthonormal with determinant +1.
        #[test]
        fn rotation_is_orthonormal(y in -3.2f64..3.2, p in -1.6f64..1.6, r in -3.2f64..3.2) {
            let m = Euler321 { yaw_rad: y, pitch_rad: p, roll_rad: r }.to_rotation().m;
            prop_assert!(mat_close(&m.mul_mat(&m.transpose()), &Mat3::IDENTITY, 1e-14));
        }
    }

    #[test]
    fn gimbal_lock_keeps_the_rotation() {
        // At pitch 90 deg only yaw - roll... is observable; the extracted
        // angles must rebuild the same matrix.
        let e = Euler321 {
            yaw_rad: 0.7,
            pitch_rad: std::f64::consts::FRAC_PI_2,
            roll_rad: 0.2,
        };
        let m = e.to_rotation();
        let back = Euler321::from_rotation(&m);
        assert_abs_diff_eq!(back.yaw_rad, 0.0, epsilon = 1e-15);
        assert_abs_diff_eq!(back.pitch_rad, std::f64::consts::FRAC_PI_2, epsilon = 1e-7);
        assert!(mat_close(&back.to_rotation().m, &m.m, 1e-7));
    }

    #[test]
    fn pitch_ninety_points_body_x_up() {
        // L is NED, so "up" is -z.
        let e = Euler321 {
            yaw_rad: 1.0,
            pitch_rad: std::f64::consts::FRAC_PI_2,
            roll_rad: -0.4,
        };
        let x_l = e.body_x_in_launch();
        assert_abs_diff_eq!(x_l.c(2), -1.0, epsilon = 1e-15);
        // And it equals the first row of C_BL (body x resolved in L).
        let row = e.to_rotation().m.row(0);
        for i in 0..3 {
            assert_abs_diff_eq!(row.0[i], x_l.c(i), epsilon = 1e-15);
        }
    }

    #[test]
    fn earth_rotation_direction() {
        // A point on the ECEF x axis, 6 hours later, is seen in ECI on +y
        // (the Earth turns eastward, counter-clockwise about +z).
        let quarter_day = std::f64::consts::FRAC_PI_2 / crate::engine::constants::OMEGA_E_RAD_S;
        let p = ecef_to_eci(quarter_day) * Vector::<Ecef>::new(1.0, 0.0, 0.0);
        assert_abs_diff_eq!(p.c(0), 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(p.c(1), 1.0, epsilon = 1e-12);
    }
}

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
//!
//! The arithmetic is nalgebra's (`Vector3<f64>`, `Rotation3<f64>`); these
//! wrappers only add the frame tags. For 3-vectors and 3x3 matrices
//! nalgebra sums products left to right (x0 y0 + x1 y1 + x2 y2), the order
//! the simulation was written and checked in.

use std::marker::PhantomData;
use std::ops::{Add, Mul, Neg, Sub};

use nalgebra::{Matrix3, Rotation3, Vector3};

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
    pub v: Vector3<f64>,
    _f: PhantomData<F>,
}

impl<F> Vector<F> {
    /// Wrap components known to be in frame `F`.
    #[inline(always)]
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Vector {
            v: Vector3::new(x, y, z),
            _f: PhantomData,
        }
    }
    /// Wrap a raw vector known to be in frame `F`.
    #[inline(always)]
    pub const fn from_vector3(v: Vector3<f64>) -> Self {
        Vector { v, _f: PhantomData }
    }
    /// The same components read in frame `G`: only for frames that
    /// coincide at the instant in question (ECEF and ECI at liftoff).
    #[inline(always)]
    pub const fn retag<G>(self) -> Vector<G> {
        Vector::from_vector3(self.v)
    }
    /// Euclidean norm.
    #[inline(always)]
    pub fn norm(&self) -> f64 {
        self.v.norm()
    }
    /// Dot product with a vector of the same frame.
    #[inline(always)]
    pub fn dot(&self, o: &Vector<F>) -> f64 {
        self.v.dot(&o.v)
    }
    /// Cross product with a vector of the same frame.
    #[inline(always)]
    pub fn cross(&self, o: &Vector<F>) -> Vector<F> {
        Vector::from_vector3(self.v.cross(&o.v))
    }
    /// Component i.
    #[inline(always)]
    pub fn c(&self, i: usize) -> f64 {
        self.v[i]
    }
    /// True when every component is finite.
    #[inline(always)]
    pub fn is_finite(&self) -> bool {
        self.v.iter().all(|c| c.is_finite())
    }
}

impl<F> Add for Vector<F> {
    type Output = Vector<F>;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Vector::from_vector3(self.v + o.v)
    }
}
impl<F> Sub for Vector<F> {
    type Output = Vector<F>;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Vector::from_vector3(self.v - o.v)
    }
}
impl<F> Neg for Vector<F> {
    type Output = Vector<F>;
    #[inline(always)]
    fn neg(self) -> Self {
        Vector::from_vector3(-self.v)
    }
}
impl<F> Mul<f64> for Vector<F> {
    type Output = Vector<F>;
    #[inline(always)]
    fn mul(self, s: f64) -> Self {
        Vector::from_vector3(self.v * s)
    }
}

/// A rotation taking coordinates in frame `A` to coordinates in frame `B`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation<A, B> {
    /// The direction cosine matrix C_BA.
    pub m: Rotation3<f64>,
    _f: PhantomData<(A, B)>,
}

impl<A, B> Rotation<A, B> {
    /// Wrap a rotation known to be C_BA.
    #[inline(always)]
    pub const fn from_rotation3(m: Rotation3<f64>) -> Self {
        Rotation { m, _f: PhantomData }
    }
    /// Wrap a matrix known to be the orthonormal C_BA, given by rows.
    #[inline(always)]
    pub fn from_rows(rows: [[f64; 3]; 3]) -> Self {
        let [[a, b, c], [d, e, f], [g, h, i]] = rows;
        Rotation::from_rotation3(Rotation3::from_matrix_unchecked(Matrix3::new(
            a, b, c, d, e, f, g, h, i,
        )))
    }
    /// Element (row i, column j) of C_BA.
    #[inline(always)]
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.m.matrix()[(i, j)]
    }
    /// Row i of C_BA: the B axis i resolved in A.
    #[inline(always)]
    pub fn row(&self, i: usize) -> Vector<A> {
        Vector::new(self.at(i, 0), self.at(i, 1), self.at(i, 2))
    }
    /// The same matrix between frames `C` and `D`: only for frames that
    /// coincide with A and B at the instant in question.
    #[inline(always)]
    pub const fn retag<C, D>(self) -> Rotation<C, D> {
        Rotation::from_rotation3(self.m)
    }
    /// The inverse rotation (transpose).
    #[inline(always)]
    pub fn inverse(&self) -> Rotation<B, A> {
        Rotation::from_rotation3(self.m.transpose())
    }
    /// Apply the inverse rotation to a vector of frame `B`.
    #[inline(always)]
    pub fn inverse_apply(&self, v: &Vector<B>) -> Vector<A> {
        Vector::from_vector3(self.m.inverse_transform_vector(&v.v))
    }
    /// Compose: `self` (A→B) then `next` (B→C).
    #[inline(always)]
    pub fn then<C>(&self, next: &Rotation<B, C>) -> Rotation<A, C> {
        Rotation::from_rotation3(next.m * self.m)
    }
}

impl<A, B> Mul<Vector<A>> for Rotation<A, B> {
    type Output = Vector<B>;
    #[inline(always)]
    fn mul(self, v: Vector<A>) -> Vector<B> {
        Vector::from_vector3(self.m * v.v)
    }
}
impl<A, B> Mul<Vector<A>> for &Rotation<A, B> {
    type Output = Vector<B>;
    #[inline(always)]
    fn mul(self, v: Vector<A>) -> Vector<B> {
        Vector::from_vector3(self.m * v.v)
    }
}

/// Passive rotation about x: R1(a) of MODEL.md §2.
pub fn r1<A, B>(a_rad: f64) -> Rotation<A, B> {
    let (s, c) = a_rad.sin_cos();
    Rotation::from_rows([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
}
/// Passive rotation about y: R2(a) of MODEL.md §2.
pub fn r2<A, B>(a_rad: f64) -> Rotation<A, B> {
    let (s, c) = a_rad.sin_cos();
    Rotation::from_rows([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
}
/// Passive rotation about z: R3(a) of MODEL.md §2.
pub fn r3<A, B>(a_rad: f64) -> Rotation<A, B> {
    let (s, c) = a_rad.sin_cos();
    Rotation::from_rows([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
}

/// ECEF → ECI at `dt_s` seconds after liftoff: R3(-omega_E dt) (MODEL.md §2).
pub fn ecef_to_eci(dt_s: f64) -> Rotation<Ecef, Eci> {
    r3(-crate::constants::OMEGA_E_RAD_S * dt_s)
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
    Rotation::from_rows([
        [ct * cp, ct * sp, -st],
        [sr * st * cp - cr * sp, sr * st * sp + cr * cp, sr * ct],
        [cr * st * cp + sr * sp, cr * st * sp - sr * cp, cr * ct],
    ])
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
        let m = |i, j| r.at(i, j);
        let s_theta = (-m(0, 2)).clamp(-1.0, 1.0);
        let pitch = s_theta.asin();
        let cos_theta = (m(0, 0) * m(0, 0) + m(0, 1) * m(0, 1)).sqrt();
        if cos_theta > 1e-12 {
            Euler321 {
                yaw_rad: m(0, 1).atan2(m(0, 0)),
                pitch_rad: pitch,
                roll_rad: m(1, 2).atan2(m(2, 2)),
            }
        } else {
            // With theta = +90 deg row 1 of C_BL is (sin(phi - psi), cos(phi - psi), 0);
            // with theta = -90 deg it is (-sin(phi + psi), cos(phi + psi), 0).
            // Setting yaw to 0 puts the whole angle in roll.
            Euler321 {
                yaw_rad: 0.0,
                pitch_rad: pitch,
                roll_rad: (m(1, 0) * s_theta).atan2(m(1, 1)),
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

    fn mat_close<A, B>(a: &Rotation<A, B>, b: &Rotation<A, B>, tol: f64) -> bool {
        (0..3).all(|i| (0..3).all(|j| (a.at(i, j) - b.at(i, j)).abs() <= tol))
    }

    /// The same rotation as rows, written out by hand (no nalgebra call).
    fn rows<A, B>(r: &Rotation<A, B>) -> [[f64; 3]; 3] {
        let mut out = [[0.0; 3]; 3];
        for (i, row) in out.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = r.at(i, j);
            }
        }
        out
    }

    proptest! {
        /// The closed form equals the product R1(phi) R2(theta) R3(psi).
        #[test]
        fn closed_form_matches_product(y in -3.2f64..3.2, p in -1.6f64..1.6, r in -3.2f64..3.2) {
            let e = Euler321 { yaw_rad: y, pitch_rad: p, roll_rad: r };
            // R3 first, then R2, then R1: C_BL = R1 R2 R3.
            let prod = r3::<Launch, Ned>(y).then(&r2::<Ned, Ecef>(p)).then(&r1::<Ecef, Body>(r));
            prop_assert!(mat_close(&e.to_rotation(), &prod, 1e-14));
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
            let m = Euler321 { yaw_rad: y, pitch_rad: p, roll_rad: r }.to_rotation();
            let identity = Rotation::<Launch, Launch>::from_rows([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
            prop_assert!(mat_close(&m.then(&m.inverse()), &identity, 1e-14));
        }

        /// nalgebra's products are the left-to-right sums of MODEL.md's
        /// matrix algebra, to the bit: C v, C^T v and C_2 C_1 against the
        /// written-out sums (the simulation's numbers depend on that order).
        #[test]
        #[allow(clippy::needless_range_loop)] // i indexes rows and columns alike
        fn products_are_left_to_right_sums(
            y in -3.2f64..3.2, p in -1.6f64..1.6, r in -3.2f64..3.2,
            x0 in -1e7f64..1e7, x1 in -1e7f64..1e7, x2 in -1e7f64..1e7,
        ) {
            let c = Euler321 { yaw_rad: y, pitch_rad: p, roll_rad: r }.to_rotation();
            let m = rows(&c);
            let x = [x0, x1, x2];
            let v = Vector::<Launch>::new(x0, x1, x2);
            let cv = c * v;
            let ctv = c.inverse_apply(&Vector::<Body>::new(x0, x1, x2));
            for i in 0..3 {
                let want = m[i][0] * x[0] + m[i][1] * x[1] + m[i][2] * x[2];
                prop_assert_eq!(cv.c(i).to_bits(), want.to_bits());
                let want_t = m[0][i] * x[0] + m[1][i] * x[1] + m[2][i] * x[2];
                prop_assert_eq!(ctv.c(i).to_bits(), want_t.to_bits());
            }
            let d = r3::<Body, Ned>(x0 * 1e-7);
            let dc = rows(&c.then(&d));
            let dm = rows(&d);
            for i in 0..3 {
                for j in 0..3 {
                    let want = dm[i][0] * m[0][j] + dm[i][1] * m[1][j] + dm[i][2] * m[2][j];
                    prop_assert_eq!(dc[i][j].to_bits(), want.to_bits());
                }
            }
            let w = Vector::<Launch>::new(x2, x0, x1);
            prop_assert_eq!(v.dot(&w).to_bits(), (x0 * x2 + x1 * x0 + x2 * x1).to_bits());
            prop_assert_eq!(v.norm().to_bits(), (x0 * x0 + x1 * x1 + x2 * x2).sqrt().to_bits());
            let k = v.cross(&w);
            prop_assert_eq!(k.c(0).to_bits(), (x1 * x1 - x2 * x0).to_bits());
            prop_assert_eq!(k.c(1).to_bits(), (x2 * x2 - x0 * x1).to_bits());
            prop_assert_eq!(k.c(2).to_bits(), (x0 * x0 - x1 * x2).to_bits());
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
        assert!(mat_close(&back.to_rotation(), &m, 1e-7));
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
        let row = e.to_rotation().row(0);
        for i in 0..3 {
            assert_abs_diff_eq!(row.c(i), x_l.c(i), epsilon = 1e-15);
        }
    }

    #[test]
    fn earth_rotation_direction() {
        // A point on the ECEF x axis, 6 hours later, is seen in ECI on +y
        // (the Earth turns eastward, counter-clockwise about +z).
        let quarter_day = std::f64::consts::FRAC_PI_2 / crate::constants::OMEGA_E_RAD_S;
        let p = ecef_to_eci(quarter_day) * Vector::<Ecef>::new(1.0, 0.0, 0.0);
        assert_abs_diff_eq!(p.c(0), 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(p.c(1), 1.0, epsilon = 1e-12);
    }
}

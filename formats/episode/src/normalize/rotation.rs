//! Rotation representations and the conversions between them, in `f64`.
//!
//! Conventions (see the module documentation of [`crate::normalize`]):
//! quaternions are Hamilton quaternions stored `x, y, z, w` like robosuite's
//! `robot0_eef_quat`; roll-pitch-yaw is scipy's extrinsic `'xyz'`, the
//! Open-X-Embodiment convention, `R = Rz(yaw) * Ry(pitch) * Rx(roll)`; a
//! rotation vector is `axis * angle` (robosuite's axis-angle).
//!
//! Conversions are written for the numerically hard cases that real action
//! data hits: tiny delta rotations (small-angle series), rotations close to
//! 180 degrees (no `acos`, axis taken from the vector part) and gimbal lock in
//! roll-pitch-yaw (a decomposition that always reconstructs the same matrix).

use std::ops::Mul;

use super::{NormalizeError, NormalizeResult};

/// A rotation vector: unit axis times angle in radians (robosuite "axis-angle").
pub type RotVec = [f64; 3];

/// Roll, pitch, yaw in radians with `R = Rz(yaw) * Ry(pitch) * Rx(roll)`.
pub type Rpy = [f64; 3];

/// Quaternions shorter than this are treated as missing data rather than
/// normalized: a unit quaternion that lost six orders of magnitude is not a
/// measurement of anything.
pub const MIN_QUATERNION_NORM: f64 = 1e-9;

/// Maximum `|R R^T - I|` entry accepted by [`RotMatrix::from_rows`]; loose
/// enough for matrices stored as `f32`, tight enough to reject scaled or
/// sheared matrices.
pub const ROTATION_MATRIX_TOLERANCE: f64 = 1e-5;

/// Below this `|v| / w` ratio (resp. angle) the rotation-vector conversions
/// use Taylor series; the first omitted term is below 1e-18 relative.
const SMALL_ANGLE: f64 = 1e-3;

/// Below this `cos(pitch)` the roll-pitch-yaw decomposition is at gimbal lock
/// and yaw is fixed to zero; the reconstruction error this causes is at most
/// of the same order.
const GIMBAL_LOCK_COS_PITCH: f64 = 1e-12;

/// A Hamilton quaternion `w + x i + y j + z k`.
///
/// The checked constructors ([`Quat::from_xyzw`], [`Quat::from_wxyz`],
/// [`Quat::normalized`]) always produce unit quaternions. The fields are public
/// for reading; a quaternion written as a struct literal skips that check, but
/// every conversion here is homogeneous (invariant to scaling the quaternion),
/// so any non-zero quaternion still maps to the rotation it points at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quat {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// A rotation matrix stored row-major: `self.0[row][column]`, acting on column
/// vectors (`v' = R v`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotMatrix(pub [[f64; 3]; 3]);

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|value| value.is_finite())
}

/// Euclidean norm scaled by the largest component, so that neither very large
/// nor very small inputs overflow or underflow while squaring.
fn scaled_norm(values: &[f64]) -> f64 {
    let largest = values.iter().fold(0.0_f64, |acc, value| acc.max(value.abs()));
    if largest == 0.0 {
        return 0.0;
    }
    let sum_of_squares: f64 = values.iter().map(|value| (value / largest).powi(2)).sum();
    largest * sum_of_squares.sqrt()
}

impl Quat {
    /// The rotation that does nothing.
    pub const IDENTITY: Quat = Quat { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// Builds a unit quaternion from scalar-last storage (robosuite, scipy).
    pub fn from_xyzw(xyzw: [f64; 4]) -> NormalizeResult<Quat> {
        Quat { x: xyzw[0], y: xyzw[1], z: xyzw[2], w: xyzw[3] }.normalized()
    }

    /// Builds a unit quaternion from scalar-first storage (MuJoCo, Eigen's
    /// constructor order).
    pub fn from_wxyz(wxyz: [f64; 4]) -> NormalizeResult<Quat> {
        Quat { x: wxyz[1], y: wxyz[2], z: wxyz[3], w: wxyz[0] }.normalized()
    }

    /// Like [`Quat::from_xyzw`] for one row of a dataset array, checking that
    /// the row really has four values.
    pub fn from_xyzw_slice(xyzw: &[f64]) -> NormalizeResult<Quat> {
        match xyzw {
            [x, y, z, w] => Quat::from_xyzw([*x, *y, *z, *w]),
            _ => Err(NormalizeError::WrongLength {
                quantity: "quaternion (x, y, z, w)",
                expected: 4,
                actual: xyzw.len(),
            }),
        }
    }

    /// Scalar-last order, the storage order of robosuite and this crate.
    pub fn to_xyzw(self) -> [f64; 4] {
        [self.x, self.y, self.z, self.w]
    }

    /// Scalar-first order, for writers that expect `w` first.
    pub fn to_wxyz(self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }

    pub fn norm(self) -> f64 {
        scaled_norm(&self.to_xyzw())
    }

    /// The unit quaternion pointing the same way; rejects NaN/infinite
    /// components and norms below [`MIN_QUATERNION_NORM`].
    pub fn normalized(self) -> NormalizeResult<Quat> {
        let components = self.to_xyzw();
        if !all_finite(&components) {
            return Err(NormalizeError::NonFinite { quantity: "quaternion" });
        }
        let norm = scaled_norm(&components);
        if norm < MIN_QUATERNION_NORM {
            return Err(NormalizeError::DegenerateQuaternion { norm });
        }
        Ok(Quat { x: self.x / norm, y: self.y / norm, z: self.z / norm, w: self.w / norm })
    }

    /// The inverse rotation for a unit quaternion.
    pub fn conjugate(self) -> Quat {
        Quat { x: -self.x, y: -self.y, z: -self.z, w: self.w }
    }

    /// `q` and `-q` are the same rotation; this picks the one with `w >= 0`
    /// so that the rotation angle `2 * atan2(|v|, w)` lies in `[0, pi]`.
    pub fn canonical(self) -> Quat {
        if self.w < 0.0 {
            Quat { x: -self.x, y: -self.y, z: -self.z, w: -self.w }
        } else {
            self
        }
    }

    /// Hamilton product `self * rhs`: apply `rhs` first, then `self`.
    pub fn multiply(self, rhs: Quat) -> Quat {
        let (a, b) = (self, rhs);
        Quat {
            x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
            w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
        }
    }

    /// Rotates a vector (`R v`).
    pub fn rotate_vector(self, vector: [f64; 3]) -> [f64; 3] {
        self.to_matrix().apply(vector)
    }

    /// Angle in `[0, pi]` of the rotation that takes `self` to `other`; a
    /// sign-independent distance, used to compare quaternions up to `q ~ -q`.
    pub fn angle_to(self, other: Quat) -> f64 {
        let delta = other.multiply(self.conjugate());
        let vector_norm = scaled_norm(&[delta.x, delta.y, delta.z]);
        2.0 * vector_norm.atan2(delta.w.abs())
    }

    /// Rotation matrix. Uses `s = 2 / |q|^2` instead of assuming `|q| = 1`, so
    /// the result is orthonormal for any non-zero quaternion.
    pub fn to_matrix(self) -> RotMatrix {
        let Quat { x, y, z, w } = self;
        let s = 2.0 / (x * x + y * y + z * z + w * w);
        RotMatrix([
            [1.0 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1.0 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1.0 - s * (x * x + y * y)],
        ])
    }

    /// Shepperd's method: build the quaternion from the largest of
    /// `w^2, x^2, y^2, z^2` (read off the trace and diagonal), so the square
    /// root argument is always >= 1 and the divisions are well conditioned,
    /// including at 180 degrees where `w` vanishes.
    pub fn from_matrix(matrix: &RotMatrix) -> Quat {
        let m = &matrix.0;
        let trace = m[0][0] + m[1][1] + m[2][2];
        let raw = if trace >= m[0][0] && trace >= m[1][1] && trace >= m[2][2] {
            let four_w = 2.0 * (1.0 + trace).sqrt();
            Quat {
                x: (m[2][1] - m[1][2]) / four_w,
                y: (m[0][2] - m[2][0]) / four_w,
                z: (m[1][0] - m[0][1]) / four_w,
                w: four_w / 4.0,
            }
        } else if m[0][0] >= m[1][1] && m[0][0] >= m[2][2] {
            let four_x = 2.0 * (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt();
            Quat {
                x: four_x / 4.0,
                y: (m[0][1] + m[1][0]) / four_x,
                z: (m[0][2] + m[2][0]) / four_x,
                w: (m[2][1] - m[1][2]) / four_x,
            }
        } else if m[1][1] >= m[2][2] {
            let four_y = 2.0 * (1.0 - m[0][0] + m[1][1] - m[2][2]).sqrt();
            Quat {
                x: (m[0][1] + m[1][0]) / four_y,
                y: four_y / 4.0,
                z: (m[1][2] + m[2][1]) / four_y,
                w: (m[0][2] - m[2][0]) / four_y,
            }
        } else {
            let four_z = 2.0 * (1.0 - m[0][0] - m[1][1] + m[2][2]).sqrt();
            Quat {
                x: (m[0][2] + m[2][0]) / four_z,
                y: (m[1][2] + m[2][1]) / four_z,
                z: four_z / 4.0,
                w: (m[1][0] - m[0][1]) / four_z,
            }
        };
        // Shepperd's square-root argument is >= 1, so the norm is far from
        // zero; dividing removes the drift of slightly non-orthonormal input.
        let norm = raw.norm();
        Quat { x: raw.x / norm, y: raw.y / norm, z: raw.z / norm, w: raw.w / norm }.canonical()
    }

    /// Rotation vector with angle in `[0, pi]`.
    ///
    /// The angle is `2 * atan2(|v|, w)` after flipping to `w >= 0`; unlike
    /// `2 * acos(w)` this stays accurate near 0 and near pi, and the axis is
    /// `v / |v|`, which is well defined near pi because `|v|` is close to 1
    /// there. At exactly pi (`w = 0`) both `r` and `-r` are valid; the one
    /// whose first non-zero component is positive is returned so the output
    /// is deterministic.
    pub fn to_rotvec(self) -> RotVec {
        let mut q = self.canonical();
        if q.w == 0.0 {
            let first_nonzero = [q.x, q.y, q.z].into_iter().find(|value| *value != 0.0);
            if first_nonzero.is_some_and(|value| value < 0.0) {
                q = Quat { x: -q.x, y: -q.y, z: -q.z, w: 0.0 };
            }
        }
        let vector_norm = scaled_norm(&[q.x, q.y, q.z]);
        if vector_norm == 0.0 {
            return [0.0; 3];
        }
        // angle / |v|: for small |v| / w use atan(t)/t = 1 - t^2/3 + t^4/5.
        let angle_per_vector_norm = if vector_norm < SMALL_ANGLE * q.w {
            let t = vector_norm / q.w;
            let t2 = t * t;
            (2.0 / q.w) * (1.0 - t2 / 3.0 + t2 * t2 / 5.0)
        } else {
            2.0 * vector_norm.atan2(q.w) / vector_norm
        };
        [q.x * angle_per_vector_norm, q.y * angle_per_vector_norm, q.z * angle_per_vector_norm]
    }

    /// Quaternion of a rotation vector of any length (angles above pi wrap).
    pub fn from_rotvec(rotvec: RotVec) -> NormalizeResult<Quat> {
        if !all_finite(&rotvec) {
            return Err(NormalizeError::NonFinite { quantity: "rotation vector" });
        }
        let angle = scaled_norm(&rotvec);
        let half_angle = 0.5 * angle;
        // sin(angle/2) / angle: series 1/2 - a^2/48 + a^4/3840 near zero.
        let sin_half_per_angle = if angle < SMALL_ANGLE {
            let a2 = angle * angle;
            0.5 - a2 / 48.0 + a2 * a2 / 3840.0
        } else {
            half_angle.sin() / angle
        };
        Ok(Quat {
            x: rotvec[0] * sin_half_per_angle,
            y: rotvec[1] * sin_half_per_angle,
            z: rotvec[2] * sin_half_per_angle,
            w: half_angle.cos(),
        })
    }

    /// Roll-pitch-yaw (extrinsic `'xyz'`), decomposed through the matrix so the
    /// gimbal-lock handling of [`RotMatrix::to_rpy`] applies.
    pub fn to_rpy(self) -> Rpy {
        self.to_matrix().to_rpy()
    }

    /// `q = qz(yaw) * qy(pitch) * qx(roll)`, the quaternion form of
    /// `Rz * Ry * Rx`.
    pub fn from_rpy(rpy: Rpy) -> NormalizeResult<Quat> {
        if !all_finite(&rpy) {
            return Err(NormalizeError::NonFinite { quantity: "roll-pitch-yaw" });
        }
        let (sin_roll, cos_roll) = (0.5 * rpy[0]).sin_cos();
        let (sin_pitch, cos_pitch) = (0.5 * rpy[1]).sin_cos();
        let (sin_yaw, cos_yaw) = (0.5 * rpy[2]).sin_cos();
        Ok(Quat {
            x: sin_roll * cos_pitch * cos_yaw - cos_roll * sin_pitch * sin_yaw,
            y: cos_roll * sin_pitch * cos_yaw + sin_roll * cos_pitch * sin_yaw,
            z: cos_roll * cos_pitch * sin_yaw - sin_roll * sin_pitch * cos_yaw,
            w: cos_roll * cos_pitch * cos_yaw + sin_roll * sin_pitch * sin_yaw,
        })
    }
}

impl Mul for Quat {
    type Output = Quat;

    /// Hamilton product, see [`Quat::multiply`].
    fn mul(self, rhs: Quat) -> Quat {
        self.multiply(rhs)
    }
}

/// The rotation from `from` to `to` expressed in the fixed (base/world) frame:
/// `to = delta * from`. This is how robosuite's OSC controller applies an
/// orientation delta with `input_ref_frame = "base"` (`goal = dR @ R`).
pub fn base_frame_delta(from: Quat, to: Quat) -> Quat {
    to.multiply(from.conjugate())
}

/// The rotation from `from` to `to` expressed in `from`'s own (body/tool)
/// frame: `to = from * delta`.
pub fn body_frame_delta(from: Quat, to: Quat) -> Quat {
    from.conjugate().multiply(to)
}

impl RotMatrix {
    pub const IDENTITY: RotMatrix = RotMatrix([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    /// Checked constructor for matrices read from data: every entry finite,
    /// `max |R R^T - I| <= ROTATION_MATRIX_TOLERANCE` and `det > 0` (a
    /// reflection is not a rotation).
    pub fn from_rows(rows: [[f64; 3]; 3]) -> NormalizeResult<RotMatrix> {
        if !rows.iter().all(|row| all_finite(row)) {
            return Err(NormalizeError::NonFinite { quantity: "rotation matrix" });
        }
        let matrix = RotMatrix(rows);
        let gram = matrix.multiply(&matrix.transpose());
        let orthogonality_error = gram.max_abs_diff(&RotMatrix::IDENTITY);
        let determinant = matrix.determinant();
        if orthogonality_error > ROTATION_MATRIX_TOLERANCE || determinant <= 0.0 {
            return Err(NormalizeError::NotARotationMatrix { orthogonality_error, determinant });
        }
        Ok(matrix)
    }

    /// [`RotMatrix::from_rows`] for nine row-major values from a dataset row.
    pub fn from_row_major_slice(values: &[f64]) -> NormalizeResult<RotMatrix> {
        if values.len() != 9 {
            return Err(NormalizeError::WrongLength {
                quantity: "row-major rotation matrix",
                expected: 9,
                actual: values.len(),
            });
        }
        let mut rows = [[0.0; 3]; 3];
        for (index, value) in values.iter().enumerate() {
            rows[index / 3][index % 3] = *value;
        }
        RotMatrix::from_rows(rows)
    }

    pub fn rows(&self) -> [[f64; 3]; 3] {
        self.0
    }

    /// The inverse of a rotation.
    pub fn transpose(&self) -> RotMatrix {
        let m = &self.0;
        RotMatrix([[m[0][0], m[1][0], m[2][0]], [m[0][1], m[1][1], m[2][1]], [m[0][2], m[1][2], m[2][2]]])
    }

    /// Matrix product `self * rhs`: apply `rhs` first, then `self`.
    pub fn multiply(&self, rhs: &RotMatrix) -> RotMatrix {
        let mut product = [[0.0; 3]; 3];
        for (row, product_row) in product.iter_mut().enumerate() {
            for (column, entry) in product_row.iter_mut().enumerate() {
                *entry = (0..3).map(|k| self.0[row][k] * rhs.0[k][column]).sum();
            }
        }
        RotMatrix(product)
    }

    /// `R v` for a column vector `v`.
    pub fn apply(&self, vector: [f64; 3]) -> [f64; 3] {
        let m = &self.0;
        [
            m[0][0] * vector[0] + m[0][1] * vector[1] + m[0][2] * vector[2],
            m[1][0] * vector[0] + m[1][1] * vector[1] + m[1][2] * vector[2],
            m[2][0] * vector[0] + m[2][1] * vector[1] + m[2][2] * vector[2],
        ]
    }

    pub fn determinant(&self) -> f64 {
        let m = &self.0;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// Largest entry-wise difference; the tolerance measure used in tests and
    /// when comparing rotations independent of representation.
    pub fn max_abs_diff(&self, other: &RotMatrix) -> f64 {
        let mut largest = 0.0_f64;
        for row in 0..3 {
            for column in 0..3 {
                largest = largest.max((self.0[row][column] - other.0[row][column]).abs());
            }
        }
        largest
    }

    pub fn from_quat(quat: Quat) -> RotMatrix {
        quat.to_matrix()
    }

    pub fn to_quat(&self) -> Quat {
        Quat::from_matrix(self)
    }

    /// Rotation vector via the quaternion, whose Shepperd extraction keeps the
    /// axis accurate near 180 degrees (where the skew part of `R` vanishes).
    pub fn to_rotvec(&self) -> RotVec {
        self.to_quat().to_rotvec()
    }

    /// Rodrigues' formula `R = I + A K + B K^2` with `A = sin(t)/t`,
    /// `B = (1 - cos t)/t^2` applied to the unnormalized skew matrix `K` of the
    /// rotation vector, with series for `A` and `B` near `t = 0`.
    pub fn from_rotvec(rotvec: RotVec) -> NormalizeResult<RotMatrix> {
        if !all_finite(&rotvec) {
            return Err(NormalizeError::NonFinite { quantity: "rotation vector" });
        }
        let angle = scaled_norm(&rotvec);
        let (sin_term, cos_term) = if angle < SMALL_ANGLE {
            let a2 = angle * angle;
            (1.0 - a2 / 6.0 + a2 * a2 / 120.0, 0.5 - a2 / 24.0 + a2 * a2 / 720.0)
        } else {
            // (1 - cos t) = 2 sin^2(t/2) avoids cancellation for small t.
            let half_sin = (0.5 * angle).sin();
            (angle.sin() / angle, 2.0 * half_sin * half_sin / (angle * angle))
        };
        let [x, y, z] = rotvec;
        let skew = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]];
        let mut rows = RotMatrix::IDENTITY.0;
        for row in 0..3 {
            for column in 0..3 {
                let skew_squared: f64 = (0..3).map(|k| skew[row][k] * skew[k][column]).sum();
                rows[row][column] += sin_term * skew[row][column] + cos_term * skew_squared;
            }
        }
        Ok(RotMatrix(rows))
    }

    /// Extrinsic `'xyz'` angles of `R = Rz(yaw) * Ry(pitch) * Rx(roll)`.
    ///
    /// Pitch comes from `atan2(-r20, hypot(r00, r10))`, yaw from
    /// `atan2(r10, r00)`, and roll is then solved from `Rz(yaw)^T R =
    /// Ry(pitch) Rx(roll)`, whose middle row is `[0, cos roll, -sin roll]`.
    /// Solving roll *after* yaw keeps the decomposition consistent even when
    /// yaw is poorly determined, so the angles always reconstruct `R`. At
    /// gimbal lock (`cos(pitch)` below 1e-12) only `roll - yaw` (pitch = pi/2)
    /// or `roll + yaw` (pitch = -pi/2) is defined; yaw is set to 0, the choice
    /// scipy makes for the third angle.
    pub fn to_rpy(&self) -> Rpy {
        let m = &self.0;
        let cos_pitch = m[0][0].hypot(m[1][0]);
        let pitch = (-m[2][0]).atan2(cos_pitch);
        let yaw = if cos_pitch < GIMBAL_LOCK_COS_PITCH { 0.0 } else { m[1][0].atan2(m[0][0]) };
        let (sin_yaw, cos_yaw) = yaw.sin_cos();
        let roll = (sin_yaw * m[0][2] - cos_yaw * m[1][2]).atan2(cos_yaw * m[1][1] - sin_yaw * m[0][1]);
        [roll, pitch, yaw]
    }

    /// `Rz(yaw) * Ry(pitch) * Rx(roll)` written out.
    pub fn from_rpy(rpy: Rpy) -> NormalizeResult<RotMatrix> {
        if !all_finite(&rpy) {
            return Err(NormalizeError::NonFinite { quantity: "roll-pitch-yaw" });
        }
        let (sr, cr) = rpy[0].sin_cos();
        let (sp, cp) = rpy[1].sin_cos();
        let (sy, cy) = rpy[2].sin_cos();
        Ok(RotMatrix([
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]))
    }
}

impl Mul for RotMatrix {
    type Output = RotMatrix;

    /// Matrix product, see [`RotMatrix::multiply`].
    fn mul(self, rhs: RotMatrix) -> RotMatrix {
        self.multiply(&rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// Deterministic xorshift64 so round-trip tests cover many rotations
    /// without a dependency and reproduce exactly.
    struct XorShift(u64);

    impl XorShift {
        fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }

        /// Uniform in [-1, 1).
        fn next_signed(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }

        fn unit_quat(&mut self) -> Quat {
            loop {
                let candidate = [self.next_signed(), self.next_signed(), self.next_signed(), self.next_signed()];
                if let Ok(quat) = Quat::from_xyzw(candidate) {
                    if scaled_norm(&candidate) > 0.1 {
                        return quat;
                    }
                }
            }
        }
    }

    fn assert_close(actual: &[f64], expected: &[f64], tolerance: f64) {
        assert_eq!(actual.len(), expected.len());
        for (index, (a, e)) in actual.iter().zip(expected).enumerate() {
            assert!(
                (a - e).abs() <= tolerance,
                "component {index}: {a} vs {e} (|diff| {:e} > {tolerance:e}); actual {actual:?}",
                (a - e).abs()
            );
        }
    }

    fn assert_same_matrix(actual: &RotMatrix, expected: &RotMatrix, tolerance: f64) {
        let diff = actual.max_abs_diff(expected);
        assert!(diff <= tolerance, "matrices differ by {diff:e}:\n{actual:?}\n{expected:?}");
    }

    /// A rotation vector equal to `expected` or, when the angle is exactly pi,
    /// to `-expected` (the same rotation).
    fn assert_same_rotvec_up_to_pi_sign(actual: RotVec, expected: RotVec, tolerance: f64) {
        let direct = (0..3).map(|i| (actual[i] - expected[i]).abs()).fold(0.0, f64::max);
        let flipped = (0..3).map(|i| (actual[i] + expected[i]).abs()).fold(0.0, f64::max);
        assert!(direct.min(flipped) <= tolerance, "rotvec {actual:?} is neither {expected:?} nor its negation");
    }

    fn yaw_90() -> [[f64; 3]; 3] {
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    }

    #[test]
    fn ninety_degrees_about_z_in_every_representation() {
        let half = FRAC_PI_4.sin();
        let quat = Quat::from_rotvec([0.0, 0.0, FRAC_PI_2]).unwrap();
        assert_close(&quat.to_xyzw(), &[0.0, 0.0, half, half], 1e-15);
        assert_close(&Quat::from_rpy([0.0, 0.0, FRAC_PI_2]).unwrap().to_xyzw(), &[0.0, 0.0, half, half], 1e-15);

        let matrix = RotMatrix::from_rows(yaw_90()).unwrap();
        assert_same_matrix(&quat.to_matrix(), &matrix, 1e-15);
        assert_close(&matrix.to_quat().to_xyzw(), &[0.0, 0.0, half, half], 1e-15);
        assert_close(&matrix.to_rpy(), &[0.0, 0.0, FRAC_PI_2], 1e-15);
        assert_close(&quat.to_rpy(), &[0.0, 0.0, FRAC_PI_2], 1e-15);
        assert_close(&matrix.to_rotvec(), &[0.0, 0.0, FRAC_PI_2], 1e-15);
        assert_same_matrix(&RotMatrix::from_rotvec([0.0, 0.0, FRAC_PI_2]).unwrap(), &matrix, 1e-15);
        assert_close(&quat.rotate_vector([1.0, 0.0, 0.0]), &[0.0, 1.0, 0.0], 1e-15);
    }

    #[test]
    fn rpy_point_one_two_three_matches_hand_computed_matrix() {
        // Entries of Rz(0.3) Ry(0.2) Rx(0.1) multiplied out by hand from
        // cos/sin of 0.1, 0.2, 0.3 (e.g. r00 = cos0.3 cos0.2, r20 = -sin0.2).
        let expected = RotMatrix([
            [0.936_293_363_584_199_2, -0.275_095_847_318_243_7, 0.218_350_663_146_334_4],
            [0.289_629_477_625_515_55, 0.956_425_085_849_232_5, -0.036_957_013_524_625_08],
            [-0.198_669_330_795_061_22, 0.097_843_395_007_255_71, 0.975_170_327_201_816],
        ]);
        let matrix = RotMatrix::from_rpy([0.1, 0.2, 0.3]).unwrap();
        assert_same_matrix(&matrix, &expected, 1e-15);
        assert_close(&matrix.to_rpy(), &[0.1, 0.2, 0.3], 1e-15);

        // The same rotation as scipy's Rotation.from_euler('xyz', [.1, .2, .3]).as_quat().
        let quat = Quat::from_rpy([0.1, 0.2, 0.3]).unwrap();
        let expected_xyzw =
            [0.034_270_798_550_482_1, 0.106_020_511_061_795_62, 0.143_572_175_027_391_9, 0.983_347_443_256_355_8];
        assert_close(&quat.to_xyzw(), &expected_xyzw, 1e-15);
        assert_same_matrix(&quat.to_matrix(), &expected, 1e-15);
        assert_close(&quat.to_rpy(), &[0.1, 0.2, 0.3], 1e-15);
    }

    #[test]
    fn identity_in_every_representation() {
        assert_eq!(Quat::IDENTITY.to_rotvec(), [0.0; 3]);
        assert_eq!(Quat::IDENTITY.to_matrix(), RotMatrix::IDENTITY);
        assert_eq!(RotMatrix::IDENTITY.to_quat(), Quat::IDENTITY);
        assert_eq!(RotMatrix::IDENTITY.to_rpy(), [0.0; 3]);
        assert_eq!(RotMatrix::IDENTITY.to_rotvec(), [0.0; 3]);
        assert_eq!(Quat::from_rotvec([0.0; 3]).unwrap(), Quat::IDENTITY);
        assert_eq!(RotMatrix::from_rotvec([0.0; 3]).unwrap(), RotMatrix::IDENTITY);
        assert_eq!(Quat::from_rpy([0.0; 3]).unwrap(), Quat::IDENTITY);
        assert_eq!(RotMatrix::from_rpy([0.0; 3]).unwrap(), RotMatrix::IDENTITY);
    }

    #[test]
    fn storage_orders_and_normalization() {
        let quat = Quat::from_xyzw([0.0, 0.0, 2.0, 2.0]).unwrap();
        let half = FRAC_PI_4.sin();
        assert_close(&quat.to_xyzw(), &[0.0, 0.0, half, half], 1e-15);
        assert_close(&quat.to_wxyz(), &[half, 0.0, 0.0, half], 1e-15);
        assert_eq!(Quat::from_wxyz([half, 0.0, 0.0, half]).unwrap(), Quat::from_xyzw([0.0, 0.0, half, half]).unwrap());
        assert_eq!(Quat::from_xyzw_slice(&[0.0, 0.0, 0.0, 3.0]).unwrap(), Quat::IDENTITY);
        // Huge components must not overflow while squaring.
        assert_eq!(Quat::from_xyzw([0.0, 0.0, 0.0, 1e300]).unwrap(), Quat::IDENTITY);
    }

    #[test]
    fn bad_quaternions_are_errors() {
        assert_eq!(Quat::from_xyzw([0.0; 4]), Err(NormalizeError::DegenerateQuaternion { norm: 0.0 }));
        assert!(matches!(Quat::from_xyzw([1e-12, 0.0, 0.0, 0.0]), Err(NormalizeError::DegenerateQuaternion { .. })));
        assert_eq!(
            Quat::from_xyzw([f64::NAN, 0.0, 0.0, 1.0]),
            Err(NormalizeError::NonFinite { quantity: "quaternion" })
        );
        assert_eq!(
            Quat::from_wxyz([1.0, f64::INFINITY, 0.0, 0.0]),
            Err(NormalizeError::NonFinite { quantity: "quaternion" })
        );
        assert_eq!(
            Quat::from_xyzw_slice(&[0.0, 0.0, 1.0]),
            Err(NormalizeError::WrongLength { quantity: "quaternion (x, y, z, w)", expected: 4, actual: 3 })
        );
        assert!(Quat::from_rotvec([f64::NAN, 0.0, 0.0]).is_err());
        assert!(Quat::from_rpy([0.0, f64::INFINITY, 0.0]).is_err());
        assert!(RotMatrix::from_rpy([f64::NAN, 0.0, 0.0]).is_err());
        assert!(RotMatrix::from_rotvec([0.0, 0.0, f64::NEG_INFINITY]).is_err());
    }

    #[test]
    fn bad_matrices_are_errors() {
        let reflection = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        assert!(matches!(
            RotMatrix::from_rows(reflection),
            Err(NormalizeError::NotARotationMatrix { determinant, .. }) if determinant == -1.0
        ));
        let scaled = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]];
        assert!(matches!(
            RotMatrix::from_rows(scaled),
            Err(NormalizeError::NotARotationMatrix { orthogonality_error, .. }) if orthogonality_error == 3.0
        ));
        let mut with_nan = yaw_90();
        with_nan[1][2] = f64::NAN;
        assert_eq!(RotMatrix::from_rows(with_nan), Err(NormalizeError::NonFinite { quantity: "rotation matrix" }));
        assert!(matches!(
            RotMatrix::from_row_major_slice(&[1.0; 8]),
            Err(NormalizeError::WrongLength { expected: 9, actual: 8, .. })
        ));
        let row_major = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(RotMatrix::from_row_major_slice(&row_major).unwrap().0, yaw_90());
    }

    #[test]
    fn multiplication_composes_like_matrices() {
        let quarter_z = Quat::from_rotvec([0.0, 0.0, FRAC_PI_2]).unwrap();
        let quarter_x = Quat::from_rotvec([FRAC_PI_2, 0.0, 0.0]).unwrap();
        // x first, then z: the y axis goes to z (by x), then stays on z.
        let composed = quarter_z * quarter_x;
        assert_close(&composed.rotate_vector([0.0, 1.0, 0.0]), &[0.0, 0.0, 1.0], 1e-15);
        // and the x axis stays x, then goes to y.
        assert_close(&composed.rotate_vector([1.0, 0.0, 0.0]), &[0.0, 1.0, 0.0], 1e-15);
        assert_same_matrix(&composed.to_matrix(), &(quarter_z.to_matrix() * quarter_x.to_matrix()), 1e-15);
        assert_close(&(quarter_z * quarter_z.conjugate()).to_xyzw(), &[0.0, 0.0, 0.0, 1.0], 1e-15);

        // Base-frame and body-frame deltas recover the factor on their side.
        let base_delta = base_frame_delta(quarter_x, composed);
        assert!(base_delta.angle_to(quarter_z) < 1e-15);
        let body_delta = body_frame_delta(quarter_z, composed);
        assert!(body_delta.angle_to(quarter_x) < 1e-15);
        assert!(base_frame_delta(quarter_z, composed).angle_to(quarter_x) > 1.0);
    }

    #[test]
    fn random_round_trips_hold_to_1e_9() {
        let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
        let mut worst = 0.0_f64;
        for _ in 0..2000 {
            let quat = rng.unit_quat();
            let matrix = quat.to_matrix();
            assert!((matrix.determinant() - 1.0).abs() < 1e-12);

            let from_matrix = RotMatrix::from_quat(quat).to_quat();
            assert!(from_matrix.w >= 0.0);
            assert!(from_matrix.angle_to(quat) < 1e-9);
            worst = worst.max(from_matrix.to_matrix().max_abs_diff(&matrix));

            let rotvec = quat.to_rotvec();
            let angle = scaled_norm(&rotvec);
            assert!(angle <= PI, "angle {angle} > pi");
            worst = worst.max(Quat::from_rotvec(rotvec).unwrap().to_matrix().max_abs_diff(&matrix));
            worst = worst.max(RotMatrix::from_rotvec(rotvec).unwrap().max_abs_diff(&matrix));
            assert_close(&matrix.to_rotvec(), &rotvec, 1e-9);

            let rpy = quat.to_rpy();
            assert!(rpy[1].abs() <= FRAC_PI_2 && rpy[0].abs() <= PI && rpy[2].abs() <= PI);
            worst = worst.max(RotMatrix::from_rpy(rpy).unwrap().max_abs_diff(&matrix));
            worst = worst.max(Quat::from_rpy(rpy).unwrap().to_matrix().max_abs_diff(&matrix));
            assert_close(&matrix.to_rpy(), &rpy, 1e-9);
        }
        assert!(worst < 1e-9, "worst matrix error {worst:e}");
    }

    #[test]
    fn random_rpy_in_principal_range_is_recovered() {
        let mut rng = XorShift(12345);
        for _ in 0..1000 {
            let rpy = [PI * rng.next_signed(), 0.999 * FRAC_PI_2 * rng.next_signed(), PI * rng.next_signed()];
            let matrix = RotMatrix::from_rpy(rpy).unwrap();
            assert_close(&matrix.to_rpy(), &rpy, 1e-9);
            assert_close(&Quat::from_rpy(rpy).unwrap().to_rpy(), &rpy, 1e-9);
            assert_same_matrix(&Quat::from_rpy(rpy).unwrap().to_matrix(), &matrix, 1e-12);
        }
    }

    #[test]
    fn random_rotvecs_up_to_pi_are_recovered() {
        let mut rng = XorShift(987_654_321);
        for _ in 0..1000 {
            let axis = rng.unit_quat();
            let axis_norm = scaled_norm(&[axis.x, axis.y, axis.z]);
            let angle = PI * 0.5 * (rng.next_signed() + 1.0);
            let rotvec = [axis.x / axis_norm * angle, axis.y / axis_norm * angle, axis.z / axis_norm * angle];
            assert_close(&Quat::from_rotvec(rotvec).unwrap().to_rotvec(), &rotvec, 1e-9);
            assert_close(&RotMatrix::from_rotvec(rotvec).unwrap().to_rotvec(), &rotvec, 1e-9);
            assert_same_matrix(
                &Quat::from_rotvec(rotvec).unwrap().to_matrix(),
                &RotMatrix::from_rotvec(rotvec).unwrap(),
                1e-12,
            );
        }
    }

    #[test]
    fn small_angles_use_the_series_without_losing_precision() {
        for angle in [1e-300, 1e-12, 1e-8, 9.99e-4, 1.001e-3] {
            let rotvec = [angle * 0.6, -angle * 0.8, 0.0];
            let quat = Quat::from_rotvec(rotvec).unwrap();
            let back = quat.to_rotvec();
            for i in 0..3 {
                assert!((back[i] - rotvec[i]).abs() <= 1e-15 * angle.max(1e-300), "{back:?} vs {rotvec:?}");
            }
            let matrix = RotMatrix::from_rotvec(rotvec).unwrap();
            assert_same_matrix(&matrix, &quat.to_matrix(), 1e-15);
        }
        // Non-unit quaternions keep their rotation (homogeneous formulas).
        let scaled = Quat { x: 3e-7, y: 0.0, z: 0.0, w: 3.0 };
        assert_close(&scaled.to_rotvec(), &[2e-7, 0.0, 0.0], 1e-20);
    }

    #[test]
    fn near_pi_rotations_keep_their_axis() {
        let skew = {
            let n = 14.0_f64.sqrt();
            [1.0 / n, 2.0 / n, -3.0 / n]
        };
        for axis in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], skew] {
            for angle in [PI - 1e-9, PI - 1e-6, PI] {
                let rotvec = [axis[0] * angle, axis[1] * angle, axis[2] * angle];
                let quat = Quat::from_rotvec(rotvec).unwrap();
                let matrix = RotMatrix::from_rotvec(rotvec).unwrap();
                assert_same_matrix(&quat.to_matrix(), &matrix, 1e-15);

                let via_quat = quat.to_rotvec();
                let via_matrix = matrix.to_rotvec();
                if angle < PI {
                    assert_close(&via_quat, &rotvec, 1e-9);
                    assert_close(&via_matrix, &rotvec, 1e-9);
                } else {
                    assert_same_rotvec_up_to_pi_sign(via_quat, rotvec, 1e-9);
                    assert_same_rotvec_up_to_pi_sign(via_matrix, rotvec, 1e-9);
                }
                assert_same_matrix(&RotMatrix::from_rotvec(via_matrix).unwrap(), &matrix, 1e-9);
                assert_same_matrix(&RotMatrix::from_rpy(matrix.to_rpy()).unwrap(), &matrix, 1e-9);
            }
        }
        // Exactly pi about x: the canonical sign is the positive axis.
        let half_turn_x = RotMatrix::from_rows([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]).unwrap();
        assert_eq!(half_turn_x.to_rotvec(), [PI, 0.0, 0.0]);
        assert_eq!(Quat { x: -1.0, y: 0.0, z: 0.0, w: 0.0 }.to_rotvec(), [PI, 0.0, 0.0]);
        assert_eq!(Quat { x: 0.0, y: 0.0, z: -1.0, w: -0.0 }.to_rotvec(), [0.0, 0.0, PI]);
        // A quaternion with w < 0 describes the short rotation the other way.
        let long_way = Quat::from_rotvec([0.0, 0.0, 1.5 * PI]).unwrap();
        assert!(long_way.w < 0.0);
        assert_close(&long_way.to_rotvec(), &[0.0, 0.0, -0.5 * PI], 1e-15);
    }

    #[test]
    fn gimbal_lock_reconstructs_the_same_matrix() {
        // pitch = +pi/2: only roll - yaw is defined; yaw is set to 0.
        let up = RotMatrix::from_rpy([0.3, FRAC_PI_2, 0.5]).unwrap();
        let rpy_up = up.to_rpy();
        assert_close(&rpy_up, &[0.3 - 0.5, FRAC_PI_2, 0.0], 1e-12);
        assert_same_matrix(&RotMatrix::from_rpy(rpy_up).unwrap(), &up, 1e-12);

        // pitch = -pi/2: only roll + yaw is defined.
        let down = RotMatrix::from_rpy([0.3, -FRAC_PI_2, 0.5]).unwrap();
        let rpy_down = down.to_rpy();
        assert_close(&rpy_down, &[0.8, -FRAC_PI_2, 0.0], 1e-12);
        assert_same_matrix(&RotMatrix::from_rpy(rpy_down).unwrap(), &down, 1e-12);

        // Just off the lock the general branch must still reconstruct the matrix.
        for offset in [1e-13, 1e-11, 1e-9, 1e-7] {
            for pitch in [FRAC_PI_2 - offset, -FRAC_PI_2 + offset] {
                let matrix = RotMatrix::from_rpy([-2.0, pitch, 2.5]).unwrap();
                let rpy = matrix.to_rpy();
                assert_same_matrix(&RotMatrix::from_rpy(rpy).unwrap(), &matrix, 1e-12);
                assert_same_matrix(&Quat::from_rpy(rpy).unwrap().to_matrix(), &matrix, 1e-12);
                assert!((rpy[1] - pitch).abs() < 1e-9);
            }
        }

        // Through the quaternion path as well (pitch exactly 90 degrees).
        let quat = Quat::from_rpy([1.0, FRAC_PI_2, -1.0]).unwrap();
        let rpy = quat.to_rpy();
        assert_close(&rpy, &[2.0, FRAC_PI_2, 0.0], 1e-7);
        assert_same_matrix(&Quat::from_rpy(rpy).unwrap().to_matrix(), &quat.to_matrix(), 1e-12);
    }
}

//! Small float helpers shared by the estimator, the controller and the mixers (no_std, libm).

use core::f32::consts::PI;

/// Wraps an angle into `[-π, π)`.
#[inline]
pub fn wrap_pi(a: f32) -> f32 {
    if !a.is_finite() {
        return 0.0;
    }
    if (-PI..PI).contains(&a) {
        return a; // already wrapped (the usual case): no `fmodf`
    }
    let mut x = libm::fmodf(a + PI, 2.0 * PI);
    if x < 0.0 {
        x += 2.0 * PI;
    }
    x - PI
}

/// Clamps `x` into `[lo, hi]` (swapped if given the wrong way round); a NaN `x` becomes 0
/// clamped, never NaN. Never panics: a NaN bound is ignored (`f32::clamp` would panic).
#[inline]
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    // Plain comparisons (false for NaN), cheaper than `min`/`max`'s NaN rules.
    let (lo, hi) = if lo > hi { (hi, lo) } else { (lo, hi) };
    let x = if x.is_nan() { 0.0 } else { x };
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// Clamps `x` into `[-m, m]` (`m` taken as its absolute value).
#[inline]
pub fn clamp_abs(x: f32, m: f32) -> f32 {
    let m = libm::fabsf(m);
    clamp(x, -m, m)
}

/// A 3-vector (x, y, z).
pub type Vec3 = [f32; 3];

/// Cross product `a × b`.
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A rotation matrix, row-major: `m[row][col]`; maps body vectors to world vectors.
pub type Mat3 = [[f32; 3]; 3];

/// `R · v`.
#[inline]
pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `Rᵀ · v`.
#[inline]
pub fn mat_t_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// Rotation matrix from Z-Y-X Euler angles (yaw ψ, then pitch θ, then roll φ), body → world.
pub fn rot_from_euler(roll: f32, pitch: f32, yaw: f32) -> Mat3 {
    let (sr, cr) = (libm::sinf(roll), libm::cosf(roll));
    let (sp, cp) = (libm::sinf(pitch), libm::cosf(pitch));
    let (sy, cy) = (libm::sinf(yaw), libm::cosf(yaw));
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// `q` (`[w, x, y, z]`) scaled to unit length; `None` if zero or not finite.
pub fn unit_quat(q: [f32; 4]) -> Option<[f32; 4]> {
    let n = libm::sqrtf(q.iter().map(|c| c * c).sum::<f32>());
    if !n.is_finite() || n < 1e-6 {
        return None;
    }
    Some([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
}

/// Z-Y-X Euler angles `(roll, pitch, yaw)` of a unit quaternion `[w, x, y, z]`, each in
/// `[-π, π]`. A zero or non-finite quaternion yields `None`.
pub fn euler_from_quat(q: [f32; 4]) -> Option<(f32, f32, f32)> {
    let [w, x, y, z] = unit_quat(q)?;
    let roll = libm::atan2f(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    let sp = clamp(2.0 * (w * y - z * x), -1.0, 1.0);
    let pitch = libm::asinf(sp);
    let yaw = libm::atan2f(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    Some((roll, pitch, yaw))
}

/// Replaces a non-finite value with `fallback`.
#[inline]
pub fn finite_or(x: f32, fallback: f32) -> f32 {
    if x.is_finite() { x } else { fallback }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn wrap_maps_into_half_open_interval() {
        assert!((wrap_pi(3.0 * PI) - (-PI)).abs() < 1e-5);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-6);
        assert!((wrap_pi(2.0 * PI + 0.25) - 0.25).abs() < 1e-5);
        assert!((wrap_pi(-2.0 * PI - 0.25) + 0.25).abs() < 1e-5);
        assert_eq!(wrap_pi(f32::NAN), 0.0);
    }

    #[test]
    fn quaternion_yaw_roundtrip() {
        let yaw = 2.5f32;
        let q = [libm::cosf(yaw / 2.0), 0.0, 0.0, libm::sinf(yaw / 2.0)];
        let (r, p, y) = euler_from_quat(q).unwrap();
        assert!(r.abs() < 1e-5 && p.abs() < 1e-5);
        assert!((y - yaw).abs() < 1e-5);
        assert!(euler_from_quat([0.0; 4]).is_none());
    }

    #[test]
    fn rotation_matches_euler_and_transpose_inverts() {
        let m = rot_from_euler(0.1, -0.2, 1.0);
        let v = [0.3, -1.0, 2.0];
        let back = mat_t_vec(&m, mat_vec(&m, v));
        for i in 0..3 {
            assert!((back[i] - v[i]).abs() < 1e-5);
        }
        // yaw of +90°: body x maps to world y.
        let m = rot_from_euler(0.0, 0.0, PI / 2.0);
        let w = mat_vec(&m, [1.0, 0.0, 0.0]);
        assert!(w[0].abs() < 1e-6 && (w[1] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn clamp_never_nan() {
        assert_eq!(clamp(f32::NAN, -1.0, 1.0), 0.0);
        assert_eq!(clamp(f32::NAN, 0.5, 1.0), 0.5);
        assert_eq!(clamp(5.0, 1.0, -1.0), 1.0);
        // A NaN bound is ignored, never a panic.
        assert_eq!(clamp(5.0, f32::NAN, 1.0), 1.0);
        assert_eq!(clamp(-5.0, -1.0, f32::NAN), -1.0);
        assert_eq!(clamp(0.3, f32::NAN, f32::NAN), 0.3);
        assert_eq!(clamp_abs(-3.0, 2.0), -2.0);
    }
}

//! Small `f64` 3-vector and quaternion helpers for the rolling model.
//!
//! Only IEEE-754 `+ - * /`, comparisons and `sqrt` (correctly rounded everywhere; taken from
//! the `libm` crate so that the host and the Cortex-M use the same implementation) are used:
//! no transcendental function, so the results are bit-identical on every target.

/// A 3-vector (metres, or a unit direction).
pub type V3 = [f64; 3];

#[inline]
pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline]
pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline]
pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub(crate) fn norm(a: V3) -> f64 {
    libm::sqrt(dot(a, a))
}

/// `a / |a|`, or `None` for a (near) zero or non-finite vector.
#[inline]
pub(crate) fn unit(a: V3) -> Option<V3> {
    let n = norm(a);
    (n > 1e-300 && n.is_finite()).then(|| scale(a, 1.0 / n))
}

/// A 3x3 matrix as rows.
pub(crate) type M3 = [V3; 3];

#[inline]
pub(crate) fn mul_mv(m: &M3, v: V3) -> V3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// `m^T v`.
#[inline]
pub(crate) fn mul_mtv(m: &M3, v: V3) -> V3 {
    add(add(scale(m[0], v[0]), scale(m[1], v[1])), scale(m[2], v[2]))
}

/// Rotates `v` by the unit quaternion `q = [w, x, y, z]` (`q v q*`).
pub(crate) fn rotate(q: [f64; 4], v: V3) -> V3 {
    let u = [q[1], q[2], q[3]];
    let t = scale(cross(u, v), 2.0);
    add(add(v, scale(t, q[0])), cross(u, t))
}

/// Rotates `v` by the inverse of the unit quaternion `q`.
pub(crate) fn rotate_inv(q: [f64; 4], v: V3) -> V3 {
    rotate([q[0], -q[1], -q[2], -q[3]], v)
}

/// Normalises a quaternion; `None` if it is not finite or (near) zero.
pub(crate) fn unit_quat(q: [f32; 4]) -> Option<[f64; 4]> {
    let q = q.map(f64::from);
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if !(n2.is_finite() && n2 > 1e-12) {
        return None;
    }
    let s = 1.0 / libm::sqrt(n2);
    Some(q.map(|c| c * s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_identities() {
        let a = [1.0, 2.0, 3.0];
        let b = [-2.0, 0.5, 4.0];
        let c = cross(a, b);
        assert_eq!(dot(c, a), 0.0);
        assert_eq!(dot(c, b), 0.0);
        assert_eq!(norm([3.0, 4.0, 0.0]), 5.0);
        assert_eq!(unit([0.0; 3]), None);
        assert_eq!(unit([f64::NAN, 0.0, 0.0]), None);
        assert_eq!(sub(add(a, b), b), a);
    }

    #[test]
    fn quaternion_rotation() {
        // 90 degrees about z: x -> y
        let h = libm::sqrt(0.5);
        let q = [h, 0.0, 0.0, h];
        let r = rotate(q, [1.0, 0.0, 0.0]);
        assert!((r[0]).abs() < 1e-15 && (r[1] - 1.0).abs() < 1e-15 && r[2].abs() < 1e-15);
        let back = rotate_inv(q, r);
        assert!((back[0] - 1.0).abs() < 1e-15 && back[1].abs() < 1e-15);
        assert_eq!(unit_quat([0.0; 4]), None);
        assert_eq!(unit_quat([f32::NAN, 0.0, 0.0, 0.0]), None);
        let u = unit_quat([2.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(u, [1.0, 0.0, 0.0, 0.0]);
        let m: M3 = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(mul_mtv(&m, mul_mv(&m, [1.0, 2.0, 3.0])), [1.0, 2.0, 3.0]);
    }
}

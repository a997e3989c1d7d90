//! The virtual IMU: a body frame for a deforming structure.
//!
//! * Orientation: the rotation that best maps the Table 2 node set (centred) onto the current
//!   nodes (centred on the centre of mass), in the least-squares sense (Kabsch, by SVD). The body
//!   axes are the model axes of Table 2: `x` along bars L5/L6, `y` along L1/L2, `z` along
//!   L3/L4; for the undeformed robot in the Table 2 orientation the quaternion is identity.
//! * Angular rate: the mean angular velocity `w = I^-1 L` of the whole structure about its
//!   centre of mass (`L` its angular momentum, `I` its inertia tensor, rods integrated
//!   exactly), expressed in the body frame.
//! * Specific force: centre-of-mass acceleration minus gravity, in the body frame (what an
//!   accelerometer at the centre of mass reads; `+g` up at rest).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use crate::world::{V3, World};

/// IMU quantities in f64 (world -> body rotation as a unit quaternion `[w, x, y, z]` with
/// `w >= 0`).
pub(crate) struct Imu {
    pub orientation_wxyz: [f64; 4],
    pub rate_body: V3,
    pub specific_force_body: V3,
}

/// Best-fit rotation from `reference` (centred) to `nodes` centred on `com`: the orthogonal
/// polar factor of `H = sum (x - c) r^T` (Kabsch), by the Newton iteration
/// `X <- (X + X^-T) / 2` (quadratic convergence; SVD only as a fallback for a degenerate `H`).
pub(crate) fn body_rotation(nodes: &[V3], reference: &[V3], com: &V3) -> Matrix3<f64> {
    let mut h = Matrix3::zeros();
    for (x, r) in nodes.iter().zip(reference) {
        h += (x - com) * r.transpose();
    }
    let scale = h.norm();
    if scale > 0.0 && h.determinant() > 1e-9 * scale * scale * scale {
        let mut x = h / scale;
        for _ in 0..30 {
            let Some(inv) = x.try_inverse() else { break };
            let next = (x + inv.transpose()) * 0.5;
            let delta = (next - x).norm();
            x = next;
            if delta < 1e-15 {
                return x;
            }
        }
        if (x.transpose() * x - Matrix3::identity()).norm() < 1e-12 {
            return x;
        }
    }
    let svd = h.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let d = (u * vt).determinant().signum();
            let fix = Matrix3::from_diagonal(&V3::new(1.0, 1.0, if d == 0.0 { 1.0 } else { d }));
            u * fix * vt
        }
        _ => Matrix3::identity(),
    }
}

pub(crate) fn measure(world: &World, reference: &[V3]) -> Imu {
    let x = world.positions();
    let v = world.velocities();
    let com = world.com();
    let vcom = world.com_velocity();
    let r = body_rotation(x, reference, &com);
    // angular momentum and inertia of uniform rods about the centre of mass
    let mut l = V3::zeros();
    let mut inertia = Matrix3::zeros();
    for (k, b) in world.bars().iter().enumerate() {
        let m = b.mass_kg;
        let (a, bb) = (x[2 * k] - com, x[2 * k + 1] - com);
        let (va, vb) = (v[2 * k] - vcom, v[2 * k + 1] - vcom);
        l += (a.cross(&va) * 2.0 + a.cross(&vb) + bb.cross(&va) + bb.cross(&vb) * 2.0) * (m / 6.0);
        let rr = (a * a.transpose() * 2.0
            + a * bb.transpose()
            + bb * a.transpose()
            + bb * bb.transpose() * 2.0)
            * (m / 6.0);
        inertia += Matrix3::identity() * rr.trace() - rr;
    }
    let w = inertia
        .try_inverse()
        .map(|i| i * l)
        .unwrap_or_else(V3::zeros);
    let sf = world.com_acceleration() - world.config().gravity_m_s2;
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let q = q.into_inner();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    Imu {
        orientation_wxyz: [s * q.w, s * q.i, s * q.j, s * q.k],
        rate_body: r.transpose() * w,
        specific_force_body: r.transpose() * sf,
    }
}

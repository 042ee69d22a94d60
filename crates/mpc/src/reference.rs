//! References the NMPC tracks, and how a reference point becomes a full reference state.
//!
//! A point-mass (PMM) reference gives position, velocity and acceleration but no attitude. The
//! reference attitude is the one whose body z axis points along the required specific force
//! `a_ref − g` (differential flatness of the quadrotor), with the body x axis as close to the
//! reference heading `yaw_rad` as that allows; the reference thrust is `‖a_ref − g‖`, and the
//! reference body rates are zero. When `‖a_ref − g‖` is tiny (free fall asked for) the thrust
//! direction falls back to world +z.

use serde::{Deserialize, Serialize};

/// One point of a reference trajectory (world frame, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefPoint {
    /// Reference position (m).
    pub pos_world: [f64; 3],
    /// Reference velocity (m/s).
    pub vel_world: [f64; 3],
    /// Reference acceleration (m/s²), gravity not included.
    pub acc_world: [f64; 3],
    /// Reference heading: yaw of the body x axis about world z (rad).
    pub yaw_rad: f64,
}

impl RefPoint {
    /// Hovering at `pos_world` with heading `yaw_rad`.
    pub fn hover(pos_world: [f64; 3], yaw_rad: f64) -> Self {
        Self { pos_world, vel_world: [0.0; 3], acc_world: [0.0; 3], yaw_rad }
    }

    /// Reference collective thrust (m/s²) and attitude quaternion body → world `[w, x, y, z]`.
    pub fn thrust_and_attitude(&self, gravity_mps2: f64) -> (f64, [f64; 4]) {
        let f = [self.acc_world[0], self.acc_world[1], self.acc_world[2] + gravity_mps2];
        let c = norm(&f);
        let zb = if c > 1e-3 * gravity_mps2.max(1e-9) { scale(&f, 1.0 / c) } else { [0.0, 0.0, 1.0] };
        let xc = [self.yaw_rad.cos(), self.yaw_rad.sin(), 0.0];
        let mut yb = cross(&zb, &xc);
        let ny = norm(&yb);
        if ny < 1e-6 {
            // Thrust horizontal and along the heading: keep body y horizontal, perpendicular to it.
            yb = [-self.yaw_rad.sin(), self.yaw_rad.cos(), 0.0];
        } else {
            yb = scale(&yb, 1.0 / ny);
        }
        let xb = cross(&yb, &zb);
        (c, quat_from_columns(&xb, &yb, &zb))
    }
}

/// Builds a reference function of absolute time from samples `points[i]` at `t0_s + i·dt_s`:
/// linear interpolation between samples; before the first sample the first point is held, and past
/// the last one the vehicle is asked to hover at the last position (velocity and acceleration zero).
pub fn sampled_reference(points: Vec<RefPoint>, t0_s: f64, dt_s: f64) -> impl Fn(f64) -> RefPoint {
    move |t: f64| {
        if points.is_empty() {
            return RefPoint::hover([0.0; 3], 0.0);
        }
        let last = points[points.len() - 1];
        let s = (t - t0_s) / dt_s;
        if !s.is_finite() || s <= 0.0 {
            return points[0];
        }
        let i = s.floor() as usize;
        if i + 1 >= points.len() {
            return RefPoint::hover(last.pos_world, last.yaw_rad);
        }
        let w = s - i as f64;
        let (a, b) = (&points[i], &points[i + 1]);
        let lerp3 = |x: &[f64; 3], y: &[f64; 3]| -> [f64; 3] { core::array::from_fn(|k| x[k] + w * (y[k] - x[k])) };
        RefPoint {
            pos_world: lerp3(&a.pos_world, &b.pos_world),
            vel_world: lerp3(&a.vel_world, &b.vel_world),
            acc_world: lerp3(&a.acc_world, &b.acc_world),
            yaw_rad: a.yaw_rad + w * (b.yaw_rad - a.yaw_rad),
        }
    }
}

fn norm(a: &[f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn scale(a: &[f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Quaternion `[w, x, y, z]` of the rotation whose matrix has columns `x`, `y`, `z`
/// (Shepperd's method: branch on the largest of the trace and the diagonal for accuracy).
pub fn quat_from_columns(x: &[f64; 3], y: &[f64; 3], z: &[f64; 3]) -> [f64; 4] {
    let (m00, m11, m22) = (x[0], y[1], z[2]);
    let (m01, m02, m10, m12, m20, m21) = (y[0], z[0], x[1], z[1], x[2], y[2]);
    let tr = m00 + m11 + m22;
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s]
    } else if m00 > m11 && m00 > m22 {
        let s = (1.0 + m00 - m11 - m22).sqrt() * 2.0;
        [(m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s]
    } else if m11 > m22 {
        let s = (1.0 + m11 - m00 - m22).sqrt() * 2.0;
        [(m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s]
    } else {
        let s = (1.0 + m22 - m00 - m11).sqrt() * 2.0;
        [(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let sgn = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [sgn * q[0] / n, sgn * q[1] / n, sgn * q[2] / n, sgn * q[3] / n]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotate(q: &[f64; 4], v: &[f64; 3]) -> [f64; 3] {
        // v' = v + 2 w (u × v) + 2 u × (u × v)
        let u = [q[1], q[2], q[3]];
        let t = scale(&cross(&u, v), 2.0);
        let c2 = cross(&u, &t);
        [v[0] + q[0] * t[0] + c2[0], v[1] + q[0] * t[1] + c2[1], v[2] + q[0] * t[2] + c2[2]]
    }

    #[test]
    fn attitude_points_thrust_along_specific_force() {
        let g = 9.8066;
        let r = RefPoint { pos_world: [0.0; 3], vel_world: [0.0; 3], acc_world: [10.0, -3.0, 2.0], yaw_rad: 0.7 };
        let (c, q) = r.thrust_and_attitude(g);
        let f = [10.0, -3.0, 2.0 + g];
        assert!((c - norm(&f)).abs() < 1e-12);
        let zb = rotate(&q, &[0.0, 0.0, 1.0]);
        for k in 0..3 {
            assert!((zb[k] - f[k] / c).abs() < 1e-12, "body z {zb:?}");
        }
        // Body y is perpendicular to the heading direction, and body x points forward along it.
        let yb = rotate(&q, &[0.0, 1.0, 0.0]);
        let xb = rotate(&q, &[1.0, 0.0, 0.0]);
        let (s, c) = 0.7f64.sin_cos();
        assert!((yb[0] * c + yb[1] * s).abs() < 1e-12, "body y not perpendicular to the heading: {yb:?}");
        assert!(xb[0] * c + xb[1] * s > 0.5, "body x not along the heading: {xb:?}");
        // Hover with a heading is a pure yaw.
        let (c, q) = RefPoint::hover([0.0; 3], 1.0).thrust_and_attitude(g);
        assert!((c - g).abs() < 1e-12);
        assert!((q[0] - 0.5f64.cos()).abs() < 1e-12 && (q[3] - 0.5f64.sin()).abs() < 1e-12, "{q:?}");
    }

    #[test]
    fn sampled_reference_interpolates_and_hovers_past_end() {
        let pts = vec![
            RefPoint { pos_world: [0.0; 3], vel_world: [1.0, 0.0, 0.0], acc_world: [2.0, 0.0, 0.0], yaw_rad: 0.0 },
            RefPoint {
                pos_world: [1.0, 0.0, 0.0],
                vel_world: [3.0, 0.0, 0.0],
                acc_world: [2.0, 0.0, 0.0],
                yaw_rad: 0.0,
            },
        ];
        let f = sampled_reference(pts, 1.0, 0.5);
        let mid = f(1.25);
        assert!((mid.pos_world[0] - 0.5).abs() < 1e-12 && (mid.vel_world[0] - 2.0).abs() < 1e-12);
        let past = f(10.0);
        assert_eq!(past, RefPoint::hover([1.0, 0.0, 0.0], 0.0));
        assert_eq!(f(0.0).vel_world[0], 1.0);
    }
}

//! The stereographic plane of a hemisphere and the planar geometry of its lookups: the projection and its inverse,
//! the clamping of query directions, barycentric coordinates in a triangle, the nearest point of a segment, and the
//! collinearity test of the samples.

use std::f64::consts::FRAC_PI_2;

use nalgebra::Matrix2;
use tt_core::Direction;

/// The largest θ used in a lookup (90° − 1e-6 rad); larger query angles are clamped to it.
pub const MAX_THETA: f64 = FRAC_PI_2 - 1e-6;

/// The stereographic projection from the south pole of a unit vector with z > −1: `(x/(1+z), y/(1+z))`.
pub fn stereographic(u: [f64; 3]) -> [f64; 2] {
    let s = 1.0 + u[2];
    [u[0] / s, u[1] / s]
}

/// The inverse of [`stereographic`]: the unit vector projecting to `p`.
pub fn inverse_stereographic(p: [f64; 2]) -> [f64; 3] {
    let r2 = p[0] * p[0] + p[1] * p[1];
    let s = 1.0 + r2;
    [2.0 * p[0] / s, 2.0 * p[1] / s, (1.0 - r2) / s]
}

/// The unit vector of a query direction after the clamping rules of the module docs.
pub fn clamped_unit(d: Direction) -> [f64; 3] {
    if !d.theta.is_finite() || !d.phi.is_finite() {
        return [0.0, 0.0, 1.0];
    }
    let u = d.to_unit();
    let zmin = MAX_THETA.cos();
    if u[2] >= zmin {
        return u;
    }
    let h = u[0].hypot(u[1]);
    let (c, s) = if h > 0.0 { (u[0] / h, u[1] / h) } else { (1.0, 0.0) };
    let st = MAX_THETA.sin();
    [st * c, st * s, zmin]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Barycentric coordinates of `q` in the triangle `p`, computed directly in the plane; `None` for a triangle
/// of (numerically) zero area.
pub(super) fn triangle_weights(p: [[f64; 2]; 3], q: [f64; 2]) -> Option<[f64; 3]> {
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let det = cross(e1, e2);
    let scale = dot2(e1, e1).max(dot2(e2, e2));
    if det.abs().is_nan() || det.abs() <= 1e-14 * scale {
        return None;
    }
    let r = sub(q, p[0]);
    let a = cross(r, e2) / det;
    let b = cross(e1, r) / det;
    let mut w = [1.0 - a - b, a, b];
    // Rounding can leave a point on an edge a hair outside: clamp and renormalise.
    for x in &mut w {
        *x = x.max(0.0);
    }
    let s: f64 = w.iter().sum();
    if s.is_nan() || s <= 0.0 {
        return None;
    }
    Some([w[0] / s, w[1] / s, w[2] / s])
}

/// The parameter t ∈ [0, 1] of the point of segment a–b nearest to q, and the squared distance to it.
pub(super) fn nearest_on_segment(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> (f64, f64) {
    let ab = sub(b, a);
    let l2 = dot2(ab, ab);
    let t = if l2 > 0.0 { (dot2(sub(q, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let p = [a[0] + t * ab[0], a[1] + t * ab[1]];
    let d = sub(q, p);
    (t, dot2(d, d))
}

/// True when every point lies within 1e-9 of one line.
pub(super) fn collinear(points: &[[f64; 2]]) -> bool {
    let n = points.len() as f64;
    let c = points.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
    let mut m = Matrix2::<f64>::zeros();
    for p in points {
        let d = sub(*p, c);
        m[(0, 0)] += d[0] * d[0];
        m[(0, 1)] += d[0] * d[1];
        m[(1, 1)] += d[1] * d[1];
    }
    m[(1, 0)] = m[(0, 1)];
    let e = m.symmetric_eigen();
    let k = if e.eigenvalues[0] >= e.eigenvalues[1] { 0 } else { 1 };
    let dir = [e.eigenvectors[(0, k)], e.eigenvectors[(1, k)]];
    let normal = [-dir[1], dir[0]];
    points.iter().all(|p| dot2(sub(*p, c), normal).abs() < 1e-9)
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::deg;
    use super::super::tps::dist3;
    use super::*;

    #[test]
    fn stereographic_round_trip() {
        let u = deg(70.0, 200.0).to_unit();
        let b = inverse_stereographic(stereographic(u));
        assert!(dist3(u, b) < 1e-14);
    }

    #[test]
    fn triangle_weights_reconstruct_point() {
        let p = [[0.0, 0.0], [1.0, 0.1], [0.2, 0.9]];
        let q = [0.3, 0.3];
        let w = triangle_weights(p, q).unwrap();
        let r = [0, 1].map(|c| w[0] * p[0][c] + w[1] * p[1][c] + w[2] * p[2][c]);
        assert!((r[0] - q[0]).abs() < 1e-14 && (r[1] - q[1]).abs() < 1e-14);
        assert!(triangle_weights([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], q).is_none());
    }
}

//! Shared test fixtures: hand-built full-rank models (identity mode matrices, basis = data).
#![allow(dead_code)]

use nalgebra::DMatrix;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Basis, DataTensor, Direction, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};

pub fn deg(t: f64, p: f64) -> Direction {
    Direction::from_degrees(t, p).unwrap()
}

/// Zenith + a ring at 30° (6) + a ring at 60° (8, offset by 10°).
pub fn lights() -> Vec<Direction> {
    let mut d = vec![deg(0.0, 0.0)];
    for k in 0..6 {
        d.push(deg(30.0, 60.0 * k as f64));
    }
    for k in 0..8 {
        d.push(deg(60.0, 45.0 * k as f64 + 10.0));
    }
    d
}

/// Zenith + a ring at 25° (5) + a ring at 55° (7).
pub fn views() -> Vec<Direction> {
    let mut d = vec![deg(0.0, 0.0)];
    for k in 0..5 {
        d.push(deg(25.0, 72.0 * k as f64 + 5.0));
    }
    for k in 0..7 {
        d.push(deg(55.0, 360.0 / 7.0 * k as f64));
    }
    d
}

/// A smooth, distinct value for every (texel, light, view).
pub fn value(t: usize, i: usize, v: usize) -> f32 {
    0.5 + 0.3 * ((t as f32) * 1.3 + (i as f32) * 0.7 + (v as f32) * 1.1).sin() + 0.01 * i as f32
}

/// The data tensor D (texels × illum × view) of `value`.
pub fn data(texels: usize, ni: usize, nv: usize) -> DataTensor {
    DataTensor::from_fn(texels, &[ni, nv], |t, idx| value(t, idx[0], idx[1])).unwrap()
}

/// The full-rank identity model of `d`: Û_illum = I, Û_view = I, T[t, i, v] = D[t, i, v].
pub fn identity_model(
    d: &DataTensor,
    width: usize,
    height: usize,
    channels: usize,
    lights: &[Direction],
    views: &[Direction],
) -> TensorTexture {
    let (ni, nv) = (lights.len(), views.len());
    assert_eq!(d.factor_dims(), &[ni, nv]);
    let t = d.texels();
    assert_eq!(t, width * height * channels);
    let mut vals = vec![0f32; t * ni * nv];
    for tt in 0..t {
        for i in 0..ni {
            for v in 0..nv {
                vals[tt * ni * nv + i * nv + v] = d.get(tt, &[i, v]);
            }
        }
    }
    let mode = |name: &str, dirs: &[Direction]| FactorMode {
        name: name.into(),
        directions: dirs.to_vec(),
        u: DMatrix::identity(dirs.len(), dirs.len()),
        sigma: vec![1.0; dirs.len()],
        merges: vec![],
    };
    TensorTexture {
        format: ImageFormat { width, height, channels, encoding: ValueEncoding::Float, linearized: false },
        modes: vec![mode(ILLUM, lights), mode(VIEW, views)],
        basis: Basis::from_f32(t, vec![ni, nv], vals).unwrap(),
        stats: FitStats::default(),
    }
}

/// The standard small model: `w × h × c` texels over `lights()` × `views()`.
pub fn model(w: usize, h: usize, c: usize) -> (TensorTexture, DataTensor) {
    let (l, v) = (lights(), views());
    let d = data(w * h * c, l.len(), v.len());
    let m = identity_model(&d, w, h, c, &l, &v);
    (m, d)
}

/// Stereographic projection, written independently of the crate.
pub fn proj(d: Direction) -> [f64; 2] {
    let (st, ct) = d.theta.sin_cos();
    let r = st / (1.0 + ct);
    [r * d.phi.cos(), r * d.phi.sin()]
}

/// Barycentric coordinates of q in triangle (a, b, c) by Cramer's rule on
/// [a-c b-c] [l1 l2]^T = q - c.
pub fn cramer(a: [f64; 2], b: [f64; 2], c: [f64; 2], q: [f64; 2]) -> [f64; 3] {
    let (m11, m12, m21, m22) = (a[0] - c[0], b[0] - c[0], a[1] - c[1], b[1] - c[1]);
    let (r1, r2) = (q[0] - c[0], q[1] - c[1]);
    let det = m11 * m22 - m12 * m21;
    let l1 = (r1 * m22 - m12 * r2) / det;
    let l2 = (m11 * r2 - r1 * m21) / det;
    [l1, l2, 1.0 - l1 - l2]
}

/// The relative max difference max|a-b| / max|b|.
pub fn rel_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let m = b.iter().fold(0f64, |m, &x| m.max(f64::from(x).abs())).max(1e-30);
    a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).abs()).fold(0.0, f64::max) / m
}

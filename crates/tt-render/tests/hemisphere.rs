//! Hemisphere lookup: exactness at samples, barycentric weights against an independent routine, outside-hull and
//! clamping rules, degenerate sets.

mod common;

use common::{cramer, deg, lights, proj};
use nalgebra::DMatrix;
use tt_core::mode::ILLUM;
use tt_core::{Direction, FactorMode};
use tt_render::hemisphere::MAX_THETA;
use tt_render::{Hemisphere, HemisphereError, Hint, Interp};

const ALL: [Interp; 3] = [Interp::Barycentric, Interp::NaturalNeighbor, Interp::ThinPlate];

/// A deterministic pseudo-random orthonormal n × r matrix (Gram–Schmidt of an LCG matrix).
fn orthonormal(n: usize, r: usize) -> DMatrix<f64> {
    let mut s = 12345u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let m = DMatrix::from_fn(n, r, |_, _| rnd());
    m.qr().q()
}

/// Queries spread over the hemisphere, none at a sample.
fn queries() -> Vec<Direction> {
    let mut q = Vec::new();
    for a in 0..9 {
        for b in 0..13 {
            q.push(deg(3.0 + 6.5 * a as f64, 7.3 + 27.7 * b as f64));
        }
    }
    q
}

#[test]
fn sampled_direction_returns_its_own_row_exactly() {
    let dirs = lights();
    let h = Hemisphere::new(&dirs).unwrap();
    let mode = FactorMode {
        name: ILLUM.into(),
        directions: dirs.clone(),
        u: orthonormal(dirs.len(), 6),
        sigma: vec![],
        merges: vec![],
    };
    for interp in ALL {
        for (i, &d) in dirs.iter().enumerate() {
            let w = h.weights(d, interp);
            assert_eq!(w.entries(), &[(i, 1.0)], "{interp}: sample {i}");
            let rep = h.representation(&mode, &w);
            let row = mode.row_f32(i);
            assert_eq!(
                rep.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                row.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
        }
    }
    // Sanity: the matrix is not trivially sparse, so the exactness above is not an accident of zeros.
    assert!(mode.u.iter().all(|&x| x != 0.0));
}

#[test]
fn barycentric_matches_an_independent_delaunay_routine() {
    let dirs = lights();
    let pts: Vec<[f64; 2]> = dirs.iter().map(|&d| proj(d)).collect();
    let h = Hemisphere::new(&dirs).unwrap();
    let mut hint = Hint::default();
    for q in queries() {
        let qp = proj(q);
        let w = h.barycentric(q);
        assert_eq!(w, h.barycentric_with_hint(q, &mut hint), "hinted lookup differs at {q:?}");
        // Every query of this set lies inside the 60° ring's hull (θ ≤ 55°; the octagon's inscribed circle is at 56.1°).
        assert_eq!(w.entries().len(), 3, "{q:?}: {w:?}");
        let idx = w.indices();
        let want = cramer(pts[idx[0]], pts[idx[1]], pts[idx[2]], qp);
        for (k, &(_, wk)) in w.entries().iter().enumerate() {
            assert!((wk - want[k]).abs() < 1e-12, "{q:?}: {w:?} vs {want:?}");
            assert!(wk >= 0.0);
        }
        assert!((w.sum() - 1.0).abs() < 1e-12);
        // The triangle is a Delaunay triangle: its circumcircle holds no other sample.
        let [a, b, c] = [pts[idx[0]], pts[idx[1]], pts[idx[2]]];
        let d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]));
        let n2 = |p: [f64; 2]| p[0] * p[0] + p[1] * p[1];
        let ux = (n2(a) * (b[1] - c[1]) + n2(b) * (c[1] - a[1]) + n2(c) * (a[1] - b[1])) / d;
        let uy = (n2(a) * (c[0] - b[0]) + n2(b) * (a[0] - c[0]) + n2(c) * (b[0] - a[0])) / d;
        let r2 = (a[0] - ux).powi(2) + (a[1] - uy).powi(2);
        for (j, p) in pts.iter().enumerate() {
            if !idx.contains(&j) {
                assert!((p[0] - ux).powi(2) + (p[1] - uy).powi(2) >= r2 * (1.0 - 1e-9), "not Delaunay at {q:?}");
            }
        }
    }
}

#[test]
fn natural_neighbour_weights_have_linear_precision() {
    let dirs = lights();
    let pts: Vec<[f64; 2]> = dirs.iter().map(|&d| proj(d)).collect();
    let h = Hemisphere::new(&dirs).unwrap();
    for q in queries() {
        let w = h.weights(q, Interp::NaturalNeighbor);
        assert!(w.entries().iter().all(|&(_, x)| x >= -1e-12), "{w:?}");
        assert!((w.sum() - 1.0).abs() < 1e-9);
        let qp = proj(q);
        for c in 0..2 {
            let s: f64 = w.entries().iter().map(|&(i, x)| x * pts[i][c]).sum();
            assert!((s - qp[c]).abs() < 1e-9, "{q:?}");
        }
    }
}

#[test]
fn thin_plate_weights_reproduce_linear_functions_of_the_unit_vector() {
    let dirs = lights();
    let units: Vec<[f64; 3]> = dirs.iter().map(|d| d.to_unit()).collect();
    let h = Hemisphere::new(&dirs).unwrap();
    for q in queries() {
        let w = h.weights(q, Interp::ThinPlate);
        assert_eq!(w.entries().len(), dirs.len());
        assert!((w.sum() - 1.0).abs() < 1e-9);
        let u = q.to_unit();
        for c in 0..3 {
            let s: f64 = w.entries().iter().map(|&(i, x)| x * units[i][c]).sum();
            assert!((s - u[c]).abs() < 1e-8, "{q:?}");
        }
    }
}

#[test]
fn outside_hull_uses_the_nearest_hull_edge_point() {
    let dirs = lights();
    let pts: Vec<[f64; 2]> = dirs.iter().map(|&d| proj(d)).collect();
    let h = Hemisphere::new(&dirs).unwrap();
    // The outer ring (60°) is samples 7..15, in φ order.
    let ring: Vec<usize> = (7..15).collect();
    let mut hull = h.hull_vertices();
    hull.sort();
    assert_eq!(hull, ring);
    for k in 0..24 {
        let q = deg(85.0, 15.0 * k as f64 + 1.0);
        let qp = proj(q);
        // Brute force: the nearest point on the ring polygon.
        let mut best = ([0.0; 2], f64::INFINITY);
        for s in 0..8 {
            let (a, b) = (pts[ring[s]], pts[ring[(s + 1) % 8]]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let t =
                (((qp[0] - a[0]) * ab[0] + (qp[1] - a[1]) * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
            let p = [a[0] + t * ab[0], a[1] + t * ab[1]];
            let d2 = (p[0] - qp[0]).powi(2) + (p[1] - qp[1]).powi(2);
            if d2 < best.1 {
                best = (p, d2);
            }
        }
        for interp in [Interp::Barycentric, Interp::NaturalNeighbor] {
            let w = h.weights(q, interp);
            assert!(w.entries().len() <= 2 && !w.entries().is_empty());
            assert!(w.entries().iter().all(|&(i, x)| x >= 0.0 && ring.contains(&i)), "{w:?}");
            assert!((w.sum() - 1.0).abs() < 1e-12);
            let p = [0, 1].map(|c| w.entries().iter().map(|&(i, x)| x * pts[i][c]).sum::<f64>());
            assert!((p[0] - best.0[0]).abs() < 1e-12 && (p[1] - best.0[1]).abs() < 1e-12, "{q:?}");
        }
        let w = h.weights(q, Interp::ThinPlate);
        assert!((w.sum() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn directions_at_or_below_the_horizon_are_clamped() {
    let h = Hemisphere::new(&lights()).unwrap();
    let at_max = Direction::new_unchecked(MAX_THETA, 0.7);
    for t in [90.0f64, 100.0, 179.0] {
        let q = Direction::new_unchecked(t.to_radians(), 0.7);
        for interp in ALL {
            let (a, b) = (h.weights(q, interp), h.weights(at_max, interp));
            assert_eq!(a.indices(), b.indices());
            for (x, y) in a.entries().iter().zip(b.entries()) {
                assert!((x.1 - y.1).abs() < 1e-9);
            }
        }
    }
    // Non-finite queries do not panic and give valid weights.
    for interp in ALL {
        let w = h.weights(Direction { theta: f64::NAN, phi: 1.0 }, interp);
        assert!((w.sum() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn degenerate_sets_are_errors() {
    assert!(matches!(Hemisphere::new(&[deg(0.0, 0.0), deg(30.0, 0.0)]), Err(HemisphereError::TooFew { count: 2 })));
    let dup = [deg(0.0, 0.0), deg(30.0, 10.0), deg(30.0, 100.0), deg(30.0, 10.0)];
    assert!(matches!(Hemisphere::new(&dup), Err(HemisphereError::Duplicate { first: 1, second: 3, .. })));
    // One vertical great circle: φ = 0° and φ = 180°, through the zenith.
    let line = [deg(0.0, 0.0), deg(30.0, 0.0), deg(60.0, 0.0), deg(45.0, 180.0), deg(80.0, 180.0)];
    assert!(matches!(Hemisphere::new(&line), Err(HemisphereError::Collinear { count: 5 })));
    // The same great circle at φ = 90°/270° (coordinates with rounding noise in x).
    let line: Vec<Direction> = [(20.0, 90.0), (40.0, 90.0), (50.0, 270.0)].iter().map(|&(t, p)| deg(t, p)).collect();
    assert!(matches!(Hemisphere::new(&line), Err(HemisphereError::Collinear { .. })));
    let bad = [deg(0.0, 0.0), deg(30.0, 10.0), Direction { theta: 2.0, phi: 0.0 }];
    assert!(matches!(Hemisphere::new(&bad), Err(HemisphereError::InvalidDirection { index: 2, .. })));
    let nan = [deg(0.0, 0.0), deg(30.0, 10.0), Direction { theta: 0.3, phi: f64::NAN }];
    assert!(matches!(Hemisphere::new(&nan), Err(HemisphereError::InvalidDirection { index: 2, .. })));
    // Three points off one line are fine.
    assert!(Hemisphere::new(&[deg(0.0, 0.0), deg(30.0, 0.0), deg(30.0, 90.0)]).is_ok());
}

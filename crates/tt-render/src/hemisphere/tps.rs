//! The thin-plate-spline system of a hemisphere: the cardinal functions of the TPS interpolant on the unit vectors,
//! φ(r) = r² ln r with a linear polynomial term in (1, x, y, z).

use nalgebra::DMatrix;

use super::weights::Weights;
use crate::error::HemisphereError;

/// Thin-plate-spline cardinal functions: `w(x) = (A⁻¹ [k(x); p(x)])[..n]` for the symmetric augmented system
/// `A = [[K, P], [Pᵀ, 0]]`, so that `Σ w_i(x) f_i` is the TPS interpolant of any data f.
#[derive(Debug, Clone)]
pub(super) struct Tps {
    pub(super) units: Vec<[f64; 3]>,
    /// Polynomial terms, as coefficients over (1, x, y, z); the constant is always kept, linear terms that are
    /// dependent on the samples (for example z on a single ring) are dropped.
    pub(super) poly: Vec<[f64; 4]>,
    /// The first n rows of A⁻¹, n × (n + k), row-major (each cardinal function's coefficients contiguous).
    pub(super) inv: Vec<f64>,
}

fn tps_kernel(r: f64) -> f64 {
    if r > 0.0 {
        r * r * r.ln()
    } else {
        0.0
    }
}

pub(super) fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn poly_eval(c: &[f64; 4], u: [f64; 3]) -> f64 {
    c[0] + c[1] * u[0] + c[2] * u[1] + c[3] * u[2]
}

impl Tps {
    pub(super) fn new(units: &[[f64; 3]]) -> Result<Self, HemisphereError> {
        let n = units.len();
        // Modified Gram–Schmidt over the sample values of 1, x, y, z, tracking coefficient vectors.
        let mut poly: Vec<[f64; 4]> = Vec::new();
        let mut vals: Vec<Vec<f64>> = Vec::new();
        for j in 0..4 {
            let mut c = [0.0; 4];
            c[j] = 1.0;
            let mut v: Vec<f64> = units.iter().map(|&u| poly_eval(&c, u)).collect();
            let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            for (pc, pv) in poly.iter().zip(&vals) {
                let d: f64 = v.iter().zip(pv).map(|(a, b)| a * b).sum();
                for (a, b) in v.iter_mut().zip(pv) {
                    *a -= d * b;
                }
                for (a, b) in c.iter_mut().zip(pc) {
                    *a -= d * b;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-8 * norm0.max(1e-300) && norm > 1e-12 {
                for a in &mut v {
                    *a /= norm;
                }
                for a in &mut c {
                    *a /= norm;
                }
                poly.push(c);
                vals.push(v);
            }
        }
        let k = poly.len();
        let m = n + k;
        let mut a = DMatrix::<f64>::zeros(m, m);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = tps_kernel(dist3(units[i], units[j]));
            }
            for (q, v) in vals.iter().enumerate() {
                a[(i, n + q)] = v[i];
                a[(n + q, i)] = v[i];
            }
        }
        let inv = a.lu().try_inverse().ok_or(HemisphereError::Singular { count: n })?;
        if inv.iter().any(|x| !x.is_finite()) {
            return Err(HemisphereError::Singular { count: n });
        }
        let mut rows = Vec::with_capacity(n * m);
        for i in 0..n {
            rows.extend(inv.row(i).iter());
        }
        Ok(Self { units: units.to_vec(), poly, inv: rows })
    }

    pub(super) fn weights(&self, u: [f64; 3]) -> Weights {
        let n = self.units.len();
        let mut b = Vec::with_capacity(n + self.poly.len());
        b.extend(self.units.iter().map(|&s| tps_kernel(dist3(u, s))));
        b.extend(self.poly.iter().map(|c| poly_eval(c, u)));
        let m = b.len();
        Weights(
            self.inv
                .chunks_exact(m)
                .enumerate()
                .map(|(i, row)| (i, row.iter().zip(&b).map(|(a, b)| a * b).sum()))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{deg, rings};
    use super::super::interp::Interp;
    use super::super::triangulation::Hemisphere;
    use tt_core::Direction;

    #[test]
    fn tps_cardinal_functions_are_exact_at_samples() {
        let h = Hemisphere::new(&rings()).unwrap();
        for (i, d) in rings().iter().enumerate() {
            let w = h.tps.as_ref().unwrap().weights(d.to_unit());
            for &(j, wj) in w.entries() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((wj - want).abs() < 1e-9, "sample {i}, weight {j}: {wj}");
            }
        }
        // Off-sample the weights still reproduce constants and linear functions.
        let q = deg(40.0, 77.0).to_unit();
        let w = h.tps.as_ref().unwrap().weights(q);
        assert!((w.sum() - 1.0).abs() < 1e-9);
        let units: Vec<[f64; 3]> = rings().iter().map(|d| d.to_unit()).collect();
        for c in 0..3 {
            let s: f64 = w.entries().iter().map(|&(i, wi)| wi * units[i][c]).sum();
            assert!((s - q[c]).abs() < 1e-9);
        }
    }

    #[test]
    fn tps_single_ring_keeps_constants() {
        // Six lights on one ring: z is constant on the samples, the polynomial term drops it, constants stay.
        let d: Vec<Direction> = (0..6).map(|k| deg(45.0, 60.0 * k as f64)).collect();
        let h = Hemisphere::new(&d).unwrap();
        assert_eq!(h.tps.as_ref().unwrap().poly.len(), 3);
        for q in [deg(0.0, 0.0), deg(20.0, 10.0), deg(44.0, 200.0)] {
            let w = h.weights(q, Interp::ThinPlate);
            assert!((w.sum() - 1.0).abs() < 1e-9);
        }
    }
}

//! The leave-one-out cross-validation behind [`Interp::Auto`]'s per-mode choice: each interior sample predicted
//! from the others, the error weighted by the mode's singular values.

use tt_core::{Direction, FactorMode};

use super::interp::Interp;
use super::triangulation::Hemisphere;
use super::weights::Weights;

impl Hemisphere {
    /// The weights with which `interp` on the hemisphere of the *other* samples predicts sample i (indices into
    /// this hemisphere's samples; `None` when the others cannot be triangulated). The thin plate's come from this
    /// hemisphere's own system by Rippa's identity — the interpolant of the others at x_i is
    /// Σ_{j≠i} −(A⁻¹)_ij / (A⁻¹)_ii · f_j — so no system is solved again; the others triangulate the rest.
    pub fn loo_weights(&self, i: usize, interp: Interp) -> Option<Weights> {
        let n = self.directions.len();
        if i >= n {
            return None;
        }
        if let (Interp::ThinPlate, Some(tps)) = (interp, &self.tps) {
            let m = n + tps.poly.len();
            let row = &tps.inv[i * m..i * m + n];
            let d = row[i];
            if d != 0.0 && d.is_finite() {
                return Some(Weights((0..n).filter(|&j| j != i).map(|j| (j, -row[j] / d)).collect()));
            }
        }
        let rest: Vec<Direction> =
            self.directions.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, &d)| d).collect();
        let needs_tps =
            matches!(interp, Interp::ThinPlate | Interp::PositiveThinPlate | Interp::Auto | Interp::HalfVector);
        let h = Hemisphere::build(&rest, needs_tps).ok()?;
        let w = h.weights(self.directions[i], interp);
        Some(Weights(w.0.into_iter().map(|(j, x)| (if j < i { j } else { j + 1 }, x)).collect()))
    }

    /// The leave-one-out error of `interp` on `mode` (whose directions must be this hemisphere's): for each
    /// sample i not on the convex hull (hull samples would test extrapolation), the hemisphere of the other
    /// samples predicts row i of Û from theirs, and the error is weighted by σ_r² per coefficient r — by the
    /// all-orthogonality of the core (paper eq. 7) the energy that coefficient error adds to a render, summed over
    /// the other mode's samples. Returns Σ_i Σ_r σ_r² (û_ir − u_ir)²; samples whose reduced set cannot be
    /// triangulated are skipped.
    pub fn loo_error(&self, mode: &FactorMode, interp: Interp) -> f64 {
        let n = self.directions.len();
        let rank = mode.u.ncols();
        if mode.u.nrows() != n || n < 4 {
            return 0.0;
        }
        let hull: std::collections::HashSet<usize> = self.hull.iter().map(|&(a, _)| a).collect();
        let mut total = 0.0;
        let mut pred = vec![0.0f64; rank];
        for i in (0..n).filter(|i| !hull.contains(i)) {
            let Some(w) = self.loo_weights(i, interp) else { continue };
            pred.iter_mut().for_each(|p| *p = 0.0);
            for &(j, wj) in w.entries() {
                for (r, p) in pred.iter_mut().enumerate() {
                    *p += wj * mode.u[(j, r)];
                }
            }
            for (r, p) in pred.iter().enumerate() {
                let sigma = mode.sigma.get(r).copied().unwrap_or(1.0);
                total += sigma * sigma * (p - mode.u[(i, r)]).powi(2);
            }
        }
        total
    }

    /// The interpolant [`Interp::Auto`] resolves to on `mode`: the one of [`Interp::AUTO_CANDIDATES`] with the least
    /// [`Hemisphere::loo_error`] (the first listed on a tie, barycentric being first).
    pub fn choose(&self, mode: &FactorMode) -> Interp {
        let mut best = (Interp::Barycentric, f64::INFINITY);
        for &c in Interp::AUTO_CANDIDATES {
            let e = self.loo_error(mode, c);
            if e < best.1 {
                best = (c, e);
            }
        }
        best.0
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::DMatrix;

    use super::super::fixtures::{deg, rings};
    use super::*;

    /// A mode over `dirs` with rank-3 coefficients f(u) given per direction, and σ = (3, 2, 1).
    fn mode_of(dirs: &[Direction], f: impl Fn([f64; 3]) -> [f64; 3]) -> FactorMode {
        let rows: Vec<[f64; 3]> = dirs.iter().map(|d| f(d.to_unit())).collect();
        let u = DMatrix::from_fn(dirs.len(), 3, |i, r| rows[i][r]);
        FactorMode { name: "view".into(), directions: dirs.to_vec(), u, sigma: vec![3.0, 2.0, 1.0], merges: vec![] }
    }

    #[test]
    fn loo_error_matches_a_direct_leave_one_out() {
        let dirs = rings();
        let mode = mode_of(&dirs, |u| [u[0] * u[0], (3.0 * u[1]).sin(), u[2].powi(3)]);
        let h = Hemisphere::new(&dirs).unwrap();
        let hull: Vec<usize> = h.hull_vertices();
        for &interp in Interp::AUTO_CANDIDATES {
            // Reference: drop each interior sample, interpolate the known function from the rest.
            let mut want = 0.0;
            for i in (0..dirs.len()).filter(|i| !hull.contains(i)) {
                let mut rest = dirs.clone();
                rest.remove(i);
                let sub = mode_of(&rest, |u| [u[0] * u[0], (3.0 * u[1]).sin(), u[2].powi(3)]);
                let w = Hemisphere::new(&rest).unwrap().weights(dirs[i], interp);
                for r in 0..3 {
                    let p: f64 = w.entries().iter().map(|&(j, wj)| wj * sub.u[(j, r)]).sum();
                    want += [9.0, 4.0, 1.0][r] * (p - mode.u[(i, r)]).powi(2);
                }
            }
            let got = h.loo_error(&mode, interp);
            assert!(want > 0.0 && (got - want).abs() <= 1e-12 * want, "{interp}: {got} vs {want}");
        }
    }

    #[test]
    fn auto_chooses_the_least_loo_error_and_its_weights_interpolate() {
        let dirs = rings();
        let h = Hemisphere::new(&dirs).unwrap();
        // Coefficients linear in the unit vector: the thin plate reproduces them exactly, the planar blends do not.
        let smooth = mode_of(&dirs, |u| [u[0], u[1], u[2]]);
        assert!(h.loo_error(&smooth, Interp::ThinPlate) < 1e-16);
        assert_eq!(h.choose(&smooth), Interp::ThinPlate);
        // The choice is the argmin over the candidates.
        let rough = mode_of(&dirs, |u| [(9.0 * u[0]).sin().max(0.0), (7.0 * u[1]).cos().abs(), u[2].powi(8)]);
        let c = h.choose(&rough);
        for &other in Interp::AUTO_CANDIDATES {
            assert!(h.loo_error(&rough, c) <= h.loo_error(&rough, other));
        }
        // Auto's weights (as a bare hemisphere lookup) sum to 1 and are exact at the samples.
        for (i, &d) in dirs.iter().enumerate() {
            assert_eq!(h.weights(d, Interp::Auto), Weights(vec![(i, 1.0)]));
        }
        assert!((h.weights(deg(40.0, 77.0), Interp::Auto).sum() - 1.0).abs() < 1e-9);
    }
}

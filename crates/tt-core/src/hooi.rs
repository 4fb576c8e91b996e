//! Dimensionality reduction: truncation of the N-mode SVD refined by alternating least squares (HOOI, De Lathauwer,
//! De Moor & Vandewalle 2000), as the paper prescribes for Û_view and Û_illum (§3).

use nalgebra::DMatrix;

use crate::eig::sym_eig;
use crate::error::{Result, TtError};
use crate::gram::projected_gram_tuned;
use crate::hosvd::NModeSvd;
use crate::source::Source;
use crate::tuning::Tuning;

/// Changes of ‖D − D̂‖² below this fraction of ‖D‖² are within the f32 rounding of the Gram matrices (twice the
/// fluctuation measured between sweeps at convergence), so HOOI treats them as converged.
pub const ROUNDING_FLOOR: f64 = 2e-8;

/// Largest ratio of two successive error decreases under which [`converged`] extrapolates the decreases to come.
pub const FAST_RATIO: f64 = 0.1;

/// Whether HOOI has converged, given `errors`: ‖D − D̂‖² of the truncated N-mode SVD, then after each sweep.
///
/// The error is within `tol` of its converged value (`tol` relative to the previous error, at least `floor`) when
/// the last sweep changed it by no more than that, or when the decreases collapse: the last two decreases Δ_{k−1},
/// Δ_k shrink by ρ = Δ_k / Δ_{k−1} ≤ [`FAST_RATIO`], and the decrease still to come if they keep shrinking
/// geometrically, Δ_k·ρ / (1 − ρ) (ALS converges linearly), is no more than that. The second test saves the sweep
/// that would only confirm a fast convergence. False when `tol` is 0 or fewer than two errors are known.
pub fn converged(errors: &[f64], tol: f64, floor: f64) -> bool {
    let &[.., prev, err] = errors else { return false };
    if tol <= 0.0 {
        return false;
    }
    let limit = (tol * prev).max(floor);
    let last = prev - err;
    if last.abs() <= limit {
        return true;
    }
    // The decrease before the last one, when there was one.
    let &[.., before, _, _] = errors else { return false };
    let earlier = before - prev;
    let rho = last / earlier;
    last > 0.0 && earlier > 0.0 && rho <= FAST_RATIO && last * rho / (1.0 - rho) <= limit
}

/// Stopping rule of the ALS iterations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HooiOptions {
    /// At most this many sweeps over the truncated modes.
    pub max_iter: usize,
    /// Stop when the error ‖D − D̂‖² is within this fraction of its converged value, as [`converged`] judges it
    /// (or within the rounding floor [`ROUNDING_FLOOR`] of ‖D‖²). Zero disables early stopping: exactly
    /// `max_iter` sweeps run.
    pub tol: f64,
}

impl Default for HooiOptions {
    fn default() -> Self {
        Self { max_iter: 25, tol: 1e-6 }
    }
}

/// The truncated mode matrices and their error history.
#[derive(Debug, Clone)]
pub struct Truncation {
    /// Û_n, `I_n × R_n`, orthonormal columns.
    pub u: Vec<DMatrix<f64>>,
    /// ‖D − D̂‖² (eq. 3) of the truncated N-mode SVD (entry 0) and after each ALS sweep.
    pub errors: Vec<f64>,
    /// ALS sweeps run; 0 when the truncated N-mode SVD is already optimal (at most one mode truncated).
    pub iterations: usize,
    /// The final ‖D − D̂‖² (eq. 3).
    pub error_sq: f64,
    /// ‖Z‖², the squared norm of the truncated core (= ‖D̂‖²).
    pub core_norm_sq: f64,
}

/// Checks per-mode ranks against the mode sizes.
pub fn check_ranks(dims: &[usize], ranks: &[usize]) -> Result<()> {
    if ranks.len() != dims.len() {
        return Err(TtError::Shape {
            arg: "ranks",
            detail: format!("{} ranks for {} factor modes", ranks.len(), dims.len()),
        });
    }
    for (n, (&r, &d)) in ranks.iter().zip(dims).enumerate() {
        if r == 0 || r > d {
            return Err(TtError::Rank { mode: n, name: format!("factor mode {n}"), rank: r, max: d });
        }
    }
    Ok(())
}

fn leading(u: &DMatrix<f64>, r: usize) -> DMatrix<f64> {
    u.columns(0, r).into_owned()
}

/// The projection ranks of the HOOI step of mode `n`: `ranks[m]` for every other truncated mode m, `dims[m]`
/// (no projection) for mode n and the modes kept whole; with `complement`, the step whose one projection keeps
/// more than half of its mode projects onto the discarded part instead, `dims[m] − ranks[m]` (see [`hooi`]).
/// Returns the ranks and whether the complement is taken.
#[doc(hidden)]
pub fn step_ranks(dims: &[usize], ranks: &[usize], n: usize, complement: bool) -> (Vec<usize>, bool) {
    let mut r: Vec<usize> = (0..dims.len()).map(|m| if m == n { dims[m] } else { ranks[m] }).collect();
    let others: Vec<usize> = (0..dims.len()).filter(|&m| m != n && ranks[m] < dims[m]).collect();
    let use_complement = complement && others.len() == 1 && 2 * ranks[others[0]] > dims[others[0]];
    if use_complement {
        r[others[0]] = dims[others[0]] - ranks[others[0]];
    }
    (r, use_complement)
}

/// GEMM flops of one HOOI sweep of [`hooi`] over a source of `texels` texels: one
/// [`crate::gram::projected_gram_flops`] per truncated mode, with the projections [`hooi`] applies (the discarded
/// part where it takes the complement); zero when at most one mode is truncated (no sweep runs).
pub fn sweep_flops(texels: usize, dims: &[usize], ranks: &[usize]) -> f64 {
    sweep_flops_tuned(texels, dims, ranks, &Tuning::default())
}

/// [`sweep_flops`] of [`hooi_tuned`] with `tuning`.
#[doc(hidden)]
pub fn sweep_flops_tuned(texels: usize, dims: &[usize], ranks: &[usize], tuning: &Tuning) -> f64 {
    let truncated: Vec<usize> = (0..dims.len()).filter(|&n| ranks[n] < dims[n]).collect();
    if truncated.len() <= 1 {
        return 0.0;
    }
    truncated
        .iter()
        .map(|&n| {
            crate::gram::projected_gram_flops(texels, dims, n, &step_ranks(dims, ranks, n, tuning.hooi_complement).0)
        })
        .sum()
}

/// Truncates the N-mode SVD `svd` of `src` to `ranks` and refines it with HOOI.
///
/// Each sweep updates every truncated mode n in turn to the R_n leading eigenvectors of the Gram of
/// D ×_{m≠n} Û_mᵀ, which maximises ‖Z‖² given the other modes, so the error never increases. Modes kept at full rank
/// are orthogonal rotations and are left out of the projections (they change no Gram). When at most one mode is
/// truncated the truncated N-mode SVD is already optimal (it is the SVD of that unfolding), so no sweep runs.
///
/// Where a step projects one other mode m and keeps more than half of it (for a BTF at 27 × 61 of 81 × 81, the
/// illumination step projects views onto 61 of 81), it projects onto the discarded part instead, with the
/// remaining eigenvectors Ū_m of mode m's last Gram, and subtracts: with P_m = Û_mÛ_mᵀ = I − Ū_mŪ_mᵀ,
/// `D_(n)(P_m ⊗ I)D_(n)ᵀ = G_n − D_(n)(Ū_mŪ_mᵀ ⊗ I)D_(n)ᵀ`, where G_n = U_n Λ_n U_nᵀ is the N-mode SVD's own Gram.
/// The same matrix for a fraction of the work (20 of 81 columns rather than 61 at 27 × 61).
pub fn hooi(src: Source<'_>, svd: &NModeSvd, ranks: &[usize], opts: &HooiOptions) -> Result<Truncation> {
    hooi_tuned(src, svd, ranks, opts, &Tuning::default())
}

/// [`hooi`] with explicit tuning (for benchmarks and probes).
#[doc(hidden)]
pub fn hooi_tuned(
    src: Source<'_>,
    svd: &NModeSvd,
    ranks: &[usize],
    opts: &HooiOptions,
    tuning: &Tuning,
) -> Result<Truncation> {
    let dims = src.factor_dims();
    check_ranks(dims, ranks)?;
    if svd.u.len() != dims.len() || svd.u.iter().zip(dims).any(|(u, &d)| u.nrows() != d) {
        return Err(TtError::Shape { arg: "svd", detail: "the N-mode SVD does not belong to this tensor".into() });
    }
    if opts.tol.is_nan() || opts.tol < 0.0 {
        return Err(TtError::Invalid {
            arg: "tol",
            detail: format!("must be a non-negative number, got {}", opts.tol),
        });
    }
    let norm_sq = svd.norm_sq;
    let mut u: Vec<DMatrix<f64>> = svd.u.iter().zip(ranks).map(|(u, &r)| leading(u, r)).collect();
    let truncated: Vec<usize> = (0..dims.len()).filter(|&n| ranks[n] < dims[n]).collect();
    if truncated.len() <= 1 {
        // Optimal already: eq. (3) reduces to the discarded eigenvalues of the one truncated mode (no cancellation).
        let error_sq = svd.error_bound_sq(ranks);
        return Ok(Truncation { u, errors: vec![error_sq], iterations: 0, error_sq, core_norm_sq: norm_sq - error_sq });
    }
    let mut errors = Vec::new();
    let mut iterations = 0;
    let mut core = 0.0;
    // Every eigenvector of each mode's last Gram: Û_m and the discarded Ū_m, for the complement steps.
    let mut full: Vec<DMatrix<f64>> = svd.u.clone();
    for it in 0..=opts.max_iter {
        for (k, &n) in truncated.iter().enumerate() {
            let (step, complement) = step_ranks(dims, ranks, n, tuning.hooi_complement);
            let bars: Vec<Option<DMatrix<f64>>> = (0..dims.len())
                .map(|m| (complement && step[m] < dims[m]).then(|| full[m].columns(ranks[m], step[m]).into_owned()))
                .collect();
            let others: Vec<Option<&DMatrix<f64>>> = (0..dims.len())
                .map(|m| match &bars[m] {
                    Some(bar) => Some(bar),
                    None => (m != n && step[m] < dims[m]).then_some(&u[m]),
                })
                .collect();
            let mut g = projected_gram_tuned(src, n, &others, tuning)?;
            if complement {
                // G̃_n = G_n − Gram of the discarded part, G_n = U_n Λ_n U_nᵀ.
                let un = &svd.u[n];
                let lambda = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&svd.eigenvalues[n]));
                g = un * lambda * un.transpose() - g;
                // Exactly symmetric, as the eigensolver expects.
                g = (&g + g.transpose()) * 0.5;
            }
            if it == 0 && k == 0 {
                // The truncated N-mode SVD's own error: ‖Z‖² = tr(Û_nᵀ G̃_n Û_n) with the initial Û_n.
                let un = &u[n];
                let z = (un.transpose() * &g * un).trace();
                errors.push((norm_sq - z).max(0.0));
                if opts.max_iter == 0 {
                    core = z;
                    break;
                }
            }
            let e = sym_eig(&g)?;
            u[n] = leading(&e.vectors, ranks[n]);
            full[n] = e.vectors;
            core = e.values.iter().take(ranks[n]).sum::<f64>();
        }
        if opts.max_iter == 0 {
            break;
        }
        iterations = it + 1;
        errors.push((norm_sq - core).max(0.0));
        // Changes under the rounding floor of the f32 Gram accumulation (about 1e-8 of ‖D‖², measured) are noise,
        // not progress. `tol = 0` runs exactly `max_iter` sweeps.
        if iterations >= opts.max_iter || converged(&errors, opts.tol, ROUNDING_FLOOR * norm_sq) {
            break;
        }
    }
    let error_sq = *errors.last().unwrap_or(&0.0);
    for un in &mut u {
        crate::eig::canonical_signs(un);
    }
    Ok(Truncation { u, errors, iterations, error_sq, core_norm_sq: core })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hosvd::nmode_svd;
    use crate::tensor::DataTensor;

    #[test]
    fn convergence_is_a_small_last_change_or_collapsing_decreases() {
        // A last change within tol (relative to the error before it) or within the floor; an increase counts too.
        assert!(converged(&[10.0, 9.99999], 1e-5, 0.0));
        assert!(!converged(&[10.0, 9.99], 1e-5, 0.0));
        assert!(converged(&[10.0, 9.99], 1e-5, 0.02));
        assert!(converged(&[10.0, 9.0, 9.000001], 1e-5, 0.0));
        assert!(!converged(&[10.0, 9.0, 9.5], 1e-5, 0.0));
        // Decreases of 90 then 1 (ρ = 1/90): about 1/89 = 0.011236 still to come. Within tol·9·10 = limit only when
        // the limit is above that, not when it is between Δ·ρ = 0.011111 and Δ·ρ/(1 − ρ).
        assert!(converged(&[100.0, 10.0, 9.0], 1.13e-3, 0.0));
        assert!(!converged(&[100.0, 10.0, 9.0], 1.12e-3, 0.0));
        // The Bonn JPEG folder at 27 × 61: the second sweep's decrease is 0.36 % of the first's.
        assert!(converged(&[2_572_621.887_811, 2_569_280.403_855, 2_569_268.470_605], 1e-6, 6.1));
        // Decreases of 40 then 10 (ρ = 1/4) leave about 3.3 to come, within a limit of 6, but ρ is too large to
        // trust the extrapolation: only a last change within the limit stops.
        assert!(!converged(&[100.0, 60.0, 50.0], 0.1, 0.0));
        assert!(converged(&[100.0, 60.0, 55.0], 0.1, 0.0));
        // No stop with tol 0 or before two errors are known.
        assert!(!converged(&[10.0, 10.0], 0.0, 1.0));
        assert!(!converged(&[10.0], 1.0, 1.0));
        assert!(!converged(&[], 1.0, 1.0));
    }

    #[test]
    fn the_complement_step_gives_the_direct_steps_result() {
        // 6 × 8 at 2 × 5: the illumination step keeps 5 of 8 views, so it takes the complement (3 columns); the view
        // step projects illumination directly. Both ways must give the same sweeps to f32 rounding.
        let d = DataTensor::from_fn(400, &[6, 8], |t, i| {
            let mut z = ((t * 48 + i[0] * 8 + i[1]) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z ^= z >> 31;
            (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .unwrap();
        let svd = nmode_svd(Source::Data(&d)).unwrap();
        let opts = HooiOptions { max_iter: 4, tol: 0.0 };
        assert_eq!(step_ranks(&[6, 8], &[2, 5], 0, true), (vec![6, 3], true));
        assert_eq!(step_ranks(&[6, 8], &[2, 5], 1, true), (vec![2, 8], false));
        let direct = Tuning { hooi_complement: false, ..Tuning::default() };
        let a = hooi_tuned(Source::Data(&d), &svd, &[2, 5], &opts, &Tuning::default()).unwrap();
        let b = hooi_tuned(Source::Data(&d), &svd, &[2, 5], &opts, &direct).unwrap();
        assert_eq!(a.iterations, 4);
        for (x, y) in a.errors.iter().zip(&b.errors) {
            assert!((x - y).abs() <= 1e-6 * svd.norm_sq, "errors {:?} against {:?}", a.errors, b.errors);
        }
        assert!(a.errors[0] - a.errors[4] > 1e-4 * a.errors[0], "HOOI did not improve: {:?}", a.errors);
        for (ua, ub) in a.u.iter().zip(&b.u) {
            // The same subspaces: Û_aᵀ Û_b is orthogonal.
            let p = ua.transpose() * ub;
            let e = (p.transpose() * &p - DMatrix::<f64>::identity(ua.ncols(), ua.ncols())).norm();
            assert!(e < 1e-5, "subspaces differ by {e}");
        }
        assert_eq!(
            sweep_flops(1, &[6, 8], &[2, 5]),
            crate::gram::projected_gram_flops(1, &[6, 8], 0, &[6, 3])
                + crate::gram::projected_gram_flops(1, &[6, 8], 1, &[2, 8])
        );
    }
}

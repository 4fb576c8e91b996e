//! Properties of the N-mode SVD, HOOI, the basis and PCA, checked against independent dense references
//! (nalgebra's SVD of explicitly built unfoldings, explicit reconstructions in f64).

use nalgebra::DMatrix;
use tt_core::basis::{basis_to_tensor, reconstruct, tensortextures_basis};
use tt_core::fit::{compress, fit, FitOptions};
use tt_core::gram::gram;
use tt_core::hooi::{hooi, HooiOptions, ROUNDING_FLOOR};
use tt_core::hosvd::nmode_svd;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::pca::pca;
use tt_core::unfold::{multi_mode_dot, unfold, TensorMode};
use tt_core::{DataTensor, Ranks, Source, TtError};

/// Names for the factor modes of the test tensors (two or three modes).
const MODES: [&str; 3] = [ILLUM, VIEW, "time"];

fn modes(d: &DataTensor) -> &'static [&'static str] {
    &MODES[..d.order()]
}

/// Ranks for the modes in storage order, keyed by their names.
fn ranks(r: &[usize]) -> Ranks {
    MODES.iter().copied().zip(r.iter().copied()).collect()
}

/// A deterministic pseudo-random generator (SplitMix64), so the tests need no extra crate.
struct Rng(u64);
impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

fn random_tensor(texels: usize, dims: &[usize], seed: u64) -> DataTensor {
    let mut r = Rng(seed);
    let n = texels * dims.iter().product::<usize>();
    DataTensor::from_vec((0..n).map(|_| r.next_f32()).collect(), texels, dims).unwrap()
}

/// A random orthonormal `n × r` matrix (QR of a random matrix).
fn random_orthonormal(n: usize, r: usize, rng: &mut Rng) -> DMatrix<f64> {
    let a = DMatrix::<f64>::from_fn(n, r, |_, _| f64::from(rng.next_f32()));
    a.qr().q().columns(0, r).into_owned()
}

/// The largest principal angle between the column spaces of two orthonormal matrices.
fn largest_principal_angle(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let s = (a.transpose() * b).svd(false, false).singular_values;
    s.iter().fold(f64::INFINITY, |m, &x| m.min(x)).clamp(-1.0, 1.0).acos()
}

fn rel_diff(a: &[f32], b: &[f32]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
    let den: f64 = b.iter().map(|&y| f64::from(y).powi(2)).sum();
    (num / den).sqrt()
}

/// D̂ = T ×₂ Û_2 ⋯ ×_N Û_N, rebuilt explicitly from the basis.
fn reconstruct_tensor(f: &tt_core::fit::Fit) -> DataTensor {
    let t = basis_to_tensor(&f.basis).unwrap();
    let prods: Vec<(TensorMode, &DMatrix<f64>)> =
        f.u.iter().enumerate().map(|(n, u)| (TensorMode::Factor(n), u)).collect();
    multi_mode_dot(&t, &prods).unwrap()
}

#[test]
fn mode_matrices_match_dense_svd_of_explicit_unfoldings() {
    let d = random_tensor(60, &[5, 7], 1);
    let svd = nmode_svd(Source::Data(&d)).unwrap();
    for n in 0..2 {
        let dense = unfold(&d, TensorMode::Factor(n)).unwrap().svd(true, false);
        let mut sv: Vec<(f64, usize)> = dense.singular_values.iter().copied().zip(0..).collect();
        sv.sort_by(|a, b| b.0.total_cmp(&a.0));
        let u_dense = dense.u.unwrap();
        for (k, &(s, col)) in sv.iter().enumerate() {
            let ours = svd.sigma[n][k];
            assert!((ours - s).abs() <= 1e-5 * s, "mode {n} σ_{k}: {ours} vs {s}");
            // Each singular vector spans the same line (random data: distinct singular values).
            let a = svd.u[n].columns(k, 1).into_owned();
            let b = u_dense.columns(col, 1).into_owned();
            assert!(largest_principal_angle(&a, &b) < 1e-4, "mode {n} vector {k}");
        }
        // Leading subspaces of every size agree too.
        for r in 1..=svd.u[n].ncols() {
            let idx: Vec<usize> = sv.iter().take(r).map(|&(_, c)| c).collect();
            let b = u_dense.select_columns(&idx);
            assert!(largest_principal_angle(&svd.u[n].columns(0, r).into_owned(), &b) < 1e-4);
        }
        // Orthonormal, with the deterministic sign convention.
        let u = &svd.u[n];
        assert!((u.transpose() * u - DMatrix::<f64>::identity(u.ncols(), u.ncols())).norm() < 1e-10);
        for c in 0..u.ncols() {
            assert!(u[(u.column(c).iamax(), c)] > 0.0);
        }
    }
}

#[test]
fn full_rank_basis_reproduces_the_data() {
    // D = T ×₂ U_illum ×₃ U_view at full rank (eqs. 5–7).
    let d = random_tensor(300, &[6, 9], 2);
    let f = fit(&d, modes(&d), &FitOptions::default()).unwrap();
    assert_eq!(f.basis.ranks(), &[6, 9]);
    let dh = reconstruct_tensor(&f);
    assert!(rel_diff(dh.as_slice(), d.as_slice()) < 1e-6);
    assert_eq!(f.stats.error_sq, 0.0);
    // Every sample image is reproduced through the eq. 8 kernel with its own coefficient rows.
    for (i, v) in [(0, 0), (5, 8), (3, 2)] {
        let img = reconstruct(&f.basis, &f.u, &[i, v]).unwrap();
        assert!(rel_diff(&img, d.image(i * 9 + v)) < 1e-6);
    }
}

#[test]
fn eq3_error_is_exact_and_within_eq4_bound() {
    let d = random_tensor(200, &[6, 8], 3);
    for ranks in [vec![3, 8], vec![6, 4], vec![2, 3], vec![5, 7], vec![1, 1]] {
        let f = fit(&d, modes(&d), &FitOptions { ranks: crate::ranks(&ranks), ..Default::default() }).unwrap();
        let dh = reconstruct_tensor(&f);
        let explicit: f64 =
            d.as_slice().iter().zip(dh.as_slice()).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum();
        let eq3 = f.stats.error_sq;
        assert!(
            (eq3.sqrt() - explicit.sqrt()).abs() <= 1e-5 * explicit.sqrt(),
            "ranks {ranks:?}: eq. 3 gives {eq3}, explicit {explicit}"
        );
        assert!(eq3 <= f.stats.error_bound_sq * (1.0 + 1e-9), "ranks {ranks:?}: eq. 4 bound violated");
        // ‖D‖² − ‖T‖² (from the stored basis) agrees as well.
        assert!(((f.stats.data_norm_sq - f.basis.norm_sq()) - eq3).abs() <= 1e-4 * f.stats.data_norm_sq);
    }
}

#[test]
fn hooi_error_never_increases_and_improves_on_truncated_nmode_svd() {
    // A tensor with decaying but coupled spectra, where HOOI has something to improve.
    let d = random_tensor(150, &[8, 10], 4);
    let svd = nmode_svd(Source::Data(&d)).unwrap();
    let t = hooi(Source::Data(&d), &svd, &[3, 4], &HooiOptions { max_iter: 30, tol: 0.0 }).unwrap();
    assert!(t.iterations >= 1);
    assert_eq!(t.errors.len(), t.iterations + 1);
    // Monotone up to the f32 rounding floor of the Grams (1e-7 of ‖D‖²); the early sweeps decrease clearly.
    for w in t.errors.windows(2) {
        assert!(w[1] <= w[0] + 1e-7 * svd.norm_sq, "error increased: {:?}", t.errors);
    }
    assert!(t.errors[0] - t.errors[3] > 1e-3 * t.errors[0], "HOOI did not improve: {:?}", t.errors);
    assert!(t.error_sq <= t.errors[0]);
    // The truncated N-mode SVD's error (entry 0) computed independently from an explicit reconstruction.
    let u0: Vec<DMatrix<f64>> = svd.u.iter().zip([3, 4]).map(|(u, r)| u.columns(0, r).into_owned()).collect();
    let b = tensortextures_basis(Source::Data(&d), &u0).unwrap();
    let tt = basis_to_tensor(&b).unwrap();
    let dh = multi_mode_dot(&tt, &[(TensorMode::Factor(0), &u0[0]), (TensorMode::Factor(1), &u0[1])]).unwrap();
    let explicit: f64 =
        d.as_slice().iter().zip(dh.as_slice()).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum();
    assert!((t.errors[0] - explicit).abs() <= 1e-5 * explicit);
    // Orthonormal columns after refinement.
    for u in &t.u {
        assert!((u.transpose() * u - DMatrix::<f64>::identity(u.ncols(), u.ncols())).norm() < 1e-9);
    }
}

#[test]
fn hooi_stops_within_its_tolerance_of_the_converged_error_without_a_confirming_sweep() {
    // BTF-like data (the coins preset at 8² texels under the Bonn dome, 81 × 81) at the Bonn ranks 27 × 61: the
    // first sweep takes most of the decrease, the second a hundredth of that, and later sweeps only move within the
    // f32 floor. Wherever the default rule stops, the error is within `tol` (or the floor) of where 30 sweeps
    // settle; and it stops after the second sweep, whose decrease says that the rest is below any `tol` here,
    // without a third that would only confirm it.
    let synth = tt_synth::Synth::new(tt_synth::SynthOptions { preset: tt_synth::Preset::Coins, res: 8, seed: 1 })
        .expect("valid synth options");
    let dirs = tt_synth::bonn_directions();
    let d = synth.tensor(&dirs, &dirs).unwrap();
    let svd = nmode_svd(Source::Data(&d)).unwrap();
    let ranks = [27, 61];
    let floor = ROUNDING_FLOOR * svd.norm_sq;
    let long = hooi(Source::Data(&d), &svd, &ranks, &HooiOptions { max_iter: 30, tol: 0.0 }).unwrap();
    let settled = long.errors.iter().copied().fold(f64::INFINITY, f64::min);
    let e = &long.errors;
    assert!(e[1] - e[2] > floor && e[1] - e[2] < 0.01 * (e[0] - e[1]) && e[2] - settled <= floor, "{e:?}");
    for tol in [1e-3, 1e-5, 1e-7] {
        let t = hooi(Source::Data(&d), &svd, &ranks, &HooiOptions { max_iter: 30, tol }).unwrap();
        assert_eq!(t.errors, e[..=t.iterations], "tol {tol}: the sweeps are not the same");
        assert!(t.error_sq - settled <= (tol * t.error_sq).max(floor), "tol {tol}: stopped early: {e:?}");
        assert_eq!(t.iterations, 2, "tol {tol}: {:?}", t.errors);
    }
}

#[test]
fn one_truncated_mode_skips_iterations() {
    let d = random_tensor(100, &[5, 6], 5);
    let f = fit(&d, modes(&d), &FitOptions { ranks: ranks(&[2, 6]), ..Default::default() }).unwrap();
    assert_eq!(f.stats.iterations, 0);
    // Optimal: equals the discarded eigenvalues of G_illum, which is also the eq. 4 bound.
    assert!((f.stats.error_sq - f.stats.error_bound_sq).abs() <= 1e-12 * f.stats.data_norm_sq);
}

#[test]
fn exact_multilinear_rank_is_recovered_exactly() {
    let mut rng = Rng(6);
    let (t, i, v, r1, r2) = (120, 7, 9, 3, 2);
    let ui = random_orthonormal(i, r1, &mut rng);
    let uv = random_orthonormal(v, r2, &mut rng);
    // Core with full texel mode: C[t, a, b] random, D = C ×₂ U_i ×₃ U_v.
    let c = random_tensor(t, &[r1, r2], 7);
    let d = multi_mode_dot(&c, &[(TensorMode::Factor(0), &ui), (TensorMode::Factor(1), &uv)]).unwrap();
    let f = fit(&d, modes(&d), &FitOptions { ranks: ranks(&[r1, r2]), ..Default::default() }).unwrap();
    let dh = reconstruct_tensor(&f);
    assert!(rel_diff(dh.as_slice(), d.as_slice()) < 1e-5);
    assert!(f.stats.rel_error() < 1e-3, "rel error {}", f.stats.rel_error());
    assert!(largest_principal_angle(&f.u[0], &ui) < 1e-4);
    assert!(largest_principal_angle(&f.u[1], &uv) < 1e-4);
}

#[test]
fn results_are_bit_identical_across_runs_and_thread_counts() {
    let d = random_tensor(40_000, &[4, 5], 8);
    let opts = FitOptions { ranks: ranks(&[2, 3]), ..Default::default() };
    let a = fit(&d, modes(&d), &opts).unwrap();
    let b = fit(&d, modes(&d), &opts).unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let c = one.install(|| fit(&d, modes(&d), &opts).unwrap());
    for other in [&b, &c] {
        assert_eq!(a.u, other.u);
        assert_eq!(a.basis.to_f32_vec(), other.basis.to_f32_vec());
        assert_eq!(a.stats, other.stats);
        assert_eq!(a.errors, other.errors);
    }
}

#[test]
fn four_mode_tensor_works() {
    // texel × illum × view × exposure (the paper's future work).
    let d = random_tensor(80, &[4, 5, 3], 9);
    let svd = nmode_svd(Source::Data(&d)).unwrap();
    for n in 0..3 {
        let dense = unfold(&d, TensorMode::Factor(n)).unwrap().svd(false, false).singular_values;
        let mut s: Vec<f64> = dense.iter().copied().collect();
        s.sort_by(|a, b| b.total_cmp(a));
        for (k, &x) in s.iter().enumerate() {
            assert!((svd.sigma[n][k] - x).abs() <= 1e-5 * x);
        }
    }
    let full = fit(&d, modes(&d), &FitOptions::default()).unwrap();
    assert!(rel_diff(reconstruct_tensor(&full).as_slice(), d.as_slice()) < 1e-6);
    let f = fit(&d, modes(&d), &FitOptions { ranks: ranks(&[2, 3, 2]), ..Default::default() }).unwrap();
    let dh = reconstruct_tensor(&f);
    let explicit: f64 =
        d.as_slice().iter().zip(dh.as_slice()).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum();
    assert!((f.stats.error_sq.sqrt() - explicit.sqrt()).abs() <= 1e-5 * explicit.sqrt());
    assert!(f.stats.error_sq <= f.stats.error_bound_sq);
    let img = reconstruct(&f.basis, &f.u, &[1, 2, 0]).unwrap();
    assert!(rel_diff(&img, dh.image(5 * 3 + 2 * 3)) < 1e-5);
}

#[test]
fn gram_matches_f64_reference_on_a_million_texels() {
    let d = random_tensor(1 << 20, &[3, 4], 10);
    for n in 0..2 {
        let g = gram(Source::Data(&d), n).unwrap();
        // f64 reference straight from the definition: G[a, b] = Σ_{t, other} D[t, a, ·] D[t, b, ·].
        let dims = [3usize, 4];
        let mut r = DMatrix::<f64>::zeros(dims[n], dims[n]);
        let other = dims[1 - n];
        for a in 0..dims[n] {
            for b in 0..dims[n] {
                let mut s = 0f64;
                for o in 0..other {
                    let (fa, fb) = if n == 0 { (a * 4 + o, b * 4 + o) } else { (o * 4 + a, o * 4 + b) };
                    s += d.image(fa).iter().zip(d.image(fb)).map(|(&x, &y)| f64::from(x) * f64::from(y)).sum::<f64>();
                }
                r[(a, b)] = s;
            }
        }
        let rel = (&g - &r).norm() / r.norm();
        assert!(rel <= 1e-6, "mode {n}: relative error {rel}");
    }
}

#[test]
fn pca_matches_dense_svd_and_its_error() {
    let d = random_tensor(500, &[3, 4], 11);
    let p = pca(&d).unwrap();
    let dense = unfold(&d, TensorMode::Texel).unwrap().svd(false, false).singular_values;
    let mut s: Vec<f64> = dense.iter().map(|x| x * x).collect();
    s.sort_by(|a, b| b.total_cmp(a));
    for (k, &x) in s.iter().enumerate() {
        assert!((p.eigenvalues[k] - x).abs() <= 1e-5 * s[0]);
    }
    // Reconstruction error of every image at k equals the sum of the discarded eigenvalues.
    let k = 5;
    let mut err = 0f64;
    for j in 0..12 {
        let r = p.reconstruct(&d, j, k).unwrap();
        err += r.iter().zip(d.image(j)).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum::<f64>();
    }
    assert!((err - p.error_sq(k)).abs() <= 1e-4 * p.error_sq(k));
    // PCA with k = R_illum·R_view basis images is at least as good as TensorTextures (Eckart–Young).
    let f = fit(&d, modes(&d), &FitOptions { ranks: ranks(&[2, 3]), ..Default::default() }).unwrap();
    assert!(p.error_sq(6) <= f.stats.error_sq * (1.0 + 1e-9));
}

#[test]
fn compress_equals_fit_at_the_same_ranks() {
    let d = random_tensor(400, &[6, 7], 12);
    let dirs = |n: usize| -> Vec<tt_core::Direction> {
        (0..n).map(|k| tt_core::Direction::from_degrees(10.0 + k as f64, 0.0).unwrap()).collect()
    };
    let fmt = tt_core::ImageFormat {
        width: 400,
        height: 1,
        channels: 1,
        encoding: tt_core::ValueEncoding::Float,
        linearized: false,
    };
    let names = || vec![(ILLUM.to_string(), dirs(6)), (VIEW.to_string(), dirs(7))];
    let full = fit(&d, modes(&d), &FitOptions::default()).unwrap().into_model(fmt, names()).unwrap();
    for ranks in [vec![3, 7], vec![4, 3]] {
        let opts = FitOptions { ranks: crate::ranks(&ranks), max_iter: 40, tol: 0.0 };
        let direct = fit(&d, modes(&d), &opts).unwrap().into_model(fmt, names()).unwrap();
        let c = compress(&full, &crate::ranks(&ranks), &HooiOptions { max_iter: 40, tol: 0.0 }, &|_| {}).unwrap();
        assert!((c.stats.error_sq - direct.stats.error_sq).abs() <= 1e-5 * direct.stats.error_sq);
        // The same approximation D̂ = T ×₂ Û_illum ×₃ Û_view (HOOI stops at the f32 rounding floor of the error,
        // where the optimum is flat, so the mode matrices themselves may differ by a rotation within it).
        let rebuild = |m: &tt_core::TensorTexture| {
            let t = basis_to_tensor(&m.basis).unwrap();
            multi_mode_dot(&t, &[(TensorMode::Factor(0), &m.modes[0].u), (TensorMode::Factor(1), &m.modes[1].u)])
                .unwrap()
        };
        let (dc, dd) = (rebuild(&c), rebuild(&direct));
        assert!(rel_diff(dc.as_slice(), dd.as_slice()) < 1e-3, "ranks {ranks:?}");
        for (a, b) in c.modes.iter().zip(&direct.modes) {
            assert!(largest_principal_angle(&a.u, &b.u) < 0.05, "mode {}", a.name);
        }
    }
}

#[test]
fn bad_input_gives_typed_errors() {
    let d = random_tensor(10, &[3, 4], 13);
    let r = |r: Vec<usize>| fit(&d, modes(&d), &FitOptions { ranks: ranks(&r), ..Default::default() });
    assert!(matches!(r(vec![0, 2]), Err(TtError::Rank { mode: 0, rank: 0, max: 3, .. })));
    assert!(matches!(r(vec![2, 5]), Err(TtError::Rank { mode: 1, rank: 5, max: 4, .. })));
    let unknown = FitOptions { ranks: Ranks::from([("time", 2)]), ..Default::default() };
    assert!(matches!(fit(&d, modes(&d), &unknown), Err(TtError::UnknownMode { .. })));
    assert!(matches!(fit(&d, &[ILLUM], &FitOptions::default()), Err(TtError::Shape { arg: "modes", .. })));
    let mut bad = d.clone();
    bad.as_mut_slice()[7] = f32::NAN;
    bad.as_mut_slice()[9] = f32::INFINITY;
    assert!(matches!(
        fit(&bad, modes(&bad), &FitOptions::default()),
        Err(TtError::NonFinite { count: 2, first: 7, .. })
    ));
    assert!(matches!(gram(Source::Data(&d), 2), Err(TtError::Invalid { arg: "mode", .. })));
    let f = fit(&d, modes(&d), &FitOptions::default()).unwrap();
    assert!(reconstruct(&f.basis, &f.u, &[3, 0]).is_err());
    assert!(tensortextures_basis(Source::Data(&d), &f.u[..1]).is_err());
    let msg = r(vec![2, 5]).unwrap_err().to_string();
    assert!(msg.contains("rank") && msg.contains('5') && msg.contains('4'), "{msg}");
}

#[test]
fn pca_of_a_full_rank_basis_is_the_pca_of_the_images() {
    let d = random_tensor(300, &[3, 4], 14);
    let p = pca(&d).unwrap();
    let f = fit(&d, modes(&d), &FitOptions::default()).unwrap();
    let pb = tt_core::pca::pca_of_basis(&f.basis).unwrap();
    for (a, b) in p.eigenvalues.iter().zip(&pb.eigenvalues) {
        assert!((a - b).abs() <= 1e-5 * p.eigenvalues[0]);
    }
    // Reconstructing image (i, v) at k through the basis equals the direct PCA reconstruction.
    let (i, v, k) = (2, 1, 4);
    let x = tt_core::contract::kron(&[
        &f.u[0].row(i).iter().map(|&a| a as f32).collect::<Vec<_>>(),
        &f.u[1].row(v).iter().map(|&a| a as f32).collect::<Vec<_>>(),
    ]);
    let w = pb.weights(&x, k).unwrap();
    let mut via_basis = vec![0f32; 300];
    tt_core::contract::contract_weights(&f.basis, &w, &mut via_basis).unwrap();
    let direct = p.reconstruct(&d, i * 4 + v, k).unwrap();
    assert!(rel_diff(&via_basis, &direct) < 1e-4);
}

#[test]
fn pca_model_error_is_its_residual_when_the_error_is_small() {
    // Rank-4 images plus noise at 1e-4 of their size: ‖D − D̂‖² is 7·10⁻⁹ of ‖D‖², below the rounding of an f32
    // image Gram, so an error taken as ‖D‖² − Σ kept eigenvalues is off by several times.
    let (texels, dims, k) = (3000, [6usize, 7], 4);
    let images = dims[0] * dims[1];
    let mut rng = Rng(21);
    let a = DMatrix::<f64>::from_fn(texels, k, |_, _| f64::from(rng.next_f32()));
    let b = DMatrix::<f64>::from_fn(k, images, |_, _| f64::from(rng.next_f32()));
    let clean = &a * &b;
    // Image-major storage: value (t, j) at j·texels + t.
    let mut v = vec![0f32; texels * images];
    for j in 0..images {
        for t in 0..texels {
            v[j * texels + t] = (clean[(t, j)] + 1e-4 * f64::from(rng.next_f32())) as f32;
        }
    }
    let d = DataTensor::from_vec(v, texels, &dims).unwrap();
    // The reference: the discarded σ² of a dense f64 SVD of D_(texel) (Eckart–Young).
    let sv = unfold(&d, TensorMode::Texel).unwrap().svd(false, false).singular_values;
    let mut s2: Vec<f64> = sv.iter().map(|x| x * x).collect();
    s2.sort_by(|x, y| y.total_cmp(x));
    let optimum: f64 = s2[k..].iter().sum();
    let dirs =
        |n: usize| (0..n).map(|i| tt_core::Direction::from_degrees(5.0 + 9.0 * i as f64, 0.0).unwrap()).collect();
    let merges = vec![
        tt_core::MergedMode { name: ILLUM.into(), directions: dirs(dims[0]) },
        tt_core::MergedMode { name: VIEW.into(), directions: dirs(dims[1]) },
    ];
    let fmt = tt_core::ImageFormat {
        width: texels,
        height: 1,
        channels: 1,
        encoding: tt_core::ValueEncoding::Float,
        linearized: false,
    };
    let (model, _) = tt_core::pca::fit_pca(d.clone(), merges, fmt, k, &|_| {}).unwrap();
    // The model's own residual, in f64 from its stored f32 basis and mode matrix.
    let joint = &model.modes[0].u;
    let basis = model.basis.to_f32_vec();
    let mut residual = 0f64;
    for j in 0..images {
        let img = d.image(j);
        for t in 0..texels {
            let r: f64 = (0..k).map(|c| f64::from(basis[t * k + c]) * joint[(j, c)]).sum();
            residual += (f64::from(img[t]) - r).powi(2);
        }
    }
    let e = model.stats.error_sq;
    eprintln!("PCA error {e:e}, residual {residual:e}, optimum {optimum:e}, ‖D‖² {:e}", model.stats.data_norm_sq);
    assert!((e - residual).abs() <= 1e-3 * residual, "reported {e:e}, residual {residual:e}");
    assert!((e - optimum).abs() <= 1e-2 * optimum, "reported {e:e}, Eckart–Young {optimum:e}");
    assert_eq!(model.stats.error_bound_sq, e);
}

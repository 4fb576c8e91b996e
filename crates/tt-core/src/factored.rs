//! Data that is stored factorised: every channel of the texel mode a product of two small factors, as a Bonn `.btf`
//! file stores it (DFMF: `D_c = U_c · SxV_cᵀ` per colour channel, C_c ≤ 64 components).
//!
//! For a texel `t = p·channels + c` (pixel p, channel c) and a flat factor index f,
//!
//! ```text
//! D[t, f] = Σ_k A_c[f, k] · S_c[p, k]        (A_c: F × C_c, S_c: P × C_c)
//! ```
//!
//! Every Gram and every HOOI step contracts D with itself over the texel mode, and over the pixels of one channel
//! that contraction is `A_c M_c A_cᵀ` with the small `M_c = S_cᵀ S_c`. With `M_c = L_c L_cᵀ` (from its
//! eigenvectors, so a rank-deficient M_c is fine), the whitened factors `E_c = A_c L_c` form a tensor of only
//! `Σ_c C_c` texels whose Gram matrices, projected or not, are exactly those of D:
//!
//! ```text
//! D_(n)(⊗_{m≠n} P_m)D_(n)ᵀ = Σ_c Σ_p … = E_(n)(⊗_{m≠n} P_m)E_(n)ᵀ   for any projections P_m on the factor modes
//! ```
//!
//! So the N-mode SVD (footnote 3) and HOOI run on E without decoding a texel ([`FactoredSource`] as
//! [`crate::Source::Factored`]), and only the basis (eq. 7) passes over the pixels, as one GEMM per channel:
//! `T[p·channels + c, ·] = S_c[p, ·] · (A_c ×₂ Û_2ᵀ ⋯ ×_N Û_Nᵀ)`, the basis of the small tensor A. This module sits
//! below the Gram, HOOI and basis code that dispatch to it, and uses none of it.

use std::sync::Mutex;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::eig::sym_eig;
use crate::error::{Result, TtError};
use crate::model::{Basis, BasisValues};
use crate::tensor::DataTensor;

/// Pixels per chunk of the passes over the pixel factors S_c (the Grams M_c and the basis).
const PIXEL_CHUNK: usize = 1024;

/// A producer of a factorised data tensor (see the [module docs](self)): per channel c the factor rows A_c, held
/// in memory, and the pixel factors S_c, read on demand.
pub trait TexelFactors: Sync {
    /// Pixels P; the data tensor has `P · channels` texels, texel `p·channels + c`.
    fn pixels(&self) -> usize;
    /// Channels per pixel.
    fn channels(&self) -> usize;
    /// Factor-mode sizes (for a BTF `[illuminations, views]`).
    fn factor_dims(&self) -> &[usize];
    /// Components C_c of channel `c`.
    fn components(&self, c: usize) -> usize;
    /// A_c, row-major `F × C_c` (`F` = the product of the factor dims), row f the flat factor index of
    /// [`crate::tensor`]'s layout.
    fn factor_rows(&self, c: usize) -> &[f32];
    /// Fills `out` (row-major `(p1 − p0) × C_c`) with the rows of S_c for pixels `p0..p1`. Called concurrently.
    fn read_pixel_factors(&self, c: usize, p0: usize, p1: usize, out: &mut [f32]) -> Result<()>;
}

/// A factorised data tensor ready for the fit: the producer, its whitened factors E (the tensor whose Grams are
/// D's) and its factor rows A (the tensor whose basis gives D's), each of `Σ_c C_c` texels.
pub struct FactoredSource<'a> {
    factors: &'a dyn TexelFactors,
    whitened: DataTensor,
    rows: DataTensor,
    /// First texel of channel c in E and A.
    offsets: Vec<usize>,
    /// The first error of a block decoded through [`crate::Source::Factored`]'s generic path.
    error: Mutex<Option<TtError>>,
}

impl std::fmt::Debug for FactoredSource<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FactoredSource")
            .field("pixels", &self.factors.pixels())
            .field("channels", &self.factors.channels())
            .field("factor_dims", &self.factors.factor_dims())
            .field("components", &self.offsets.last())
            .finish()
    }
}

impl<'a> FactoredSource<'a> {
    /// Checks the factors' shapes and computes `M_c = S_cᵀ S_c` (one pass over the pixel factors, accumulated in
    /// f64 in fixed chunks, so the result does not depend on the thread count), its square root L_c and the
    /// whitened factors `E_c = A_c L_c`.
    pub fn new(factors: &'a dyn TexelFactors) -> Result<Self> {
        let dims = factors.factor_dims().to_vec();
        let f: usize = dims.iter().product();
        let (nch, pixels) = (factors.channels(), factors.pixels());
        if nch == 0 || pixels == 0 || f == 0 {
            return Err(TtError::EmptyMode {
                arg: "factors",
                detail: format!("{pixels} pixels × {nch} channels under factor dims {dims:?}"),
            });
        }
        let mut offsets = vec![0usize];
        for c in 0..nch {
            let k = factors.components(c);
            let got = factors.factor_rows(c).len();
            if k == 0 || got != f * k {
                return Err(TtError::Shape {
                    arg: "factors",
                    detail: format!("channel {c}: {got} factor values for {f} rows × {k} components"),
                });
            }
            offsets.push(offsets[c] + k);
        }
        let total = offsets[nch];
        let mut whitened = vec![0f32; total * f];
        let mut rows = vec![0f32; total * f];
        for c in 0..nch {
            let k = factors.components(c);
            let l = sqrt_psd(&pixel_gram(factors, c)?)?;
            let a = factors.factor_rows(c);
            // E_c = A_c L_c in f64, stored as texels offsets[c] + j of a factor-major tensor (value [f·total + t]).
            let lf: Vec<f64> = l.iter().copied().collect(); // column-major k × k
            for row in 0..f {
                let ar = &a[row * k..(row + 1) * k];
                for j in 0..k {
                    let col = &lf[j * k..(j + 1) * k];
                    let e: f64 = ar.iter().zip(col).map(|(&x, &y)| f64::from(x) * y).sum();
                    whitened[row * total + offsets[c] + j] = e as f32;
                }
                rows[row * total + offsets[c]..row * total + offsets[c] + k].copy_from_slice(ar);
            }
        }
        Ok(Self {
            factors,
            whitened: DataTensor::from_vec(whitened, total, &dims)?,
            rows: DataTensor::from_vec(rows, total, &dims)?,
            offsets,
            error: Mutex::new(None),
        })
    }

    /// The first error of a block decoded so far, if any (as [`crate::BlockSource::check`]).
    pub fn check(&self) -> Result<()> {
        match self.error.lock().map(|g| g.clone()) {
            Ok(Some(e)) => Err(e),
            Ok(None) => Ok(()),
            Err(_) => Err(TtError::Read { what: "factored block".into(), detail: "a block read failed".into() }),
        }
    }

    /// Decodes a block for the generic paths, recording the first failure; a failed block is left zero.
    pub(crate) fn read(&self, t0: usize, t1: usize, out: &mut [f32]) {
        if let Err(e) = self.decode_block(t0, t1, out) {
            out.fill(0.0);
            if let Ok(mut g) = self.error.lock() {
                g.get_or_insert(e);
            }
        }
    }

    /// The data tensor's texels, `P · channels`.
    pub fn texels(&self) -> usize {
        self.factors.pixels() * self.factors.channels()
    }

    /// The factor-mode sizes.
    pub fn factor_dims(&self) -> &[usize] {
        self.factors.factor_dims()
    }

    /// The whitened factors E: a tensor of `Σ_c C_c` texels with exactly D's Gram matrices (see the module docs).
    pub fn whitened(&self) -> &DataTensor {
        &self.whitened
    }

    /// Decodes texels `t0..t1` under every factor index into `out` (factor-major, `out[f·(t1 − t0) + t − t0]`),
    /// as a [`crate::source::TexelBlocks`] producer would.
    pub(crate) fn decode_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> Result<()> {
        let nch = self.factors.channels();
        let (p0, p1) = (t0 / nch, (t1 - 1) / nch + 1);
        let np = p1 - p0;
        let f = self.rows.images();
        let b = t1 - t0;
        let mut s = Vec::new();
        let mut tmp = vec![0f32; f * np];
        for c in 0..nch {
            let k = self.factors.components(c);
            s.resize(np * k, 0.0);
            self.factors.read_pixel_factors(c, p0, p1, &mut s)?;
            let lhs = MatRef::from_row_major_slice(self.factors.factor_rows(c), f, k);
            let rhs = MatRef::from_row_major_slice(&s, np, k).transpose();
            matmul(MatMut::from_row_major_slice_mut(&mut tmp, f, np), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
            for p in 0..np {
                let t = (p0 + p) * nch + c;
                if (t0..t1).contains(&t) {
                    for row in 0..f {
                        out[row * b + t - t0] = tmp[row * np + p];
                    }
                }
            }
        }
        Ok(())
    }

    /// Pixels per piece of the basis: texel pieces must hold whole pixels.
    pub(crate) fn basis_chunk_texels(&self) -> usize {
        PIXEL_CHUNK * self.factors.channels()
    }

    /// The basis of the factor rows, `A ×₂ Û_2ᵀ ⋯ ×_N Û_Nᵀ` (`Σ_c C_c` texels, texel-major), one mode product at a
    /// time in f64 (the tensor is small), from which D's basis is one GEMM per channel
    /// ([`FactoredSource::fill_basis`]).
    pub(crate) fn row_basis(&self, u: &[DMatrix<f64>]) -> Result<RowBasis> {
        let dims = self.factor_dims().to_vec();
        if u.len() != dims.len() || u.iter().zip(&dims).any(|(m, &d)| m.nrows() != d || m.ncols() == 0 || m.ncols() > d)
        {
            return Err(TtError::Shape { arg: "u", detail: format!("mode matrices {u:?} for factor dims {dims:?}") });
        }
        let t = self.rows.texels();
        let f: usize = dims.iter().product();
        // [t, I_1, …, I_N] row-major from the factor-major rows (value [f·t + x]).
        let src = self.rows.as_slice();
        let mut cur = vec![0f64; t * f];
        for (x, row) in cur.chunks_exact_mut(f).enumerate() {
            for (fi, v) in row.iter_mut().enumerate() {
                *v = f64::from(src[fi * t + x]);
            }
        }
        let mut shape = dims;
        for (n, un) in u.iter().enumerate() {
            let (i, r) = (un.nrows(), un.ncols());
            let inner: usize = shape[n + 1..].iter().product();
            // Each outer index's I_n × inner slab becomes an R_n × inner one: out[b, ·] = Σ_a Û_n[a, b] · in[a, ·].
            let mut next = vec![0f64; cur.len() / i * r];
            next.par_chunks_mut(r * inner).zip(cur.par_chunks(i * inner)).for_each(|(out, slab)| {
                for (a, srow) in slab.chunks_exact(inner).enumerate() {
                    for (b, drow) in out.chunks_exact_mut(inner).enumerate() {
                        let w = un[(a, b)];
                        for (d, &x) in drow.iter_mut().zip(srow) {
                            *d += w * x;
                        }
                    }
                }
            });
            shape[n] = r;
            cur = next;
        }
        Ok(RowBasis { values: cur.iter().map(|&x| x as f32).collect(), ranks: shape })
    }

    /// Writes D's basis for texels `t0 .. t0 + out.len() / p` (whole pixels; `p` values per texel) into `out`,
    /// texel-major: `T[p·channels + c, ·] = S_c[p, ·] · row_basis[offsets[c] .. offsets[c] + C_c, ·]`.
    pub(crate) fn fill_basis(&self, row_basis: &RowBasis, t0: usize, out: &mut [f32]) -> Result<()> {
        let nch = self.factors.channels();
        let p = row_basis.per_texel();
        let tb = &row_basis.values;
        let stride = nch * p;
        out.par_chunks_mut(PIXEL_CHUNK * stride).enumerate().try_for_each_init(
            || (Vec::new(), Vec::new()),
            |(s, tmp), (k, piece)| -> Result<()> {
                let np = piece.len() / stride;
                let p0 = t0 / nch + k * PIXEL_CHUNK;
                for c in 0..nch {
                    let kc = self.factors.components(c);
                    s.resize(np * kc, 0.0);
                    self.factors.read_pixel_factors(c, p0, p0 + np, s)?;
                    tmp.resize(np * p, 0.0);
                    let rhs = MatRef::from_row_major_slice(&tb[self.offsets[c] * p..(self.offsets[c] + kc) * p], kc, p);
                    let lhs = MatRef::from_row_major_slice(s, np, kc);
                    let dst = MatMut::from_row_major_slice_mut(tmp, np, p);
                    matmul(dst, Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
                    for q in 0..np {
                        piece[q * stride + c * p..q * stride + (c + 1) * p].copy_from_slice(&tmp[q * p..(q + 1) * p]);
                    }
                }
                Ok(())
            },
        )
    }

    /// D's whole basis in memory.
    pub(crate) fn basis(&self, u: &[DMatrix<f64>]) -> Result<Basis> {
        let rb = self.row_basis(u)?;
        let p = rb.per_texel();
        let tuning = crate::tuning::Tuning::default();
        let mut storage =
            crate::buffer::LargeF32::zeroed_tuned(self.texels() * p, tuning.basis_huge_pages, tuning.basis_populate);
        self.fill_basis(&rb, 0, storage.as_mut_slice())?;
        Basis::new(self.texels(), rb.ranks, BasisValues::F32(std::sync::Arc::new(storage)))
    }
}

/// The basis of the factor rows ([`FactoredSource::row_basis`]): texel-major values, `Σ_c C_c` texels.
pub(crate) struct RowBasis {
    values: Vec<f32>,
    ranks: Vec<usize>,
}

impl RowBasis {
    /// Values per texel, `R_1⋯R_N`.
    pub(crate) fn per_texel(&self) -> usize {
        self.ranks.iter().product()
    }
}

/// `M_c = S_cᵀ S_c` (C_c × C_c) over every pixel, in f64: fixed chunks of [`PIXEL_CHUNK`] pixels, summed in order.
fn pixel_gram(factors: &dyn TexelFactors, c: usize) -> Result<DMatrix<f64>> {
    let k = factors.components(c);
    let pixels = factors.pixels();
    let chunks: Vec<usize> = (0..pixels).step_by(PIXEL_CHUNK).collect();
    let parts = chunks
        .par_iter()
        .map_init(Vec::new, |s, &p0| -> Result<Mat<f64>> {
            let p1 = (p0 + PIXEL_CHUNK).min(pixels);
            s.resize((p1 - p0) * k, 0.0);
            factors.read_pixel_factors(c, p0, p1, s)?;
            let s64 = Mat::from_fn(p1 - p0, k, |i, j| f64::from(s[i * k + j]));
            let mut m = Mat::<f64>::zeros(k, k);
            matmul(m.as_mut(), Accum::Replace, s64.transpose(), s64.as_ref(), 1.0, Par::Seq);
            Ok(m)
        })
        .collect::<Result<Vec<_>>>()?;
    let mut m = DMatrix::<f64>::zeros(k, k);
    for part in &parts {
        for j in 0..k {
            for i in 0..k {
                m[(i, j)] += part[(i, j)];
            }
        }
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(TtError::Invalid {
            arg: "factors",
            detail: format!("channel {c}'s pixel factors hold NaN or Inf"),
        });
    }
    Ok(m)
}

/// A square root L of a symmetric positive semi-definite M (`L Lᵀ = M`): `Q Λ^{1/2}` from its eigenvectors, with the
/// rounding's tiny negative eigenvalues taken as zero.
fn sqrt_psd(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let e = sym_eig(m)?;
    let mut l = e.vectors;
    for (j, &lambda) in e.values.iter().enumerate() {
        let s = lambda.max(0.0).sqrt();
        l.column_mut(j).scale_mut(s);
    }
    Ok(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::tensortextures_basis_into;
    use crate::fit::{fit_source, FitOptions};
    use crate::mode::{Ranks, ILLUM, VIEW};
    use crate::source::Source;

    /// Factors in memory: channel c has `k[c]` components.
    struct Mem {
        dims: Vec<usize>,
        pixels: usize,
        a: Vec<Vec<f32>>,
        s: Vec<Vec<f32>>,
        k: Vec<usize>,
    }

    impl TexelFactors for Mem {
        fn pixels(&self) -> usize {
            self.pixels
        }
        fn channels(&self) -> usize {
            self.a.len()
        }
        fn factor_dims(&self) -> &[usize] {
            &self.dims
        }
        fn components(&self, c: usize) -> usize {
            self.k[c]
        }
        fn factor_rows(&self, c: usize) -> &[f32] {
            &self.a[c]
        }
        fn read_pixel_factors(&self, c: usize, p0: usize, p1: usize, out: &mut [f32]) -> Result<()> {
            out.copy_from_slice(&self.s[c][p0 * self.k[c]..p1 * self.k[c]]);
            Ok(())
        }
    }

    fn rnd(z: &mut u64) -> f32 {
        *z = z.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*z >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    }

    /// Six separable terms `0.75ʲ φ_j(l) ψ_j(v) χ_j,c` (φ, ψ cosines of the DCT, orthogonal) plus a little noise:
    /// mode eigenvalues about 0.56 apart in ratio, so that the leading eigenvectors are well separated (an f32 Gram,
    /// within about 3e-8 of ‖G‖, then pins them down to a few 1e-7).
    fn mem(dims: &[usize], pixels: usize, k: &[usize]) -> Mem {
        let (nl, nv) = (dims[0], dims[1]);
        let mut z = 7u64;
        let chi: Vec<Vec<f32>> = (0..6 * k.len()).map(|j| (0..k[j % k.len()]).map(|_| rnd(&mut z)).collect()).collect();
        let dct = |j: usize, i: usize, n: usize| (std::f32::consts::PI * j as f32 * (i as f32 + 0.5) / n as f32).cos();
        let a = k
            .iter()
            .enumerate()
            .map(|(c, &kc)| {
                let mut a = vec![0f32; nl * nv * kc];
                for l in 0..nl {
                    for v in 0..nv {
                        for q in 0..kc {
                            let x: f32 = (0..6)
                                .map(|j| {
                                    dct(j, l, nl) * dct(j, v, nv) * chi[j * k.len() + c][q] * 0.75f32.powi(j as i32)
                                })
                                .sum();
                            a[(l * nv + v) * kc + q] = x + 1e-4 * rnd(&mut z);
                        }
                    }
                }
                a
            })
            .collect();
        let s = k.iter().map(|&kc| (0..pixels * kc).map(|_| rnd(&mut z)).collect()).collect();
        Mem { dims: dims.to_vec(), pixels, a, s, k: k.to_vec() }
    }

    /// D decoded independently, in f64: `D[p·channels + c, f] = Σ_k A_c[f, k] S_c[p, k]`.
    fn decoded(m: &Mem) -> DataTensor {
        let nch = m.a.len();
        let t = m.pixels * nch;
        DataTensor::from_fn(t, &m.dims, |texel, idx| {
            let (p, c) = (texel / nch, texel % nch);
            let f = crate::tensor::flat_index(&m.dims, idx);
            let k = m.k[c];
            (0..k).map(|j| f64::from(m.a[c][f * k + j]) * f64::from(m.s[c][p * k + j])).sum::<f64>() as f32
        })
        .unwrap()
    }

    fn rel(a: &[f32], b: &[f32]) -> f64 {
        let num: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
        let den: f64 = b.iter().map(|&y| f64::from(y).powi(2)).sum();
        (num / den).sqrt()
    }

    #[test]
    fn the_factor_space_fit_is_the_decoded_fit() {
        // 2000 pixels × 3 channels of 5, 6 and 4 components under 9 lights × 11 views, both modes truncated to 4
        // (of the 6 terms) so that HOOI sweeps; three sweeps each way.
        let m = mem(&[9, 11], 2000, &[5, 6, 4]);
        let d = decoded(&m);
        let fs = FactoredSource::new(&m).unwrap();
        let opts = FitOptions { ranks: Ranks::from([(ILLUM, 4), (VIEW, 4)]), max_iter: 3, tol: 0.0 };
        let a = fit_source(Source::Factored(&fs), &[ILLUM, VIEW], &opts, &|_| {}).unwrap();
        let b = fit_source(Source::Data(&d), &[ILLUM, VIEW], &opts, &|_| {}).unwrap();
        assert_eq!(a.stats.iterations, 3);
        assert!((a.stats.data_norm_sq - b.stats.data_norm_sq).abs() <= 1e-6 * b.stats.data_norm_sq);
        assert!((a.stats.error_sq - b.stats.error_sq).abs() <= 1e-6 * b.stats.data_norm_sq);
        for (x, y) in a.svd.eigenvalues.iter().flatten().zip(b.svd.eigenvalues.iter().flatten()) {
            assert!((x - y).abs() <= 1e-6 * b.svd.eigenvalues[0][0], "eigenvalue {x} against {y}");
        }
        for (ua, ub) in a.u.iter().zip(&b.u) {
            let e = (ua - ub).norm() / ub.norm();
            assert!(e <= 1e-6, "mode matrices {e:e} apart");
        }
        let (ta, tb) = (a.basis.to_f32_vec(), b.basis.to_f32_vec());
        assert!(rel(&ta, &tb) <= 1e-6, "bases {:e} apart", rel(&ta, &tb));
        // Streamed to a sink in small pieces: the same values.
        struct Collect(Vec<f32>);
        impl crate::BasisSink for Collect {
            fn write(&mut self, t0: usize, values: &[f32]) -> Result<()> {
                assert_eq!(t0 * 16, self.0.len());
                self.0.extend_from_slice(values);
                Ok(())
            }
        }
        let mut c = Collect(Vec::new());
        tensortextures_basis_into(Source::Factored(&fs), &a.u, &mut c, 16 * 4 * 3 * 1024 * 2).unwrap();
        assert_eq!(c.0, ta);
        // The generic block path decodes the same data.
        let mut blk = vec![0f32; 99 * 7];
        fs.decode_block(5, 12, &mut blk).unwrap();
        for f in 0..99 {
            for t in 5..12 {
                let want = d.as_slice()[f * d.texels() + t];
                assert!((blk[f * 7 + t - 5] - want).abs() <= 1e-6 * want.abs().max(1.0));
            }
        }
    }
}

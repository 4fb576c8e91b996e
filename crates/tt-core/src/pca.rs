//! The PCA baseline (eigentextures, Fig. 8): the principal components of the sample images, the comparison the paper
//! makes against TensorTextures at the same number of basis images.
//!
//! PCA of the images is the SVD of the texel-mode unfolding D_(texel) (T × I·V, eq. 5's U_texel). As in footnote 3,
//! the small (I·V) × (I·V) image Gram D_(texel)ᵀ D_(texel) gives the right singular vectors V and σ² without ever
//! forming U_texel; a k-term reconstruction of image j is D_(texel) V_k V_kᵀ e_j.
//!
//! As a renderable model ([`fit_pca`], [`pca_model`]) PCA is the merged-mode case of the N-mode model: the data
//! tensor with its factor modes merged into one joint mode `illum*view` ([`FactorMode::merges`]) has the single
//! mode matrix V_k (`samples × k`) and the basis T = D ×₁ V_kᵀ = D_(texel) V_k (`texels × k`, the eigentextures
//! scaled by their singular values), so `T · V_k[j]ᵀ` is the k-term reconstruction of image j.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::basis::tensortextures_basis;
use crate::eig::{canonical_signs, sym_eig};
use crate::error::{Result, TtError};
use crate::fit::{fit_source, FitOptions, FitStage, Timings};
use crate::hooi::{hooi, HooiOptions};
use crate::hosvd::nmode_svd;
use crate::mode::{joint_name, Ranks};
use crate::model::{Basis, BasisValues, FactorMode, FitStats, ImageFormat, MergedMode, TensorTexture};
use crate::source::Source;
use crate::tensor::{multi_index, DataTensor};

/// The PCA of the sample images.
#[derive(Debug, Clone)]
pub struct Pca {
    /// Eigenvalues of the image Gram (σ² of D_(texel)), descending, one per image.
    pub eigenvalues: Vec<f64>,
    /// Right singular vectors V (`images × images`), columns in the order of `eigenvalues`.
    pub vectors: DMatrix<f64>,
    /// ‖D‖².
    pub norm_sq: f64,
}

/// The image Gram D_(texel)ᵀ D_(texel) (`images × images`), accumulated in f64 over texel chunks.
pub fn image_gram(d: &DataTensor) -> DMatrix<f64> {
    let (f, t) = (d.images(), d.texels());
    let chunk = 16384usize;
    let mut acc = vec![0f64; f * f];
    let mut g = Mat::<f32>::zeros(f, f);
    for t0 in (0..t).step_by(chunk) {
        let c = chunk.min(t - t0);
        let len = (f - 1) * t + c;
        let y = MatRef::from_row_major_slice_with_stride(&d.as_slice()[t0..t0 + len], f, c, t);
        // One large product per chunk: faer's own parallelism is efficient at this square shape.
        matmul(g.as_mut(), Accum::Replace, y, y.transpose(), 1.0, Par::rayon(0));
        add_chunk(&mut acc, &g);
    }
    symmetrized(f, &acc)
}

/// The image Gram `TᵀT` (`P × P`) of a texel-major basis T (`texels × P`), accumulated in f64 over texel chunks.
///
/// For a full-rank model, T_(texel) = D_(texel) (U_2 ⊗ ⋯ ⊗ U_N) with an orthogonal Kronecker factor, so this Gram
/// has the eigenvalues of the data's image Gram: PCA of the images, without the images.
pub fn basis_image_gram(b: &Basis) -> DMatrix<f64> {
    let (t, p) = (b.texels(), b.per_texel());
    let chunk = (16384 * 64 / p.max(1)).clamp(256, 16384);
    let mut acc = vec![0f64; p * p];
    let mut g = Mat::<f32>::zeros(p, p);
    let mut buf = Vec::new();
    for t0 in (0..t).step_by(chunk) {
        let c = chunk.min(t - t0);
        let rows: &[f32] = match b.values() {
            BasisValues::F32(s) => &s.as_ref().as_ref()[t0 * p..(t0 + c) * p],
            BasisValues::F16(s) => {
                buf.clear();
                buf.extend(s.as_ref().as_ref()[t0 * p..(t0 + c) * p].iter().map(|h| h.to_f32()));
                &buf
            }
        };
        let y = MatRef::from_row_major_slice(rows, c, p);
        matmul(g.as_mut(), Accum::Replace, y.transpose(), y, 1.0, Par::rayon(0));
        add_chunk(&mut acc, &g);
    }
    symmetrized(p, &acc)
}

/// PCA of the images a model represents, from its basis (exact for a full-rank model; see [`basis_image_gram`]).
/// The eigenvectors are in the basis' coordinates: use [`Pca::weights`] to reconstruct through the basis.
pub fn pca_of_basis(b: &Basis) -> Result<Pca> {
    let g = basis_image_gram(b);
    let norm_sq = g.trace();
    let e = sym_eig(&g)?;
    Ok(Pca { eigenvalues: e.values, vectors: e.vectors, norm_sq })
}

/// Adds one chunk's f32 Gram into the f64 accumulator (row-major).
fn add_chunk(acc: &mut [f64], g: &Mat<f32>) {
    let n = g.nrows();
    acc.par_chunks_mut(n).enumerate().for_each(|(i, row)| {
        for (j, a) in row.iter_mut().enumerate() {
            *a += f64::from(g[(i, j)]);
        }
    });
}

/// The `n × n` row-major accumulator as a matrix, symmetrised exactly (faer's GEMM rounds the two triangles in
/// different orders).
fn symmetrized(n: usize, acc: &[f64]) -> DMatrix<f64> {
    let mut m = DMatrix::from_row_slice(n, n, acc);
    for i in 0..n {
        for j in 0..i {
            let s = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = s;
            m[(j, i)] = s;
        }
    }
    m
}

/// Computes the PCA of the sample images of `d`.
pub fn pca(d: &DataTensor) -> Result<Pca> {
    d.check_finite()?;
    let g = image_gram(d);
    let norm_sq = g.trace();
    let e = sym_eig(&g)?;
    Ok(Pca { eigenvalues: e.values, vectors: e.vectors, norm_sq })
}

impl Pca {
    /// ‖D − D̂_k‖² of the rank-k PCA reconstruction: the sum of the discarded eigenvalues (Eckart–Young).
    pub fn error_sq(&self, k: usize) -> f64 {
        self.eigenvalues.iter().skip(k).map(|&l| l.max(0.0)).sum()
    }

    /// Contraction weights of the k-term PCA reconstruction of the image whose coordinates are `x`: `V_k V_kᵀ x`.
    /// With [`pca_of_basis`], `x` is the image's coefficient vector `l ⊗ v` (rows of Û_illum and Û_view), and
    /// `tt_core::contract::contract_weights(basis, &w, out)` renders the PCA reconstruction.
    pub fn weights(&self, x: &[f32], k: usize) -> Result<Vec<f32>> {
        let f = self.vectors.nrows();
        if x.len() != f || k == 0 || k > f {
            return Err(TtError::Invalid {
                arg: "pca",
                detail: format!("{} coordinates / k = {k} for a PCA of {f} images", x.len()),
            });
        }
        let vk = self.vectors.columns(0, k);
        let xv = nalgebra::DVector::from_iterator(f, x.iter().map(|&a| f64::from(a)));
        let c = vk.transpose() * xv;
        Ok((vk * c).iter().map(|&a| a as f32).collect())
    }

    /// The k-eigentexture reconstruction of sample image `j` (flat factor index): D_(texel) V_k V_kᵀ e_j.
    pub fn reconstruct(&self, d: &DataTensor, j: usize, k: usize) -> Result<Vec<f32>> {
        let f = d.images();
        if j >= f || k == 0 || k > f || self.vectors.nrows() != f {
            return Err(TtError::Invalid {
                arg: "pca",
                detail: format!("image {j} / k = {k} out of range for {f} images (or PCA of another tensor)"),
            });
        }
        let vk = self.vectors.columns(0, k);
        let w: Vec<f64> = (0..f).map(|i| vk.row(i).dot(&vk.row(j))).collect();
        let t = d.texels();
        let mut out = vec![0f32; t];
        out.par_chunks_mut(4096).enumerate().for_each(|(b, o)| {
            let t0 = b * 4096;
            let mut acc = vec![0f64; o.len()];
            for (i, &wi) in w.iter().enumerate() {
                let img = &d.image(i)[t0..t0 + o.len()];
                for (a, &x) in acc.iter_mut().zip(img) {
                    *a += wi * f64::from(x);
                }
            }
            for (y, a) in o.iter_mut().zip(acc) {
                *y = a as f32;
            }
        });
        Ok(out)
    }
}

/// Fits the PCA of the sample images of `d` as a model with one joint mode of `k` basis images (see the module
/// docs): the modes of `d` (in data-tensor order, for a BTF `[illum, view]`) are merged into the joint mode
/// named after them, whose row `flat_index([il, iv])` is the coefficient vector of that sample.
///
/// `merges` names each factor mode of `d` with its sampled directions (their counts must be `d`'s factor sizes).
/// The data tensor is taken by value and viewed with its factor modes merged, without a copy. Errors with
/// [`TtError::Rank`] (naming the joint mode) for `k = 0` or `k` above the number of samples.
pub fn fit_pca(
    d: DataTensor,
    merges: Vec<MergedMode>,
    format: ImageFormat,
    k: usize,
    progress: &(dyn Fn(FitStage) + Sync),
) -> Result<(TensorTexture, Timings)> {
    let sizes: Vec<usize> = merges.iter().map(|m| m.directions.len()).collect();
    if sizes != d.factor_dims() {
        return Err(TtError::Shape {
            arg: "merges",
            detail: format!("directions for modes of sizes {sizes:?}, but the data's are {:?}", d.factor_dims()),
        });
    }
    let name = joint_name(&merges.iter().map(|m| m.name.as_str()).collect::<Vec<_>>());
    let (texels, images) = (d.texels(), d.images());
    // The same memory with one factor mode of all the samples (flat index, the last mode fastest).
    let joint = DataTensor::from_vec(d.into_vec(), texels, &[images])?;
    let opts = FitOptions { ranks: Ranks::new().with(name.clone(), k), ..FitOptions::default() };
    let mut fit = fit_source(Source::Data(&joint), &[name.as_str()], &opts, progress)?;
    let (Some(u), Some(sigma)) = (fit.u.pop(), fit.svd.sigma.pop()) else {
        return Err(TtError::Shape { arg: "fit", detail: "a one-mode fit returned no mode matrix".into() });
    };
    // For one mode eq. (4) is an equality: the bound is the error.
    let error_sq = residual_sq(Source::Data(&joint), &u, &fit.basis);
    fit.stats.error_sq = error_sq;
    fit.stats.error_bound_sq = error_sq;
    let mode = FactorMode { name, directions: Vec::new(), u, sigma, merges };
    let model = TensorTexture { format, modes: vec![mode], basis: fit.basis, stats: fit.stats };
    model.validate()?;
    Ok((model, fit.timings))
}

/// The PCA with `k` basis images of the images a stored model represents, as a one-joint-mode model, without the
/// original images (`tt compress --method pca`).
///
/// The model's image (i_1, …, i_N) is T · x with x = Û_1\[i_1\] ⊗ ⋯ ⊗ Û_N\[i_N\], so its images are T Xᵀ with
/// ‖D − T Vᵀ‖² (eq. 3 for one factor mode) of a one-mode source D (`texels × images`), its mode matrix V
/// (`images × k`) and basis T (`texels × k`), summed in f64 over texel blocks.
///
/// Measured from the residual itself: ‖D‖² − Σ kept eigenvalues of an f32-accumulated Gram cancels when the
/// error is small (a rel. error of 0.002 leaves 4·10⁻⁶ of ‖D‖², near the Gram's own rounding).
pub fn residual_sq(src: Source<'_>, v: &DMatrix<f64>, basis: &Basis) -> f64 {
    const BLOCK: usize = 1024;
    let (t, f, k) = (src.texels(), v.nrows(), v.ncols());
    let v32 = Mat::<f32>::from_fn(f, k, |i, j| v[(i, j)] as f32);
    let blocks = t.div_ceil(BLOCK);
    (0..blocks)
        .into_par_iter()
        .map(|b| {
            let (t0, t1) = (b * BLOCK, ((b + 1) * BLOCK).min(t));
            let c = t1 - t0;
            let tb: Vec<f32> = match basis.values() {
                BasisValues::F32(s) => s.as_ref().as_ref()[t0 * k..t1 * k].to_vec(),
                BasisValues::F16(s) => s.as_ref().as_ref()[t0 * k..t1 * k].iter().map(|h| h.to_f32()).collect(),
            };
            src.with_block(t0, t1, |blk| {
                // E = D_block − V · T_blockᵀ (images × c).
                let y = MatRef::from_row_major_slice_with_stride(blk.data, f, c, blk.row_stride);
                let mut e = y.to_owned();
                let tbm = MatRef::from_row_major_slice(&tb, c, k);
                matmul(e.as_mut(), Accum::Add, v32.as_ref(), tbm.transpose(), -1.0, Par::Seq);
                let mut sum = 0f64;
                for j in 0..c {
                    for i in 0..f {
                        sum += f64::from(e[(i, j)]).powi(2);
                    }
                }
                sum
            })
        })
        .sum()
}

/// X = Û_1 ⊗ ⋯ ⊗ Û_N (orthonormal columns). With the SVD of the basis unfolded as one mode, T = (T U') U'ᵀ
/// (U' the top-k right singular vectors, from the N-mode SVD of T with its modes merged), the PCA of T Xᵀ has the
/// mode matrix C = X U' and the basis T U'. For a full-rank model this is exactly the PCA of the data; in general
/// its error is the model's plus that of the truncation (orthogonality, as in [`crate::fit::compress`]). A joint
/// mode of the input (a PCA model) is merged as its own merged modes.
pub fn pca_model(
    model: &TensorTexture,
    k: usize,
    hooi_opts: &HooiOptions,
    progress: &(dyn Fn(FitStage) + Sync),
) -> Result<TensorTexture> {
    model.validate()?;
    let merges: Vec<MergedMode> = model
        .modes
        .iter()
        .flat_map(|m| {
            m.direction_lists().into_iter().map(|(n, d)| MergedMode { name: n.to_string(), directions: d.to_vec() })
        })
        .collect();
    let name = joint_name(&merges.iter().map(|m| m.name.as_str()).collect::<Vec<_>>());
    let p = model.basis.per_texel();
    // The basis with its factor modes merged into one: the same values (texel-major, flat rank index).
    let merged = Basis::new(model.basis.texels(), vec![p], model.basis.values().clone())?;
    let src = Source::Basis(&merged);
    let ranks = Ranks::new().with(name.clone(), k).resolve(&[name.as_str()], &[p]).map_err(|e| match e {
        TtError::Rank { mode, name, rank, .. } => {
            let samples: usize = model.modes.iter().map(|m| m.samples()).product();
            TtError::Rank { mode, name, rank, max: p.min(samples) }
        }
        e => e,
    })?;
    let svd = nmode_svd(src)?;
    progress(FitStage::NModeSvd);
    let tr = hooi(src, &svd, &ranks, hooi_opts)?;
    progress(FitStage::Truncated { iterations: tr.iterations, error_sq: tr.error_sq });
    let mut up = tr.u.into_iter().next().unwrap_or_else(|| DMatrix::zeros(p, 0));
    let x = kron_rows(&model.modes);
    let mut c = &x * &up;
    for (col, flipped) in canonical_signs(&mut c).into_iter().enumerate() {
        if flipped {
            up.column_mut(col).neg_mut();
        }
    }
    let basis = tensortextures_basis(src, std::slice::from_ref(&up))?;
    progress(FitStage::Basis);
    // The truncation's own error, measured; for one mode eq. (4) is an equality.
    let truncation_sq = residual_sq(src, &up, &basis);
    let stats = FitStats {
        data_norm_sq: model.stats.data_norm_sq,
        error_sq: model.stats.error_sq + truncation_sq,
        error_bound_sq: model.stats.error_sq + truncation_sq,
        iterations: 0,
    };
    let sigma = svd.sigma.into_iter().next().unwrap_or_default();
    let mode = FactorMode { name, directions: Vec::new(), u: c, sigma, merges };
    let out = TensorTexture { format: model.format, modes: vec![mode], basis, stats };
    out.validate()?;
    Ok(out)
}

/// X = Û_1 ⊗ ⋯ ⊗ Û_N (`∏ samples × ∏ ranks`), rows and columns in flat (row-major) order: row j holds the
/// coefficients `Û_1[i_1] ⊗ ⋯ ⊗ Û_N[i_N]` that eq. (8) contracts the basis with for sample j.
fn kron_rows(modes: &[FactorMode]) -> DMatrix<f64> {
    let samples: Vec<usize> = modes.iter().map(|m| m.samples()).collect();
    let ranks: Vec<usize> = modes.iter().map(|m| m.rank()).collect();
    let (s, p): (usize, usize) = (samples.iter().product(), ranks.iter().product());
    let mut x = DMatrix::zeros(s, p);
    for j in 0..s {
        let i = multi_index(&samples, j);
        for c in 0..p {
            let r = multi_index(&ranks, c);
            x[(j, c)] = modes.iter().zip(i.iter().zip(&r)).map(|(m, (&a, &b))| m.u[(a, b)]).product();
        }
    }
    x
}

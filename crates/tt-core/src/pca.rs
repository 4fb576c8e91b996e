//! The PCA baseline (eigentextures, Fig. 8): the principal components of the sample images, the comparison the paper
//! makes against TensorTextures at the same number of basis images.
//!
//! PCA of the images is the SVD of the texel-mode unfolding D_(texel) (T × I·V, eq. 5's U_texel). As in footnote 3,
//! the small (I·V) × (I·V) image Gram D_(texel)ᵀ D_(texel) gives the right singular vectors V and σ² without ever
//! forming U_texel; a k-term reconstruction of image j is D_(texel) V_k V_kᵀ e_j.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::eig::sym_eig;
use crate::error::{Result, TtError};
use crate::model::{Basis, BasisValues};
use crate::tensor::DataTensor;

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

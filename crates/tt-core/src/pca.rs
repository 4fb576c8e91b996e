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
        acc.par_chunks_mut(f).enumerate().for_each(|(i, row)| {
            for (j, a) in row.iter_mut().enumerate() {
                *a += f64::from(g[(i, j)]);
            }
        });
    }
    let mut m = DMatrix::from_row_slice(f, f, &acc);
    for i in 0..f {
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

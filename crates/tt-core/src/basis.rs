//! The TensorTextures basis T = D ×₂ Û_illumᵀ ×₃ Û_viewᵀ (eq. 7), computed from D and the small mode matrices,
//! never through U_texel (eq. 6).

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::block;
use crate::error::{Result, TtError};
use crate::gram::{order_projections, project, scratch_per_texel, Projection};
use crate::model::{Basis, BasisValues};
use crate::source::{transpose_f32, Source};

/// Computes the basis T = D ×₂ Û_2ᵀ ⋯ ×_N Û_Nᵀ (eq. 7) for mode matrices `u[n]` (`I_n × R_n`), in texel-major
/// layout, and its squared norm ‖T‖² = ‖Z‖² (accumulated in f64).
///
/// The products are streamed over texel chunks in parallel, with the strongest reduction first; each chunk is
/// transposed into its slice of the output, so the only large allocation is the basis itself.
pub fn tensortextures_basis(src: Source<'_>, u: &[DMatrix<f64>]) -> Result<(Basis, f64)> {
    let dims = src.factor_dims();
    if u.len() != dims.len() {
        return Err(TtError::Shape { arg: "u", detail: format!("{} mode matrices for {} modes", u.len(), dims.len()) });
    }
    for (m, (um, &d)) in u.iter().zip(dims).enumerate() {
        if um.nrows() != d || um.ncols() == 0 || um.ncols() > d {
            return Err(TtError::Shape {
                arg: "u",
                detail: format!("mode matrix {m} is {}×{} for a mode of size {d}", um.nrows(), um.ncols()),
            });
        }
    }
    let ranks: Vec<usize> = u.iter().map(|m| m.ncols()).collect();
    let p: usize = ranks.iter().product();
    let proj = order_projections(u.iter().enumerate().map(|(m, um)| Projection::new(m, um)).collect());
    // About 1 MiB of scratch per thread, so the chunk's intermediate blocks stay in L2 for the transposes.
    // At least one 64-texel tile of the mode-product kernel: with many images (6561 for the Bonn set) the budget
    // alone gives 16-texel chunks, which waste three quarters of the kernel's lanes and read every image row one
    // cache line at a time (the Bonn-size basis took 4.0 s at 16 texels against 2.7–2.8 s at 64).
    let chunk = block::chunk_size(scratch_per_texel(&src, &proj) + p, 1 << 18).max(64);
    let texels = src.texels();
    let mut storage = crate::buffer::LargeF32::zeroed(texels * p);
    let values = storage.as_mut_slice();
    let norms: Vec<f64> = values
        .par_chunks_mut(chunk * p)
        .enumerate()
        .map_init(Vec::new, |bufs, (k, out)| {
            let t0 = k * chunk;
            let t1 = (t0 + chunk).min(texels);
            src.with_block(t0, t1, |b| {
                // `proj` holds every mode, so the projection always exists.
                let z = project(b, &proj, bufs).map(|blk| {
                    let c = t1 - t0;
                    // blk is `p × c` (factor-major); the basis wants `c × p` (texel-major).
                    transpose_f32(blk.values(), p, c, out);
                    block::norm_sq(&blk.as_ref())
                });
                z.unwrap_or(0.0)
            })
        })
        .collect();
    let norm_sq = norms.iter().sum();
    Ok((Basis::new(texels, ranks, BasisValues::F32(std::sync::Arc::new(storage)))?, norm_sq))
}

/// The basis as a data tensor (factor dims = ranks), e.g. to check D = T ×₂ U_illum ×₃ U_view at full rank with
/// [`crate::unfold::multi_mode_dot`].
pub fn basis_to_tensor(b: &Basis) -> Result<crate::tensor::DataTensor> {
    let p = b.per_texel();
    let mut out = vec![0f32; p * b.texels()];
    let vals = b.to_f32_vec();
    transpose_f32(&vals, b.texels(), p, &mut out);
    crate::tensor::DataTensor::from_vec(out, b.texels(), b.ranks())
}

/// Reconstructs the sample image at factor indices `idx` (for a BTF `[illum, view]`): eq. (8) with the rows of Û_n
/// at those indices as coefficient vectors, d = T ×₂ Û_illum\[i,:\] ×₃ Û_view\[v,:\].
pub fn reconstruct(b: &Basis, u: &[DMatrix<f64>], idx: &[usize]) -> Result<Vec<f32>> {
    if u.len() != b.ranks().len() || idx.len() != u.len() {
        return Err(TtError::Shape {
            arg: "idx",
            detail: format!("{} indices and {} mode matrices for {} modes", idx.len(), u.len(), b.ranks().len()),
        });
    }
    let mut rows = Vec::with_capacity(u.len());
    for (n, (um, &i)) in u.iter().zip(idx).enumerate() {
        if i >= um.nrows() {
            return Err(TtError::Invalid {
                arg: "idx",
                detail: format!("index {i} out of range for mode {n} with {} samples", um.nrows()),
            });
        }
        rows.push(um.row(i).iter().map(|&x| x as f32).collect::<Vec<f32>>());
    }
    let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
    let mut out = vec![0f32; b.texels()];
    crate::contract::contract(b, &refs, &mut out)?;
    Ok(out)
}

//! Streaming over texel blocks: the machinery under the Gram, HOOI and basis loops.
//!
//! A *block* is the data tensor (or an intermediate) restricted to a range of texels: a matrix whose rows are the
//! factor multi-indices (row-major over `dims`) and whose columns are texels, stored with a row stride. In the data
//! tensor's layout ([`crate::tensor`]) a texel range of D is such a block with row stride T, so a block is a view,
//! never a copy. Mode-n products and Gram matrices of a block are sums of GEMMs on strided sub-matrices with unit
//! column stride, computed with faer's single-threaded f32 kernel; parallelism comes from running blocks on rayon
//! threads, which scales better than a multithreaded GEMM on these tall-and-skinny shapes.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use crate::tensor::factor_strides;

/// A read-only block: element `(f, c)` at `data[f * row_stride + c]`, `f` row-major over `dims`.
#[derive(Clone, Copy)]
pub(crate) struct BlockRef<'a> {
    pub data: &'a [f32],
    pub dims: &'a [usize],
    pub cols: usize,
    pub row_stride: usize,
}

/// An owned, contiguous block (row stride = `cols`).
pub(crate) struct Block {
    pub data: Vec<f32>,
    pub dims: Vec<usize>,
    pub cols: usize,
}

impl Block {
    pub fn as_ref(&self) -> BlockRef<'_> {
        BlockRef { data: &self.data, dims: &self.dims, cols: self.cols, row_stride: self.cols }
    }
}

/// The `rows × cols` sub-matrix starting at `offset` with the given row stride (column stride 1).
fn sub<'a>(data: &'a [f32], offset: usize, rows: usize, cols: usize, row_stride: usize) -> MatRef<'a, f32> {
    let len = if rows == 0 { 0 } else { (rows - 1) * row_stride + cols };
    MatRef::from_row_major_slice_with_stride(&data[offset..offset + len], rows, cols, row_stride)
}

fn sub_mut<'a>(data: &'a mut [f32], offset: usize, rows: usize, cols: usize, row_stride: usize) -> MatMut<'a, f32> {
    let len = if rows == 0 { 0 } else { (rows - 1) * row_stride + cols };
    // Built as the transpose of a column-major view: faer 0.24.4's `from_row_major_slice_with_stride_mut` swaps the
    // strides (it lays the matrix out column-major), which the block tests catch.
    MatMut::from_column_major_slice_with_stride_mut(&mut data[offset..offset + len], cols, rows, row_stride)
        .transpose_mut()
}

/// Calls `f(offset, stride, width)` once per strided `I_n × width` sub-matrix of the mode-n unfolding of `b`: rows
/// `i_n`, row stride `stride`, starting at `offset`. The unfolding B_(n) is the horizontal concatenation of these.
/// When the block is contiguous, the texel columns and the trailing modes merge into one wide matrix.
fn for_each_unfolding_part(b: &BlockRef<'_>, n: usize, mut f: impl FnMut(usize, usize, usize)) {
    let strides = factor_strides(b.dims);
    let (i_n, s_n) = (b.dims[n], strides[n]);
    let outer: usize = b.dims[..n].iter().product();
    if b.row_stride == b.cols {
        for o in 0..outer {
            f(o * i_n * s_n * b.cols, s_n * b.cols, s_n * b.cols);
        }
    } else {
        for o in 0..outer {
            for inner in 0..s_n {
                f((o * i_n * s_n + inner) * b.row_stride, s_n * b.row_stride, b.cols);
            }
        }
    }
}

/// The mode-n product `b ×_n M` of a block with `M` (`J × I_n`), as a new contiguous block.
pub(crate) fn mode_dot(b: &BlockRef<'_>, n: usize, m: MatRef<'_, f32>) -> Block {
    let j = m.nrows();
    debug_assert_eq!(m.ncols(), b.dims[n]);
    let mut dims = b.dims.to_vec();
    dims[n] = j;
    let rows: usize = dims.iter().product();
    let mut out = Block { data: vec![0.0; rows * b.cols], dims, cols: b.cols };
    let s_n: usize = b.dims[n + 1..].iter().product();
    let i_n = b.dims[n];
    let (cols, rs) = (b.cols, b.row_stride);
    let outer: usize = b.dims[..n].iter().product();
    for o in 0..outer {
        if rs == cols {
            let src = sub(b.data, o * i_n * s_n * cols, i_n, s_n * cols, s_n * cols);
            let dst = sub_mut(&mut out.data, o * j * s_n * cols, j, s_n * cols, s_n * cols);
            matmul(dst, Accum::Replace, m, src, 1.0, Par::Seq);
        } else {
            for inner in 0..s_n {
                let src = sub(b.data, (o * i_n * s_n + inner) * rs, i_n, cols, s_n * rs);
                let dst = sub_mut(&mut out.data, (o * j * s_n + inner) * cols, j, cols, s_n * cols);
                matmul(dst, Accum::Replace, m, src, 1.0, Par::Seq);
            }
        }
    }
    out
}

/// Adds the Gram matrix B_(n) B_(n)ᵀ of a block's mode-n unfolding into `acc` (`I_n × I_n`, row-major, f64).
/// Each part's f32 GEMM result is added in f64, so accuracy does not degrade with the number of texels.
pub(crate) fn gram_acc(b: &BlockRef<'_>, n: usize, acc: &mut [f64], scratch: &mut Vec<f32>) {
    let i_n = b.dims[n];
    scratch.clear();
    scratch.resize(i_n * i_n, 0.0);
    for_each_unfolding_part(b, n, |offset, stride, width| {
        let y = sub(b.data, offset, i_n, width, stride);
        let g = MatMut::from_row_major_slice_mut(scratch.as_mut_slice(), i_n, i_n);
        matmul(g, Accum::Replace, y, y.transpose(), 1.0, Par::Seq);
        for (a, &s) in acc.iter_mut().zip(scratch.iter()) {
            *a += f64::from(s);
        }
    });
}

/// The squared Frobenius norm of a block, in f64.
pub(crate) fn norm_sq(b: &BlockRef<'_>) -> f64 {
    let rows: usize = b.dims.iter().product();
    (0..rows)
        .map(|f| {
            b.data[f * b.row_stride..f * b.row_stride + b.cols]
                .iter()
                .map(|&x| f64::from(x) * f64::from(x))
                .sum::<f64>()
        })
        .sum()
}

/// Texel chunk boundaries: fixed-size ranges, independent of the thread count (so results are bit-reproducible).
pub(crate) fn chunks(texels: usize, chunk: usize) -> Vec<(usize, usize)> {
    let chunk = chunk.max(1);
    (0..texels.div_ceil(chunk)).map(|k| (k * chunk, ((k + 1) * chunk).min(texels))).collect()
}

/// A texel chunk size for loops whose per-texel scratch is `scratch_per_texel` floats: about 4 M floats (16 MiB) of
/// scratch per thread, a multiple of 64, between 64 and 16384.
pub(crate) fn chunk_size(scratch_per_texel: usize) -> usize {
    let c = (4 << 20) / scratch_per_texel.max(1);
    (c / 64 * 64).clamp(64, 16384)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive_gram(data: &[f32], dims: &[usize], cols: usize, n: usize) -> Vec<f64> {
        let strides = factor_strides(dims);
        let rows: usize = dims.iter().product();
        let mut g = vec![0f64; dims[n] * dims[n]];
        for f in 0..rows {
            let i = (f / strides[n]) % dims[n];
            for f2 in 0..rows {
                // Same multi-index except in mode n.
                if f2 - (f2 / strides[n]) % dims[n] * strides[n] != f - i * strides[n] {
                    continue;
                }
                let i2 = (f2 / strides[n]) % dims[n];
                for c in 0..cols {
                    g[i * dims[n] + i2] += f64::from(data[f * cols + c]) * f64::from(data[f2 * cols + c]);
                }
            }
        }
        g
    }

    #[test]
    fn gram_and_mode_dot_match_naive_for_views_and_blocks() {
        let dims = [3usize, 4, 2];
        let cols = 5;
        let rows: usize = dims.iter().product();
        let data: Vec<f32> = (0..rows * cols).map(|k| ((k * 7919 % 97) as f32 - 48.0) / 31.0).collect();
        // A view with a larger row stride holding the same values in its first `cols` columns.
        let rs = 9;
        let mut wide = vec![0f32; rows * rs];
        for f in 0..rows {
            wide[f * rs..f * rs + cols].copy_from_slice(&data[f * cols..(f + 1) * cols]);
        }
        for n in 0..3 {
            let want = naive_gram(&data, &dims, cols, n);
            for b in [
                BlockRef { data: &data, dims: &dims, cols, row_stride: cols },
                BlockRef { data: &wide, dims: &dims, cols, row_stride: rs },
            ] {
                let mut acc = vec![0f64; dims[n] * dims[n]];
                gram_acc(&b, n, &mut acc, &mut Vec::new());
                for (a, w) in acc.iter().zip(&want) {
                    assert!((a - w).abs() < 1e-4, "mode {n}: {a} vs {w}");
                }
                // Mode product with a 2 × I_n matrix against the definition.
                let m: Vec<f32> = (0..2 * dims[n]).map(|k| k as f32 * 0.5 - 1.0).collect();
                let mm = MatRef::from_row_major_slice(&m, 2, dims[n]);
                let out = mode_dot(&b, n, mm);
                let st = factor_strides(&out.dims);
                let sin = factor_strides(&dims);
                for fo in 0..out.dims.iter().product::<usize>() {
                    let j = (fo / st[n]) % 2;
                    let base = fo - j * st[n];
                    // Same multi-index in the input, except mode n.
                    let mut idx = crate::tensor::multi_index(&out.dims, base);
                    for c in 0..cols {
                        let mut s = 0f64;
                        for i in 0..dims[n] {
                            idx[n] = i;
                            let fi: usize = idx.iter().zip(&sin).map(|(a, b)| a * b).sum();
                            s += f64::from(m[j * dims[n] + i]) * f64::from(data[fi * cols + c]);
                        }
                        assert!(
                            (f64::from(out.data[fo * cols + c]) - s).abs() < 1e-4,
                            "n={n} fo={fo} c={c} rs={} got={} want={s}",
                            b.row_stride,
                            out.data[fo * cols + c]
                        );
                    }
                }
            }
        }
    }
}

//! Streaming over texel blocks: the machinery under the Gram, HOOI and basis loops.
//!
//! A *block* is the data tensor (or an intermediate) restricted to a range of texels: a matrix whose rows are the
//! factor multi-indices (row-major over `dims`) and whose columns are texels, stored with a row stride. In the data
//! tensor's layout ([`crate::tensor`]) a texel range of D is such a block with row stride T, so a block is a view,
//! never a copy. Mode-n products and Gram matrices of a block are sums of small GEMMs on strided sub-matrices with
//! unit column stride: the kernels of [`crate::kernels`] (a lower-triangle SYRK for the Grams, register tiles for
//! the mode products) where the CPU has them, faer's single-threaded f32 GEMM or portable code elsewhere.
//! Parallelism comes from running blocks on rayon threads, which scales better than a multithreaded GEMM on these
//! tall-and-skinny shapes. Strided parts are copied into 64-byte-aligned buffers before they are multiplied (see
//! [`aligned`] and [`Prefetch`]).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use crate::kernels::gemm::small_gemm;
pub(crate) use crate::kernels::syrk::KC;
use crate::kernels::syrk::{syrk_lower, syrk_tiles, Prefetch};
use crate::kernels::view::aligned_start;
// The block view and the aligned buffers live with the kernels, which read them (no arrow from the kernels up).
pub(crate) use crate::kernels::view::{aligned, BlockRef};
use crate::kernels::Isa;
use crate::tensor::factor_strides;

/// An owned, contiguous block (row stride = `cols`) whose values start on a 64-byte cache line (see [`aligned`]).
pub(crate) struct Block {
    buf: Vec<f32>,
    off: usize,
    pub dims: Vec<usize>,
    pub cols: usize,
}

impl Block {
    /// An empty block.
    pub fn new() -> Self {
        Self { buf: Vec::new(), off: 0, dims: Vec::new(), cols: 0 }
    }

    /// Reshapes the block to `dims × cols`, reusing its allocation. Values are unspecified until written (old values
    /// or zeros): every caller overwrites them all.
    pub fn reshape(&mut self, dims: &[usize], cols: usize) {
        self.dims.clear();
        self.dims.extend_from_slice(dims);
        self.cols = cols;
        let len = self.len();
        self.off = aligned_start(&mut self.buf, len);
    }

    fn len(&self) -> usize {
        self.dims.iter().product::<usize>() * self.cols
    }

    /// The values, row-major.
    pub fn values(&self) -> &[f32] {
        &self.buf[self.off..self.off + self.len()]
    }

    /// The values, mutable.
    pub fn values_mut(&mut self) -> &mut [f32] {
        let len = self.len();
        &mut self.buf[self.off..self.off + len]
    }

    /// The values as a vector.
    pub fn into_vec(mut self) -> Vec<f32> {
        let len = self.len();
        self.buf.truncate(self.off + len);
        self.buf.drain(..self.off);
        self.buf
    }

    pub fn as_ref(&self) -> BlockRef<'_> {
        BlockRef { data: self.values(), dims: &self.dims, cols: self.cols, row_stride: self.cols }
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
    let mut out = Block::new();
    mode_dot_into(b, n, m, &mut out);
    out
}

/// [`mode_dot`] into `out`, reusing its allocation (the streaming loops keep one per thread, so chunks do not
/// page-fault fresh buffers).
pub(crate) fn mode_dot_into(b: &BlockRef<'_>, n: usize, m: MatRef<'_, f32>, out: &mut Block) {
    mode_dot_into_at(Isa::active(), b, n, m, out);
}

/// [`mode_dot_into`] at the given instruction-set level: the register tiles of [`small_gemm`] from AVX2 on, faer's
/// GEMM at [`Isa::Scalar`] (or a level the CPU lacks).
pub(crate) fn mode_dot_into_at(isa: Isa, b: &BlockRef<'_>, n: usize, m: MatRef<'_, f32>, out: &mut Block) {
    mode_dot_parts(isa, b, n, m, out, None);
}

/// [`mode_dot_into_at`] for a strided view (a texel range of the data tensor), each `I_n × cols` part of the
/// unfolding copied into `part_buf` just before it is multiplied, instead of the whole block before the first
/// product. The copy stays in L2 while the product reads it, rather than going out to memory and back; and its rows
/// lie in different cache sets, while the view's rows are T floats apart (often a multiple of the cache's way size,
/// so that the product's repeated reads of a strided part would miss). Same values as [`mode_dot_into_at`].
pub(crate) fn mode_dot_packed_into(
    isa: Isa,
    b: &BlockRef<'_>,
    n: usize,
    m: MatRef<'_, f32>,
    out: &mut Block,
    part_buf: &mut Vec<f32>,
) {
    mode_dot_parts(isa, b, n, m, out, (b.row_stride != b.cols).then_some(part_buf));
}

fn mode_dot_parts(
    isa: Isa,
    b: &BlockRef<'_>,
    n: usize,
    m: MatRef<'_, f32>,
    out: &mut Block,
    mut part_buf: Option<&mut Vec<f32>>,
) {
    let j = m.nrows();
    debug_assert_eq!(m.ncols(), b.dims[n]);
    let mut dims = b.dims.to_vec();
    dims[n] = j;
    // Every entry is overwritten below.
    out.reshape(&dims, b.cols);
    let s_n: usize = b.dims[n + 1..].iter().product();
    let i_n = b.dims[n];
    let (cols, rs) = (b.cols, b.row_stride);
    let outer: usize = b.dims[..n].iter().product();
    let simd = (isa.has_avx2() && isa.runs()).then_some(isa);
    let mrow: Vec<f32> = (0..j * i_n).map(|k| m[(k / i_n, k % i_n)]).collect();
    // One strided product `dst (J × width) = M · src (I_n × width)` per part, from a packed copy of the part when
    // a buffer is given.
    let part_dims = [i_n];
    let mut part = |src_off: usize, src_stride: usize, dst_off: usize, dst_stride: usize, width: usize| {
        let (data, src_off, src_stride) = match part_buf.as_deref_mut() {
            Some(buf) => {
                let view = BlockRef { data: &b.data[src_off..], dims: &part_dims, cols: width, row_stride: src_stride };
                let p = pack(&view, buf);
                (p.data, 0, p.row_stride)
            }
            None => (b.data, src_off, src_stride),
        };
        if let Some(isa) = simd {
            small_gemm(isa, &mrow, j, i_n, data, src_off, src_stride, out.values_mut(), dst_off, dst_stride, width);
        } else {
            let src = sub(data, src_off, i_n, width, src_stride);
            let dst = sub_mut(out.values_mut(), dst_off, j, width, dst_stride);
            matmul(dst, Accum::Replace, m, src, 1.0, Par::Seq);
        }
    };
    for o in 0..outer {
        if rs == cols {
            part(o * i_n * s_n * cols, s_n * cols, o * j * s_n * cols, s_n * cols, s_n * cols);
        } else {
            for inner in 0..s_n {
                part((o * i_n * s_n + inner) * rs, s_n * rs, (o * j * s_n + inner) * cols, s_n * cols, cols);
            }
        }
    }
}

/// Adds the Gram matrix B_(n) B_(n)ᵀ of a block's mode-n unfolding into `acc` (`I_n × I_n`, row-major, f64, and
/// symmetric on entry). Each part is split into pieces of at most [`KC`] texels whose lower-triangle f32 SYRK results
/// are added in f64, so accuracy does not degrade with the number of texels; the upper triangle is mirrored at the
/// end (so `acc` stays exactly symmetric).
///
/// With `pack_parts`, each part's rows are first copied into a contiguous buffer (for strided blocks whose rows
/// would conflict in the caches; see [`pack`]), and the AVX-512 kernel prefetches the next part into L2 while it
/// multiplies the current one, so the copy reads from L2 rather than waiting on memory. `part_buf` holds the copy
/// (callers keep it across calls, so it is not allocated and zero-filled each time).
pub(crate) fn gram_acc(
    b: &BlockRef<'_>,
    n: usize,
    acc: &mut [f64],
    scratch: &mut Vec<f32>,
    part_buf: &mut Vec<f32>,
    pack_parts: bool,
) {
    let i_n = b.dims[n];
    scratch.clear();
    scratch.resize(i_n * i_n, 0.0);
    let kernel = Isa::active();
    let data = b.data;
    // Every (offset, stride, k0, k) piece of the unfolding, in order.
    let mut pieces = Vec::new();
    for_each_unfolding_part(b, n, |offset, stride, width| {
        for k0 in (0..width).step_by(KC) {
            pieces.push((offset, stride, k0, KC.min(width - k0)));
        }
    });
    let steps = syrk_tiles(kernel, i_n);
    for (p, &(offset, stride, k0, k)) in pieces.iter().enumerate() {
        if pack_parts {
            let mut next = match pieces.get(p + 1) {
                Some(&(o, s, k0, k)) => Prefetch::new(data, o + k0, s, i_n, k, steps),
                None => Prefetch::none(),
            };
            let part = BlockRef { data: &data[offset + k0..], dims: &[i_n], cols: k, row_stride: stride };
            let p = pack(&part, part_buf);
            let rows: Vec<&[f32]> = (0..i_n).map(|i| &p.data[i * p.row_stride..i * p.row_stride + k]).collect();
            syrk_lower(kernel, &rows, k, scratch, &mut next);
        } else {
            let rows: Vec<&[f32]> =
                (0..i_n).map(|i| &data[offset + i * stride + k0..offset + i * stride + k0 + k]).collect();
            syrk_lower(kernel, &rows, k, scratch, &mut Prefetch::none());
        }
        for i in 0..i_n {
            let (a, s) = (&mut acc[i * i_n..i * i_n + i + 1], &scratch[i * i_n..i * i_n + i + 1]);
            for (x, &y) in a.iter_mut().zip(s) {
                *x += f64::from(y);
            }
        }
    }
    for i in 0..i_n {
        for j in 0..i {
            acc[j * i_n + i] = acc[i * i_n + j];
        }
    }
}

/// Copies a block into `buf` with a row stride of `cols` rounded up to 16 floats plus 16 (so consecutive rows start
/// in different cache sets) and every row on a 64-byte line, and returns the packed view.
pub(crate) fn pack<'a>(b: &BlockRef<'a>, buf: &'a mut Vec<f32>) -> BlockRef<'a> {
    let rows: usize = b.dims.iter().product();
    let rs = b.cols.div_ceil(16) * 16 + 16;
    let dst = aligned(buf, rows * rs);
    for (f, d) in dst.chunks_exact_mut(rs).enumerate() {
        d[..b.cols].copy_from_slice(&b.data[f * b.row_stride..f * b.row_stride + b.cols]);
    }
    BlockRef { data: dst, dims: b.dims, cols: b.cols, row_stride: rs }
}

/// Texel chunk boundaries: fixed-size ranges, independent of the thread count (so results are bit-reproducible).
pub(crate) fn chunks(texels: usize, chunk: usize) -> Vec<(usize, usize)> {
    let chunk = chunk.max(1);
    (0..texels.div_ceil(chunk)).map(|k| (k * chunk, ((k + 1) * chunk).min(texels))).collect()
}

/// A texel chunk size for loops whose per-texel scratch is `scratch_per_texel` floats, within `budget` floats of
/// scratch per thread: a multiple of 16, between 16 and 16384.
pub(crate) fn chunk_size(scratch_per_texel: usize, budget: usize) -> usize {
    let c = budget / scratch_per_texel.max(1);
    (c / 16 * 16).clamp(16, 16384)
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
            for (b, pack) in [
                (BlockRef { data: &data, dims: &dims, cols, row_stride: cols }, false),
                (BlockRef { data: &wide, dims: &dims, cols, row_stride: rs }, true),
                (BlockRef { data: &wide, dims: &dims, cols, row_stride: rs }, false),
            ] {
                let mut acc = vec![0f64; dims[n] * dims[n]];
                gram_acc(&b, n, &mut acc, &mut Vec::new(), &mut Vec::new(), pack);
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
                            (f64::from(out.values()[fo * cols + c]) - s).abs() < 1e-4,
                            "n={n} fo={fo} c={c} rs={} got={} want={s}",
                            b.row_stride,
                            out.values()[fo * cols + c]
                        );
                    }
                }
            }
        }
    }
}

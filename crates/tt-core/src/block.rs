//! Streaming over texel blocks: the machinery under the Gram, HOOI and basis loops.
//!
//! A *block* is the data tensor (or an intermediate) restricted to a range of texels: a matrix whose rows are the
//! factor multi-indices (row-major over `dims`) and whose columns are texels, stored with a row stride. In the data
//! tensor's layout ([`crate::tensor`]) a texel range of D is such a block with row stride T, so a block is a view,
//! never a copy. Mode-n products and Gram matrices of a block are sums of small GEMMs on strided sub-matrices with
//! unit column stride: hand-written AVX-512 or AVX2 kernels (a lower-triangle SYRK for the Grams, a 6 × 64 or
//! 6 × 16 tile for the mode products) where the CPU has them, faer's single-threaded f32 GEMM or portable code
//! elsewhere. Parallelism
//! comes from running blocks on rayon threads, which scales better than a multithreaded GEMM on these
//! tall-and-skinny shapes. Strided parts are copied into 64-byte-aligned buffers before they are multiplied (see
//! [`aligned`] and [`Prefetch`]).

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
    let simd = crate::tile::best();
    let mrow: Vec<f32> = (0..j * i_n).map(|k| m[(k / i_n, k % i_n)]).collect();
    // One strided product `dst (J × width) = M · src (I_n × width)` per part.
    let mut part = |src_off: usize, src_stride: usize, dst_off: usize, dst_stride: usize, width: usize| {
        if let Some(isa) = simd {
            small_gemm(isa, &mrow, j, i_n, b.data, src_off, src_stride, out.values_mut(), dst_off, dst_stride, width);
        } else {
            let src = sub(b.data, src_off, i_n, width, src_stride);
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

/// `dst[dst_off + r·dst_stride + c] = Σ_i m[r·i_n + i] · src[src_off + i·src_stride + c]` for `r < j`, `c < width`
/// (a small matrix times a strided block with unit column stride), with the tiles of `isa`. Bounds are checked
/// here, before the kernel runs; callers must have checked that the CPU runs `isa`.
#[allow(clippy::too_many_arguments)]
fn small_gemm(
    isa: crate::tile::Isa,
    m: &[f32],
    j: usize,
    i_n: usize,
    src: &[f32],
    src_off: usize,
    src_stride: usize,
    dst: &mut [f32],
    dst_off: usize,
    dst_stride: usize,
    width: usize,
) {
    if j == 0 || width == 0 {
        return;
    }
    assert!(m.len() >= j * i_n && i_n > 0, "small_gemm: matrix too small");
    assert!(src_off + (i_n - 1) * src_stride + width <= src.len(), "small_gemm: source out of bounds");
    assert!(dst_off + (j - 1) * dst_stride + width <= dst.len(), "small_gemm: destination out of bounds");
    assert!(isa.runs(), "small_gemm: the CPU lacks {isa:?}");
    // 6-row register tiles of 64 columns (AVX-512) or 16 (AVX2), masked at the right edge.
    #[cfg(target_arch = "x86_64")]
    {
        use crate::tile::Isa;
        let cols = match isa {
            Isa::Avx512 => 64,
            Isa::Avx2 => 16,
        };
        // Raw pointers, not slices (the bounds are asserted above): the tiles are short (21 steps for the paper's
        // illuminations), and with bounds-checked slices here the basis stage took medians of 0.139–0.142 s against
        // 0.132–0.139 s (`perf_probe basis`, three processes each, 16 Dec 2026).
        let (mb, sb, db) = (m.as_ptr(), src.as_ptr().wrapping_add(src_off), dst.as_mut_ptr().wrapping_add(dst_off));
        for c0 in (0..width).step_by(cols) {
            let w = (width - c0).min(cols);
            let (mk, lanes) = (crate::tile::lane_masks::<4>(w), crate::tile::lane_counts::<4>(w));
            for r0 in (0..j).step_by(6) {
                let rows = (j - r0).min(6);
                // Rows past j repeat row j − 1 (valid pointers; their results are not stored).
                let mp: [*const f32; 6] = std::array::from_fn(|r| mb.wrapping_add((r0 + r).min(j - 1) * i_n));
                let (sp, dp) = (sb.wrapping_add(c0), db.wrapping_add(r0 * dst_stride + c0));
                // SAFETY: the CPU runs `isa` (asserted above); mp[r] is read at i < i_n inside a row of m; src rows
                // i < i_n and dst rows r0 + r < j are accessed at the covered columns c0 + c < width only, inside
                // the bounds asserted above.
                unsafe {
                    match isa {
                        Isa::Avx512 => crate::tile::t6x4(&mp, 1, sp, src_stride, i_n, &mk, dp, dst_stride, rows),
                        // Tiles of 5 and 4 rows for the last rows, so that fewer multiply-adds go to repeated rows
                        // (the paper's 11 illumination ranks are 6 + 5 rows). Against 6-row tiles with a repeated
                        // row, the basis stage took medians 3% lower (0.99–1.07 in five runs of 16 or 24
                        // alternating, `perf_probe basis`, AMD EPYC, 16 Dec 2026).
                        Isa::Avx2 if rows == 6 => {
                            crate::tile::u6x2(&mp, 1, sp, src_stride, i_n, &lanes, dp, dst_stride, rows)
                        }
                        Isa::Avx2 if rows == 5 => {
                            let mp: [*const f32; 5] = std::array::from_fn(|r| mp[r]);
                            crate::tile::u5x2(&mp, 1, sp, src_stride, i_n, &lanes, dp, dst_stride, rows)
                        }
                        Isa::Avx2 => {
                            let mp: [*const f32; 4] = std::array::from_fn(|r| mp[r]);
                            crate::tile::u4x2(&mp, 1, sp, src_stride, i_n, &lanes, dp, dst_stride, rows)
                        }
                    }
                }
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
    let kernel = best_syrk_kernel();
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

/// A software prefetch of a strided region (`rows` rows of `cols` floats, `stride` apart, from `offset`) into L2,
/// spread evenly over a known number of steps (one per SYRK tile; only the AVX-512 kernel issues them).
///
/// The Gram loops copy each unfolding part (rows of a few KiB, one per image, far apart in memory) into a packed
/// buffer before multiplying it. One core reads such rows at only about 7 GB/s (the copy waits on memory latency),
/// and the multiplications cannot start until the copy is done, so for the 81 × 81 Bonn shape the copy took about a
/// third of the time. Prefetching the *next* part while the current one is multiplied overlaps the two: the AVX-512
/// kernel issues its share one line every few iterations of its loop (a burst at the end of each tile would hold
/// every line-fill buffer for a memory latency and stall the kernel's own loads). Measured on the Bonn shape
/// (`perf_probe gram 24576 81 81`), 1-thread Gram throughput rose by about 10%.
///
/// Where a whole piece of every row is packed at once (the paper shape's 777 rows, and the basis and HOOI
/// projections), prefetching the next piece was slower in every form tried on 15 Dec 2026: bursts or spread over the
/// loop, pieces of 128 to 1024 texels (e.g. 155 against 168 GFLOP/s for the 196608 × 21 × 37 Grams, and a slower
/// basis), so those loops do not prefetch.
pub(crate) struct Prefetch<'a> {
    data: &'a [f32],
    offset: usize,
    stride: usize,
    rows: usize,
    cols: usize,
    row: usize,
    col: usize,
    per_step: usize,
}

impl<'a> Prefetch<'a> {
    /// A prefetch of nothing.
    pub(crate) fn none() -> Self {
        Self { data: &[], offset: 0, stride: 0, rows: 0, cols: 0, row: 0, col: 0, per_step: 0 }
    }

    /// Prefetches `data[offset + r·stride ..][..cols]` for `r < rows` over `steps` steps (nothing when the region
    /// does not lie inside `data`).
    pub(crate) fn new(data: &'a [f32], offset: usize, stride: usize, rows: usize, cols: usize, steps: usize) -> Self {
        let inside = rows > 0 && cols > 0 && offset + (rows - 1) * stride + cols <= data.len();
        if !inside {
            return Self::none();
        }
        // One call per 16 floats; a row's last call also fetches its last line (rows need not start on a line).
        let lines = rows * cols.div_ceil(16);
        Self { data, offset, stride, rows, cols, row: 0, col: 0, per_step: lines.div_ceil(steps.max(1)) }
    }

    /// Lines to prefetch per step.
    #[inline(always)]
    pub(crate) fn quota(&self) -> usize {
        self.per_step
    }

    /// Prefetches the next line (nothing once the region is done).
    #[inline(always)]
    pub(crate) fn one(&mut self) {
        if self.row >= self.rows {
            return;
        }
        let base = self.offset + self.row * self.stride;
        prefetch_l2(&self.data[base + self.col]);
        self.col += 16;
        if self.col >= self.cols {
            prefetch_l2(&self.data[base + self.cols - 1]);
            self.col = 0;
            self.row += 1;
        }
    }

    /// Whether every line has been prefetched.
    #[cfg(test)]
    fn done(&self) -> bool {
        self.row >= self.rows
    }

    /// Issues the next step's share of the prefetches at once.
    #[cfg(test)]
    fn step(&mut self) {
        for _ in 0..self.per_step {
            self.one();
        }
    }
}

/// Hints the CPU to bring the cache line holding `x` into L2 (a no-op off x86-64).
#[inline(always)]
fn prefetch_l2(x: &f32) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
        // SAFETY: SSE is part of the x86-64 baseline; a prefetch never faults, and the address is a valid reference.
        unsafe { _mm_prefetch::<_MM_HINT_T1>(std::ptr::from_ref(x).cast::<i8>()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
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

/// `len` floats of `buf` starting on a 64-byte cache line, reusing its allocation; their values are whatever the
/// buffer held (callers overwrite what they read, and re-zeroing a part on every call cost more than the copy).
/// The allocator aligns a `Vec<f32>` to 16 bytes only, and a 64-byte vector load from a misaligned row splits across
/// two lines on every load, which costs the SYRK kernel a third of its speed.
pub(crate) fn aligned(buf: &mut Vec<f32>, len: usize) -> &mut [f32] {
    let skip = aligned_start(buf, len);
    &mut buf[skip..skip + len]
}

/// Grows `buf` (if needed) to hold `len` floats from a 64-byte boundary, and returns that boundary's index.
fn aligned_start(buf: &mut Vec<f32>, len: usize) -> usize {
    if buf.len() < len + 15 {
        buf.resize(len + 15, 0.0);
    }
    (buf.as_ptr() as usize).wrapping_neg() % 64 / 4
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

// ---------------------------------------------------------------------------------------------------------------
// Symmetric rank-k kernel for the Gram matrices.
//
// The Gram of one unfolding part is G = Y Yᵀ for a small `I × K` matrix Y whose rows are contiguous runs of texels
// at arbitrary offsets (the data tensor's layout). Each entry is a dot product over K, so the kernel vectorises
// along K (unit stride) and blocks registers over a tile of MR × NR row pairs: per K-step it loads MR + NR vectors
// and issues MR·NR FMAs. Only the tiles on or below the diagonal are computed (half the flops of a GEMM), and the
// K range is split into pieces of at most `KC` so the MR rows of a tile stay in L1 while the NR rows stream from L2,
// and so no f32 partial sums more than KC products (pieces are added in f64 by the caller).
// ---------------------------------------------------------------------------------------------------------------

/// Texels per kernel call: f32 partial sums cover at most this many products, and an MR-row tile (6 × 4 KiB) stays
/// in L1.
pub(crate) const KC: usize = 1024;

/// Which SYRK kernel the CPU runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SyrkKernel {
    /// Portable scalar code (also the reference the SIMD kernels are tested against).
    Scalar,
    /// AVX2 + FMA, 8 lanes, 4 × 3 tiles.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// AVX-512F + VL, 16 lanes, 6 × 4 tiles.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl SyrkKernel {
    /// Whether this CPU can run the kernel.
    pub(crate) fn supported(self) -> bool {
        match self {
            SyrkKernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            SyrkKernel::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            SyrkKernel::Avx512 => is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vl"),
        }
    }
}

/// The fastest kernel this CPU supports (detected once).
pub(crate) fn best_syrk_kernel() -> SyrkKernel {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static K: OnceLock<SyrkKernel> = OnceLock::new();
        *K.get_or_init(|| {
            if SyrkKernel::Avx512.supported() {
                SyrkKernel::Avx512
            } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                SyrkKernel::Avx2
            } else {
                SyrkKernel::Scalar
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        SyrkKernel::Scalar
    }
}

/// Overwrites `out[i * n + j]` for every `j <= i < n` with `Σ_k rows[i][k] · rows[j][k]` (f32), `n = rows.len()`.
/// Entries above the diagonal may be overwritten with values of no meaning. Every row must hold exactly `k` values
/// and `out` at least `n²` (panics otherwise: these are internal invariants, checked before any unsafe code runs).
pub(crate) fn syrk_lower(kernel: SyrkKernel, rows: &[&[f32]], k: usize, out: &mut [f32], pf: &mut Prefetch<'_>) {
    let n = rows.len();
    assert!(rows.iter().all(|r| r.len() == k), "syrk: every row must hold k values");
    assert!(out.len() >= n * n, "syrk: output too small");
    if n == 0 {
        return;
    }
    // A kernel the CPU lacks falls back to scalar code, so no caller can reach an unsupported instruction.
    let kernel = if kernel.supported() { kernel } else { SyrkKernel::Scalar };
    match kernel {
        // Only the AVX-512 kernel prefetches: it spreads the lines over its loop. A burst per tile, all the other
        // kernels could do, was slower than none on the AVX-512 machine, and they were not measured elsewhere.
        SyrkKernel::Scalar => tiles::<2, 2>(rows, k, out, pf, |a, b, k, _| {
            let mut acc = [[0f32; 2]; 2];
            for (i, ra) in a.iter().enumerate() {
                for (j, rb) in b.iter().enumerate() {
                    // SAFETY: `tiles` hands out pointers to rows of `rows`, each valid for `k` reads.
                    let (x, y) = unsafe { (std::slice::from_raw_parts(*ra, k), std::slice::from_raw_parts(*rb, k)) };
                    acc[i][j] = x.iter().zip(y).map(|(&p, &q)| p * q).sum();
                }
            }
            acc
        }),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: AVX2 and FMA are supported (checked just above); pointers are valid for `k` reads (see `tiles`).
        SyrkKernel::Avx2 => tiles::<4, 3>(rows, k, out, pf, |a, b, k, _| unsafe { x86::tile_avx2(a, b, k) }),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above, for AVX-512F.
        SyrkKernel::Avx512 => tiles::<6, 4>(rows, k, out, pf, |a, b, k, pf| unsafe { x86::tile_avx512(a, b, k, pf) }),
    }
}

/// The number of tiles (and so of prefetch steps) [`syrk_lower`] runs for `n` rows.
pub(crate) fn syrk_tiles(kernel: SyrkKernel, n: usize) -> usize {
    let (mr, nr) = match kernel {
        SyrkKernel::Scalar => (2, 2),
        #[cfg(target_arch = "x86_64")]
        SyrkKernel::Avx2 => (4, 3),
        #[cfg(target_arch = "x86_64")]
        SyrkKernel::Avx512 => (6, 4),
    };
    (0..n).step_by(mr).map(|a0| (a0 + mr).min(n).div_ceil(nr)).sum()
}

/// Runs `tile` on every MR × NR tile of row pairs on or below the diagonal; each tile issues one step of `pf`. Tiles
/// at the edges repeat the last row (pointers stay valid; the extra results are dropped).
fn tiles<const MR: usize, const NR: usize>(
    rows: &[&[f32]],
    k: usize,
    out: &mut [f32],
    pf: &mut Prefetch<'_>,
    tile: impl Fn(&[*const f32; MR], &[*const f32; NR], usize, &mut Prefetch<'_>) -> [[f32; NR]; MR],
) {
    let n = rows.len();
    let ptr = |i: usize| rows[i.min(n - 1)].as_ptr();
    for a0 in (0..n).step_by(MR) {
        let mut a = [std::ptr::null::<f32>(); MR];
        for (i, p) in a.iter_mut().enumerate() {
            *p = ptr(a0 + i);
        }
        let a_end = (a0 + MR).min(n);
        for b0 in (0..a_end).step_by(NR) {
            let mut b = [std::ptr::null::<f32>(); NR];
            for (j, p) in b.iter_mut().enumerate() {
                *p = ptr(b0 + j);
            }
            let r = tile(&a, &b, k, pf);
            for (i, ri) in r.iter().enumerate().take(a_end - a0) {
                for (j, &v) in ri.iter().enumerate().take(n.saturating_sub(b0).min(NR)) {
                    out[(a0 + i) * n + b0 + j] = v;
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Prefetch;
    use std::arch::x86_64::*;

    /// 6 × 4 tile of dot products of length `k`.
    ///
    /// # Safety
    /// The CPU must support AVX-512F and AVX-512VL, and every pointer must be valid for `k` consecutive f32 reads.
    #[target_feature(enable = "avx512f,avx512vl")]
    pub(super) unsafe fn tile_avx512(
        a: &[*const f32; 6],
        b: &[*const f32; 4],
        k: usize,
        pf: &mut Prefetch<'_>,
    ) -> [[f32; 4]; 6] {
        // Named accumulators (not an array) so that all 24 stay in zmm registers.
        let mut c00 = _mm512_setzero_ps();
        let mut c01 = _mm512_setzero_ps();
        let mut c02 = _mm512_setzero_ps();
        let mut c03 = _mm512_setzero_ps();
        let mut c10 = _mm512_setzero_ps();
        let mut c11 = _mm512_setzero_ps();
        let mut c12 = _mm512_setzero_ps();
        let mut c13 = _mm512_setzero_ps();
        let mut c20 = _mm512_setzero_ps();
        let mut c21 = _mm512_setzero_ps();
        let mut c22 = _mm512_setzero_ps();
        let mut c23 = _mm512_setzero_ps();
        let mut c30 = _mm512_setzero_ps();
        let mut c31 = _mm512_setzero_ps();
        let mut c32 = _mm512_setzero_ps();
        let mut c33 = _mm512_setzero_ps();
        let mut c40 = _mm512_setzero_ps();
        let mut c41 = _mm512_setzero_ps();
        let mut c42 = _mm512_setzero_ps();
        let mut c43 = _mm512_setzero_ps();
        let mut c50 = _mm512_setzero_ps();
        let mut c51 = _mm512_setzero_ps();
        let mut c52 = _mm512_setzero_ps();
        let mut c53 = _mm512_setzero_ps();
        let mut p = 0;
        // One K-step of 16 lanes: `$load` is `_mm512_loadu_ps`, or `_mm512_maskz_loadu_ps` with a mask for the last,
        // partial vector (masked-off lanes are neither read nor faulted on, and load as zero).
        macro_rules! step {
            ($load:ident $(, $m:ident)?) => {{
                let b0 = $load($($m,)? b[0].add(p));
                let b1 = $load($($m,)? b[1].add(p));
                let b2 = $load($($m,)? b[2].add(p));
                let b3 = $load($($m,)? b[3].add(p));
                let a0 = $load($($m,)? a[0].add(p));
                c00 = _mm512_fmadd_ps(a0, b0, c00);
                c01 = _mm512_fmadd_ps(a0, b1, c01);
                c02 = _mm512_fmadd_ps(a0, b2, c02);
                c03 = _mm512_fmadd_ps(a0, b3, c03);
                let a1 = $load($($m,)? a[1].add(p));
                c10 = _mm512_fmadd_ps(a1, b0, c10);
                c11 = _mm512_fmadd_ps(a1, b1, c11);
                c12 = _mm512_fmadd_ps(a1, b2, c12);
                c13 = _mm512_fmadd_ps(a1, b3, c13);
                let a2 = $load($($m,)? a[2].add(p));
                c20 = _mm512_fmadd_ps(a2, b0, c20);
                c21 = _mm512_fmadd_ps(a2, b1, c21);
                c22 = _mm512_fmadd_ps(a2, b2, c22);
                c23 = _mm512_fmadd_ps(a2, b3, c23);
                let a3 = $load($($m,)? a[3].add(p));
                c30 = _mm512_fmadd_ps(a3, b0, c30);
                c31 = _mm512_fmadd_ps(a3, b1, c31);
                c32 = _mm512_fmadd_ps(a3, b2, c32);
                c33 = _mm512_fmadd_ps(a3, b3, c33);
                let a4 = $load($($m,)? a[4].add(p));
                c40 = _mm512_fmadd_ps(a4, b0, c40);
                c41 = _mm512_fmadd_ps(a4, b1, c41);
                c42 = _mm512_fmadd_ps(a4, b2, c42);
                c43 = _mm512_fmadd_ps(a4, b3, c43);
                let a5 = $load($($m,)? a[5].add(p));
                c50 = _mm512_fmadd_ps(a5, b0, c50);
                c51 = _mm512_fmadd_ps(a5, b1, c51);
                c52 = _mm512_fmadd_ps(a5, b2, c52);
                c53 = _mm512_fmadd_ps(a5, b3, c53);
            }};
        }
        // The prefetch quota is spread evenly over the loop: a burst would hold every line-fill buffer for a memory
        // latency and stall the loads of the B rows from L2.
        let quota = pf.quota();
        let every = if quota == 0 { usize::MAX } else { (k / 16).div_ceil(quota).max(1) };
        let (mut due, mut it, mut issued) = (every, 0, 0);
        while p + 16 <= k {
            it += 1;
            if it == due {
                if issued < quota {
                    pf.one();
                    issued += 1;
                }
                due += every;
            }
            // SAFETY: p + 16 <= k, so every load reads inside the rows (valid for k reads).
            unsafe { step!(_mm512_loadu_ps) };
            p += 16;
        }
        for _ in issued..quota {
            pf.one();
        }
        if p < k {
            let m: __mmask16 = ((1u32 << (k - p)) - 1) as u16;
            // SAFETY: the unmasked lanes p..k lie inside every row.
            unsafe { step!(_mm512_maskz_loadu_ps, m) };
        }
        [
            hsum4(c00, c01, c02, c03),
            hsum4(c10, c11, c12, c13),
            hsum4(c20, c21, c22, c23),
            hsum4(c30, c31, c32, c33),
            hsum4(c40, c41, c42, c43),
            hsum4(c50, c51, c52, c53),
        ]
    }

    /// The horizontal sums of four vectors, `[Σ v0, Σ v1, Σ v2, Σ v3]`, with 8 shuffles (half of four
    /// `_mm512_reduce_add_ps`).
    #[target_feature(enable = "avx512f,avx512vl")]
    fn hsum4(v0: __m512, v1: __m512, v2: __m512, v3: __m512) -> [f32; 4] {
        // Per 128-bit lane: [a0+a2, b0+b2, a1+a3, b1+b3].
        let t01 = _mm512_add_ps(_mm512_unpacklo_ps(v0, v1), _mm512_unpackhi_ps(v0, v1));
        let t23 = _mm512_add_ps(_mm512_unpacklo_ps(v2, v3), _mm512_unpackhi_ps(v2, v3));
        // Per 128-bit lane: [Σa, Σb, Σc, Σd] of that lane.
        let lo = _mm512_castpd_ps(_mm512_unpacklo_pd(_mm512_castps_pd(t01), _mm512_castps_pd(t23)));
        let hi = _mm512_castpd_ps(_mm512_unpackhi_pd(_mm512_castps_pd(t01), _mm512_castps_pd(t23)));
        let u = _mm512_add_ps(lo, hi);
        // Sum the four 128-bit lanes.
        let upper = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(u)));
        let h = _mm256_add_ps(_mm512_castps512_ps256(u), upper);
        let q = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps::<1>(h));
        let mut r = [0f32; 4];
        // SAFETY: `r` holds four f32.
        unsafe { _mm_storeu_ps(r.as_mut_ptr(), q) };
        r
    }

    /// 4 × 3 tile of dot products of length `k`.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA, and every pointer must be valid for `k` consecutive f32 reads.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tile_avx2(a: &[*const f32; 4], b: &[*const f32; 3], k: usize) -> [[f32; 3]; 4] {
        let mut acc = [[_mm256_setzero_ps(); 3]; 4];
        let mut p = 0;
        while p + 8 <= k {
            // SAFETY: p + 8 <= k, so every load reads inside the rows.
            let bv =
                unsafe { [_mm256_loadu_ps(b[0].add(p)), _mm256_loadu_ps(b[1].add(p)), _mm256_loadu_ps(b[2].add(p))] };
            for i in 0..4 {
                // SAFETY: as above.
                let av = unsafe { _mm256_loadu_ps(a[i].add(p)) };
                for j in 0..3 {
                    acc[i][j] = _mm256_fmadd_ps(av, bv[j], acc[i][j]);
                }
            }
            p += 8;
        }
        let mut r = [[0f32; 3]; 4];
        for i in 0..4 {
            for j in 0..3 {
                let mut t = crate::tile::hsum_avx(acc[i][j]);
                for q in p..k {
                    // SAFETY: q < k.
                    t += unsafe { *a[i].add(q) * *b[j].add(q) };
                }
                r[i][j] = t;
            }
        }
        r
    }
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

    fn kernels() -> Vec<SyrkKernel> {
        let mut k = vec![SyrkKernel::Scalar];
        #[cfg(target_arch = "x86_64")]
        k.extend([SyrkKernel::Avx2, SyrkKernel::Avx512].into_iter().filter(|k| k.supported()));
        k
    }

    #[test]
    fn syrk_kernels_match_f64_reference_on_odd_sizes_and_strides() {
        let buf: Vec<f32> = (0..200_000).map(|k| ((k * 7919 % 1009) as f32 - 504.0) / 300.0).collect();
        for kernel in kernels() {
            for n in [1usize, 2, 3, 5, 6, 7, 13, 21, 37, 81] {
                for k in [0usize, 1, 7, 15, 16, 17, 33, 100, 1031] {
                    // Rows at irregular offsets and a non-multiple-of-16 stride.
                    let stride = k + 3 + n % 5;
                    let rows: Vec<&[f32]> = (0..n).map(|i| &buf[5 + i * stride..5 + i * stride + k]).collect();
                    let mut out = vec![f32::NAN; n * n];
                    syrk_lower(kernel, &rows, k, &mut out, &mut Prefetch::none());
                    for i in 0..n {
                        for j in 0..=i {
                            let r: f64 = rows[i].iter().zip(rows[j]).map(|(&a, &b)| f64::from(a) * f64::from(b)).sum();
                            let mag: f64 =
                                rows[i].iter().zip(rows[j]).map(|(&a, &b)| (f64::from(a) * f64::from(b)).abs()).sum();
                            let got = f64::from(out[i * n + j]);
                            assert!(
                                (got - r).abs() <= 1e-5 * mag + 1e-30,
                                "{kernel:?} n={n} k={k} ({i},{j}): {got} vs {r}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn prefetch_covers_its_region_in_the_given_steps_and_leaves_results_unchanged() {
        let buf: Vec<f32> = (0..100_000).map(|k| ((k * 31 % 101) as f32 - 50.0) / 40.0).collect();
        for (rows, cols, stride, steps) in
            [(81usize, 1024usize, 1100usize, 161usize), (5, 17, 40, 2), (21, 576, 600, 16)]
        {
            let mut pf = Prefetch::new(&buf, 7, stride, rows, cols, steps);
            assert!(!pf.done());
            for _ in 0..steps {
                pf.step();
            }
            assert!(pf.done(), "{rows}×{cols} not covered in {steps} steps");
        }
        // A region that does not lie inside the data prefetches nothing.
        assert!(Prefetch::new(&buf, 99_990, 10, 3, 16, 1).done());
        // The SYRK kernels give the same bits with and without a prefetch running.
        let (n, k) = (81, 1024);
        let rows: Vec<&[f32]> = (0..n).map(|i| &buf[i * 300..i * 300 + k]).collect();
        for kernel in kernels() {
            let (mut a, mut b) = (vec![0f32; n * n], vec![0f32; n * n]);
            syrk_lower(kernel, &rows, k, &mut a, &mut Prefetch::none());
            let mut pf = Prefetch::new(&buf, 0, 1000, 40, 1000, syrk_tiles(kernel, n));
            syrk_lower(kernel, &rows, k, &mut b, &mut pf);
            #[cfg(target_arch = "x86_64")]
            if kernel == SyrkKernel::Avx512 {
                assert!(pf.done(), "{kernel:?}: prefetch not finished in one SYRK");
            }
            for i in 0..n {
                assert_eq!(a[i * n..i * n + i + 1], b[i * n..i * n + i + 1], "{kernel:?} row {i}");
            }
        }
    }

    #[test]
    fn small_gemm_matches_f64_reference() {
        // Each instruction set this CPU runs, and the same bits from each (both sum over i in order with FMAs).
        let isas: Vec<_> =
            [crate::tile::Isa::Avx512, crate::tile::Isa::Avx2].into_iter().filter(|isa| isa.runs()).collect();
        let buf: Vec<f32> = (0..100_000).map(|k| ((k * 7919 % 1009) as f32 - 504.0) / 300.0).collect();
        // Every count of last rows (j mod 6: 1, 4, 5, 0, 1, 2, 3, 4, 5, 1), so every AVX2 tile height runs.
        for (j, i_n) in
            [(1usize, 1usize), (4, 5), (5, 3), (6, 21), (7, 37), (8, 7), (9, 21), (10, 3), (11, 21), (13, 37), (37, 37)]
        {
            for width in [1usize, 15, 16, 17, 63, 64, 65, 130, 200] {
                let m: Vec<f32> = (0..j * i_n).map(|k| ((k * 31 % 17) as f32 - 8.0) / 5.0).collect();
                let (src_off, src_stride) = (3, width + 5);
                let (dst_off, dst_stride) = (2, width + 7);
                let run = |isa| {
                    let mut dst = vec![f32::NAN; dst_off + j * dst_stride];
                    small_gemm(isa, &m, j, i_n, &buf, src_off, src_stride, &mut dst, dst_off, dst_stride, width);
                    dst
                };
                let Some((&first, rest)) = isas.split_first() else { return };
                let dst = run(first);
                for &isa in rest {
                    let other = run(isa);
                    assert!(dst.iter().zip(&other).all(|(a, b)| a.to_bits() == b.to_bits()), "{isa:?} differs");
                }
                for r in 0..j {
                    for c in 0..width {
                        let mut s = 0f64;
                        let mut mag = 0f64;
                        for i in 0..i_n {
                            let p = f64::from(m[r * i_n + i]) * f64::from(buf[src_off + i * src_stride + c]);
                            s += p;
                            mag += p.abs();
                        }
                        let got = f64::from(dst[dst_off + r * dst_stride + c]);
                        assert!((got - s).abs() <= 1e-5 * mag + 1e-30, "j={j} i={i_n} w={width} ({r},{c})");
                    }
                    // Nothing written beyond the row.
                    if r + 1 < j {
                        assert!(dst[dst_off + r * dst_stride + width].is_nan());
                    }
                }
            }
        }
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

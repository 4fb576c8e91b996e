//! The symmetric rank-k kernel of the Gram matrices, and the software prefetch that runs inside it.
//!
//! The Gram of one unfolding part is G = Y Yᵀ for a small `I × K` matrix Y whose rows are contiguous runs of texels
//! at arbitrary offsets (the data tensor's layout). Each entry is a dot product over K, so the kernel vectorises
//! along K (unit stride) and blocks registers over a tile of MR × NR row pairs: per K-step it loads MR + NR vectors
//! and issues MR·NR FMAs. Only the tiles on or below the diagonal are computed (half the flops of a GEMM), and the
//! K range is split into pieces of at most [`KC`] so the MR rows of a tile stay in L1 while the NR rows stream from
//! L2, and so no f32 partial sum covers more than KC products (pieces are added in f64 by the caller).

use super::isa::Isa;

/// Texels per kernel call: f32 partial sums cover at most this many products, and an MR-row tile (6 × 4 KiB) stays
/// in L1.
pub(crate) const KC: usize = 1024;

/// Overwrites `out[i * n + j]` for every `j <= i < n` with `Σ_k rows[i][k] · rows[j][k]` (f32), `n = rows.len()`.
/// Entries above the diagonal may be overwritten with values of no meaning. Every row must hold exactly `k` values
/// and `out` at least `n²` (panics otherwise: these are internal invariants, checked before any unsafe code runs).
pub(crate) fn syrk_lower(isa: Isa, rows: &[&[f32]], k: usize, out: &mut [f32], pf: &mut Prefetch<'_>) {
    let n = rows.len();
    assert!(rows.iter().all(|r| r.len() == k), "syrk: every row must hold k values");
    assert!(out.len() >= n * n, "syrk: output too small");
    if n == 0 {
        return;
    }
    // A level the CPU lacks falls back to scalar code, so no caller can reach an unsupported instruction.
    let isa = if isa.runs() { isa } else { Isa::Scalar };
    match isa {
        // Only the AVX-512 kernel prefetches: it spreads the lines over its loop (a burst per tile, which the
        // others could issue, stalls the kernel's own loads).
        Isa::Scalar => tiles::<2, 2>(rows, k, out, pf, |a, b, k, _| {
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
        // SAFETY: the CPU runs AVX2 and FMA (checked just above); pointers are valid for `k` reads (see `tiles`).
        Isa::Avx2Fma | Isa::Avx2FmaF16c => {
            tiles::<4, 3>(rows, k, out, pf, |a, b, k, _| unsafe { x86::tile_avx2(a, b, k) })
        }
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above, for AVX-512F and VL.
        Isa::Avx512 => tiles::<6, 4>(rows, k, out, pf, |a, b, k, pf| unsafe { x86::tile_avx512(a, b, k, pf) }),
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the scalar level runs off x86-64"),
    }
}

/// The number of tiles (and so of prefetch steps) [`syrk_lower`] runs for `n` rows.
pub(crate) fn syrk_tiles(isa: Isa, n: usize) -> usize {
    let isa = if isa.runs() { isa } else { Isa::Scalar };
    let (mr, nr) = match isa {
        Isa::Scalar => (2, 2),
        Isa::Avx2Fma | Isa::Avx2FmaF16c => (4, 3),
        Isa::Avx512 => (6, 4),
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
                let mut t = crate::kernels::tile::hsum_avx(acc[i][j]);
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

/// A software prefetch of a strided region (`rows` rows of `cols` floats, `stride` apart, from `offset`) into L2,
/// spread evenly over a known number of steps (one per SYRK tile; only the AVX-512 kernel issues them).
///
/// The Gram loops copy each strided unfolding part (rows far apart in memory) into a packed buffer before
/// multiplying it, and one core's copy waits on memory latency. Prefetching the *next* part while the current one is
/// multiplied overlaps the two; the kernel issues its share one line every few iterations of its loop, since a burst
/// would hold every line-fill buffer and stall its own loads. Where a whole piece of every row is packed at once
/// (many rows, and the basis and HOOI projections), the loops do not prefetch: it did not pay there.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn syrk_kernels_match_f64_reference_on_odd_sizes_and_strides() {
        let buf: Vec<f32> = (0..200_000).map(|k| ((k * 7919 % 1009) as f32 - 504.0) / 300.0).collect();
        for kernel in Isa::levels() {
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
        for kernel in Isa::levels() {
            let (mut a, mut b) = (vec![0f32; n * n], vec![0f32; n * n]);
            syrk_lower(kernel, &rows, k, &mut a, &mut Prefetch::none());
            let mut pf = Prefetch::new(&buf, 0, 1000, 40, 1000, syrk_tiles(kernel, n));
            syrk_lower(kernel, &rows, k, &mut b, &mut pf);
            if kernel == Isa::Avx512 {
                assert!(pf.done(), "{kernel:?}: prefetch not finished in one SYRK");
            }
            for i in 0..n {
                assert_eq!(a[i * n..i * n + i + 1], b[i * n..i * n + i + 1], "{kernel:?} row {i}");
            }
        }
    }
}

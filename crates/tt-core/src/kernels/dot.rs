//! The dot products of the eq. (8) contraction: f32, and f16 converted on the fly, each with its portable reference.

use half::f16;

use super::isa::Isa;

/// AVX2 dot product: 4 × 8 lanes, then one vector at a time, then a masked tail (no scalar loop).
///
/// Written with intrinsics: compiled for AVX2, the portable loop of [`dot_plain`] with `mul_add` became 128-bit
/// multiply-adds and shuffles, well below memory speed.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn dot_avx2(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let (mut c0, mut c1, mut c2, mut c3) =
        (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
    let mut k = 0;
    // SAFETY (all loads below): k + 32 <= n (resp. k + 8 <= n, or the masked lanes below n), and both slices hold
    // at least n values.
    while k + 32 <= n {
        unsafe {
            c0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(k)), _mm256_loadu_ps(pb.add(k)), c0);
            c1 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(k + 8)), _mm256_loadu_ps(pb.add(k + 8)), c1);
            c2 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(k + 16)), _mm256_loadu_ps(pb.add(k + 16)), c2);
            c3 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(k + 24)), _mm256_loadu_ps(pb.add(k + 24)), c3);
        }
        k += 32;
    }
    while k + 8 <= n {
        unsafe { c0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(k)), _mm256_loadu_ps(pb.add(k)), c0) };
        k += 8;
    }
    if k < n {
        let m = _mm256_cmpgt_epi32(_mm256_set1_epi32((n - k) as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
        unsafe { c1 = _mm256_fmadd_ps(_mm256_maskload_ps(pa.add(k), m), _mm256_maskload_ps(pb.add(k), m), c1) };
    }
    super::tile::hsum_avx(_mm256_add_ps(_mm256_add_ps(c0, c1), _mm256_add_ps(c2, c3)))
}

/// AVX-512 dot product: 4 × 16 lanes, masked tail (no scalar loop).
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn dot_avx512(a: &[f32], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let (mut c0, mut c1, mut c2, mut c3) =
        (_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps());
    let mut k = 0;
    // SAFETY (all loads below): the unmasked lanes lie below n, and both slices hold at least n values.
    while k + 64 <= n {
        unsafe {
            c0 = _mm512_fmadd_ps(_mm512_loadu_ps(pa.add(k)), _mm512_loadu_ps(pb.add(k)), c0);
            c1 = _mm512_fmadd_ps(_mm512_loadu_ps(pa.add(k + 16)), _mm512_loadu_ps(pb.add(k + 16)), c1);
            c2 = _mm512_fmadd_ps(_mm512_loadu_ps(pa.add(k + 32)), _mm512_loadu_ps(pb.add(k + 32)), c2);
            c3 = _mm512_fmadd_ps(_mm512_loadu_ps(pa.add(k + 48)), _mm512_loadu_ps(pb.add(k + 48)), c3);
        }
        k += 64;
    }
    while k < n {
        let m: __mmask16 = if n - k >= 16 { 0xffff } else { ((1u32 << (n - k)) - 1) as u16 };
        unsafe {
            c0 = _mm512_fmadd_ps(_mm512_maskz_loadu_ps(m, pa.add(k)), _mm512_maskz_loadu_ps(m, pb.add(k)), c0);
        }
        k += 16;
    }
    _mm512_reduce_add_ps(_mm512_add_ps(_mm512_add_ps(c0, c1), _mm512_add_ps(c2, c3)))
}

#[inline(always)]
pub(crate) fn dot_plain(a: &[f32], b: &[f32]) -> f32 {
    // Without FMA hardware `mul_add` is a libm call; use a separate multiply and add.
    const L: usize = 32;
    let mut acc = [0f32; L];
    let ra = a.len() % L;
    for (x, y) in a.chunks_exact(L).zip(b.chunks_exact(L)) {
        for k in 0..L {
            acc[k] += x[k] * y[k];
        }
    }
    let n = a.len() - ra;
    let mut tail = 0f32;
    for k in n..a.len() {
        tail += a[k] * b[k];
    }
    acc.iter().sum::<f32>() + tail
}

/// `Σ a[k]·b[k]` at level `isa`: [`dot_avx512`], [`dot_avx2`], or [`dot_plain`] (also for a level the CPU lacks).
#[inline]
pub(crate) fn dot_f32(isa: Isa, a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    if isa.runs() {
        if isa == Isa::Avx512 {
            // SAFETY: the CPU runs AVX-512F (checked above).
            return unsafe { dot_avx512(a, b) };
        }
        if isa.has_avx2() {
            // SAFETY: the CPU runs AVX2 and FMA (checked above).
            return unsafe { dot_avx2(a, b) };
        }
    }
    let _ = isa;
    dot_plain(a, b)
}

/// Fused f16 → f32 conversion (F16C `vcvtph2ps`) and dot product, 4 × 8 lanes: the basis is read once, with no
/// scratch round trip.
///
/// # Safety
/// The CPU must support AVX2, FMA and F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
pub(crate) unsafe fn dot_f16_f16c(a: &[f16], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr().cast::<u16>(), b.as_ptr());
    let (mut c0, mut c1, mut c2, mut c3) =
        (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
    let mut k = 0;
    // SAFETY (all loads below): k + 32 <= n (resp. k + 8 <= n), and both slices hold at least n values.
    while k + 32 <= n {
        unsafe {
            let h = |o: usize| _mm256_cvtph_ps(_mm_loadu_si128(pa.add(k + o).cast::<__m128i>()));
            c0 = _mm256_fmadd_ps(h(0), _mm256_loadu_ps(pb.add(k)), c0);
            c1 = _mm256_fmadd_ps(h(8), _mm256_loadu_ps(pb.add(k + 8)), c1);
            c2 = _mm256_fmadd_ps(h(16), _mm256_loadu_ps(pb.add(k + 16)), c2);
            c3 = _mm256_fmadd_ps(h(24), _mm256_loadu_ps(pb.add(k + 24)), c3);
        }
        k += 32;
    }
    while k + 8 <= n {
        unsafe {
            let x = _mm256_cvtph_ps(_mm_loadu_si128(pa.add(k).cast::<__m128i>()));
            c0 = _mm256_fmadd_ps(x, _mm256_loadu_ps(pb.add(k)), c0);
        }
        k += 8;
    }
    if k < n {
        // The last n − k < 8 values through one vector: the f16 values copied into a zero-padded buffer (AVX2 has
        // no 16-bit masked load), the weights loaded under a mask, rather than up to 7 scalar conversions per
        // texel.
        let mut h = [0u16; 8];
        // SAFETY: a holds n >= k + (n − k) values, and h has room for n − k < 8.
        unsafe { std::ptr::copy_nonoverlapping(pa.add(k), h.as_mut_ptr(), n - k) };
        let m = _mm256_cmpgt_epi32(_mm256_set1_epi32((n - k) as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
        // SAFETY: h holds 8 values; the masked lanes of b lie below n.
        unsafe {
            let x = _mm256_cvtph_ps(_mm_loadu_si128(h.as_ptr().cast::<__m128i>()));
            c1 = _mm256_fmadd_ps(x, _mm256_maskload_ps(pb.add(k), m), c1);
        }
    }
    super::tile::hsum_avx(_mm256_add_ps(_mm256_add_ps(c0, c1), _mm256_add_ps(c2, c3)))
}

/// AVX-512 fused f16 → f32 conversion and dot product, 4 × 16 lanes, masked tail.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn dot_f16_avx512(a: &[f16], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    // Software prefetch 1024 halves (2 KiB) ahead: the hardware prefetcher alone does not keep the f16 stream at
    // memory speed. Prefetching past the end is harmless (the address is only a hint, computed with wrapping
    // arithmetic).
    const PF: usize = 1024;
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr().cast::<u16>(), b.as_ptr());
    let (mut c0, mut c1, mut c2, mut c3) =
        (_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps());
    let mut k = 0;
    // SAFETY (all loads below): the unmasked lanes lie below n, and both slices hold at least n values.
    while k + 64 <= n {
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(pa.wrapping_add(k + PF).cast::<i8>());
            _mm_prefetch::<_MM_HINT_T0>(pa.wrapping_add(k + PF + 32).cast::<i8>());
            let h0 = _mm512_cvtph_ps(_mm256_loadu_si256(pa.add(k).cast::<__m256i>()));
            let h1 = _mm512_cvtph_ps(_mm256_loadu_si256(pa.add(k + 16).cast::<__m256i>()));
            let h2 = _mm512_cvtph_ps(_mm256_loadu_si256(pa.add(k + 32).cast::<__m256i>()));
            let h3 = _mm512_cvtph_ps(_mm256_loadu_si256(pa.add(k + 48).cast::<__m256i>()));
            c0 = _mm512_fmadd_ps(h0, _mm512_loadu_ps(pb.add(k)), c0);
            c1 = _mm512_fmadd_ps(h1, _mm512_loadu_ps(pb.add(k + 16)), c1);
            c2 = _mm512_fmadd_ps(h2, _mm512_loadu_ps(pb.add(k + 32)), c2);
            c3 = _mm512_fmadd_ps(h3, _mm512_loadu_ps(pb.add(k + 48)), c3);
        }
        k += 64;
    }
    while k + 16 <= n {
        unsafe {
            let h = _mm512_cvtph_ps(_mm256_loadu_si256(pa.add(k).cast::<__m256i>()));
            c1 = _mm512_fmadd_ps(h, _mm512_loadu_ps(pb.add(k)), c1);
        }
        k += 16;
    }
    if k < n {
        let len = n - k;
        let m: __mmask16 = ((1u32 << len) - 1) as u16;
        // The last halves go through a zero-padded stack buffer (a masked 16-bit load would need AVX-512BW).
        let mut hb = [0u16; 16];
        // SAFETY: `len` < 16 halves are read from `a` (k + len = n) into the 16-entry buffer.
        unsafe {
            std::ptr::copy_nonoverlapping(pa.add(k), hb.as_mut_ptr(), len);
            let h = _mm512_cvtph_ps(_mm256_loadu_si256(hb.as_ptr().cast::<__m256i>()));
            c2 = _mm512_fmadd_ps(h, _mm512_maskz_loadu_ps(m, pb.add(k)), c2);
        }
    }
    _mm512_reduce_add_ps(_mm512_add_ps(_mm512_add_ps(c0, c1), _mm512_add_ps(c2, c3)))
}

/// `Σ a[k]·b[k]` for an f16 `a` at level `isa`: [`dot_f16_avx512`], [`dot_f16_f16c`], or [`dot_f16_plain`]
/// (converted through `scratch`, which must then hold `a.len()` values, and summed at `isa`).
#[inline]
pub(crate) fn dot_f16(isa: Isa, a: &[f16], b: &[f32], scratch: &mut [f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    if isa.runs() {
        if isa == Isa::Avx512 {
            // SAFETY: the CPU runs AVX-512F (checked above).
            return unsafe { dot_f16_avx512(a, b) };
        }
        if isa >= Isa::Avx2FmaF16c {
            // SAFETY: the CPU runs AVX2, FMA and F16C (checked above).
            return unsafe { dot_f16_f16c(a, b) };
        }
    }
    dot_f16_plain(isa, a, b, scratch)
}

/// The f16 dot product through a converted copy in `scratch`, summed by [`dot_f32`] at `isa`.
pub(crate) fn dot_f16_plain(isa: Isa, a: &[f16], b: &[f32], scratch: &mut [f32]) -> f32 {
    use half::slice::HalfFloatSliceExt;
    let s = &mut scratch[..a.len()];
    a.convert_to_f32_slice(s);
    dot_f32(isa, s, b)
}

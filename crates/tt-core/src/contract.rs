//! The rendering kernel: the coefficient-vector contraction d = T ×₂ lᵀ ×₃ vᵀ (eq. 8), per texel (eq. 9).
//!
//! For the basis layout of [`Basis`] (texel-major), contracting every factor mode with a coefficient vector is one
//! dot product per texel with the Kronecker product w = c_1 ⊗ … ⊗ c_N (for a BTF, w = l ⊗ v). Precomputing w once
//! turns eq. (8) into a single memory-bound pass over the basis; contracting mode after mode would read the basis and
//! then a large intermediate.

use half::f16;
use rayon::prelude::*;

use crate::error::{Result, TtError};
use crate::model::{Basis, BasisValues};

/// The Kronecker product w = c_1 ⊗ … ⊗ c_N, row-major (the last vector varies fastest), matching the basis layout.
pub fn kron(vectors: &[&[f32]]) -> Vec<f32> {
    let mut w = vec![1.0f32];
    for v in vectors {
        let mut next = Vec::with_capacity(w.len() * v.len());
        for &a in &w {
            next.extend(v.iter().map(|&b| a * b));
        }
        w = next;
    }
    w
}

fn check_weights(basis: &Basis, w: &[f32]) -> Result<()> {
    if w.len() != basis.per_texel() {
        return Err(TtError::Shape {
            arg: "weights",
            detail: format!("{} weights for a basis with {} vectors per texel", w.len(), basis.per_texel()),
        });
    }
    Ok(())
}

/// Checks that one coefficient vector per mode is given, each of that mode's rank, and returns their Kronecker
/// product.
pub fn weights(basis: &Basis, coeffs: &[&[f32]]) -> Result<Vec<f32>> {
    if coeffs.len() != basis.ranks().len() {
        return Err(TtError::Shape {
            arg: "coeffs",
            detail: format!("{} coefficient vectors for {} factor modes", coeffs.len(), basis.ranks().len()),
        });
    }
    for (n, (c, &r)) in coeffs.iter().zip(basis.ranks()).enumerate() {
        if c.len() != r {
            return Err(TtError::Shape {
                arg: "coeffs",
                detail: format!("coefficient vector {n} has length {} but the mode's rank is {r}", c.len()),
            });
        }
    }
    Ok(kron(coeffs))
}

/// Eq. (8): `out[t] = Σ_r T[t, r] · w[r]` for every texel, with w from [`weights`] or [`kron`]. Parallel over texel
/// blocks.
pub fn contract_weights(basis: &Basis, w: &[f32], out: &mut [f32]) -> Result<()> {
    check_weights(basis, w)?;
    if out.len() != basis.texels() {
        return Err(TtError::Shape {
            arg: "out",
            detail: format!("output has {} values for {} texels", out.len(), basis.texels()),
        });
    }
    let p = w.len();
    // About 1 MiB of basis per task: large enough to amortise scheduling, small enough to balance 2+ threads.
    let block = ((1 << 18) / p.max(1)).clamp(16, 1 << 14);
    match basis.values() {
        BasisValues::F32(s) => {
            let vals: &[f32] = s.as_ref().as_ref();
            out.par_chunks_mut(block).enumerate().for_each(|(b, o)| {
                let base = b * block;
                for (k, y) in o.iter_mut().enumerate() {
                    let t = base + k;
                    *y = dot_f32(&vals[t * p..(t + 1) * p], w);
                }
            });
        }
        BasisValues::F16(s) => {
            let vals: &[f16] = s.as_ref().as_ref();
            out.par_chunks_mut(block).enumerate().for_each(|(b, o)| {
                let base = b * block;
                let mut buf = vec![0f32; p];
                for (k, y) in o.iter_mut().enumerate() {
                    let t = base + k;
                    *y = dot_f16(&vals[t * p..(t + 1) * p], w, &mut buf);
                }
            });
        }
    }
    Ok(())
}

/// Eq. (8) with one coefficient vector per factor mode (for a BTF: `[l, v]`).
pub fn contract(basis: &Basis, coeffs: &[&[f32]], out: &mut [f32]) -> Result<()> {
    let w = weights(basis, coeffs)?;
    contract_weights(basis, &w, out)
}

/// Eq. (9) for one texel: `Σ_r T[t, r] · w[r]`. `w` must have [`Basis::per_texel`] entries and `t < texels`
/// (checked by debug assertions only: this is the inner loop of curved-surface rendering). `scratch` is reused for
/// f16 conversion and must hold `per_texel` values.
pub fn texel_value(basis: &Basis, t: usize, w: &[f32], scratch: &mut [f32]) -> f32 {
    let p = w.len();
    debug_assert_eq!(p, basis.per_texel());
    match basis.values() {
        BasisValues::F32(s) => dot_f32(&s.as_ref().as_ref()[t * p..(t + 1) * p], w),
        BasisValues::F16(s) => dot_f16(&s.as_ref().as_ref()[t * p..(t + 1) * p], w, scratch),
    }
}

/// AVX2 dot product: 4 × 8 lanes, then one vector at a time, then a masked tail (no scalar loop).
///
/// Written with intrinsics: the compiler vectorised the portable 32-accumulator loop of `dot_plain` with `mul_add`,
/// compiled for AVX2, into 128-bit multiply-adds and shuffles, and the eq. 8 contraction ran at 26.3 GB/s against
/// 35.5 GB/s for a plain parallel sum of the same bytes (AMD EPYC, 2 threads, `perf_probe contract`, 16 Dec 2026).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_avx2(a: &[f32], b: &[f32]) -> f32 {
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
    crate::tile::hsum_avx(_mm256_add_ps(_mm256_add_ps(c0, c1), _mm256_add_ps(c2, c3)))
}

/// AVX-512 dot product: 4 × 16 lanes, masked tail (no scalar loop).
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn dot_avx512(a: &[f32], b: &[f32]) -> f32 {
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

fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static F: OnceLock<bool> = OnceLock::new();
        *F.get_or_init(|| is_x86_feature_detected!("avx512f"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline(always)]
fn dot_plain(a: &[f32], b: &[f32]) -> f32 {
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

fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static F: OnceLock<bool> = OnceLock::new();
        *F.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `Σ a[k]·b[k]` with a vectorised kernel chosen at run time.
#[inline]
pub fn dot_f32(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F (checked above).
        return unsafe { dot_avx512(a, b) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { dot_avx2(a, b) };
    }
    dot_plain(a, b)
}

fn has_f16c() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static F: OnceLock<bool> = OnceLock::new();
        *F.get_or_init(|| has_avx2_fma() && is_x86_feature_detected!("f16c"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Fused f16 → f32 conversion (F16C `vcvtph2ps`) and dot product, 4 × 8 lanes: the basis is read once, with no
/// scratch round trip.
///
/// # Safety
/// The CPU must support AVX2, FMA and F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn dot_f16_f16c(a: &[f16], b: &[f32]) -> f32 {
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
    crate::tile::hsum_avx(_mm256_add_ps(_mm256_add_ps(c0, c1), _mm256_add_ps(c2, c3)))
}

/// AVX-512 fused f16 → f32 conversion and dot product, 4 × 16 lanes, masked tail.
///
/// # Safety
/// The CPU must support AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn dot_f16_avx512(a: &[f16], b: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    // Software prefetch 1024 halves (2 KiB) ahead: the hardware prefetcher alone left the f16 stream at ~1.6× the
    // f32 speed; with it, ~1.95× (examples/perf_probe.rs `contract`). Prefetching past the end is harmless (the
    // address is only a hint, computed with wrapping arithmetic).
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

/// `Σ a[k]·b[k]` for an f16 `a`: a fused F16C convert-and-dot kernel where the CPU has AVX2, FMA and F16C, else
/// converted through `scratch` (which must then hold `a.len()` values).
#[inline]
pub fn dot_f16(a: &[f16], b: &[f32], scratch: &mut [f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F (checked above).
        return unsafe { dot_f16_avx512(a, b) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_f16c() {
        // SAFETY: AVX2, FMA and F16C are supported (checked above).
        return unsafe { dot_f16_f16c(a, b) };
    }
    dot_f16_plain(a, b, scratch)
}

fn dot_f16_plain(a: &[f16], b: &[f32], scratch: &mut [f32]) -> f32 {
    use half::slice::HalfFloatSliceExt;
    let s = &mut scratch[..a.len()];
    a.convert_to_f32_slice(s);
    dot_f32(s, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_f64_reference() {
        for n in [0usize, 1, 7, 31, 32, 33, 100, 1647] {
            let a: Vec<f32> = (0..n).map(|i| ((i * 37 % 101) as f32 - 50.0) / 17.0).collect();
            let b: Vec<f32> = (0..n).map(|i| ((i * 53 % 89) as f32 - 44.0) / 13.0).collect();
            let r: f64 = a.iter().zip(&b).map(|(&x, &y)| f64::from(x) * f64::from(y)).sum();
            let norm: f64 = a.iter().zip(&b).map(|(&x, &y)| (f64::from(x) * f64::from(y)).abs()).sum();
            assert!((f64::from(dot_f32(&a, &b)) - r).abs() <= 1e-6 * norm.max(1.0), "n={n}");
            assert!((f64::from(dot_plain(&a, &b)) - r).abs() <= 1e-6 * norm.max(1.0), "n={n}");
            #[cfg(target_arch = "x86_64")]
            if has_avx2_fma() {
                // SAFETY: AVX2 and FMA detected.
                let d = unsafe { dot_avx2(&a, &b) };
                assert!((f64::from(d) - r).abs() <= 1e-6 * norm.max(1.0), "n={n}");
            }
        }
    }

    #[test]
    fn f16_kernels_match_f64_reference() {
        for n in [0usize, 1, 7, 8, 9, 31, 32, 33, 100, 1647] {
            let a: Vec<f16> = (0..n).map(|i| f16::from_f32(((i * 37 % 101) as f32 - 50.0) / 17.0)).collect();
            let b: Vec<f32> = (0..n).map(|i| ((i * 53 % 89) as f32 - 44.0) / 13.0).collect();
            let r: f64 = a.iter().zip(&b).map(|(&x, &y)| f64::from(x.to_f32()) * f64::from(y)).sum();
            let norm: f64 = a.iter().zip(&b).map(|(&x, &y)| (f64::from(x.to_f32()) * f64::from(y)).abs()).sum();
            let mut scratch = vec![0f32; n];
            let mut got = vec![dot_f16(&a, &b, &mut scratch), dot_f16_plain(&a, &b, &mut scratch)];
            #[cfg(target_arch = "x86_64")]
            if has_f16c() {
                // SAFETY: AVX2, FMA and F16C detected.
                got.push(unsafe { dot_f16_f16c(&a, &b) });
            }
            for g in got {
                assert!((f64::from(g) - r).abs() <= 1e-6 * norm.max(1.0), "n={n}: {g} vs {r}");
            }
        }
    }

    #[test]
    fn contraction_equals_explicit_sum() {
        let (t, r1, r2) = (50, 3, 4);
        let vals: Vec<f32> = (0..t * r1 * r2).map(|i| (i as f32 * 0.37).sin()).collect();
        let basis = Basis::from_f32(t, vec![r1, r2], vals.clone()).unwrap();
        let l = [0.2f32, -0.5, 0.9];
        let v = [1.0f32, 0.1, -0.3, 0.4];
        let mut out = vec![0.0; t];
        contract(&basis, &[&l, &v], &mut out).unwrap();
        for tt in 0..t {
            let mut s = 0f64;
            for i in 0..r1 {
                for j in 0..r2 {
                    s += f64::from(vals[tt * r1 * r2 + i * r2 + j]) * f64::from(l[i]) * f64::from(v[j]);
                }
            }
            assert!((f64::from(out[tt]) - s).abs() < 1e-5);
        }
        let mut out16 = vec![0.0; t];
        contract(&basis.to_f16(), &[&l, &v], &mut out16).unwrap();
        for (a, b) in out.iter().zip(&out16) {
            assert!((a - b).abs() < 1e-2);
        }
        assert!(contract(&basis, &[&l], &mut out).is_err());
        assert!(contract(&basis, &[&l, &l], &mut out).is_err());
        assert!(contract(&basis, &[&l, &v], &mut out[..3]).is_err());
    }
}

//! Weighted sums of rows, out = Σ_n b[n] · rows[n], accumulated in f64 from f64 or f32 rows: the joint
//! interpolant's distances and cardinal functions.

use super::isa::Isa;

/// `out[r] += Σ_n b[n] · rows[n · m + r]` for `r < m = out.len()`, `n < b.len()`, from f32 rows (half the bytes to
/// read), each value widened to f64 before its multiply-add: the AVX2 kernel from [`Isa::Avx2Fma`] on, else
/// [`weighted_rows_f32_plain`]. Panics when `rows` is shorter than `b.len() · m` (an internal invariant of the
/// callers).
pub(crate) fn weighted_rows_f32(isa: Isa, rows: &[f32], b: &[f64], out: &mut [f64]) {
    let m = out.len();
    assert!(rows.len() >= b.len() * m, "weighted_rows_f32: {} row values for {} rows of {m}", rows.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    if isa.has_avx2() && isa.runs() {
        // SAFETY: the CPU runs AVX2 and FMA (checked above); the bounds are asserted above.
        unsafe { weighted_rows_f32_avx2(rows, b, out) };
        return;
    }
    let _ = isa;
    weighted_rows_f32_plain(rows, b, out);
}

/// The portable reference of [`weighted_rows_f32`]: for each row in order, a multiply and an add per value (without
/// FMA hardware `mul_add` is a libm call).
pub(crate) fn weighted_rows_f32_plain(rows: &[f32], b: &[f64], out: &mut [f64]) {
    let m = out.len();
    for (row, &bn) in rows.chunks_exact(m.max(1)).zip(b) {
        for (o, &x) in out.iter_mut().zip(row) {
            *o += bn * f64::from(x);
        }
    }
}

/// AVX2 for f32 rows: 16 outputs at a time held in four ymm accumulators across all rows (each row's values loaded
/// once, 4 f32 widened to a ymm of f64), then 4 at a time, then the last < 4 with scalar multiply-adds.
///
/// # Safety
/// The CPU must support AVX2 and FMA, and `rows` must hold `b.len() · out.len()` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn weighted_rows_f32_avx2(rows: &[f32], b: &[f64], out: &mut [f64]) {
    use std::arch::x86_64::*;
    let (m, n) = (out.len(), b.len());
    let (pr, po) = (rows.as_ptr(), out.as_mut_ptr());
    let mut c = 0;
    // SAFETY (every access below): c + lanes <= m, so out[c..c + lanes] and rows[k·m + c..][..lanes] (k < n) are in
    // bounds (the caller guarantees rows.len() >= n·m).
    while c + 16 <= m {
        unsafe {
            let mut acc = [
                _mm256_loadu_pd(po.add(c)),
                _mm256_loadu_pd(po.add(c + 4)),
                _mm256_loadu_pd(po.add(c + 8)),
                _mm256_loadu_pd(po.add(c + 12)),
            ];
            for (k, &bk) in b.iter().enumerate() {
                let (w, p) = (_mm256_set1_pd(bk), pr.add(k * m + c));
                for (t, a) in acc.iter_mut().enumerate() {
                    *a = _mm256_fmadd_pd(w, _mm256_cvtps_pd(_mm_loadu_ps(p.add(4 * t))), *a);
                }
            }
            for (t, a) in acc.iter().enumerate() {
                _mm256_storeu_pd(po.add(c + 4 * t), *a);
            }
        }
        c += 16;
    }
    while c + 4 <= m {
        unsafe {
            let mut a = _mm256_loadu_pd(po.add(c));
            for (k, &bk) in b.iter().enumerate() {
                a = _mm256_fmadd_pd(_mm256_set1_pd(bk), _mm256_cvtps_pd(_mm_loadu_ps(pr.add(k * m + c))), a);
            }
            _mm256_storeu_pd(po.add(c), a);
        }
        c += 4;
    }
    for r in c..m {
        let mut s = out[r];
        for k in 0..n {
            s = b[k].mul_add(f64::from(rows[k * m + r]), s);
        }
        out[r] = s;
    }
}

/// The distances `out[n] = √max(0, norms[n] + |x|² − 2 Σ_d x[d] · coords[d · m + n])` of a query x to m points
/// given by coordinate (`coords`: D rows of m) with their squared norms, `m = out.len()`: the AVX2 kernel from
/// [`Isa::Avx2Fma`] on, else [`distances_plain`]. Panics when `coords` or `norms` is short (an internal invariant).
pub(crate) fn distances_f64(isa: Isa, coords: &[f64], norms: &[f64], x: &[f64], out: &mut [f64]) {
    let m = out.len();
    assert!(
        coords.len() >= x.len() * m && norms.len() >= m,
        "distances_f64: {} coordinates, {} norms",
        coords.len(),
        norms.len()
    );
    #[cfg(target_arch = "x86_64")]
    if isa.has_avx2() && isa.runs() {
        // SAFETY: the CPU runs AVX2 and FMA (checked above); the bounds are asserted above.
        unsafe { distances_avx2(coords, norms, x, out) };
        return;
    }
    let _ = isa;
    distances_plain(coords, norms, x, out);
}

/// The portable reference of [`distances_f64`].
pub(crate) fn distances_plain(coords: &[f64], norms: &[f64], x: &[f64], out: &mut [f64]) {
    let m = out.len();
    let x2: f64 = x.iter().map(|v| v * v).sum();
    for (o, &e2) in out.iter_mut().zip(norms) {
        *o = e2 + x2;
    }
    for (row, &xd) in coords.chunks_exact(m.max(1)).zip(x) {
        for (o, &e) in out.iter_mut().zip(row) {
            *o += -2.0 * xd * e;
        }
    }
    for o in out.iter_mut() {
        *o = o.max(0.0).sqrt();
    }
}

/// AVX2 distances: 4 points at a time through every coordinate row, then the square roots, in registers.
///
/// # Safety
/// The CPU must support AVX2 and FMA; `coords` must hold `x.len() · out.len()` values and `norms` `out.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn distances_avx2(coords: &[f64], norms: &[f64], x: &[f64], out: &mut [f64]) {
    use std::arch::x86_64::*;
    let m = out.len();
    let x2: f64 = x.iter().map(|v| v * v).sum();
    let (pc, pn, po) = (coords.as_ptr(), norms.as_ptr(), out.as_mut_ptr());
    let mut c = 0;
    // SAFETY (every access below): c + 4 <= m, so out[c..c + 4], norms[c..c + 4] and coords[d·m + c..][..4] (d <
    // x.len()) are in bounds (asserted by the caller).
    while c + 4 <= m {
        unsafe {
            let mut acc = _mm256_add_pd(_mm256_loadu_pd(pn.add(c)), _mm256_set1_pd(x2));
            for (d, &xd) in x.iter().enumerate() {
                acc = _mm256_fmadd_pd(_mm256_set1_pd(-2.0 * xd), _mm256_loadu_pd(pc.add(d * m + c)), acc);
            }
            _mm256_storeu_pd(po.add(c), _mm256_sqrt_pd(_mm256_max_pd(acc, _mm256_setzero_pd())));
        }
        c += 4;
    }
    for r in c..m {
        let mut s = norms[r] + x2;
        for (d, &xd) in x.iter().enumerate() {
            s = (-2.0 * xd).mul_add(coords[d * m + r], s);
        }
        out[r] = s.max(0.0).sqrt();
    }
}

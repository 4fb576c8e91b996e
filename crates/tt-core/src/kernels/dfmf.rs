//! Decoding three channels stored as low-rank products (a DFMF `.btf` block, see [`crate::dfmf`]): per channel c,
//! rows × pixels of `U_c · SxV_cᵀ`, then the colour transform, the per-row scale and the RGB interleave, written
//! as texel rows.
//!
//! The AVX2 path fuses them: per group of [`MR`] rows and strip of 16 pixels it runs one 6 × 16 register tile per
//! channel (`k` multiply-adds deep, broadcasting U from the packed row groups, loading the block's SxV packed
//! k-major per strip), leaves the three tiles in L1, and applies the transform, the scale and the interleave to
//! them there (8 pixels at a time: eˣ as [`crate::dfmf::exp_fast`], 8 lanes), so that no decoded value goes
//! through memory before its texel row. The interleaved vectors are stored straight into the output rows, whose
//! lines, like the next row groups' packed U, are prefetched while the group before them is decoded.
//! [`Isa::Scalar`] runs [`decode_scalar`], the reference: the same sums, one value at a time.

use super::isa::Isa;
use crate::dfmf::{exp_fast, log_yuv_to_rgb, RgbBlock, Transform, LOG_EPS};

/// Rows per group of the packed rows (the register tile's height).
pub(crate) const MR: usize = 6;
/// Pixels per strip (the register tile's width: two 8-lane vectors).
const NR: usize = 16;
/// Row groups decoded strip by strip together: their widened U (4 × 6 rows × 3 × 64 floats, 18 KiB) and one strip
/// of the packed SxV (3 × 64 × 16 floats, 12 KiB) stay in L1 together.
const SG: usize = 4;

/// Buffers of [`decode`], reused across blocks.
#[derive(Default)]
pub(crate) struct Buffers {
    /// The block's SxV, k-major per 16-pixel strip, zero past the last pixel.
    packed: Vec<f32>,
    /// One row group's U widened from f16.
    wide: Vec<f32>,
}

/// Decodes `job` into `out` (`rows × texels`) at `isa`. The shapes are checked by [`crate::dfmf::decode_rgb`].
pub(crate) fn decode(isa: Isa, job: &RgbBlock<'_>, out: &mut [f32], bufs: &mut Buffers) {
    assert!(isa.runs(), "dfmf::decode: the CPU lacks {isa:?}");
    #[cfg(target_arch = "x86_64")]
    if isa.has_avx2() {
        // SAFETY: the CPU runs AVX2 and FMA (asserted above); the shapes were checked by the caller
        // (`crate::dfmf::decode_rgb`): every SxV row, packed row group, scale and output row read or written lies
        // inside its slice.
        unsafe {
            let f16c = isa >= Isa::Avx2FmaF16c;
            if job.scale.is_some() {
                avx2::decode::<true>(job, out, bufs, f16c)
            } else {
                avx2::decode::<false>(job, out, bufs, f16c)
            }
        }
        return;
    }
    let _ = bufs;
    decode_scalar(job, out);
}

/// The reference: each value as `Σ_k U_c[r, k] · SxV_c[p, k]` in k order, then the transform, `exp_after` and the
/// scale, one texel at a time.
pub(crate) fn decode_scalar(job: &RgbBlock<'_>, out: &mut [f32]) {
    let (b, first, k) = (job.texels, job.first, job.rows.k);
    let np = job.pixels();
    for r in 0..job.rows.rows {
        let s = job.scale.map_or(1.0, |s| s[r]);
        let urows: [Vec<f32>; 3] = std::array::from_fn(|c| job.rows.row(c, r));
        for p in 0..np {
            let mut v = [0f32; 3];
            for (c, x) in v.iter_mut().enumerate() {
                let (u, sx) = (&urows[c], &job.sxv[c][p * k[c]..(p + 1) * k[c]]);
                *x = u.iter().zip(sx).fold(0.0, |a, (&x, &y)| a + x * y);
            }
            if job.transform == Transform::LogYuv {
                v = log_yuv_to_rgb(v);
            }
            for (c, &x) in v.iter().enumerate() {
                let x = if job.exp_after { exp_fast(x) - LOG_EPS } else { x };
                let t = p * 3 + c;
                if t >= first && t - first < b {
                    out[r * b + t - first] = x * s;
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Buffers, MR, NR, SG};
    use crate::dfmf::exp_consts::{LN2_HI, LN2_LO, MAGIC, MAGIC_BITS};
    use crate::dfmf::{Packed, RgbBlock, Transform, LOG_EPS};
    use crate::kernels::view::aligned_start;
    use half::slice::HalfFloatSliceExt;
    use std::arch::x86_64::*;

    /// 8 lanes of [`crate::dfmf::exp_fast`]: the same clamp, Cody–Waite reduction and degree-7 polynomial, with
    /// fused multiply-adds (so within a rounding or two of the scalar one); NaN stays NaN.
    #[inline(always)]
    unsafe fn exp8(x: __m256) -> __m256 {
        // `max_ps(lo, x)` returns x where x is NaN (the second operand), so the clamp keeps NaN.
        let x = _mm256_min_ps(_mm256_set1_ps(88.0), _mm256_max_ps(_mm256_set1_ps(-87.0), x));
        let sum = _mm256_fmadd_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E), _mm256_set1_ps(MAGIC));
        let n = _mm256_sub_ps(sum, _mm256_set1_ps(MAGIC));
        let f = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_HI), x);
        let f = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_LO), f);
        let mut p = _mm256_set1_ps(1.0 / 5040.0);
        for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
            p = _mm256_fmadd_ps(p, f, _mm256_set1_ps(c));
        }
        // 2ⁿ: n sits in the low mantissa bits of `sum`; the bias and MAGIC's bits in one addition.
        let bits = _mm256_slli_epi32::<23>(_mm256_add_epi32(
            _mm256_castps_si256(sum),
            _mm256_set1_epi32(127i32.wrapping_sub(MAGIC_BITS as i32)),
        ));
        _mm256_mul_ps(p, _mm256_castsi256_ps(bits))
    }

    /// One 6 × 16 tile of one channel: `tile[r·16 + l] = Σ_i u[r·k + i] · s[i·16 + l]`, `k` deep.
    ///
    /// Safety: the CPU runs AVX2 and FMA; `u` holds 6 · k floats, `s` 16 · k floats from a 32-byte boundary, and
    /// `tile` 96 from a 32-byte boundary.
    #[inline(always)]
    unsafe fn tile6x16(u: *const f32, k: usize, s: *const f32, tile: *mut f32) {
        let mut a0 = [_mm256_setzero_ps(); MR];
        let mut a1 = [_mm256_setzero_ps(); MR];
        let step = |i: usize, a0: &mut [__m256; MR], a1: &mut [__m256; MR]| {
            let b0 = _mm256_load_ps(s.add(i * NR));
            let b1 = _mm256_load_ps(s.add(i * NR + 8));
            for r in 0..MR {
                let a = _mm256_broadcast_ss(&*u.add(r * k + i));
                a0[r] = _mm256_fmadd_ps(a, b0, a0[r]);
                a1[r] = _mm256_fmadd_ps(a, b1, a1[r]);
            }
        };
        let mut i = 0;
        while i + 4 <= k {
            step(i, &mut a0, &mut a1);
            step(i + 1, &mut a0, &mut a1);
            step(i + 2, &mut a0, &mut a1);
            step(i + 3, &mut a0, &mut a1);
            i += 4;
        }
        while i < k {
            step(i, &mut a0, &mut a1);
            i += 1;
        }
        for r in 0..MR {
            _mm256_store_ps(tile.add(r * NR), a0[r]);
            _mm256_store_ps(tile.add(r * NR + 8), a1[r]);
        }
    }

    /// (R, G, B) of 8 pixels as their 24 interleaved values: one lane permutation per channel, then two blends per
    /// output vector.
    #[inline(always)]
    unsafe fn interleave(r: __m256, g: __m256, b: __m256) -> [__m256; 3] {
        let rp = _mm256_permutevar8x32_ps(r, _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5));
        let gp = _mm256_permutevar8x32_ps(g, _mm256_setr_epi32(5, 0, 3, 6, 1, 4, 7, 2));
        let bp = _mm256_permutevar8x32_ps(b, _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7));
        [
            _mm256_blend_ps::<0b0010_0100>(_mm256_blend_ps::<0b1001_0010>(rp, gp), bp),
            _mm256_blend_ps::<0b0010_0100>(_mm256_blend_ps::<0b1001_0010>(bp, rp), gp),
            _mm256_blend_ps::<0b0010_0100>(_mm256_blend_ps::<0b1001_0010>(gp, bp), rp),
        ]
    }

    /// `dst = src` widened, 8 values per F16C conversion.
    ///
    /// # Safety
    /// The CPU runs AVX2 and F16C; `dst` is as long as `src`.
    #[target_feature(enable = "avx2,fma,f16c")]
    unsafe fn widen_f16c(src: &[half::f16], dst: &mut [f32]) {
        let n8 = src.len() / 8 * 8;
        for i in (0..n8).step_by(8) {
            let h = _mm_loadu_si128(src.as_ptr().add(i).cast::<__m128i>());
            _mm256_storeu_ps(dst.as_mut_ptr().add(i), _mm256_cvtph_ps(h));
        }
        for (d, h) in dst[n8..].iter_mut().zip(&src[n8..]) {
            *d = h.to_f32();
        }
    }

    /// The three channels' tiles, one cache line apart.
    #[repr(C, align(64))]
    struct Tiles([[f32; MR * NR]; 3]);

    /// See [`super::decode`]; `SCALE`: whether `job.scale` is set.
    ///
    /// # Safety
    /// The CPU runs AVX2 and FMA, and F16C where `f16c` is set; `job`'s shapes are those
    /// [`crate::dfmf::decode_rgb`] checks, with `out.len() == rows · texels`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn decode<const SCALE: bool>(
        job: &RgbBlock<'_>,
        out: &mut [f32],
        bufs: &mut Buffers,
        f16c: bool,
    ) {
        let (b, first, rows, k) = (job.texels, job.first, job.rows.rows, job.rows.k);
        let np = job.pixels();
        let strips = np.div_ceil(NR);
        // Packed SxV: channel c from off[c], strip j at off[c] + j·k_c·16, [i][16], zero past the last pixel.
        let off = [0, strips * k[0] * NR, strips * (k[0] + k[1]) * NR];
        let total = strips * (k[0] + k[1] + k[2]) * NR;
        let at = aligned_start(&mut bufs.packed, total);
        let packed = &mut bufs.packed[at..at + total];
        packed.fill(0.0);
        for c in 0..3 {
            for (p, row) in job.sxv[c].chunks_exact(k[c]).take(np).enumerate() {
                let base = off[c] + p / NR * k[c] * NR + p % NR;
                for (i, &x) in row.iter().enumerate() {
                    packed[base + i * NR] = x;
                }
            }
        }
        let pk = packed.as_ptr();
        let ob = out.as_mut_ptr();
        let last = rows * b;
        let mut tiles = Tiles([[0.0; MR * NR]; 3]);
        let tp: [*mut f32; 3] = std::array::from_fn(|c| tiles.0[c].as_mut_ptr());
        let eps = _mm256_set1_ps(LOG_EPS);
        let group_floats = MR * (k[0] + k[1] + k[2]);
        let coff = [0, MR * k[0], MR * (k[0] + k[1])];
        let wide_at = aligned_start(&mut bufs.wide, SG * group_floats);
        let groups = rows.div_ceil(MR);
        for g0 in (0..groups).step_by(SG) {
            let ng = (groups - g0).min(SG);
            let r0 = g0 * MR;
            let nrows = (rows - r0).min(ng * MR);
            let mut gps = [std::ptr::null::<f32>(); SG];
            for (sg, gp) in gps.iter_mut().enumerate().take(ng) {
                let g = g0 + sg;
                *gp = match &job.rows.data {
                    Packed::F32(d) => d.as_ptr().add(g * group_floats),
                    Packed::F16(d) => {
                        // Widened into L1 once per group.
                        let at = wide_at + sg * group_floats;
                        let wide = &mut bufs.wide[at..at + group_floats];
                        let src = &d[g * group_floats..(g + 1) * group_floats];
                        if f16c {
                            widen_f16c(src, wide);
                        } else {
                            src.convert_to_f32_slice(wide);
                        }
                        wide.as_ptr()
                    }
                };
            }
            let scales: [f32; SG * MR] = std::array::from_fn(|r| job.scale.map_or(1.0, |s| s[(r0 + r).min(rows - 1)]));
            // The next SG groups' output lines and packed U, prefetched a share per tile: the stores would
            // otherwise wait on their lines' reads, and the widening on U's.
            let next = ((r0 + SG * MR) * b).min(last);
            let out_lines = (((r0 + 2 * SG * MR) * b).min(last) - next).div_ceil(16);
            let (u_base, u_len, u_size) = match &job.rows.data {
                Packed::F32(d) => (d.as_ptr().cast::<i8>(), d.len(), 4),
                Packed::F16(d) => (d.as_ptr().cast::<i8>(), d.len(), 2),
            };
            let u_at = ((g0 + SG) * group_floats).min(u_len);
            let u_next = u_base.wrapping_add(u_at * u_size);
            let u_lines = (u_size * (u_len - u_at).min(SG * group_floats)).div_ceil(64);
            let (out_per, u_per) = (out_lines.div_ceil(strips * ng), u_lines.div_ceil(strips * ng));
            let mut it = 0usize;
            // Strip by strip, each over the SG groups (so that a strip's packed SxV stays in L1 while they use it),
            // right to left, so that a row's last vectors, which may run past its end into the next row's first
            // texels, are overwritten by that row's own values later.
            for j in (0..strips).rev() {
                for (sg, &gp) in gps.iter().enumerate().take(ng) {
                    for l in it * out_per..((it + 1) * out_per).min(out_lines) {
                        _mm_prefetch::<_MM_HINT_T0>(ob.wrapping_add(next + l * 16).cast::<i8>());
                    }
                    for l in it * u_per..((it + 1) * u_per).min(u_lines) {
                        _mm_prefetch::<_MM_HINT_T1>(u_next.wrapping_add(l * 64));
                    }
                    it += 1;
                    for c in 0..3 {
                        tile6x16(gp.add(coff[c]), k[c], pk.add(off[c] + j * k[c] * NR), tp[c]);
                    }
                    let mr = (nrows - sg * MR).min(MR);
                    for (r, &sr) in scales[sg * MR..].iter().enumerate().take(mr) {
                        let row0 = (r0 + sg * MR + r) * b;
                        let row = ob.add(row0);
                        let s = _mm256_set1_ps(sr);
                        for v in 0..NR / 8 {
                            let p = j * NR + v * 8;
                            if p >= np {
                                break;
                            }
                            let q = r * NR + v * 8;
                            let (c0, c1, c2) = (
                                _mm256_load_ps(tp[0].add(q)),
                                _mm256_load_ps(tp[1].add(q)),
                                _mm256_load_ps(tp[2].add(q)),
                            );
                            let (x, y, z) = match job.transform {
                                Transform::LogYuv => {
                                    // The scale folded into eˣ where nothing nonlinear follows.
                                    let folded = SCALE && !job.exp_after;
                                    let e = if folded { _mm256_mul_ps(exp8(c0), s) } else { exp8(c0) };
                                    let yy = _mm256_sub_ps(e, if folded { _mm256_mul_ps(eps, s) } else { eps });
                                    let (uu, vv) = (_mm256_mul_ps(c1, e), _mm256_mul_ps(c2, e));
                                    let x = _mm256_fmadd_ps(_mm256_set1_ps(1.13983), vv, yy);
                                    let y = _mm256_fnmadd_ps(
                                        _mm256_set1_ps(0.5806),
                                        vv,
                                        _mm256_fnmadd_ps(_mm256_set1_ps(0.39465), uu, yy),
                                    );
                                    (x, y, _mm256_fmadd_ps(_mm256_set1_ps(2.03211), uu, yy))
                                }
                                Transform::Linear => (c0, c1, c2),
                            };
                            let (x, y, z) = if job.exp_after {
                                (_mm256_sub_ps(exp8(x), eps), _mm256_sub_ps(exp8(y), eps), _mm256_sub_ps(exp8(z), eps))
                            } else {
                                (x, y, z)
                            };
                            let scaled_late = SCALE && (job.exp_after || job.transform == Transform::Linear);
                            let o = if scaled_late {
                                interleave(_mm256_mul_ps(x, s), _mm256_mul_ps(y, s), _mm256_mul_ps(z, s))
                            } else {
                                interleave(x, y, z)
                            };
                            let t = p * 3;
                            if t >= first && row0 + t - first + 24 <= last {
                                // Whole vectors: past the row's end they land in the next row's first texels,
                                // which that row writes later (strips go right to left, rows upwards).
                                let d = row.add(t - first);
                                _mm256_storeu_ps(d, o[0]);
                                _mm256_storeu_ps(d.add(8), o[1]);
                                _mm256_storeu_ps(d.add(16), o[2]);
                            } else {
                                // The block's first pixel cut (texels from `first` on only), or the vector past the
                                // end of the last row (texels up to `b` only).
                                let mut tmp = [0f32; 24];
                                for (w, &ov) in o.iter().enumerate() {
                                    _mm256_storeu_ps(tmp.as_mut_ptr().add(8 * w), ov);
                                }
                                let (skip, to) = (first.saturating_sub(t), t.saturating_sub(first));
                                let n = (24 - skip).min(b - to);
                                std::ptr::copy_nonoverlapping(tmp.as_ptr().add(skip), row.add(to), n);
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dfmf::PackedRows;

    /// A block of `rows` rows with components `k`, pixels covering `first .. first + texels`, values of either sign
    /// (colour model 11's c₀ is a log, so kept in [−6, 1]).
    fn case(rows: usize, k: [usize; 3], first: usize, texels: usize, seed: u64) -> (PackedRows, Vec<Vec<f32>>) {
        // Even seeds round U to f16 values, so that it is packed as f16.
        let to_half = |x: f32| if seed.is_multiple_of(2) { half::f16::from_f32(x).to_f32() } else { x };
        let mut s = seed;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let np = (first + texels).div_ceil(3);
        let u: Vec<Vec<f32>> = (0..3).map(|c| (0..rows * k[c]).map(|_| to_half(rnd() * 0.6)).collect()).collect();
        let sxv: Vec<Vec<f32>> = (0..3)
            .map(|c| (0..np * k[c]).map(|i| rnd() * 0.6 + if c == 0 && i % k[0] == 0 { -2.5 } else { 0.0 }).collect())
            .collect();
        let packed = PackedRows::new([&u[0], &u[1], &u[2]], k, rows).unwrap();
        assert_eq!(packed.is_half(), seed.is_multiple_of(2));
        (packed, sxv)
    }

    /// Each value as an f64 evaluation of the same formula, and a bound on an f32 evaluation's error: the f32
    /// sums err by at most k·2⁻²⁴ of their products' magnitudes, carried through eˣ (exp_fast within 2e-7, see
    /// its test) and the colour matrix, plus a few roundings of each result.
    fn want(job: &RgbBlock<'_>, u: &PackedRows, r: usize, t: usize) -> (f64, f64) {
        const ROUND: f64 = 6e-8;
        let (p, ch) = ((t + job.first) / 3, (t + job.first) % 3);
        let (mut v, mut d) = ([0f64; 3], [0f64; 3]);
        for c in 0..3 {
            let k = u.k[c];
            for i in 0..k {
                let prod = f64::from(u.row(c, r)[i]) * f64::from(job.sxv[c][p * k + i]);
                v[c] += prod;
                d[c] += prod.abs() * k as f64 * ROUND;
            }
        }
        let eps = f64::from(LOG_EPS);
        let (mut x, mut tol) = if job.transform == Transform::LogYuv {
            let e = v[0].exp();
            let de = e * (d[0] + 2e-7 + 2.0 * ROUND);
            let (uu, vv) = (v[1] * e, v[2] * e);
            let (du, dv) = (v[1].abs() * de + e * d[1], v[2].abs() * de + e * d[2]);
            let y = e - eps;
            let rgb = [y + 1.13983 * vv, y - 0.39465 * uu - 0.5806 * vv, y + 2.03211 * uu];
            let mag = [e + 1.13983 * vv.abs(), e + 0.39465 * uu.abs() + 0.5806 * vv.abs(), e + 2.03211 * uu.abs()];
            let err = [de + 1.13983 * dv, de + 0.39465 * du + 0.5806 * dv, de + 2.03211 * du];
            (rgb[ch], err[ch] + mag[ch] * 4.0 * ROUND)
        } else {
            (v[ch], d[ch])
        };
        if job.exp_after {
            tol = x.exp() * (tol + 2e-7 + 2.0 * ROUND);
            x = x.exp() - eps;
        }
        let s = job.scale.map_or(1.0, |s| f64::from(s[r]));
        (x * s, (tol + x.abs() * 2.0 * ROUND) * s.abs() + 1e-30)
    }

    #[test]
    fn every_level_matches_the_f64_formula_and_the_scalar_path() {
        // Cut pixels at either end, strips with 1..16 pixels in the last one, row groups with a short last one,
        // unequal component counts, both transforms, with and without the scale and exp_after.
        let shapes =
            [(13, [64, 64, 64], 0, 183), (7, [5, 3, 9], 1, 47), (6, [64, 64, 64], 2, 176), (1, [8, 8, 8], 2, 1)];
        for (n, &(rows, k, first, texels)) in shapes.iter().enumerate() {
            let (u, sxv) = case(rows, k, first, texels, n as u64 + 1);
            let scale: Vec<f32> = (0..rows).map(|r| 1.0 + r as f32 * 0.37).collect();
            for (transform, exp_after, scaled) in [
                (Transform::LogYuv, false, true),
                (Transform::LogYuv, false, false),
                (Transform::Linear, false, true),
                (Transform::Linear, true, false),
            ] {
                let job = RgbBlock {
                    rows: &u,
                    sxv: [&sxv[0], &sxv[1], &sxv[2]],
                    first,
                    texels,
                    scale: scaled.then_some(&scale[..]),
                    transform,
                    exp_after,
                };
                let mut reference = vec![f32::NAN; rows * texels];
                decode_scalar(&job, &mut reference);
                for isa in Isa::levels() {
                    let mut got = vec![f32::NAN; rows * texels];
                    decode(isa, &job, &mut got, &mut Buffers::default());
                    for r in 0..rows {
                        for t in 0..texels {
                            let (w, tol) = want(&job, &u, r, t);
                            let (g, s) = (f64::from(got[r * texels + t]), f64::from(reference[r * texels + t]));
                            let what = format!("{isa:?} {transform:?} exp_after {exp_after} scale {scaled}, shape {n}");
                            assert!((g - w).abs() <= tol, "{what}: row {r} texel {t}: {g} against {w} (± {tol:e})");
                            assert!((g - s).abs() <= 2.0 * tol, "{what}: row {r} texel {t}: {g} against scalar {s}");
                        }
                    }
                }
            }
        }
    }
}

//! Transposes between factor-major blocks and the texel-major basis: the portable tiled loop, and 8 × 8 AVX
//! register transposes.

use super::isa::Isa;

/// `dst[j * rows + i] = conv(src[i * cols + j])` for a `rows × cols` row-major `src`, in cache tiles.
pub(crate) fn transpose_into<T: Copy>(src: &[T], rows: usize, cols: usize, dst: &mut [f32], conv: impl Fn(T) -> f32) {
    const B: usize = 32;
    for i0 in (0..rows).step_by(B) {
        for j0 in (0..cols).step_by(B) {
            for i in i0..(i0 + B).min(rows) {
                for j in j0..(j0 + B).min(cols) {
                    dst[j * rows + i] = conv(src[i * cols + j]);
                }
            }
        }
    }
}

/// `dst[j * rows + i] = src[i * cols + j]` for a `rows × cols` row-major `src`, at the active level (see
/// [`transpose_f32_at`]). It reads a stored basis back into factor-major blocks, and writes the basis where its
/// fused last product does not apply (see [`crate::basis`]), at memory speed rather than one scalar store per value.
pub(crate) fn transpose_f32(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    transpose_f32_at(Isa::active(), src, rows, cols, dst);
}

/// [`transpose_f32`] at level `isa`: 8 × 8 AVX register transposes from AVX2 on, with the tiled scalar loop for the
/// edges; [`transpose_into`] at [`Isa::Scalar`] (or a level the CPU lacks).
pub(crate) fn transpose_f32_at(isa: Isa, src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    assert!(src.len() >= rows * cols && dst.len() >= rows * cols, "transpose: buffers too small");
    #[cfg(target_arch = "x86_64")]
    if isa.has_avx2() && isa.runs() {
        let (r8, c8) = (rows / 8 * 8, cols / 8 * 8);
        const B: usize = 64;
        for i0 in (0..r8).step_by(B) {
            for j0 in (0..c8).step_by(B) {
                for i in (i0..(i0 + B).min(r8)).step_by(8) {
                    for j in (j0..(j0 + B).min(c8)).step_by(8) {
                        // SAFETY: AVX is available (part of the AVX2 level); the 8 × 8 block at (i, j) lies inside both buffers because
                        // i + 8 ≤ rows, j + 8 ≤ cols and both hold rows · cols values (asserted above).
                        unsafe {
                            x86::transpose8(
                                src.as_ptr().add(i * cols + j),
                                cols,
                                dst.as_mut_ptr().add(j * rows + i),
                                rows,
                            )
                        };
                    }
                }
            }
        }
        // Edges: the last rows % 8 rows, and the last cols % 8 columns of the other rows.
        for i in 0..rows {
            let j_start = if i < r8 { c8 } else { 0 };
            for j in j_start..cols {
                dst[j * rows + i] = src[i * cols + j];
            }
        }
        return;
    }
    let _ = isa;
    transpose_into(src, rows, cols, dst, |x| x);
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// Transposes the 8 × 8 block at `src` (row stride `ss`) into `dst` (row stride `ds`).
    ///
    /// # Safety
    /// AVX must be available, and 8 rows of 8 floats must be readable at `src` and writable at `dst` with the
    /// given strides.
    #[target_feature(enable = "avx")]
    pub unsafe fn transpose8(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
        let r0 = _mm256_loadu_ps(src);
        let r1 = _mm256_loadu_ps(src.add(ss));
        let r2 = _mm256_loadu_ps(src.add(2 * ss));
        let r3 = _mm256_loadu_ps(src.add(3 * ss));
        let r4 = _mm256_loadu_ps(src.add(4 * ss));
        let r5 = _mm256_loadu_ps(src.add(5 * ss));
        let r6 = _mm256_loadu_ps(src.add(6 * ss));
        let r7 = _mm256_loadu_ps(src.add(7 * ss));
        let t0 = _mm256_unpacklo_ps(r0, r1);
        let t1 = _mm256_unpackhi_ps(r0, r1);
        let t2 = _mm256_unpacklo_ps(r2, r3);
        let t3 = _mm256_unpackhi_ps(r2, r3);
        let t4 = _mm256_unpacklo_ps(r4, r5);
        let t5 = _mm256_unpackhi_ps(r4, r5);
        let t6 = _mm256_unpacklo_ps(r6, r7);
        let t7 = _mm256_unpackhi_ps(r6, r7);
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
        let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
        _mm256_storeu_ps(dst, _mm256_permute2f128_ps::<0x20>(u0, u4));
        _mm256_storeu_ps(dst.add(ds), _mm256_permute2f128_ps::<0x20>(u1, u5));
        _mm256_storeu_ps(dst.add(2 * ds), _mm256_permute2f128_ps::<0x20>(u2, u6));
        _mm256_storeu_ps(dst.add(3 * ds), _mm256_permute2f128_ps::<0x20>(u3, u7));
        _mm256_storeu_ps(dst.add(4 * ds), _mm256_permute2f128_ps::<0x31>(u0, u4));
        _mm256_storeu_ps(dst.add(5 * ds), _mm256_permute2f128_ps::<0x31>(u1, u5));
        _mm256_storeu_ps(dst.add(6 * ds), _mm256_permute2f128_ps::<0x31>(u2, u6));
        _mm256_storeu_ps(dst.add(7 * ds), _mm256_permute2f128_ps::<0x31>(u3, u7));
    }
}

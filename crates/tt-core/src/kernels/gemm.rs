//! A small matrix times a strided block: the mode products of a block ([`crate::block::mode_dot_into`]).

use super::isa::Isa;

/// `dst[dst_off + r·dst_stride + c] = Σ_i m[r·i_n + i] · src[src_off + i·src_stride + c]` for `r < j`, `c < width`
/// (a small matrix times a strided block with unit column stride), with the tiles of `isa`: 6 rows × 64 columns
/// with AVX-512, 6, 5 and 4 rows × 16 columns with AVX2 (the shorter tiles for the last rows, so that fewer
/// multiply-adds go to repeated rows), masked at the right edge. [`Isa::Scalar`] runs [`small_gemm_scalar`], which
/// gives the same bits.
///
/// Bounds are checked here, before any kernel runs. Panics if the CPU lacks `isa` (an internal invariant).
#[allow(clippy::too_many_arguments)]
pub(crate) fn small_gemm(
    isa: Isa,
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
    small_gemm_strided(isa, m, (i_n, 1), j, i_n, src, src_off, src_stride, dst, dst_off, dst_stride, width);
}

/// [`small_gemm`] with the matrix given transposed: `dst[dst_off + r·dst_stride + c] = Σ_i mt[i·j + r] ·
/// src[src_off + i·src_stride + c]` (mt is i_n × j, row-major), so a sum of outer products Σ_i mt[i] ⊗ src[i] needs
/// no transpose. Same tiles and bits as [`small_gemm`] of the transposed matrix.
#[allow(clippy::too_many_arguments)]
pub(crate) fn small_gemm_tn(
    isa: Isa,
    mt: &[f32],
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
    small_gemm_strided(isa, mt, (1, j), j, i_n, src, src_off, src_stride, dst, dst_off, dst_stride, width);
}

/// The body of [`small_gemm`] and [`small_gemm_tn`]: m's entry (r, i) at `m[r·row + i·step]`.
#[allow(clippy::too_many_arguments)]
fn small_gemm_strided(
    isa: Isa,
    m: &[f32],
    (row, step): (usize, usize),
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
    assert!(i_n > 0 && m.len() > (j - 1) * row + (i_n - 1) * step, "small_gemm: matrix too small");
    assert!(src_off + (i_n - 1) * src_stride + width <= src.len(), "small_gemm: source out of bounds");
    assert!(dst_off + (j - 1) * dst_stride + width <= dst.len(), "small_gemm: destination out of bounds");
    assert!(isa.runs(), "small_gemm: the CPU lacks {isa:?}");
    if !isa.has_avx2() {
        gemm_scalar_strided(m, (row, step), j, i_n, src, src_off, src_stride, dst, dst_off, dst_stride, width);
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        use super::tile;
        let cols = if isa == Isa::Avx512 { 64 } else { 16 };
        // Raw pointers into the tiles (the bounds are asserted above): the tiles are short, and bounds-checked
        // slices here cost a measurable part of the basis stage.
        let (mb, sb, db) = (m.as_ptr(), src.as_ptr().wrapping_add(src_off), dst.as_mut_ptr().wrapping_add(dst_off));
        for c0 in (0..width).step_by(cols) {
            let w = (width - c0).min(cols);
            let (mk, lanes) = (tile::lane_masks::<4>(w), tile::lane_counts::<4>(w));
            for r0 in (0..j).step_by(6) {
                let rows = (j - r0).min(6);
                // Rows past j repeat row j − 1 (valid pointers; their results are not stored).
                let mp: [*const f32; 6] = std::array::from_fn(|r| mb.wrapping_add((r0 + r).min(j - 1) * row));
                let (sp, dp) = (sb.wrapping_add(c0), db.wrapping_add(r0 * dst_stride + c0));
                // SAFETY: the CPU runs `isa` (asserted above); mp[r] is read at i·step, i < i_n, below the bound on m
                // asserted above; src rows
                // i < i_n and dst rows r0 + r < j are accessed at the covered columns c0 + c < width only, inside
                // the bounds asserted above.
                unsafe {
                    match isa {
                        Isa::Avx512 => tile::t6x4(&mp, step, sp, src_stride, i_n, &mk, dp, dst_stride, rows),
                        _ if rows == 6 => tile::u6x2(&mp, step, sp, src_stride, i_n, &lanes, dp, dst_stride, rows),
                        _ if rows == 5 => {
                            let mp: [*const f32; 5] = std::array::from_fn(|r| mp[r]);
                            tile::u5x2(&mp, step, sp, src_stride, i_n, &lanes, dp, dst_stride, rows)
                        }
                        _ => {
                            let mp: [*const f32; 4] = std::array::from_fn(|r| mp[r]);
                            tile::u4x2(&mp, step, sp, src_stride, i_n, &lanes, dp, dst_stride, rows)
                        }
                    }
                }
            }
        }
    }
}

/// The scalar reference of [`small_gemm`]: each sum over i in order, from zero, with `f32::mul_add`, as the tiles
/// do, so it gives their bits.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn small_gemm_scalar(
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
    gemm_scalar_strided(m, (i_n, 1), j, i_n, src, src_off, src_stride, dst, dst_off, dst_stride, width);
}

/// The scalar body of [`small_gemm_strided`] (m's entry (r, i) at `m[r·row + i·step]`).
#[allow(clippy::too_many_arguments)]
fn gemm_scalar_strided(
    m: &[f32],
    (row, step): (usize, usize),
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
    for r in 0..j {
        for c in 0..width {
            let mut s = 0f32;
            for i in 0..i_n {
                s = m[r * row + i * step].mul_add(src[src_off + i * src_stride + c], s);
            }
            dst[dst_off + r * dst_stride + c] = s;
        }
    }
}

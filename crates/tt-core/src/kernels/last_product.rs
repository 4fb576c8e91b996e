//! The last mode product of the basis (eq. 7), fused with its transpose: it writes the texel-major basis directly
//! from the factor-major block of the products before it (see [`crate::basis`]).

use super::isa::Isa;
use super::tile;
use super::view::{aligned, BlockRef};

/// Texels per staging tile: 16 rows of `p` floats are `64·p` bytes, so every tile of the basis starts on a
/// cache line when the basis does, as non-temporal stores need.
const TILE: usize = 16;

/// Whether the `rem` columns past the last full vector of `J` go through [`tile::texel_lanes`] (16 texels in
/// the lanes, then scattered) rather than a vector of 16 column lanes, for a product over `i_n` and `p`
/// values per texel. That saves `i_n·(16 − rem)` of the tiles' multiply-adds per texel row of 16, at two per
/// cycle, and costs `rem` scatters of 16 lanes (about 10 cycles each); the rule keeps a margin of about 2.5.
pub(crate) fn use_texel_lanes(rem: usize, i_n: usize, p: usize) -> bool {
    cfg!(target_arch = "x86_64")
        && (1..=8).contains(&rem)
        && i_n * (16 - rem) >= 24 * rem
        && TILE * p <= i32::MAX as usize
}

/// [`use_texel_lanes`] for the AVX2 tiles: whether the `rem` columns past the last full vector of 8 lanes go
/// through [`tile::texel_lanes8`] (8 texels in the lanes, then stored through the stack) rather than a vector
/// of 8 column lanes with `8 − rem` of them unused. That saves `i_n·(8 − rem)` multiply-adds per 8 texels and
/// costs `8·rem` scalar stores (the compiler transposes the accumulators with shuffles first): the rule asks
/// for 12 saved per column.
pub(crate) fn use_texel_lanes8(rem: usize, i_n: usize) -> bool {
    cfg!(target_arch = "x86_64") && (1..8).contains(&rem) && i_n * (8 - rem) >= 12 * rem
}

/// `out[t·p + o·j + r] = Σ_i m[i·jp + r] · y[(o·i_n + i)·rs + t]` for `t < y.cols`, `o < outer`, `r < j`, with
/// `p = outer·j` and `jp = j` rounded up to 16 (`m` is Û_n, `i_n × jp`, zero-padded), in the tiles of `isa`.
/// [`Isa::Scalar`] runs [`last_product_scalar`], which gives the same bits.
///
/// The tiles broadcast 8 texels' values of Y (AVX-512; 12, 6 or 4 with AVX2) and multiply them with rows of Û_n
/// into a staging tile of [`TILE`] texels, which is streamed to the basis with non-temporal stores (the basis is
/// written once here and not read back, so its lines need not be fetched first).
///
/// Panics (before any unsafe code) if the buffers are too small or the CPU lacks `isa`: internal invariants.
#[allow(clippy::too_many_arguments)]
pub(crate) fn last_product(
    isa: Isa,
    y: &BlockRef<'_>,
    outer: usize,
    i_n: usize,
    m: &[f32],
    j: usize,
    out: &mut [f32],
    stage: &mut Vec<f32>,
) {
    let (c, rs) = (y.cols, y.row_stride);
    let (jp, p) = (j.div_ceil(16) * 16, outer * j);
    assert!(isa.runs(), "last_product: the CPU lacks {isa:?}");
    assert!(y.dims.iter().product::<usize>() == outer * i_n && i_n > 0 && j > 0, "last_product: shape");
    assert!(c == 0 || (outer * i_n - 1) * rs + c <= y.data.len(), "last_product: block out of bounds");
    assert!(m.len() >= i_n * jp && out.len() == c * p, "last_product: buffers too small");
    if !isa.has_avx2() {
        last_product_scalar(y, outer, i_n, m, j, out);
        return;
    }
    // The columns past the last full vector (of 16 lanes, or 8), and whether they go through texel lanes.
    let (rem, lanes) = match isa {
        Isa::Avx512 => (j % 16, use_texel_lanes(j % 16, i_n, p)),
        _ => (j % 8, use_texel_lanes8(j % 8, i_n)),
    };
    // Columns per tile (its vectors: at most three of 16 lanes, or two of 8).
    let group = match isa {
        Isa::Avx512 => 48,
        _ => 16,
    };
    let st = aligned(stage, TILE * p);
    for t0 in (0..c).step_by(TILE) {
        let tt = (c - t0).min(TILE);
        // Columns below jv go through the row tiles, the rest (in full tiles only) through texel lanes.
        let jv = if tt == TILE && lanes { j - rem } else { j };
        for o in 0..outer {
            let base = o * i_n * rs + t0;
            for g0 in (0..jv).step_by(group) {
                let w = (jv - g0).min(group);
                #[cfg(target_arch = "x86_64")]
                let (mk, lc, mp) = (tile::lane_masks::<4>(w), tile::lane_counts::<4>(w), m[g0..].as_ptr());
                let mut h = 0;
                loop {
                    // Texels per tile (its rows): 8 with AVX-512; with AVX2, 12 for a single vector of
                    // columns (so that its accumulators cover the FMA latency), else 6, then 4.
                    let step = match isa {
                        Isa::Avx512 => 8,
                        _ if w <= 8 && tt - h >= 12 => 12,
                        _ if tt - h >= 6 => 6,
                        _ => 4,
                    };
                    if h + step > tt {
                        break;
                    }
                    #[cfg(target_arch = "x86_64")]
                    {
                        let yp = y.data[base + h..].as_ptr();
                        let d = st[h * p + o * j + g0..].as_mut_ptr();
                        // SAFETY: the CPU runs the tiles of `isa` (asserted above). a[t] + i·rs is texel
                        // base + h + t (h + step <= tt) of row o·i_n + i < outer·i_n, inside the block (bounds
                        // asserted above); row i of m is read at g0 + c for covered c < w, inside its jp
                        // columns; stage rows h + t < TILE are written at o·j + g0 + c, c < w, inside their p
                        // columns.
                        unsafe {
                            match (isa, step) {
                                (Isa::Avx512, _) => {
                                    let a: [*const f32; 8] = std::array::from_fn(|t| yp.wrapping_add(t));
                                    match w.div_ceil(16) {
                                        1 => tile::t8x1(&a, rs, mp, jp, i_n, &mk, d, p, 8),
                                        2 => tile::t8x2(&a, rs, mp, jp, i_n, &mk, d, p, 8),
                                        _ => tile::t8x3(&a, rs, mp, jp, i_n, &mk, d, p, 8),
                                    }
                                }
                                (_, 12) => {
                                    let a: [*const f32; 12] = std::array::from_fn(|t| yp.wrapping_add(t));
                                    tile::u12x1(&a, rs, mp, jp, i_n, &lc, d, p, 12)
                                }
                                (_, 6) => {
                                    let a: [*const f32; 6] = std::array::from_fn(|t| yp.wrapping_add(t));
                                    match w.div_ceil(8) {
                                        1 => tile::u6x1(&a, rs, mp, jp, i_n, &lc, d, p, 6),
                                        _ => tile::u6x2(&a, rs, mp, jp, i_n, &lc, d, p, 6),
                                    }
                                }
                                (_, _) => {
                                    let a: [*const f32; 4] = std::array::from_fn(|t| yp.wrapping_add(t));
                                    match w.div_ceil(8) {
                                        1 => tile::u4x1(&a, rs, mp, jp, i_n, &lc, d, p, 4),
                                        _ => tile::u4x2(&a, rs, mp, jp, i_n, &lc, d, p, 4),
                                    }
                                }
                            }
                        };
                    }
                    h += step;
                }
                // The last few texels of the chunk, in the same order of operations (fused multiply-adds over
                // i), so a texel's value does not depend on where its chunk ends.
                for tx in h..tt {
                    for r in 0..w {
                        let mut s = 0f32;
                        for i in 0..i_n {
                            s = y.data[base + i * rs + tx].mul_add(m[i * jp + g0 + r], s);
                        }
                        st[tx * p + o * j + g0 + r] = s;
                    }
                }
            }
        }
        #[cfg(target_arch = "x86_64")]
        if jv < j {
            let st = &mut *st;
            match (isa, rem) {
                (Isa::Avx512, 1) => remainder::<8, 1>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, 2) => remainder::<8, 2>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, 3) => remainder::<8, 3>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, 4) => remainder::<6, 4>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, 5) => remainder::<4, 5>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, 6) => remainder::<4, 6>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, 7) => remainder::<3, 7>(isa, y, t0, i_n, m, j, st),
                (Isa::Avx512, _) => remainder::<3, 8>(isa, y, t0, i_n, m, j, st),
                // G·(S + 1) + 1 ≤ 15 ymm registers (see `tile::texel_lanes8`).
                (_, 1) => remainder::<7, 1>(isa, y, t0, i_n, m, j, st),
                (_, 2) => remainder::<4, 2>(isa, y, t0, i_n, m, j, st),
                (_, 3) => remainder::<3, 3>(isa, y, t0, i_n, m, j, st),
                (_, 4) => remainder::<2, 4>(isa, y, t0, i_n, m, j, st),
                (_, 5) => remainder::<2, 5>(isa, y, t0, i_n, m, j, st),
                (_, 6) => remainder::<2, 6>(isa, y, t0, i_n, m, j, st),
                (_, _) => remainder::<1, 7>(isa, y, t0, i_n, m, j, st),
            }
        }
        let dst = &mut out[t0 * p..(t0 + tt) * p];
        #[cfg(target_arch = "x86_64")]
        if tt == TILE && (dst.as_ptr() as usize) & 63 == 0 {
            // SAFETY: the CPU runs `isa` (so AVX-512F, or AVX); both buffers hold TILE·p floats (a multiple of
            // 16) and start on a 64-byte line (stage from `aligned`, dst checked just above).
            unsafe {
                match isa {
                    Isa::Avx512 => tile::stream_copy(st.as_ptr(), dst.as_mut_ptr(), TILE * p),
                    _ => tile::stream_copy_avx(st.as_ptr(), dst.as_mut_ptr(), TILE * p),
                }
            };
            continue;
        }
        dst.copy_from_slice(&st[..tt * p]);
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of the x86-64 baseline. The fence orders the non-temporal stores before whatever
    // synchronisation hands the basis to another thread.
    unsafe {
        std::arch::x86_64::_mm_sfence()
    };
}

/// The last `S` columns of J (`m` is Û_n, padded to rows of J rounded up to 16) for the full tile at texel `t0`
/// of the block `y` (`outer·i_n` rows), written into the staging tile `st`: `G` outer indices per texel-lane call
/// ([`tile::texel_lanes`], 16 texels, with AVX-512; [`tile::texel_lanes8`], 8 texels, with AVX2), with
/// accumulators for G·S vectors (at most 24 zmm, or 15 ymm registers with the rows of Y and a broadcast).
#[cfg(target_arch = "x86_64")]
fn remainder<const G: usize, const S: usize>(
    isa: Isa,
    y: &BlockRef<'_>,
    t0: usize,
    i_n: usize,
    m: &[f32],
    j: usize,
    st: &mut [f32],
) {
    let outer = y.dims.iter().product::<usize>() / i_n;
    let (rs, p, jp, jv) = (y.row_stride, outer * j, j.div_ceil(16) * 16, j - S);
    // Texels per call; the AVX-512 scatter takes i32 lane offsets.
    let lanes = match isa {
        Isa::Avx512 => 16,
        _ => 8,
    };
    assert!(isa.runs(), "remainder: the CPU lacks {isa:?}");
    assert!(isa != Isa::Avx512 || TILE * p <= i32::MAX as usize, "remainder: an i32 lane stride");
    assert!(S <= j && t0 + TILE <= y.cols && st.len() >= TILE * p && m.len() >= i_n * jp, "remainder: bounds");
    assert!(outer > 0 && (outer * i_n - 1) * rs + y.cols <= y.data.len(), "remainder: block out of bounds");
    let (yb, sb, mb) = (y.data.as_ptr(), st.as_mut_ptr(), m.as_ptr().wrapping_add(jv));
    for o0 in (0..outer).step_by(G) {
        let rows = (outer - o0).min(G);
        // Indices past outer repeat the last one (valid pointers; their results are not stored).
        let o = |g: usize| (o0 + g).min(outer - 1);
        for h in (0..TILE).step_by(lanes) {
            let yp: [*const f32; G] = std::array::from_fn(|g| yb.wrapping_add(o(g) * i_n * rs + t0 + h));
            let dp: [*mut f32; G] = std::array::from_fn(|g| sb.wrapping_add(h * p + o(g) * j + jv));
            // SAFETY: the CPU runs the tiles of `isa` (asserted above). yp[g] + i·rs + l is texel t0 + h + l <
            // t0 + TILE <= cols of row o·i_n + i < outer·i_n, inside the block (asserted above); m is read at
            // i·jp + jv + s < i·jp + j; the staging tile is written at (h + l)·p + o·j + jv + s < TILE·p; and
            // for the AVX-512 scatter, 15·p < TILE·p fits in an i32.
            unsafe {
                match isa {
                    Isa::Avx512 => tile::texel_lanes::<G, S>(&yp, rs, mb, jp, i_n, &dp, p, rows),
                    _ => tile::texel_lanes8::<G, S>(&yp, rs, mb, jp, i_n, &dp, p, rows),
                }
            }
        }
    }
}

/// The scalar reference of [`last_product`]: each sum over i in order, from zero, with `f32::mul_add`, as the tiles
/// do, so it gives their bits.
pub(crate) fn last_product_scalar(y: &BlockRef<'_>, outer: usize, i_n: usize, m: &[f32], j: usize, out: &mut [f32]) {
    let (c, rs) = (y.cols, y.row_stride);
    let (jp, p) = (j.div_ceil(16) * 16, outer * j);
    for t in 0..c {
        for o in 0..outer {
            for r in 0..j {
                let mut s = 0f32;
                for i in 0..i_n {
                    s = y.data[(o * i_n + i) * rs + t].mul_add(m[i * jp + r], s);
                }
                out[t * p + o * j + r] = s;
            }
        }
    }
}

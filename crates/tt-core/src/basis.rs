//! The TensorTextures basis T = D ×₂ Û_illumᵀ ×₃ Û_viewᵀ (eq. 7), computed from D and the small mode matrices,
//! never through U_texel (eq. 6).

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::block::{self, BlockRef};
use crate::error::{Result, TtError};
use crate::gram::{order_projections, prepare, scratch_per_texel, Projection};
use crate::model::{Basis, BasisValues};
use crate::source::{transpose_f32, Source};

/// Computes the basis T = D ×₂ Û_2ᵀ ⋯ ×_N Û_Nᵀ (eq. 7) for mode matrices `u[n]` (`I_n × R_n`), in texel-major
/// layout.
///
/// The products are streamed over texel chunks in parallel, in the cheapest order; the last one writes each chunk's
/// slice of the texel-major output directly (a fused AVX-512 or AVX2 kernel where the CPU has one), so the only
/// large allocation is the basis itself.
pub fn tensortextures_basis(src: Source<'_>, u: &[DMatrix<f64>]) -> Result<Basis> {
    let dims = src.factor_dims();
    if u.len() != dims.len() {
        return Err(TtError::Shape { arg: "u", detail: format!("{} mode matrices for {} modes", u.len(), dims.len()) });
    }
    for (m, (um, &d)) in u.iter().zip(dims).enumerate() {
        if um.nrows() != d || um.ncols() == 0 || um.ncols() > d {
            return Err(TtError::Shape {
                arg: "u",
                detail: format!("mode matrix {m} is {}×{} for a mode of size {d}", um.nrows(), um.ncols()),
            });
        }
    }
    let ranks: Vec<usize> = u.iter().map(|m| m.ncols()).collect();
    let p: usize = ranks.iter().product();
    let proj = order_projections(u.iter().enumerate().map(|(m, um)| Projection::new(m, um)).collect(), dims);
    let (last, first) = proj.split_last().ok_or(TtError::Shape { arg: "u", detail: "no factor modes".into() })?;
    // `TT_BASIS_UNFUSED` forces the transposing path (an internal knob for A/B probes, not an interface).
    let last = LastProduct::new(last, dims.len(), std::env::var_os("TT_BASIS_UNFUSED").is_none());
    // About 1 MiB of scratch per thread, so the chunk's intermediate blocks stay in L2.
    // At least one 64-texel tile of the mode-product kernel: with many images (6561 for the Bonn set) the budget
    // alone gives 16-texel chunks, which waste three quarters of the kernel's lanes and read every image row one
    // cache line at a time (the Bonn-size basis took 4.0 s at 16 texels against 2.7–2.8 s at 64). Wider chunks were
    // no faster for the paper shape (256 to 1024 texels against 128, 16 Dec 2026).
    let chunk = block::chunk_size(scratch_per_texel(&src, &proj) + p, 1 << 18).max(64);
    let texels = src.texels();
    let mut storage = crate::buffer::LargeF32::zeroed(texels * p);
    let values = storage.as_mut_slice();
    values.par_chunks_mut(chunk * p).enumerate().for_each_init(
        || (Vec::new(), block::Block::new(), Vec::new()),
        |(bufs, tmp, stage), (k, out)| {
            let t0 = k * chunk;
            let t1 = (t0 + chunk).min(texels);
            src.with_block(t0, t1, |b| {
                let y = prepare(b, first, bufs);
                last.apply(&y, out, tmp, stage)
            })
        },
    );
    Basis::new(texels, ranks, BasisValues::F32(std::sync::Arc::new(storage)))
}

/// The last mode product of eq. (7), `Y ×_n Û_nᵀ`, written straight into the texel-major basis.
///
/// The products before it leave a factor-major block Y (one row of texels per factor multi-index), but the basis stores
/// each texel's coefficients together (the layout eq. 8 reads). When n is the innermost mode, the output of texel t for
/// outer index o is the row vector `Y[o, :, t]ᵀ Û_n`: a register tile ([`crate::tile`]) broadcasts 8 texels' values of
/// Y (AVX-512; 12, 6 or 4 with AVX2) and multiplies them with rows of Û_n into a small staging tile (the few columns
/// past the last full vector, 5 of 37 for the paper's views, go through a tile with texels in the lanes), which is
/// streamed to the basis with non-temporal stores (the basis is written once here and not read back, so its lines
/// need not be fetched first; plain copies measured the same on the development machine, and writing the tiles
/// straight into the basis was 6–12% slower). This replaces a factor-major product, its store and reload, and a
/// transpose. Alternating the two paths in one process (`perf_probe basis`, 196608 × 21 × 37 at 11 × 37, 16 Dec
/// 2026), the median basis stage took 0.143 and 0.149 s against 0.196 and 0.206 s (1.37× and 1.38×). With AVX2 (an
/// AMD EPYC, no AVX-512, 16 alternating runs each): 0.138 s against 0.153 s for the transposing path through faer's
/// GEMM, which the CPUs without AVX-512 took until then, and 0.140 s against 0.150 s for the transposing path through
/// the AVX2 mode-product tile. With n not innermost (an order chosen for its cost), or without AVX-512 or AVX2, the product goes into a block that is transposed; both paths give the same bits where the
/// tiles run (the same products, and the same order of fused multiply-adds).
struct LastProduct<'a> {
    proj: &'a Projection,
    /// Û_n as `I_n × jp` (columns padded with zeros to a multiple of 16), when the fused kernel runs, and the
    /// instruction set it runs with. A block, so that its rows start on cache lines: the kernel loads each row as
    /// whole vectors, and a 16-byte-aligned `Vec` could leave each of those loads spanning two lines.
    fused: Option<(block::Block, crate::tile::Isa)>,
}

impl<'a> LastProduct<'a> {
    /// The last product `proj` of a tensor with `modes` factor modes; `fuse` allows the fused kernel (where the CPU
    /// supports it).
    fn new(proj: &'a Projection, modes: usize, fuse: bool) -> Self {
        Self::with_isa(proj, modes, fuse.then(crate::tile::best).flatten())
    }

    /// [`LastProduct::new`] with the fused kernel's instruction set given (`None`: the transposing path).
    fn with_isa(proj: &'a Projection, modes: usize, isa: Option<crate::tile::Isa>) -> Self {
        let (j, i_n) = (proj.ut.nrows(), proj.ut.ncols());
        let jp = j.div_ceil(16) * 16;
        let isa = isa.filter(|isa| proj.mode + 1 == modes && isa.runs());
        let fused = isa.map(|isa| {
            let mut b = block::Block::new();
            b.reshape(&[i_n], jp);
            let m = b.values_mut();
            m.fill(0.0);
            for i in 0..i_n {
                for r in 0..j {
                    m[i * jp + r] = proj.ut[(r, i)];
                }
            }
            (b, isa)
        });
        Self { proj, fused }
    }

    /// Writes `y ×_n Û_nᵀ` texel-major into `out` (`y.cols × p` values).
    fn apply(&self, y: &BlockRef<'_>, out: &mut [f32], tmp: &mut block::Block, stage: &mut Vec<f32>) {
        let c = y.cols;
        let (j, i_n) = (self.proj.ut.nrows(), self.proj.ut.ncols());
        let outer: usize = y.dims[..self.proj.mode].iter().product();
        // Values per texel: the block's rows with mode n reduced from I_n to J.
        let p = y.dims.iter().product::<usize>() / i_n * j;
        let out = &mut out[..c * p];
        match &self.fused {
            Some((m, isa)) => kernel::last_product(*isa, y, outer, i_n, m.values(), j, out, stage),
            None => {
                block::mode_dot_into(y, self.proj.mode, self.proj.ut.as_ref(), tmp);
                // tmp is `p × c` (factor-major); the basis wants `c × p` (texel-major).
                transpose_f32(tmp.values(), p, c, out);
            }
        }
    }
}

/// The basis as a data tensor (factor dims = ranks), e.g. to check D = T ×₂ U_illum ×₃ U_view at full rank with
/// [`crate::unfold::multi_mode_dot`].
pub fn basis_to_tensor(b: &Basis) -> Result<crate::tensor::DataTensor> {
    let p = b.per_texel();
    let mut out = vec![0f32; p * b.texels()];
    let vals = b.to_f32_vec();
    transpose_f32(&vals, b.texels(), p, &mut out);
    crate::tensor::DataTensor::from_vec(out, b.texels(), b.ranks())
}

/// Reconstructs the sample image at factor indices `idx` (for a BTF `[illum, view]`): eq. (8) with the rows of Û_n
/// at those indices as coefficient vectors, d = T ×₂ Û_illum\[i,:\] ×₃ Û_view\[v,:\].
pub fn reconstruct(b: &Basis, u: &[DMatrix<f64>], idx: &[usize]) -> Result<Vec<f32>> {
    if u.len() != b.ranks().len() || idx.len() != u.len() {
        return Err(TtError::Shape {
            arg: "idx",
            detail: format!("{} indices and {} mode matrices for {} modes", idx.len(), u.len(), b.ranks().len()),
        });
    }
    let mut rows = Vec::with_capacity(u.len());
    for (n, (um, &i)) in u.iter().zip(idx).enumerate() {
        if i >= um.nrows() {
            return Err(TtError::Invalid {
                arg: "idx",
                detail: format!("index {i} out of range for mode {n} with {} samples", um.nrows()),
            });
        }
        rows.push(um.row(i).iter().map(|&x| x as f32).collect::<Vec<f32>>());
    }
    let refs: Vec<&[f32]> = rows.iter().map(|r| r.as_slice()).collect();
    let mut out = vec![0f32; b.texels()];
    crate::contract::contract(b, &refs, &mut out)?;
    Ok(out)
}

/// The fused texel-major last product (see [`LastProduct`]).
mod kernel {
    use crate::block::{self, BlockRef};
    use crate::tile::{self, Isa};

    /// Texels per staging tile: 16 rows of `p` floats are `64·p` bytes, so every tile of the basis starts on a
    /// cache line when the basis does, as non-temporal stores need.
    const TILE: usize = 16;

    /// Whether the `rem` columns past the last full vector of `J` go through [`tile::texel_lanes`] (16 texels in
    /// the lanes, then scattered) rather than a vector of 16 column lanes, for a product over `i_n` and `p`
    /// values per texel. That saves `i_n·(16 − rem)` of the tiles' multiply-adds per texel row of 16, at two per
    /// cycle, and costs `rem` scatters of 16 lanes (about 10 cycles each on the development machine). The rule
    /// keeps a margin of about 2.5: it holds for the paper's 37 views (rem 5) and fails for 61 (rem 13). For the
    /// paper's shape at 11 × 37, the kernels of the last product took 15.8 % of a `perf record` of `perf_probe
    /// basis` (8 × 32 tiles 12.6 %, texel lanes 3.1 %), against 18.6 % for 8 × 48 tiles alone (16 Dec 2026).
    pub(super) fn use_texel_lanes(rem: usize, i_n: usize, p: usize) -> bool {
        cfg!(target_arch = "x86_64")
            && (1..=8).contains(&rem)
            && i_n * (16 - rem) >= 24 * rem
            && TILE * p <= i32::MAX as usize
    }

    /// [`use_texel_lanes`] for the AVX2 tiles: whether the `rem` columns past the last full vector of 8 lanes go
    /// through [`tile::texel_lanes8`] (8 texels in the lanes, then stored through the stack) rather than a vector
    /// of 8 column lanes with `8 − rem` of them unused. That saves `i_n·(8 − rem)` multiply-adds per 8 texels and
    /// costs `8·rem` scalar stores (the compiler transposes the accumulators with shuffles first): the rule asks
    /// for 12 saved per column (it holds for the paper's 37 views, rem 5, and for 61 at Bonn size). For the paper's
    /// shape at 11 × 37, these columns took 4.8% of a `perf record` of `perf_probe basis` against 7.2% for the 12-
    /// and 4-texel tiles of one vector before, and the basis stage took medians 5–7% lower (1.05–1.16 in five runs
    /// of 16 or 24 alternating, AMD EPYC, 16 Dec 2026).
    pub(super) fn use_texel_lanes8(rem: usize, i_n: usize) -> bool {
        cfg!(target_arch = "x86_64") && (1..8).contains(&rem) && i_n * (8 - rem) >= 12 * rem
    }

    /// `out[t·p + o·j + r] = Σ_i m[i·jp + r] · y[(o·i_n + i)·rs + t]` for `t < y.cols`, `o < outer`, `r < j`, with
    /// `p = outer·j` and `jp = j` rounded up to 16 (`m` is Û_n, `i_n × jp`, zero-padded), in the tiles of `isa`.
    ///
    /// Panics (before any unsafe code) if the buffers are too small or the CPU lacks `isa`: internal invariants.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn last_product(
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
        // The columns past the last full vector (of 16 lanes, or 8), and whether they go through texel lanes.
        let (rem, lanes) = match isa {
            Isa::Avx512 => (j % 16, use_texel_lanes(j % 16, i_n, p)),
            Isa::Avx2 => (j % 8, use_texel_lanes8(j % 8, i_n)),
        };
        // Columns per tile (its vectors: at most three of 16 lanes, or two of 8).
        let group = match isa {
            Isa::Avx512 => 48,
            Isa::Avx2 => 16,
        };
        let st = block::aligned(stage, TILE * p);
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
                        // columns (so that its accumulators cover the FMA latency; against 6, the basis stage took
                        // 0.155 and 0.144 s against 0.158 and 0.151 s, 16 alternating runs each), else 6, then 4.
                        let step = match isa {
                            Isa::Avx512 => 8,
                            Isa::Avx2 if w <= 8 && tt - h >= 12 => 12,
                            Isa::Avx2 if tt - h >= 6 => 6,
                            Isa::Avx2 => 4,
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
                                    (Isa::Avx2, 12) => {
                                        let a: [*const f32; 12] = std::array::from_fn(|t| yp.wrapping_add(t));
                                        tile::u12x1(&a, rs, mp, jp, i_n, &lc, d, p, 12)
                                    }
                                    (Isa::Avx2, 6) => {
                                        let a: [*const f32; 6] = std::array::from_fn(|t| yp.wrapping_add(t));
                                        match w.div_ceil(8) {
                                            1 => tile::u6x1(&a, rs, mp, jp, i_n, &lc, d, p, 6),
                                            _ => tile::u6x2(&a, rs, mp, jp, i_n, &lc, d, p, 6),
                                        }
                                    }
                                    (Isa::Avx2, _) => {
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
                    (Isa::Avx2, 1) => remainder::<7, 1>(isa, y, t0, i_n, m, j, st),
                    (Isa::Avx2, 2) => remainder::<4, 2>(isa, y, t0, i_n, m, j, st),
                    (Isa::Avx2, 3) => remainder::<3, 3>(isa, y, t0, i_n, m, j, st),
                    (Isa::Avx2, 4) => remainder::<2, 4>(isa, y, t0, i_n, m, j, st),
                    (Isa::Avx2, 5) => remainder::<2, 5>(isa, y, t0, i_n, m, j, st),
                    (Isa::Avx2, 6) => remainder::<2, 6>(isa, y, t0, i_n, m, j, st),
                    (Isa::Avx2, _) => remainder::<1, 7>(isa, y, t0, i_n, m, j, st),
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
                        Isa::Avx2 => tile::stream_copy_avx(st.as_ptr(), dst.as_mut_ptr(), TILE * p),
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
            Isa::Avx2 => 8,
        };
        assert!(isa.runs(), "remainder: the CPU lacks {isa:?}");
        assert!(isa == Isa::Avx2 || TILE * p <= i32::MAX as usize, "remainder: an i32 lane stride");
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
                        Isa::Avx2 => tile::texel_lanes8::<G, S>(&yp, rs, mb, jp, i_n, &dp, p, rows),
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tile::Isa;

    /// A deterministic pseudo-random value in [-1, 1).
    fn rnd(k: usize) -> f32 {
        let x = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }

    #[test]
    fn fused_last_product_matches_the_transposing_path_and_an_f64_reference() {
        // (outer, I_n, J, texels, row stride): a BTF-like 11 × 37 chunk, two column groups (J > 48), a single
        // partial vector, texel counts that leave partial 8- and 16-texel tiles, and a strided block; then each
        // count of remainder columns (J mod 16) that goes through texel lanes, with partial groups of outer
        // indices, and with no full vector at all (J < 16).
        let cases = [
            (11, 37, 37, 45, 45),
            (2, 61, 53, 16, 16),
            (1, 5, 3, 7, 7),
            (3, 20, 16, 64, 64),
            (4, 9, 30, 24, 40),
            (9, 30, 17, 48, 48),
            (13, 30, 34, 16, 16),
            (2, 40, 35, 16, 16),
            (7, 25, 20, 32, 32),
            (5, 20, 5, 32, 40),
            (5, 30, 38, 32, 32),
            (3, 40, 7, 16, 16),
            (7, 30, 24, 33, 40),
            (3, 90, 15, 16, 16),
            (2, 40, 14, 32, 32),
        ];
        // (The cases cover every remainder count the texel lanes take; they take none off x86-64.)
        for rem in (1..=8).filter(|_| cfg!(target_arch = "x86_64")) {
            assert!(
                cases.iter().any(|&(o, i, j, c, _)| j % 16 == rem && c >= 16 && kernel::use_texel_lanes(rem, i, o * j)),
                "no case for {rem} remainder columns"
            );
        }
        // The same for the AVX2 texel lanes (J mod 8), for every count the rule lets through at some I_n.
        for rem in (1..8).filter(|&r| (1..=256).any(|i| kernel::use_texel_lanes8(r, i))) {
            assert!(
                cases.iter().any(|&(_, i, j, c, _)| j % 8 == rem && c >= 16 && kernel::use_texel_lanes8(rem, i)),
                "no case for {rem} remainder columns of the AVX2 tiles"
            );
        }
        for &(outer, i_n, j, c, rs) in &cases {
            let data: Vec<f32> = (0..outer * i_n * rs).map(|k| rnd(k + 7 * c)).collect();
            let dims = [outer, i_n];
            let y = BlockRef { data: &data, dims: &dims, cols: c, row_stride: rs };
            let u = DMatrix::from_fn(i_n, j, |i, r| f64::from(rnd(1000 + i * j + r)));
            let proj = Projection::new(1, &u);
            let p = outer * j;
            let run = |isa: Option<Isa>| {
                let lp = LastProduct::with_isa(&proj, 2, isa);
                assert_eq!(lp.fused.is_some(), isa.is_some());
                let mut out = vec![f32::NAN; c * p];
                let (mut tmp, mut stage) = (block::Block::new(), Vec::new());
                lp.apply(&y, &mut out, &mut tmp, &mut stage);
                out
            };
            // The transposing path, then the fused kernel in each instruction set this CPU runs.
            let b = run(None);
            let mut a = b.clone();
            for isa in [Isa::Avx512, Isa::Avx2].into_iter().filter(|isa| isa.runs()) {
                a = run(Some(isa));
                let same = a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{isa:?} and the transposing path differ at {outer}×{i_n}→{j}");
            }
            for t in 0..c {
                for o in 0..outer {
                    for r in 0..j {
                        let e: f64 = (0..i_n)
                            .map(|i| f64::from(data[(o * i_n + i) * rs + t]) * f64::from(proj.ut[(r, i)]))
                            .sum();
                        let got = f64::from(a[t * p + o * j + r]);
                        assert!((got - e).abs() <= 1e-5 * (1.0 + e.abs()), "({t}, {o}, {r}): {got} against {e}");
                    }
                }
            }
        }
    }

    #[test]
    fn last_product_on_an_outer_mode_is_texel_major() {
        // Mode 0 of a [6, 8] block to 4 rows: out[t, (r, v)] = Σ_i u[i, r] · y[(i, v), t]. Only the transposing
        // path handles it (the fused kernel needs the innermost mode).
        let (i_n, s, j, c) = (6, 8, 4, 13);
        let data: Vec<f32> = (0..i_n * s * c).map(|k| rnd(k + 99)).collect();
        let dims = [i_n, s];
        let y = BlockRef { data: &data, dims: &dims, cols: c, row_stride: c };
        let u = DMatrix::from_fn(i_n, j, |i, r| f64::from(rnd(500 + i * j + r)));
        let proj = Projection::new(0, &u);
        let lp = LastProduct::new(&proj, 2, true);
        assert!(lp.fused.is_none());
        let mut out = vec![f32::NAN; c * j * s];
        let (mut tmp, mut stage) = (block::Block::new(), Vec::new());
        lp.apply(&y, &mut out, &mut tmp, &mut stage);
        for t in 0..c {
            for r in 0..j {
                for v in 0..s {
                    let e: f64 =
                        (0..i_n).map(|i| f64::from(data[(i * s + v) * c + t]) * f64::from(proj.ut[(r, i)])).sum();
                    let got = f64::from(out[t * j * s + r * s + v]);
                    assert!((got - e).abs() <= 1e-5 * (1.0 + e.abs()), "({t}, {r}, {v}): {got} against {e}");
                }
            }
        }
    }
}

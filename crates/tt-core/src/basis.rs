//! The TensorTextures basis T = D ×₂ Û_illumᵀ ×₃ Û_viewᵀ (eq. 7), computed from D and the small mode matrices,
//! never through U_texel (eq. 6).

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::block::{self, BlockRef};
use crate::error::{Result, TtError};
use crate::gram::{order_projections, prepare, scratch_per_texel, Projection};
use crate::kernels::{last_product, Isa};
use crate::model::{Basis, BasisValues};
use crate::source::{transpose_f32, Source};
use crate::tuning::Tuning;

/// Computes the basis T = D ×₂ Û_2ᵀ ⋯ ×_N Û_Nᵀ (eq. 7) for mode matrices `u[n]` (`I_n × R_n`), in texel-major
/// layout.
///
/// The products are streamed over texel chunks in parallel, in the cheapest order; the last one writes each chunk's
/// slice of the texel-major output directly (a fused AVX-512 or AVX2 kernel where the CPU has one), so the only
/// large allocation is the basis itself.
pub fn tensortextures_basis(src: Source<'_>, u: &[DMatrix<f64>]) -> Result<Basis> {
    tensortextures_basis_tuned(src, u, &Tuning::default())
}

/// [`tensortextures_basis`] with explicit tuning (for benchmarks and probes).
#[doc(hidden)]
pub fn tensortextures_basis_tuned(src: Source<'_>, u: &[DMatrix<f64>], tuning: &Tuning) -> Result<Basis> {
    if let Source::Factored(f) = src {
        return f.basis(u);
    }
    let plan = Plan::new(&src, u, tuning)?;
    let texels = src.texels();
    let mut storage =
        crate::buffer::LargeF32::zeroed_tuned(texels * plan.p, tuning.basis_huge_pages, tuning.basis_populate);
    plan.fill(&src, 0, storage.as_mut_slice());
    Basis::new(texels, plan.ranks, BasisValues::F32(std::sync::Arc::new(storage)))
}

/// Where [`tensortextures_basis_into`] puts the basis as it is computed: consecutive texel-major pieces, in
/// texel order (a model file writer, so that a basis larger than memory is never held). It is handed to a writer
/// thread, so that each piece is written while the next one is computed.
pub trait BasisSink: Send {
    /// Takes the coefficients of texels `t0 .. t0 + values.len() / p` (texel-major, `p = R_1⋯R_N` values per
    /// texel); `t0` is where the previous piece ended (0 for the first).
    fn write(&mut self, t0: usize, values: &[f32]) -> Result<()>;
}

/// [`tensortextures_basis`] handed to `sink` in texel order, piece by piece, holding at most about `max_bytes` of
/// it at a time (two pieces of half that, each at least one chunk of texels): each piece is computed in parallel,
/// exactly as the in-memory basis (the same chunks, so the same values bit for bit), while a writer thread hands
/// the one before it to `sink`. Writing a model file is bound by the disk, so it runs beside the products rather
/// than after them.
///
/// A block read error of a [`Source::Blocks`] source is returned before the piece it spoilt is written; the first
/// error of `sink` stops the products.
pub fn tensortextures_basis_into(
    src: Source<'_>,
    u: &[DMatrix<f64>],
    sink: &mut dyn BasisSink,
    max_bytes: usize,
) -> Result<()> {
    // Each piece is filled in parallel, as the in-memory basis is (the same chunks, so the same values).
    match src {
        Source::Factored(f) => {
            let rb = f.row_basis(u)?;
            let p = rb.per_texel();
            pieces_into(src.texels(), p, f.basis_chunk_texels(), sink, max_bytes, &|t0, buf| f.fill_basis(&rb, t0, buf))
        }
        _ => {
            let plan = Plan::new(&src, u, &Tuning::default())?;
            pieces_into(src.texels(), plan.p, plan.chunk, sink, max_bytes, &|t0, buf| {
                plan.fill(&src, t0, buf);
                src.check()
            })
        }
    }
}

/// Hands a texel-major basis of `texels × p` values to `sink` in pieces of whole `chunk`s, at most about
/// `max_bytes` held at a time (two pieces), `fill(t0, piece)` computing each piece while a writer thread hands the
/// one before it to `sink`.
fn pieces_into(
    texels: usize,
    p: usize,
    chunk: usize,
    sink: &mut dyn BasisSink,
    max_bytes: usize,
    fill: &dyn Fn(usize, &mut [f32]) -> Result<()>,
) -> Result<()> {
    // Whole chunks per piece, so the chunk boundaries are those of the in-memory basis.
    let per_piece = (max_bytes / 2 / (4 * p * chunk)).max(1) * chunk;
    let piece_len = per_piece.min(texels) * p;
    // Computed pieces go to the writer, and their buffers come back to be filled again: two in all.
    let (to_writer, written) = std::sync::mpsc::sync_channel::<(usize, Vec<f32>)>(1);
    let (to_fill, spare) = std::sync::mpsc::channel::<Vec<f32>>();
    std::thread::scope(|scope| {
        let writer = std::thread::Builder::new()
            .name("tt-basis-writer".into())
            .spawn_scoped(scope, move || -> Result<()> {
                for (t0, buf) in written {
                    sink.write(t0, &buf)?;
                    // The filler may have stopped already; the buffer is then simply dropped.
                    let _ = to_fill.send(buf);
                }
                Ok(())
            })
            .map_err(|e| TtError::Thread { what: "the basis writer thread", detail: e.to_string() })?;
        let mut fresh = 2;
        let mut t0 = 0;
        let filled = loop {
            if t0 >= texels {
                break Ok(());
            }
            let mut buf = if fresh > 0 {
                fresh -= 1;
                vec![0f32; piece_len]
            } else {
                match spare.recv() {
                    Ok(b) => b,
                    // The writer stopped on an error, which its join returns.
                    Err(_) => break Ok(()),
                }
            };
            let t1 = (t0 + per_piece).min(texels);
            buf.truncate((t1 - t0) * p);
            if let Err(e) = fill(t0, &mut buf) {
                break Err(e);
            }
            if to_writer.send((t0, buf)).is_err() {
                break Ok(());
            }
            t0 = t1;
        };
        drop(to_writer);
        // A panic of the sink is passed on, as if it had been called on this thread.
        let wrote = writer.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        filled.and(wrote)
    })
}

/// The products of eq. (7) for given mode matrices, in the cheapest order, and the texel chunk each thread takes.
struct Plan {
    /// The projections in the order they run; the last one writes the texel-major output.
    proj: Vec<Projection>,
    modes: usize,
    fuse: bool,
    ranks: Vec<usize>,
    /// Values per texel, R_1⋯R_N.
    p: usize,
    chunk: usize,
}

impl Plan {
    fn new(src: &Source<'_>, u: &[DMatrix<f64>], tuning: &Tuning) -> Result<Plan> {
        let dims = src.factor_dims();
        if u.len() != dims.len() {
            return Err(TtError::Shape {
                arg: "u",
                detail: format!("{} mode matrices for {} modes", u.len(), dims.len()),
            });
        }
        for (m, (um, &d)) in u.iter().zip(dims).enumerate() {
            if um.nrows() != d || um.ncols() == 0 || um.ncols() > d {
                return Err(TtError::Shape {
                    arg: "u",
                    detail: format!("mode matrix {m} is {}×{} for a mode of size {d}", um.nrows(), um.ncols()),
                });
            }
        }
        if u.is_empty() {
            return Err(TtError::Shape { arg: "u", detail: "no factor modes".into() });
        }
        let ranks: Vec<usize> = u.iter().map(|m| m.ncols()).collect();
        let p: usize = ranks.iter().product();
        let proj = order_projections(u.iter().enumerate().map(|(m, um)| Projection::new(m, um)).collect(), dims);
        // About 1 MiB of scratch per thread, so the chunk's intermediate blocks stay in L2, and at least one
        // 64-texel tile of the AVX-512 mode-product kernel: with many images the budget alone gives 16-texel
        // chunks, which waste most of the kernel's lanes and read every image row one cache line at a time.
        let chunk = block::chunk_size(scratch_per_texel(src, &proj) + p, 1 << 18).max(64);
        Ok(Plan { proj, modes: dims.len(), fuse: tuning.basis_fused, ranks, p, chunk })
    }

    /// Fills `out` with the basis of texels `t0 .. t0 + out.len() / p`, chunk by chunk in parallel (chunks counted
    /// from `t0`, which callers keep a multiple of the chunk size).
    fn fill(&self, src: &Source<'_>, t0: usize, out: &mut [f32]) {
        // (Never empty: `Plan::new` refuses a model without factor modes.)
        let Some((last, first)) = self.proj.split_last() else { return };
        let last = LastProduct::new(last, self.modes, Isa::active(), self.fuse);
        let (chunk, p) = (self.chunk, self.p);
        let end = t0 + out.len() / p;
        out.par_chunks_mut(chunk * p).enumerate().for_each_init(
            || (Vec::new(), block::Block::new(), Vec::new()),
            |(bufs, tmp, stage), (k, out)| {
                let a = t0 + k * chunk;
                let b = (a + chunk).min(end);
                src.with_block(a, b, |blk| {
                    let y = prepare(blk, first, bufs);
                    last.apply(&y, out, tmp, stage)
                })
            },
        );
    }
}

/// The last mode product of eq. (7), `Y ×_n Û_nᵀ`, written straight into the texel-major basis.
///
/// The products before it leave a factor-major block Y (one row of texels per factor multi-index), but the basis
/// stores each texel's coefficients together (the layout eq. 8 reads). When n is the innermost mode, the output of
/// texel t for outer index o is the row vector `Y[o, :, t]ᵀ Û_n`, which [`last_product`] computes texel-major in
/// register tiles. This replaces a factor-major product, its store and reload, and a transpose. With n not innermost
/// (an order chosen for its cost), or without AVX2, the product goes into a block that is transposed; both paths
/// give the same bits where the tiles run (the same products, and the same order of fused multiply-adds).
struct LastProduct<'a> {
    proj: &'a Projection,
    /// The instruction-set level of the mode products.
    isa: Isa,
    /// Û_n as `I_n × jp` (columns padded with zeros to a multiple of 16), when the fused kernel runs. A block, so
    /// that its rows start on cache lines: the kernel loads each row as whole vectors, and a 16-byte-aligned `Vec`
    /// could leave each of those loads spanning two lines.
    fused: Option<block::Block>,
}

impl<'a> LastProduct<'a> {
    /// The last product `proj` of a tensor with `modes` factor modes at level `isa`; `fuse` allows the fused kernel
    /// (where `isa` has it and n is the innermost mode).
    fn new(proj: &'a Projection, modes: usize, isa: Isa, fuse: bool) -> Self {
        let (j, i_n) = (proj.ut.nrows(), proj.ut.ncols());
        let jp = j.div_ceil(16) * 16;
        let fused = (fuse && isa.has_avx2() && isa.runs() && proj.mode + 1 == modes).then(|| {
            let mut b = block::Block::new();
            b.reshape(&[i_n], jp);
            let m = b.values_mut();
            m.fill(0.0);
            for i in 0..i_n {
                for r in 0..j {
                    m[i * jp + r] = proj.ut[(r, i)];
                }
            }
            b
        });
        Self { proj, isa, fused }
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
            Some(m) => last_product::last_product(self.isa, y, outer, i_n, m.values(), j, out, stage),
            None => {
                block::mode_dot_into_at(self.isa, y, self.proj.mode, self.proj.ut.as_ref(), tmp);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::last_product as kernel;

    /// A deterministic pseudo-random value in [-1, 1).
    fn rnd(k: usize) -> f32 {
        let x = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }

    /// Records the pieces it takes; fails on piece `fail_at`.
    struct Recorder {
        pieces: Vec<(usize, usize)>,
        values: Vec<f32>,
        fail_at: usize,
    }

    impl BasisSink for Recorder {
        fn write(&mut self, t0: usize, values: &[f32]) -> Result<()> {
            if self.pieces.len() == self.fail_at {
                return Err(TtError::Read { what: "the sink".into(), detail: "disk full".into() });
            }
            self.pieces.push((t0, values.len()));
            self.values.extend_from_slice(values);
            Ok(())
        }
    }

    #[test]
    fn basis_into_hands_every_piece_in_texel_order_and_stops_at_the_sinks_error() {
        // 20000 texels under 7 × 9 directions at ranks 4 × 5 (20 values per texel): several chunks of texels.
        let (t, dims) = (20_000, [7usize, 9]);
        let v: Vec<f32> = (0..t * 63).map(rnd).collect();
        let d = crate::tensor::DataTensor::from_vec(v, t, &dims).unwrap();
        let u: Vec<DMatrix<f64>> = [(7, 4), (9, 5)]
            .iter()
            .enumerate()
            .map(|(m, &(i, r))| DMatrix::from_fn(i, r, |a, b| f64::from(rnd(10_000 * (m + 1) + a * 16 + b))))
            .collect();
        let whole = tensortextures_basis(Source::Data(&d), &u).unwrap().to_f32_vec();
        // Pieces of one chunk of texels (the least a piece holds), of a few chunks, and one piece for all.
        for max_bytes in [10_240, 1 << 20, 1 << 30] {
            let mut r = Recorder { pieces: Vec::new(), values: Vec::new(), fail_at: usize::MAX };
            tensortextures_basis_into(Source::Data(&d), &u, &mut r, max_bytes).unwrap();
            assert_eq!(r.values, whole, "pieces of at most {max_bytes} bytes");
            let mut next = 0;
            for &(t0, len) in &r.pieces {
                assert_eq!(t0, next, "pieces of at most {max_bytes} bytes: {:?}", r.pieces);
                next += len / 20;
            }
            assert_eq!(next, t);
            if max_bytes == 10_240 {
                assert!(r.pieces.len() >= 4, "{} pieces", r.pieces.len());
            }
        }
        // A sink that fails on its third piece: that error comes back, and no piece is handed over after it.
        let mut r = Recorder { pieces: Vec::new(), values: Vec::new(), fail_at: 2 };
        let e = tensortextures_basis_into(Source::Data(&d), &u, &mut r, 10_240).unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert_eq!(r.pieces.len(), 2);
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
            let run = |isa: Isa, fuse: bool| {
                let lp = LastProduct::new(&proj, 2, isa, fuse);
                assert_eq!(lp.fused.is_some(), fuse && isa > Isa::Scalar);
                let mut out = vec![f32::NAN; c * p];
                let (mut tmp, mut stage) = (block::Block::new(), Vec::new());
                lp.apply(&y, &mut out, &mut tmp, &mut stage);
                out
            };
            // At each level this CPU runs: the fused kernel against the transposing path (the same bits), and both
            // against an f64 reference.
            for isa in Isa::levels() {
                let (a, b) = (run(isa, true), run(isa, false));
                let same = a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{isa:?}: the fused and transposing paths differ at {outer}×{i_n}→{j}");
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
        let lp = LastProduct::new(&proj, 2, Isa::active(), true);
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

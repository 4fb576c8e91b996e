//! Gram matrices G_n = D_(n) D_(n)ᵀ of the factor-mode unfoldings (footnote 3).
//!
//! The N-mode SVD needs only the left singular vectors of each unfolding D_(n) ∈ ℝ^{I_n × (T·∏_{m≠n} I_m)}, and
//! footnote 3 gets them from the small I_n × I_n matrix D_(n) D_(n)ᵀ = U S² Uᵀ. The huge texel mode is never
//! decomposed. The Gram is streamed over fixed texel chunks in parallel (rayon), taken in fixed groups of
//! consecutive chunks; each chunk is a sum of f32 GEMMs whose results are accumulated in its group's f64 partial,
//! and the group partials are summed in order, so the result is accurate to f64 accumulation and identical bit for
//! bit whatever the thread count.

use faer::Mat;
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::block::{self, Block, BlockRef};
use crate::error::{Result, TtError};
use crate::kernels::Isa;
use crate::source::Source;
use crate::tuning::Tuning;

/// Texels per group of chunks whose Grams accumulate into one f64 partial: the partials held until the end stay
/// few however small the chunks are (for a UBO2014 file, 151² values per mode each).
const GROUP_TEXELS: usize = 4096;

/// The fewest groups a pass is split into when it has that many chunks (see [`GROUP_TEXELS`]).
const MIN_GROUPS: usize = 16;

/// Floats of scratch per thread (8 MiB) that a chunk of a projected pass is sized to, as a streamed block and its
/// projections need it, over the data tensor and over every streamed source without a size of its own
/// ([`crate::source::TexelBlocks::chunk_floats`]); a streamed Gram pass's chunks start from it too.
const CHUNK_SCRATCH_FLOATS: usize = 2 << 20;

/// Floats of scratch per thread in a chunk of a pass over a model's basis (compression).
const BASIS_CHUNK_FLOATS: usize = 4 << 20;

/// Texels per chunk of a Gram pass over the data tensor with no projection, at most (no per-texel scratch: pieces
/// are packed as they are read).
const IN_MEMORY_GRAM_CHUNK: usize = 4096;

/// A mode matrix to project a mode with before taking Grams: `Ûᵀ` as f32, `R × I`.
pub(crate) struct Projection {
    pub mode: usize,
    pub ut: Mat<f32>,
}

impl Projection {
    /// `Ûᵀ` of a `I × R` mode matrix.
    pub fn new(mode: usize, u: &DMatrix<f64>) -> Self {
        Self { mode, ut: Mat::from_fn(u.ncols(), u.nrows(), |r, i| u[(i, r)] as f32) }
    }
}

/// Orders projections into the cheapest sequence for a tensor with factor dims `dims`: each product
/// `×_m Û_mᵀ` costs (current size) · R_m multiply-adds per texel, so the order matters. With ranks 16 × 27 of a
/// 21 × 37 tensor, for instance, projecting illumination first costs 28416 per texel, view first 30051, although
/// view has the stronger reduction R/I. Every order is tried for up to six projections (ties keep the earlier order,
/// strongest reduction first); beyond that, the strongest reduction goes first.
pub(crate) fn order_projections(mut p: Vec<Projection>, dims: &[usize]) -> Vec<Projection> {
    p.sort_by(|a, b| {
        let ra = a.ut.nrows() as f64 / a.ut.ncols() as f64;
        let rb = b.ut.nrows() as f64 / b.ut.ncols() as f64;
        ra.total_cmp(&rb).then(a.mode.cmp(&b.mode))
    });
    if p.len() < 2 || p.len() > 6 {
        return p;
    }
    let cost = |order: &[usize]| -> f64 {
        let mut d: Vec<f64> = dims.iter().map(|&x| x as f64).collect();
        let mut c = 0.0;
        for &k in order {
            let (m, r) = (p[k].mode, p[k].ut.nrows() as f64);
            c += d.iter().product::<f64>() * r;
            d[m] = r;
        }
        c
    };
    // Permutations in lexicographic order of the sorted list, so the first minimum found is kept on ties.
    fn permute(prefix: &mut Vec<usize>, left: &mut Vec<usize>, visit: &mut dyn FnMut(&[usize])) {
        if left.is_empty() {
            visit(prefix);
            return;
        }
        for k in 0..left.len() {
            let x = left.remove(k);
            prefix.push(x);
            permute(prefix, left, visit);
            prefix.pop();
            left.insert(k, x);
        }
    }
    let mut best: (f64, Vec<usize>) = (f64::INFINITY, Vec::new());
    permute(&mut Vec::new(), &mut (0..p.len()).collect(), &mut |order| {
        let c = cost(order);
        if c < best.0 {
            best = (c, order.to_vec());
        }
    });
    let mut slots: Vec<Option<Projection>> = p.into_iter().map(Some).collect();
    best.1.iter().filter_map(|&k| slots[k].take()).collect()
}

/// Applies `b ×_m Û_mᵀ` for every projection, in the given order, into the reusable buffers `bufs` (one per
/// projection); `None` when there is none. With `part_buf`, a strided view is not copied whole first: the first
/// product packs each part of its unfolding into `part_buf` as it goes ([`block::mode_dot_packed_into`]).
pub(crate) fn project<'s>(
    b: BlockRef<'_>,
    proj: &[Projection],
    bufs: &'s mut Vec<Block>,
    part_buf: Option<&mut Vec<f32>>,
) -> Option<&'s Block> {
    let (first, buf) = match (proj.first(), part_buf) {
        (None, _) => return None,
        (Some(p), Some(buf)) if b.row_stride != b.cols => (p, buf),
        _ => {
            prepare(b, proj, bufs);
            return Some(&bufs[proj.len()]);
        }
    };
    while bufs.len() < proj.len() + 1 {
        bufs.push(Block::new());
    }
    block::mode_dot_packed_into(Isa::active(), &b, first.mode, first.ut.as_ref(), &mut bufs[1], buf);
    for (k, p) in proj.iter().enumerate().skip(1) {
        let (done, rest) = bufs.split_at_mut(k + 1);
        block::mode_dot_into(&done[k].as_ref(), p.mode, p.ut.as_ref(), &mut rest[0]);
    }
    Some(&bufs[proj.len()])
}

/// [`project`], but always returning a block: the projected one, or with no projections the block itself (packed
/// into `bufs[0]` when strided).
///
/// A strided view (a texel range of the data tensor) is first copied into a contiguous block: its rows lie T floats
/// apart, often a multiple of the cache's way size, and contiguous rows let each product run as one wide GEMM.
pub(crate) fn prepare<'r>(b: BlockRef<'r>, proj: &[Projection], bufs: &'r mut Vec<Block>) -> BlockRef<'r> {
    while bufs.len() < proj.len() + 1 {
        bufs.push(Block::new());
    }
    let packed = b.row_stride != b.cols;
    if packed {
        let dst = &mut bufs[0];
        dst.reshape(b.dims, b.cols);
        for (f, d) in dst.values_mut().chunks_exact_mut(b.cols.max(1)).enumerate() {
            d.copy_from_slice(&b.data[f * b.row_stride..f * b.row_stride + b.cols]);
        }
    }
    for (k, p) in proj.iter().enumerate() {
        let (done, rest) = bufs.split_at_mut(k + 1);
        let src = if k == 0 && !packed { b } else { done[k].as_ref() };
        block::mode_dot_into(&src, p.mode, p.ut.as_ref(), &mut rest[0]);
    }
    if proj.is_empty() && !packed {
        b
    } else {
        bufs[proj.len()].as_ref()
    }
}

/// Floats of per-texel scratch for streaming `src` with `proj` applied.
pub(crate) fn scratch_per_texel(src: &Source<'_>, proj: &[Projection]) -> usize {
    let mut dims = src.factor_dims().to_vec();
    // The data tensor's chunk is packed before projecting (see `project`); a basis chunk is a transposed copy.
    let mut total = if proj.is_empty() && matches!(src, Source::Data(_)) { 0 } else { dims.iter().product() };
    for p in proj {
        dims[p.mode] = p.ut.nrows();
        total += dims.iter().product::<usize>();
    }
    total
}

pub(crate) fn check_mode(src: &Source<'_>, n: usize) -> Result<()> {
    if n >= src.factor_dims().len() {
        return Err(TtError::Invalid {
            arg: "mode",
            detail: format!("factor mode {n} does not exist (the tensor has {})", src.factor_dims().len()),
        });
    }
    Ok(())
}

/// Grams of the modes in `modes` of `src ×_m Û_mᵀ` (for every projection), in one streaming pass.
pub(crate) fn stream_grams(
    src: Source<'_>,
    modes: &[usize],
    proj: &[Projection],
    tuning: &Tuning,
) -> Vec<DMatrix<f64>> {
    if let Source::Factored(f) = src {
        // The whitened factors have exactly D's Grams, projected or not (crate::factored).
        return stream_grams(Source::Data(f.whitened()), modes, proj, tuning);
    }
    let dims = src.factor_dims();
    let mut pdims = dims.to_vec();
    for p in proj {
        pdims[p.mode] = p.ut.nrows();
    }
    // A strided view with projections is packed one unfolding part at a time (see `project`), not copied whole.
    let pack_parts = tuning.hooi_pack_parts && matches!(src, Source::Data(_)) && !proj.is_empty();
    let spt = scratch_per_texel(&src, proj);
    // Texel pieces small enough to stay in L2 while every mode's Gram reads them (the data is read from memory
    // once, not once per mode); each piece's Gram is one f32 sum.
    let rows: usize = pdims.iter().product();
    let piece = gram_piece(rows, tuning);
    // The data tensor and a streamed producer without a chunk size of its own are cut so that their f32 sums
    // cover the same texels, and a folder streamed from its cache gives the in-memory Grams bit for bit: a Gram
    // pass's chunks are whole pieces (so every piece starts at a multiple of the piece), a projected pass's chunk
    // (one f32 sum each where the piece is larger) is sized as a streamed block and its projections need it.
    let whole_pieces = |c: usize| (c / piece).max(1) * piece;
    let own = match src {
        Source::Blocks(b) => b.chunk_floats(),
        Source::Data(_) | Source::Basis(_) | Source::Factored(_) => None,
    };
    let chunk = match (tuning.hooi_chunk, tuning.gram_chunk) {
        (Some(c), _) if !proj.is_empty() => c.max(16),
        (_, Some(c)) if proj.is_empty() => c.max(1),
        _ => match (src, own) {
            (_, Some(floats)) => block::chunk_size(spt, floats),
            (Source::Basis(_), None) => block::chunk_size(spt, BASIS_CHUNK_FLOATS),
            _ if !proj.is_empty() => block::chunk_size(spt, CHUNK_SCRATCH_FLOATS),
            (Source::Data(_) | Source::Factored(_), None) => whole_pieces(IN_MEMORY_GRAM_CHUNK),
            (Source::Blocks(_), None) => whole_pieces(block::chunk_size(spt, CHUNK_SCRATCH_FLOATS)),
        },
    };
    let chunks = block::chunks(src.texels(), chunk);
    // At most GROUP_TEXELS per group, and at least MIN_GROUPS groups where there are chunks enough, so that small
    // tensors still spread over the threads (a rule of the shapes alone, so the sums do not depend on the threads).
    let per_group = (GROUP_TEXELS / chunk).min(chunks.len() / MIN_GROUPS).max(1);
    let parts: Vec<Vec<Vec<f64>>> = chunks
        .par_chunks(per_group)
        // Per-thread buffers, reused across chunks, so that the packed piece is not allocated and zero-filled per
        // chunk.
        .map_init(
            || (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new()),
            |(bufs, scratch, packed, part_buf, proj_buf), group| {
                let mut accs: Vec<Vec<f64>> = modes.iter().map(|&n| vec![0f64; pdims[n] * pdims[n]]).collect();
                for &(t0, t1) in group {
                    src.with_block(t0, t1, |b| {
                        let projected = project(b, proj, bufs, pack_parts.then_some(&mut *proj_buf));
                        let b = projected.map_or(b, |p| p.as_ref());
                        // Pieces are copied into a contiguous buffer when they fit in L2: the data tensor's row
                        // stride (T floats) is often a multiple of the L2 way size, so the rows of a strided piece
                        // would all compete for the same cache sets. Larger blocks are packed one unfolding part at
                        // a time instead.
                        // In a Gram pass a piece shorter than a whole one (the data's last) is copied too, whatever
                        // its layout: a contiguous block's unfolding parts would merge across the trailing modes
                        // and cut its f32 sums elsewhere than the data tensor's strided parts, one per index.
                        let whole = rows * piece * 4 <= PACK_BYTES;
                        for k0 in (0..b.cols).step_by(piece) {
                            let sub = BlockRef { data: &b.data[k0..], cols: piece.min(b.cols - k0), ..b };
                            let short = proj.is_empty() && sub.cols < piece;
                            let sub = if whole || short { block::pack(&sub, packed) } else { sub };
                            for (acc, &n) in accs.iter_mut().zip(modes) {
                                block::gram_acc(&sub, n, acc, scratch, part_buf, !whole);
                            }
                        }
                    });
                }
                accs
            },
        )
        .collect();
    modes
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let mut g = vec![0f64; pdims[n] * pdims[n]];
            for p in &parts {
                for (a, b) in g.iter_mut().zip(&p[k]) {
                    *a += b;
                }
            }
            // Exactly symmetric already: `gram_acc` mirrors its lower triangle.
            DMatrix::from_row_slice(pdims[n], pdims[n], &g)
        })
        .collect()
}

/// The Gram matrix G_n = D_(n) D_(n)ᵀ of factor mode `n` (0 = the first factor mode, illumination for a BTF).
pub fn gram(src: Source<'_>, n: usize) -> Result<DMatrix<f64>> {
    check_mode(&src, n)?;
    Ok(stream_grams(src, &[n], &[], &Tuning::default()).remove(0))
}

/// The Gram matrices of every factor mode, from one streaming pass.
pub fn grams(src: Source<'_>) -> Vec<DMatrix<f64>> {
    grams_tuned(src, &Tuning::default())
}

/// [`grams`] with explicit tuning (for benchmarks and probes).
#[doc(hidden)]
pub fn grams_tuned(src: Source<'_>, tuning: &Tuning) -> Vec<DMatrix<f64>> {
    let modes: Vec<usize> = (0..src.factor_dims().len()).collect();
    stream_grams(src, &modes, &[], tuning)
}

/// The Gram of mode `n` of `D ×_m Û_mᵀ` for every `m` with `u[m] = Some(Û_m)` (the HOOI step, De Lathauwer et al.
/// 2000). The projected tensor is streamed in texel chunks, never stored whole.
pub fn projected_gram(src: Source<'_>, n: usize, u: &[Option<&DMatrix<f64>>]) -> Result<DMatrix<f64>> {
    projected_gram_tuned(src, n, u, &Tuning::default())
}

/// [`projected_gram`] with explicit tuning (for benchmarks and probes).
#[doc(hidden)]
pub fn projected_gram_tuned(
    src: Source<'_>,
    n: usize,
    u: &[Option<&DMatrix<f64>>],
    tuning: &Tuning,
) -> Result<DMatrix<f64>> {
    check_mode(&src, n)?;
    let dims = src.factor_dims();
    if u.len() != dims.len() {
        return Err(TtError::Shape { arg: "u", detail: format!("{} mode matrices for {} modes", u.len(), dims.len()) });
    }
    let mut proj = Vec::new();
    for (m, um) in u.iter().enumerate() {
        if let Some(um) = um {
            if um.nrows() != dims[m] || um.ncols() == 0 || um.ncols() > dims[m] {
                return Err(TtError::Shape {
                    arg: "u",
                    detail: format!("mode matrix {m} is {}×{} for a mode of size {}", um.nrows(), um.ncols(), dims[m]),
                });
            }
            if m != n {
                proj.push(Projection::new(m, um));
            }
        }
    }
    Ok(stream_grams(src, &[n], &order_projections(proj, dims), tuning).remove(0))
}

/// GEMM flops of one Gram pass over every factor mode ([`grams`]): 2·T·F·ΣI_n for `F = ∏ I_n` factor rows. Each
/// mode-n Gram counts as the GEMM D_(n) D_(n)ᵀ (2·I_n² flops per column), although the SYRK computes half of it;
/// [`projected_gram_flops`] counts the same way, so the rates of the two passes compare.
pub fn gram_pass_flops(texels: usize, dims: &[usize]) -> f64 {
    let f: f64 = dims.iter().map(|&x| x as f64).product();
    2.0 * texels as f64 * f * dims.iter().map(|&x| x as f64).sum::<f64>()
}

/// GEMM flops of one [`projected_gram`] of mode `n` (a HOOI step) over a source of `texels` texels and factor dims
/// `dims`, with every other mode `m` for which `ranks[m] < dims[m]` projected to `ranks[m]` (in the order
/// [`projected_gram`] applies them): each product `×_m Û_mᵀ` costs 2·(current size)·R_m per texel, and the Gram of
/// the projected mode-n unfolding 2·I_n²·(∏_{m≠n} size_m) per texel, counted as a GEMM as [`gram_pass_flops`]
/// counts it.
pub fn projected_gram_flops(texels: usize, dims: &[usize], n: usize, ranks: &[usize]) -> f64 {
    let proj: Vec<Projection> = (0..dims.len())
        .filter(|&m| m != n && ranks[m] < dims[m])
        .map(|m| Projection { mode: m, ut: Mat::zeros(ranks[m], dims[m]) })
        .collect();
    let mut d: Vec<f64> = dims.iter().map(|&x| x as f64).collect();
    let mut per_texel = 0.0;
    for p in order_projections(proj, dims) {
        per_texel += 2.0 * d.iter().product::<f64>() * p.ut.nrows() as f64;
        d[p.mode] = p.ut.nrows() as f64;
    }
    per_texel += 2.0 * d.iter().product::<f64>() * d[n];
    texels as f64 * per_texel
}

/// The largest piece (bytes) copied whole into a contiguous buffer: most of a 2 MiB L2.
const PACK_BYTES: usize = 1792 << 10;

/// Texels per fused piece for a block of `rows` factor rows: a piece that fits [`PACK_BYTES`] when that leaves at
/// least 256 texels (so the kernel's horizontal reductions stay amortised), else [`block::KC`];
/// [`Tuning::gram_piece`] overrides it.
fn gram_piece(rows: usize, tuning: &Tuning) -> usize {
    if let Some(p) = tuning.gram_piece {
        return p.max(16);
    }
    let fit = PACK_BYTES / (4 * rows.max(1)) / 64 * 64;
    if fit >= 256 {
        fit.min(block::KC)
    } else {
        block::KC
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn order(dims: &[usize], ranks: &[usize]) -> Vec<usize> {
        let proj = ranks.iter().enumerate().map(|(m, &r)| Projection::new(m, &DMatrix::identity(dims[m], r))).collect();
        order_projections(proj, dims).iter().map(|p| p.mode).collect()
    }

    /// A random orthonormal `n × r` matrix (QR of a deterministic pseudo-random matrix).
    fn orthonormal(n: usize, r: usize, seed: usize) -> DMatrix<f64> {
        let a = DMatrix::<f64>::from_fn(n, r, |i, j| (((i * 31 + j * 17 + seed) * 7919 % 1009) as f64 - 504.0) / 300.0);
        a.qr().q().columns(0, r).into_owned()
    }

    #[test]
    fn projected_gram_matches_a_dense_reference_on_every_path() {
        // 300 texels (chunks of 16 leave a remainder of 12) under 5 × 7 × 4 factor modes: the data tensor's strided
        // view, packed part by part or copied whole, against Y = D ×_m Û_mᵀ and G = Y_(n) Y_(n)ᵀ summed in f64.
        let (t, dims) = (300usize, [5usize, 7, 4]);
        let d = crate::tensor::DataTensor::from_fn(t, &dims, |tt, i| {
            (((tt * 131 + i[0] * 37 + i[1] * 11 + i[2] * 5) * 7919 % 997) as f32 - 498.0) / 250.0
        })
        .unwrap();
        let u = [orthonormal(5, 2, 1), orthonormal(7, 6, 2), orthonormal(4, 3, 3)];
        for n in 0..3 {
            let others: Vec<Option<&DMatrix<f64>>> = (0..3).map(|m| (m != n).then_some(&u[m])).collect();
            // Dense reference: G[a, b] = Σ_t Σ_{other projected indices} Y[t, ..a..] Y[t, ..b..].
            let r: Vec<usize> = (0..3).map(|m| if m == n { dims[m] } else { u[m].ncols() }).collect();
            let mut y = vec![0f64; t * r[0] * r[1] * r[2]];
            for a in 0..r[0] {
                for b in 0..r[1] {
                    for c in 0..r[2] {
                        let w = |m: usize, k: usize, i: usize| {
                            if m == n {
                                f64::from(u8::from(k == i))
                            } else {
                                u[m][(i, k)]
                            }
                        };
                        for i0 in 0..5 {
                            for i1 in 0..7 {
                                for i2 in 0..4 {
                                    let f = w(0, a, i0) * w(1, b, i1) * w(2, c, i2);
                                    if f == 0.0 {
                                        continue;
                                    }
                                    let img = d.image((i0 * 7 + i1) * 4 + i2);
                                    let row = &mut y[((a * r[1] + b) * r[2] + c) * t..][..t];
                                    for (o, &x) in row.iter_mut().zip(img) {
                                        *o += f * f64::from(x);
                                    }
                                }
                            }
                        }
                    }
                }
            }
            let strides = crate::tensor::factor_strides(&r);
            let mut want = DMatrix::<f64>::zeros(dims[n], dims[n]);
            for f in 0..r.iter().product::<usize>() {
                let a = (f / strides[n]) % r[n];
                for b in 0..r[n] {
                    let g = f - a * strides[n] + b * strides[n];
                    want[(a, b)] += (0..t).map(|tt| y[f * t + tt] * y[g * t + tt]).sum::<f64>();
                }
            }
            for (pack, chunk) in [(true, None), (true, Some(16)), (false, Some(16)), (false, None)] {
                let tuning = Tuning { hooi_pack_parts: pack, hooi_chunk: chunk, ..Tuning::default() };
                let got = projected_gram_tuned(Source::Data(&d), n, &others, &tuning).unwrap();
                let rel = (&got - &want).norm() / want.norm();
                assert!(rel < 1e-6, "mode {n}, pack {pack}, chunk {chunk:?}: relative error {rel}");
            }
        }
    }

    /// The data tensor as a block producer asking for `floats` of scratch per chunk (`None`: no size of its own).
    struct Copied<'a>(&'a crate::tensor::DataTensor, Option<usize>);

    impl crate::source::TexelBlocks for Copied<'_> {
        fn texels(&self) -> usize {
            self.0.texels()
        }
        fn factor_dims(&self) -> &[usize] {
            self.0.factor_dims()
        }
        fn chunk_floats(&self) -> Option<usize> {
            self.1
        }
        fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> Result<()> {
            for (f, row) in out.chunks_exact_mut(t1 - t0).enumerate() {
                row.copy_from_slice(&self.0.image(f)[t0..t1]);
            }
            Ok(())
        }
    }

    #[test]
    fn grams_sum_every_chunk_of_every_group() {
        // 1995 texels under 3 × 4 images in chunks of 16: 125 chunks (the last of 11 texels) in groups of 7 (the
        // last of 6), streamed and in memory, against the dense Gram of each mode summed in f64.
        let (t, dims) = (1995usize, [3usize, 4]);
        let d = crate::tensor::DataTensor::from_fn(t, &dims, |tt, i| {
            (((tt * 131 + i[0] * 37 + i[1] * 11) * 7919 % 997) as f32 - 498.0) / 250.0
        })
        .unwrap();
        let want = |n: usize| {
            let mut g = DMatrix::<f64>::zeros(dims[n], dims[n]);
            for f in 0..12 {
                for h in 0..12 {
                    let (a, b) = if n == 0 { (f / 4, h / 4) } else { (f % 4, h % 4) };
                    let same_other = if n == 0 { f % 4 == h % 4 } else { f / 4 == h / 4 };
                    if same_other {
                        g[(a, b)] +=
                            d.image(f).iter().zip(d.image(h)).map(|(&x, &y)| f64::from(x) * f64::from(y)).sum::<f64>();
                    }
                }
            }
            g
        };
        let blocks = Copied(&d, Some(12 * 16));
        let src = crate::source::BlockSource::new(&blocks);
        let tuned = Tuning { gram_chunk: Some(16), ..Tuning::default() };
        for (name, got) in
            [("streamed", grams(Source::Blocks(&src))), ("in memory", grams_tuned(Source::Data(&d), &tuned))]
        {
            for (n, g) in got.iter().enumerate() {
                let w = want(n);
                let rel = (g - &w).norm() / w.norm();
                assert!(rel < 1e-6, "{name}, mode {n}: relative error {rel}");
            }
        }
    }

    #[test]
    fn a_streamed_source_without_a_chunk_size_gives_the_in_memory_grams() {
        // 5000 texels under 45 × 45 images (2025 rows: pieces of 1024 texels, summed part by part, as at the Bonn
        // shape) at ranks 15 × 34, and under 21 × 37 (777 rows: pieces of 576, copied whole) at 11 × 27. In memory
        // the Gram pass takes chunks of up to 4096 texels, a streamed source blocks of whole pieces, the last piece
        // short in both; both projected steps (the complement step onto the discarded views, the view step onto
        // the kept lights) take chunks sized alike. Every f32 sum then covers the same texels in the same order,
        // so the Grams agree to f64 rounding (here bit for bit). Before, the streamed chunks (2064 texels at
        // 45 × 45) and the in-memory projected ones (6208) were sized by other rules, and the short last piece
        // merged its parts only when streamed: 1e-9 apart.
        for (dims, ranks) in [([45usize, 45], [15usize, 34]), ([21, 37], [11, 27])] {
            let t = 5000;
            let d = crate::tensor::DataTensor::from_fn(t, &dims, |tt, i| {
                let z = ((tt * 131 + i[0] * 37 + i[1] * 11) * 7919 % 997) as f32;
                1.0 + z / 997.0 + 0.25 * ((i[0] as f32) * 0.3).sin() * ((tt as f32) * 0.01).cos()
            })
            .unwrap();
            let blocks = Copied(&d, None);
            let streamed = crate::source::BlockSource::new(&blocks);
            let equal = |a: &DMatrix<f64>, b: &DMatrix<f64>, what: &str| {
                let rel = (a - b).norm() / b.norm();
                assert!(rel <= 1e-14, "{dims:?}, {what}: the streamed Gram is {rel:e} from the in-memory one");
            };
            for (n, (a, b)) in grams(Source::Blocks(&streamed)).iter().zip(&grams(Source::Data(&d))).enumerate() {
                equal(a, b, &format!("Gram pass, mode {n}"));
            }
            let bar = orthonormal(dims[1], dims[1] - ranks[1], 3);
            let u_illum = orthonormal(dims[0], ranks[0], 5);
            for (n, u) in [(0, [None, Some(&bar)]), (1, [Some(&u_illum), None])] {
                let a = projected_gram(Source::Blocks(&streamed), n, &u).unwrap();
                let b = projected_gram(Source::Data(&d), n, &u).unwrap();
                equal(&a, &b, &format!("projected Gram of mode {n}"));
            }
        }
    }

    #[test]
    fn flop_counts_follow_the_projection_order() {
        // 81 × 81 at 27 × 61: the illumination step projects views (2·6561·61) and takes the Gram of 81 × 61 rows
        // (2·4941·81); the view step projects illumination (2·6561·27) and takes the Gram of 27 × 81 rows.
        assert_eq!(projected_gram_flops(1, &[81, 81], 0, &[27, 61]), 2.0 * 6561.0 * 61.0 + 2.0 * 4941.0 * 81.0);
        assert_eq!(projected_gram_flops(1, &[81, 81], 1, &[27, 61]), 2.0 * 6561.0 * 27.0 + 2.0 * 2187.0 * 81.0);
        assert_eq!(gram_pass_flops(10, &[81, 81]), 10.0 * 2.0 * 6561.0 * 162.0);
        // 21 × 37 at 16 × 27, mode 1 of three modes with a third kept whole: only mode 0 is projected.
        assert_eq!(
            projected_gram_flops(2, &[21, 37, 3], 1, &[16, 27, 3]),
            2.0 * (2.0 * 2331.0 * 16.0 + 2.0 * 1776.0 * 37.0)
        );
    }

    #[test]
    fn projections_run_in_the_cheapest_order() {
        // 21 × 37 at 16 × 27: illumination first costs 21·37·16 + 16·37·27 = 28416 per texel, view first
        // 21·37·27 + 21·27·16 = 30051, although view has the stronger reduction (27/37 < 16/21).
        assert_eq!(order(&[21, 37], &[16, 27]), vec![0, 1]);
        assert_eq!(order(&[21, 37], &[11, 37]), vec![0, 1]);
        assert_eq!(order(&[37, 21], &[27, 16]), vec![1, 0]);
        // 3 modes, 10 × 20 × 30 at 5 × 4 × 30: 1,0,2 costs 6000·4 + 1200·5 + 600·30 = 48000, the minimum; 0,1,2
        // costs 6000·5 + 3000·4 + 600·30 = 60000, 1,2,0 costs 24000 + 1200·30 + 1200·5 = 66000, and the others more.
        assert_eq!(order(&[10, 20, 30], &[5, 4, 30]), vec![1, 0, 2]);
    }
}

//! Where streamed texel blocks come from: the data tensor (a view, no copy), a texel-major basis (transposed
//! chunk by chunk), so that `tt compress` can run HOOI on a stored model's basis without the images, or any
//! [`TexelBlocks`] producer (a `.btf` file decoded block by block), so that data larger than memory is never held.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use crate::block::BlockRef;
use crate::error::{Result, TtError};
use crate::factored::FactoredSource;
use crate::model::{Basis, BasisValues};
use crate::tensor::DataTensor;

pub(crate) use crate::kernels::transpose::{transpose_f32, transpose_into};

/// A producer of factor-major texel blocks: the data tensor D without holding it.
///
/// `read_block(t0, t1, out)` fills `out` (`images × (t1 − t0)` values, `images` = the product of
/// [`TexelBlocks::factor_dims`]) with `out[f·(t1 − t0) + (t − t0)] = D[t, f]`, f the flat (row-major) factor index
/// of [`crate::tensor`]'s layout. It is called concurrently from several threads. It must write every value of
/// `out`: the buffer is reused and holds an earlier block's values.
pub trait TexelBlocks: Sync {
    /// Number of texels T.
    fn texels(&self) -> usize;
    /// Factor-mode sizes (for a BTF `[illuminations, views]`).
    fn factor_dims(&self) -> &[usize];
    /// Fills `out` with texels `t0..t1` under every factor index (see the trait docs).
    fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> Result<()>;

    /// The floats of scratch per thread (the block and its projections) that a Gram pass's chunks should be sized
    /// to, where the producer has a preference (one whose every block costs a fixed read, a `.btf` file's whole U
    /// matrix, prefers large blocks). `None`, the default, cuts the chunks as the in-memory data tensor's passes
    /// cut theirs, so that every f32 sum covers the same texels and the Grams equal the in-memory ones bit for bit:
    /// a folder's on-disk cache asks for that.
    fn chunk_floats(&self) -> Option<usize> {
        None
    }
}

/// A [`TexelBlocks`] producer as a [`Source`]: it keeps the first error of any block read.
///
/// The streaming passes cannot stop midway, so a failed read leaves its block zero, later reads are skipped, and
/// [`BlockSource::check`] returns the error. [`crate::fit::fit_source`] checks after every pass; callers of
/// [`crate::gram::grams`], [`crate::hooi::hooi`] or [`crate::basis::tensortextures_basis`] on their own call
/// [`Source::check`] after each.
pub struct BlockSource<'a> {
    blocks: &'a dyn TexelBlocks,
    failed: AtomicBool,
    error: Mutex<Option<TtError>>,
}

impl<'a> BlockSource<'a> {
    /// Wraps a block producer.
    pub fn new(blocks: &'a dyn TexelBlocks) -> Self {
        Self { blocks, failed: AtomicBool::new(false), error: Mutex::new(None) }
    }

    /// [`TexelBlocks::chunk_floats`] of the producer.
    pub fn chunk_floats(&self) -> Option<usize> {
        self.blocks.chunk_floats()
    }

    /// The first error of a block read so far, if any.
    pub fn check(&self) -> Result<()> {
        if !self.failed.load(Ordering::Acquire) {
            return Ok(());
        }
        let e = self.error.lock().map(|g| g.clone()).unwrap_or(None);
        Err(e.unwrap_or_else(|| TtError::Read { what: "texel block".into(), detail: "a block read failed".into() }))
    }

    /// Reads a block into `out`, recording the first failure; a failed or skipped block is left zero.
    fn read(&self, t0: usize, t1: usize, out: &mut [f32]) {
        if self.failed.load(Ordering::Acquire) {
            out.fill(0.0);
            return;
        }
        if let Err(e) = self.blocks.read_block(t0, t1, out) {
            out.fill(0.0);
            if let Ok(mut g) = self.error.lock() {
                g.get_or_insert(e);
            }
            self.failed.store(true, Ordering::Release);
        }
    }
}

thread_local! {
    static BLOCK_BUF: std::cell::Cell<Vec<f32>> = const { std::cell::Cell::new(Vec::new()) };
}

/// A tensor with a texel mode and factor modes that can be streamed in texel blocks.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    /// The data tensor D in its own layout.
    Data(&'a DataTensor),
    /// A basis in texel-major layout, treated as a data tensor with factor dims = its ranks.
    Basis(&'a Basis),
    /// Factor-major blocks produced on demand (see [`TexelBlocks`]).
    Blocks(&'a BlockSource<'a>),
    /// Data stored factorised per channel ([`crate::factored`]): Grams and HOOI run on its small whitened factors,
    /// the basis is one GEMM per channel, and no texel is decoded.
    Factored(&'a FactoredSource<'a>),
}

impl<'a> Source<'a> {
    /// Number of texels.
    pub fn texels(&self) -> usize {
        match self {
            Source::Data(d) => d.texels(),
            Source::Basis(b) => b.texels(),
            Source::Blocks(s) => s.blocks.texels(),
            Source::Factored(f) => f.texels(),
        }
    }

    /// Factor-mode sizes.
    pub fn factor_dims(&self) -> &'a [usize] {
        match self {
            Source::Data(d) => d.factor_dims(),
            Source::Basis(b) => b.ranks(),
            Source::Blocks(s) => s.blocks.factor_dims(),
            Source::Factored(f) => f.factor_dims(),
        }
    }

    /// The first error of a block read so far ([`BlockSource::check`]); always `Ok` for the in-memory sources.
    pub fn check(&self) -> Result<()> {
        match self {
            Source::Blocks(s) => s.check(),
            Source::Factored(f) => f.check(),
            Source::Data(_) | Source::Basis(_) => Ok(()),
        }
    }

    /// Calls `f` with the block of texels `t0..t1`: a view for the data tensor, a transposed copy for a basis.
    pub(crate) fn with_block<R>(&self, t0: usize, t1: usize, f: impl FnOnce(BlockRef<'_>) -> R) -> R {
        let dims = self.factor_dims();
        match self {
            Source::Data(d) => {
                let t = d.texels();
                let data = &d.as_slice()[t0..];
                f(BlockRef { data, dims, cols: t1 - t0, row_stride: t })
            }
            Source::Basis(b) => {
                let p = b.per_texel();
                let c = t1 - t0;
                let mut buf = vec![0f32; p * c];
                match b.values() {
                    BasisValues::F32(s) => transpose_f32(&s.as_ref().as_ref()[t0 * p..t1 * p], c, p, &mut buf),
                    BasisValues::F16(s) => {
                        transpose_into(&s.as_ref().as_ref()[t0 * p..t1 * p], c, p, &mut buf, |x| x.to_f32());
                    }
                }
                f(BlockRef { data: &buf, dims, cols: c, row_stride: c })
            }
            Source::Blocks(s) => {
                let c = t1 - t0;
                // A per-thread buffer (taken out while in use, so a nested call on this thread gets its own): a
                // pass reads thousands of blocks of images × c values.
                let mut buf = BLOCK_BUF.with(|b| b.take());
                buf.resize(dims.iter().product::<usize>() * c, 0.0);
                s.read(t0, t1, &mut buf);
                let r = f(BlockRef { data: &buf, dims, cols: c, row_stride: c });
                BLOCK_BUF.with(|b| b.set(buf));
                r
            }
            Source::Factored(fs) => {
                // Only the generic paths come here (the Grams, HOOI and the basis use the factors directly); a
                // block that cannot be read is left zero, as a streamed one is.
                let c = t1 - t0;
                let mut buf = vec![0f32; dims.iter().product::<usize>() * c];
                fs.read(t0, t1, &mut buf);
                f(BlockRef { data: &buf, dims, cols: c, row_stride: c })
            }
        }
    }
}

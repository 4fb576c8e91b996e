//! The texel-blocked on-disk cache: an image folder too large for the memory budget, decoded once and streamed.
//!
//! The fit reads the data tensor D as texel blocks, each block's values factor-major (`[illum × view × texels]`,
//! [`TexelBlocks::read_block`]). An image holds one factor index for all texels, so reading a texel block straight
//! from the images would decode every image once per block. [`build`] decodes the folder once instead, in groups
//! of as many images as [`CacheOptions::gather_bytes`] allows (decoded in parallel, as [`super::load`] does), and
//! writes each group's part of every texel block's slab. The file is then a sequence of slabs, block `b` (texels
//! `b·B .. min((b+1)·B, T)`, `B` = [`CacheOptions::block`]) at byte `b·B·F·4`, holding `D[t, f]` at
//! `(f·B_b + t − b·B)·4` (F images, `B_b` the block's texels; f32 in the machine's byte order: the file lives
//! only as long as the process). A group of consecutive images `f0 .. f0+n` is one contiguous run of every slab,
//! so the build does one positioned write per (group, block).
//!
//! [`TexelCache`] reads blocks back with positioned reads (`pread`), not a memory map: file-backed mapped pages
//! count in the process's resident set, page-cache pages behind `pread` do not, so the cache never raises the
//! fit's peak RSS. The file is unlinked as soon as it is created (Unix): it disappears with the last handle, on
//! success, on error, on Ctrl-C and on SIGKILL alike, and a killed run leaves nothing behind. Where an open file
//! cannot be unlinked, the cache removes it when dropped, and [`build`] first removes caches left by processes
//! that no longer run ([`crate::write::remove_stale_temporaries`]).

use std::cell::RefCell;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use rayon::prelude::*;
use tt_core::source::TexelBlocks;
use tt_core::{Direction, ImageFormat, TtError};

use super::{decode, image_format, plan, read_image_into, DatasetError, Plan};
use crate::colour::ColourSpace;

/// The name part of a cache file: `.tt-cache.tmp-<pid>-<counter>` in the cache folder (the pattern of
/// [`crate::write`]'s temporaries, so that the same stale-file cleanup applies).
pub const CACHE_NAME: &str = "tt-cache";

/// Texels per block of the cache file: 16, the granularity of the fit's texel chunks (multiples of 16), so that
/// every block read covers whole slabs and nothing is read twice.
pub const DEFAULT_BLOCK: usize = 16;

/// Bytes read per `pread` when a block read spans many slabs (the per-thread read buffer).
pub const READ_CHUNK_BYTES: usize = 4 << 20;

static CACHE_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Errors of building or reading the cache; each names its file.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// The folder cannot be read as a dataset, or an image fails to decode.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Creating, sizing or writing the cache file failed (e.g. the disk is full).
    #[error("cannot write the on-disk cache {path}: {what}: {source}")]
    Io {
        /// The cache file.
        path: PathBuf,
        /// The step that failed.
        what: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

fn io<'p>(path: &'p Path, what: &'static str) -> impl FnOnce(std::io::Error) -> CacheError + 'p {
    move |source| CacheError::Io { path: path.to_path_buf(), what, source }
}

/// Options of [`build`].
#[derive(Clone, Copy)]
pub struct CacheOptions<'a> {
    /// The folder the cache file is created in.
    pub dir: &'a Path,
    /// Texels per block ([`DEFAULT_BLOCK`]).
    pub block: usize,
    /// At most this many bytes of decoded images are held at once (at least one image).
    pub gather_bytes: u64,
    /// Decode 8/16-bit samples from sRGB to linear (an error for OpenEXR datasets).
    pub linearize: bool,
    /// Called as `progress(done, total)` after each decoded image, from the decoding threads.
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
}

/// A folder decoded into a [`TexelCache`], with what [`super::Dataset`] says about it besides the tensor.
pub struct CachedDataset {
    /// The texel-blocked data tensor D (factor dims `[lights, views]`).
    pub cache: TexelCache,
    /// The sorted unique light directions.
    pub lights: Vec<Direction>,
    /// The sorted unique view directions.
    pub views: Vec<Direction>,
    /// The images' geometry and encoding.
    pub format: ImageFormat,
    /// The image file of each flat index `il·V + iv`.
    pub files: Vec<PathBuf>,
    /// Files seen but not used.
    pub ignored: usize,
    /// What the values are.
    pub colour_space: ColourSpace,
}

/// The data tensor D of a folder in a texel-blocked file (see the module docs), read block by block.
pub struct TexelCache {
    file: File,
    path: PathBuf,
    texels: usize,
    dims: [usize; 2],
    block: usize,
    /// Whether the file still has a name to remove on drop (it was not unlinked at creation).
    named: bool,
}

impl TexelCache {
    /// Creates an empty cache of `texels × dims` values in `dir` (unlinked at once where the OS allows).
    fn create(dir: &Path, texels: usize, dims: [usize; 2], block: usize) -> Result<Self, CacheError> {
        crate::write::remove_stale_temporaries(dir, std::ffi::OsStr::new(CACHE_NAME));
        let n = CACHE_COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = dir.join(format!(".{CACHE_NAME}.tmp-{}-{n}", std::process::id()));
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(io(&path, "creating the file"))?;
        // From here on a failure drops `cache`, which removes the file if it still has a name.
        let mut cache = Self { file, path, texels, dims, block: block.max(1), named: true };
        if cfg!(unix) && std::fs::remove_file(&cache.path).is_ok() {
            cache.named = false;
        }
        let bytes = (texels as u64).saturating_mul(cache.images() as u64).saturating_mul(4);
        cache.file.set_len(bytes).map_err(io(&cache.path, "sizing the file"))?;
        Ok(cache)
    }

    /// A cache of the in-memory tensor `d` (factor dims `[lights, views]`) in `dir`, for benches and tests that
    /// compare the streamed fit with the in-memory one on the same data.
    #[doc(hidden)]
    pub fn from_tensor(dir: &Path, d: &tt_core::DataTensor, block: usize) -> Result<Self, CacheError> {
        let dims = match d.factor_dims() {
            &[l, v] => [l, v],
            other => {
                let source = std::io::Error::other(format!("{} factor modes, not 2", other.len()));
                return Err(CacheError::Io { path: dir.to_path_buf(), what: "caching a tensor", source });
            }
        };
        let cache = Self::create(dir, d.texels(), dims, block)?;
        cache.write_group(0, dims[0] * dims[1], d.as_slice())?;
        Ok(cache)
    }

    /// The file's path (already unlinked on Unix: it names where the data lives, not a file to open).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's size in bytes (texels × images × 4).
    pub fn bytes(&self) -> u64 {
        (self.texels as u64) * (self.images() as u64) * 4
    }

    /// Texels per block.
    pub fn block(&self) -> usize {
        self.block
    }

    fn images(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    /// Texels `b·B .. ` of block `b` and its slab's byte offset.
    fn slab(&self, b: usize) -> (usize, usize, u64) {
        let t0 = b * self.block;
        let len = self.block.min(self.texels - t0);
        (t0, len, (t0 as u64) * (self.images() as u64) * 4)
    }

    /// Writes images `f0 .. f0 + n` (`group`, image-major, `n × T` values) into every slab.
    fn write_group(&self, f0: usize, n: usize, group: &[f32]) -> Result<(), CacheError> {
        let t = self.texels;
        let blocks = t.div_ceil(self.block);
        (0..blocks).into_par_iter().try_for_each_init(Vec::<f32>::new, |run, b| {
            let (b0, len, off) = self.slab(b);
            run.clear();
            for j in 0..n {
                run.extend_from_slice(&group[j * t + b0..j * t + b0 + len]);
            }
            let at = off + (f0 as u64) * (len as u64) * 4;
            write_at(&self.file, bytemuck::cast_slice(run), at).map_err(io(&self.path, "writing a block"))
        })
    }
}

impl Drop for TexelCache {
    fn drop(&mut self) {
        if self.named {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

thread_local! {
    /// Each reading thread's slab buffer, reused across reads.
    static READ_BUF: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

impl TexelBlocks for TexelCache {
    fn texels(&self) -> usize {
        self.texels
    }

    fn factor_dims(&self) -> &[usize] {
        &self.dims
    }

    fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        let (f_n, n) = (self.images(), t1 - t0);
        if t1 > self.texels || t0 > t1 || out.len() != f_n * n {
            return Err(TtError::Shape {
                arg: "texel block",
                detail: format!("texels {t0}..{t1} of {} into {} values", self.texels, out.len()),
            });
        }
        if n == 0 {
            return Ok(());
        }
        // Runs of whole slabs, each read with one pread, then copied row by row into `out`.
        let (b_first, b_end) = (t0 / self.block, t1.div_ceil(self.block));
        let per_run = (READ_CHUNK_BYTES / (4 * f_n * self.block)).max(1);
        READ_BUF.with_borrow_mut(|buf| {
            let mut b = b_first;
            while b < b_end {
                let e = (b + per_run).min(b_end);
                let (r0, _, off) = self.slab(b);
                let r1 = (e * self.block).min(self.texels);
                buf.resize(f_n * (r1 - r0), 0.0);
                read_at(&self.file, bytemuck::cast_slice_mut(buf), off).map_err(|e| TtError::Read {
                    what: format!("the on-disk cache {}", self.path.display()),
                    detail: e.to_string(),
                })?;
                for k in b..e {
                    let (s0, len, soff) = self.slab(k);
                    let slab = &buf[((soff - off) / 4) as usize..][..f_n * len];
                    let (lo, hi) = (s0.max(t0), (s0 + len).min(t1));
                    if len == DEFAULT_BLOCK && (lo, hi) == (s0, s0 + len) {
                        // A whole slab of the usual size: fixed-length rows, copied without a call per row.
                        for (f, row) in slab.chunks_exact(DEFAULT_BLOCK).enumerate() {
                            let at = f * n + lo - t0;
                            out[at..at + DEFAULT_BLOCK].copy_from_slice(row);
                        }
                        continue;
                    }
                    for f in 0..f_n {
                        out[f * n + lo - t0..f * n + hi - t0]
                            .copy_from_slice(&slab[f * len + lo - s0..f * len + hi - s0]);
                    }
                }
                b = e;
            }
            Ok(())
        })
    }
}

#[cfg(unix)]
fn read_at(file: &File, buf: &mut [u8], at: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, at)
}

#[cfg(unix)]
fn write_at(file: &File, buf: &[u8], at: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::write_all_at(file, buf, at)
}

#[cfg(windows)]
fn read_at(file: &File, mut buf: &mut [u8], mut at: u64) -> std::io::Result<()> {
    while !buf.is_empty() {
        match std::os::windows::fs::FileExt::seek_read(file, buf, at)? {
            0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            k => {
                buf = &mut buf[k..];
                at += k as u64;
            }
        }
    }
    Ok(())
}

#[cfg(windows)]
fn write_at(file: &File, mut buf: &[u8], mut at: u64) -> std::io::Result<()> {
    while !buf.is_empty() {
        match std::os::windows::fs::FileExt::seek_write(file, buf, at)? {
            0 => return Err(std::io::ErrorKind::WriteZero.into()),
            k => {
                buf = &buf[k..];
                at += k as u64;
            }
        }
    }
    Ok(())
}

/// Decodes the image folder `dir` once into a [`TexelCache`] in `opts.dir` (see the module docs).
///
/// Discovery, the grid check and the probe of every header run first ([`super::load`]'s checks), so a bad folder
/// is refused before the file is created. Memory: one group of at most `opts.gather_bytes` of decoded images (at
/// least one image), plus one block's run per writing thread.
pub fn build(dir: &Path, opts: &CacheOptions) -> Result<CachedDataset, CacheError> {
    let Plan { grid, info, texels, ignored } = plan(dir, opts.linearize)?;
    let dims = [grid.lights.len(), grid.views.len()];
    let cache = TexelCache::create(opts.dir, texels, dims, opts.block)?;
    let total = grid.files.len();
    let per_image = (texels as u64).saturating_mul(4).max(1);
    let group = (opts.gather_bytes / per_image).clamp(1, total.max(1) as u64) as usize;
    let mut buf = vec![0f32; group * texels];
    let done = AtomicUsize::new(0);
    for f0 in (0..total).step_by(group) {
        let n = group.min(total - f0);
        let files = &grid.files[f0..f0 + n];
        buf[..n * texels].par_chunks_mut(texels).zip(files.par_iter()).try_for_each(|(chunk, file)| {
            read_image_into(file, &info, opts.linearize, chunk)?;
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(cb) = opts.progress {
                cb(d, total);
            }
            Ok::<(), DatasetError>(())
        })?;
        cache.write_group(f0, n, &buf[..n * texels])?;
    }
    let colour_space = decode::colour_space(grid.files.first(), &info, opts.linearize);
    Ok(CachedDataset {
        cache,
        lights: grid.lights,
        views: grid.views,
        format: image_format(&info, opts.linearize),
        files: grid.files,
        ignored,
        colour_space,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cache holding D[t, f] = 1000·f + t, written in groups of `group` images.
    fn filled(dir: &Path, texels: usize, dims: [usize; 2], block: usize, group: usize) -> TexelCache {
        let cache = TexelCache::create(dir, texels, dims, block).unwrap();
        let f_n = dims[0] * dims[1];
        for f0 in (0..f_n).step_by(group) {
            let n = group.min(f_n - f0);
            let vals: Vec<f32> = (0..n * texels).map(|i| (1000 * (f0 + i / texels) + i % texels) as f32).collect();
            cache.write_group(f0, n, &vals).unwrap();
        }
        cache
    }

    #[test]
    fn blocks_read_back_factor_major_at_any_alignment() {
        let t = tempfile::tempdir().unwrap();
        // 53 texels in blocks of 16 (a short last block), 3 × 4 images written in uneven groups of 5.
        let cache = filled(t.path(), 53, [3, 4], 16, 5);
        for (t0, t1) in [(0, 53), (0, 16), (16, 48), (48, 53), (5, 37), (17, 18), (52, 53), (7, 7)] {
            let n = t1 - t0;
            let mut out = vec![-1f32; 12 * n];
            cache.read_block(t0, t1, &mut out).unwrap();
            for f in 0..12 {
                for tt in t0..t1 {
                    assert_eq!(out[f * n + tt - t0], (1000 * f + tt) as f32, "block {t0}..{t1}, f {f}, t {tt}");
                }
            }
        }
        assert!(cache.read_block(50, 54, &mut [0f32; 48]).is_err());
    }

    #[test]
    fn the_cache_file_is_gone_when_dropped_and_stale_ones_are_removed() {
        let t = tempfile::tempdir().unwrap();
        // A cache left by a process that no longer runs (pid far above any pid_max).
        let stale = t.path().join(format!(".{CACHE_NAME}.tmp-4294967295-0"));
        std::fs::write(&stale, b"stale").unwrap();
        let cache = filled(t.path(), 20, [2, 2], 16, 4);
        assert!(!stale.exists() || !Path::new("/proc/self").exists(), "the stale cache is still there");
        drop(cache);
        let left: Vec<_> = std::fs::read_dir(t.path()).unwrap().flatten().map(|e| e.file_name()).collect();
        assert!(left.is_empty() || !Path::new("/proc/self").exists(), "left behind: {left:?}");
    }
}

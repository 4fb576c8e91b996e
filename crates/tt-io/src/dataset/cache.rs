//! The texel-blocked on-disk cache: an image folder too large for the memory budget, decoded once and streamed.
//!
//! The fit reads the data tensor D as texel blocks, each block's values factor-major (`[illum × view × texels]`,
//! [`TexelBlocks::read_block`]). An image holds one factor index for all texels, so reading a texel block straight
//! from the images would decode every image once per block. [`build`] decodes the folder once instead, in groups
//! of as many images as [`CacheOptions::gather_bytes`] allows (decoded in parallel, as [`super::load`] does), and
//! writes each group's part of every texel block's slab. The file is then a sequence of slabs, block `b` (texels
//! `b·B .. min((b+1)·B, T)`, `B` = [`CacheOptions::block`]) at byte `b·B·F·s`, holding `D[t, f]` at
//! `(f·B_b + t − b·B)·s` (F images, `B_b` the block's texels; in the machine's byte order: the file lives only as
//! long as the process). A group of consecutive images `f0 .. f0+n` is one contiguous run of every slab, so the
//! build does one positioned write per (group, block).
//!
//! A value takes `s` bytes: 8- and 16-bit images keep their sample codes (`s` = 1 or 2), converted to f32 through
//! the same table as the in-memory decode when a block is read, so the cached values are the in-memory tensor's
//! exactly, and the file and every pass's reads are a quarter (a half) of the f32 tensor; float images are stored
//! as f32 (`s` = 4).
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

use super::decode::{self, read_image_into};
use super::error::DatasetError;
use super::plan::{image_format, plan, Plan};
use super::types::ImageInfo;
use crate::budget::MemoryBudget;
use crate::colour::ColourSpace;

/// The name part of a cache file: `.tt-cache.tmp-<pid>-<counter>` in the cache folder (the pattern of
/// [`crate::write`]'s temporaries, so that the same stale-file cleanup applies).
pub const CACHE_NAME: &str = "tt-cache";

/// Texels per block of the cache file: 16, the granularity of the fit's texel chunks (multiples of 16), so that
/// every block read covers whole slabs and nothing is read twice.
pub const DEFAULT_BLOCK: usize = 16;

/// Bytes read per `pread` when a block read spans many slabs (the per-thread read buffer): at most 16 MiB, so
/// that a block of the fit's chunks (8 MiB of f32 and its projections in a projected pass, about a Gram piece of
/// every image in a Gram pass) is read whole and each image's row of the block is converted in one sweep across
/// its slabs, rather than one sweep over the block per run of slabs.
pub const READ_CHUNK_BYTES: usize = 16 << 20;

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
    /// What each image's decoder may allocate.
    pub budget: MemoryBudget,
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

/// How the cache stores a value (see the module docs).
#[derive(Clone, Copy)]
enum Stored {
    /// The value as f32.
    F32,
    /// An 8-bit sample code; its value is `table[code]`.
    Code8(&'static [f32; 256]),
    /// A 16-bit sample code (native-endian); its value is `table[code]` (65536 entries).
    Code16(&'static [f32]),
}

impl Stored {
    /// How images of `info` are stored, `linearize` as for [`read_image_into`].
    fn of(info: &ImageInfo, linearize: bool) -> Self {
        match decode::code_bytes(info.encoding) {
            Some(1) => {
                let table = decode::code_values(1, linearize).try_into();
                table.map_or(Stored::F32, Stored::Code8)
            }
            Some(_) => Stored::Code16(decode::code_values(2, linearize)),
            None => Stored::F32,
        }
    }

    /// Bytes per value.
    fn bytes(self) -> usize {
        match self {
            Stored::F32 => 4,
            Stored::Code8(_) => 1,
            Stored::Code16(_) => 2,
        }
    }
}

/// Bytes of the cache file of `images` images of `info`: 1, 2 or 4 per value (see the module docs).
pub fn cache_bytes(info: &ImageInfo, images: usize) -> u64 {
    let s = Stored::of(info, false).bytes() as u64;
    (info.texels() as u64).saturating_mul(images as u64).saturating_mul(s)
}

/// The data tensor D of a folder in a texel-blocked file (see the module docs), read block by block.
pub struct TexelCache {
    file: File,
    path: PathBuf,
    texels: usize,
    dims: [usize; 2],
    block: usize,
    stored: Stored,
    /// Bytes per `pread` of a block read ([`READ_CHUNK_BYTES`] unless a probe sets it).
    run_bytes: usize,
    /// Whether the file still has a name to remove on drop (it was not unlinked at creation).
    named: bool,
}

impl TexelCache {
    /// Creates an empty cache of `texels × dims` values in `dir` (unlinked at once where the OS allows).
    fn create(dir: &Path, texels: usize, dims: [usize; 2], block: usize, stored: Stored) -> Result<Self, CacheError> {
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
        let mut cache =
            Self { file, path, texels, dims, block: block.max(1), stored, run_bytes: READ_CHUNK_BYTES, named: true };
        if cfg!(unix) && std::fs::remove_file(&cache.path).is_ok() {
            cache.named = false;
        }
        cache.file.set_len(cache.bytes()).map_err(io(&cache.path, "sizing the file"))?;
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
        let cache = Self::create(dir, d.texels(), dims, block, Stored::F32)?;
        cache.write_group(0, dims[0] * dims[1], bytemuck::cast_slice(d.as_slice()))?;
        Ok(cache)
    }

    /// A cache of 8-bit sample codes (`codes`, image-major: `dims[0]·dims[1]` images of `texels` codes) whose
    /// values are `i / 255` (sRGB-decoded when `linear`), as [`build`] makes of an 8-bit folder; for benches and
    /// tests.
    #[doc(hidden)]
    pub fn from_codes(
        dir: &Path,
        codes: &[u8],
        texels: usize,
        dims: [usize; 2],
        block: usize,
        linear: bool,
    ) -> Result<Self, CacheError> {
        let info = ImageInfo { width: texels, height: 1, channels: 1, encoding: tt_core::ValueEncoding::Unorm8 };
        let cache = Self::create(dir, texels, dims, block, Stored::of(&info, linear))?;
        if codes.len() != cache.bytes() as usize {
            let source = std::io::Error::other(format!("{} codes, not {}", codes.len(), cache.bytes()));
            return Err(CacheError::Io { path: dir.to_path_buf(), what: "caching codes", source });
        }
        cache.write_group(0, dims[0] * dims[1], codes)?;
        Ok(cache)
    }

    /// Sets the bytes per `pread` of a block read (`None`: [`READ_CHUNK_BYTES`]), for probes.
    #[doc(hidden)]
    pub fn set_read_run_bytes(&mut self, bytes: Option<usize>) {
        self.run_bytes = bytes.unwrap_or(READ_CHUNK_BYTES).max(1);
    }

    /// The file's path (already unlinked on Unix: it names where the data lives, not a file to open).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's size in bytes (texels × images × bytes per value).
    pub fn bytes(&self) -> u64 {
        (self.texels as u64) * (self.images() as u64) * (self.stored.bytes() as u64)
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
        (t0, len, (t0 as u64) * (self.images() as u64) * (self.stored.bytes() as u64))
    }

    /// Writes images `f0 .. f0 + n` (`group`: their stored bytes, image-major, `n × T` values) into every slab.
    fn write_group(&self, f0: usize, n: usize, group: &[u8]) -> Result<(), CacheError> {
        let s = self.stored.bytes();
        let t = self.texels * s;
        let blocks = self.texels.div_ceil(self.block);
        (0..blocks).into_par_iter().try_for_each_init(Vec::<u8>::new, |run, b| {
            let (b0, len, off) = self.slab(b);
            let (b0, len) = (b0 * s, len * s);
            run.clear();
            for j in 0..n {
                run.extend_from_slice(&group[j * t + b0..j * t + b0 + len]);
            }
            let at = off + (f0 as u64) * (len as u64);
            write_at(&self.file, run, at).map_err(io(&self.path, "writing a block"))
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
        // Runs of whole slabs, each read with one pread, then converted row by row into `out`.
        let s = self.stored.bytes();
        let (b_first, b_end) = (t0 / self.block, t1.div_ceil(self.block));
        let per_run = (self.run_bytes / (s * f_n * self.block)).max(1);
        READ_BUF.with_borrow_mut(|buf| {
            let mut b = b_first;
            while b < b_end {
                let e = (b + per_run).min(b_end);
                let (r0, _, off) = self.slab(b);
                let r1 = (e * self.block).min(self.texels);
                let len = f_n * (r1 - r0) * s;
                // An f32 buffer, so that f32 slabs read into it are aligned.
                buf.resize(len.div_ceil(4), 0.0);
                let bytes = &mut bytemuck::cast_slice_mut::<f32, u8>(buf)[..len];
                read_at(&self.file, bytes, off).map_err(|e| TtError::Read {
                    what: format!("the on-disk cache {}", self.path.display()),
                    detail: e.to_string(),
                })?;
                // Image row by image row across the run's slabs: each row of `out` is written contiguously (slab by
                // slab, each slab's row far apart in `out`, would touch one page of `out` per image and slab).
                let parts: Vec<SlabPart> = (b..e)
                    .map(|k| {
                        let (s0, len, soff) = self.slab(k);
                        let (lo, hi) = (s0.max(t0), (s0 + len).min(t1));
                        SlabPart { src: ((soff - off) as usize) / s, len, lo: lo - s0, hi: hi - s0, at: lo - t0 }
                    })
                    .collect();
                match self.stored {
                    Stored::F32 => convert_rows::<4>(bytes, &parts, f_n, n, out, f32::from_ne_bytes),
                    Stored::Code8(table) => convert_rows::<1>(bytes, &parts, f_n, n, out, |[c]| table[usize::from(c)]),
                    Stored::Code16(table) => convert_rows::<2>(bytes, &parts, f_n, n, out, |c| {
                        table.get(usize::from(u16::from_ne_bytes(c))).copied().unwrap_or(0.0)
                    }),
                }
                b = e;
            }
            Ok(())
        })
    }
}

/// Where one slab read into the run buffer goes in the block being read: its values start at value `src` of the
/// buffer, image-major rows of `len` texels, of which texels `lo .. hi` go to texel `at` of every row of `out`.
struct SlabPart {
    src: usize,
    len: usize,
    lo: usize,
    hi: usize,
    at: usize,
}

/// Converts the run buffer's `S`-byte values (`bytes`, the slabs of `parts`) into `out` (`f_n` rows of `n`
/// texels) with `value`, one row of `out` at a time.
#[inline(always)]
fn convert_rows<const S: usize>(
    bytes: &[u8],
    parts: &[SlabPart],
    f_n: usize,
    n: usize,
    out: &mut [f32],
    value: impl Fn([u8; S]) -> f32,
) {
    let convert = |src: &[u8], dst: &mut [f32]| {
        for (d, c) in dst.iter_mut().zip(src.chunks_exact(S)) {
            *d = value(c.try_into().unwrap_or([0; S]));
        }
    };
    for (f, row) in out.chunks_exact_mut(n).enumerate().take(f_n) {
        for p in parts {
            let src = &bytes[(p.src + f * p.len) * S..];
            if (p.len, p.lo, p.hi) == (DEFAULT_BLOCK, 0, DEFAULT_BLOCK) {
                // A whole slab of the usual size: a fixed-length row.
                convert(&src[..DEFAULT_BLOCK * S], &mut row[p.at..p.at + DEFAULT_BLOCK]);
            } else {
                convert(&src[p.lo * S..p.hi * S], &mut row[p.at..p.at + p.hi - p.lo]);
            }
        }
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
    let Plan { grid, info, texels, ignored } = plan(dir, opts.linearize, &opts.budget)?;
    let dims = [grid.lights.len(), grid.views.len()];
    let stored = Stored::of(&info, opts.linearize);
    let cache = TexelCache::create(opts.dir, texels, dims, opts.block, stored)?;
    let total = grid.files.len();
    let per_image = texels.saturating_mul(stored.bytes()).max(1);
    let group = (opts.gather_bytes / per_image as u64).clamp(1, total.max(1) as u64) as usize;
    // An f32 buffer viewed as bytes, so that each image's f32 part is aligned.
    let mut buf = vec![0f32; (group * per_image).div_ceil(4)];
    let bytes = &mut bytemuck::cast_slice_mut::<f32, u8>(&mut buf)[..group * per_image];
    let done = AtomicUsize::new(0);
    for f0 in (0..total).step_by(group) {
        let n = group.min(total - f0);
        let files = &grid.files[f0..f0 + n];
        bytes[..n * per_image].par_chunks_mut(per_image).zip(files.par_iter()).try_for_each(|(chunk, file)| {
            match stored {
                Stored::F32 => {
                    let got = chunk.len() / 4;
                    let values = bytemuck::try_cast_slice_mut(chunk).map_err(|_| DatasetError::BufferSize {
                        file: file.clone(),
                        needed: texels,
                        got,
                    })?;
                    read_image_into(file, &info, opts.linearize, &opts.budget, values)?;
                }
                Stored::Code8(_) | Stored::Code16(_) => decode::read_codes_into(file, &info, &opts.budget, chunk)?,
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(cb) = opts.progress {
                cb(d, total);
            }
            Ok::<(), DatasetError>(())
        })?;
        cache.write_group(f0, n, &bytes[..n * per_image])?;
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
        let cache = TexelCache::create(dir, texels, dims, block, Stored::F32).unwrap();
        let f_n = dims[0] * dims[1];
        for f0 in (0..f_n).step_by(group) {
            let n = group.min(f_n - f0);
            let vals: Vec<f32> = (0..n * texels).map(|i| (1000 * (f0 + i / texels) + i % texels) as f32).collect();
            cache.write_group(f0, n, bytemuck::cast_slice(&vals)).unwrap();
        }
        cache
    }

    #[test]
    fn blocks_read_back_factor_major_at_any_alignment() {
        let t = tempfile::tempdir().unwrap();
        // 53 texels in blocks of 16 (a short last block), 3 × 4 images written in uneven groups of 5.
        let mut cache = filled(t.path(), 53, [3, 4], 16, 5);
        // Each block read whole, then in runs of one and of two slabs (a slab is 12 · 16 · 4 bytes here), so that
        // reads span several runs with a short last one.
        for run in [None, Some(1), Some(2 * 12 * 16 * 4)] {
            cache.set_read_run_bytes(run);
            for (t0, t1) in [(0, 53), (0, 16), (16, 48), (48, 53), (5, 37), (17, 18), (52, 53), (7, 7)] {
                let n = t1 - t0;
                let mut out = vec![-1f32; 12 * n];
                cache.read_block(t0, t1, &mut out).unwrap();
                for f in 0..12 {
                    for tt in t0..t1 {
                        let got = out[f * n + tt - t0];
                        assert_eq!(got, (1000 * f + tt) as f32, "runs {run:?}, block {t0}..{t1}, f {f}, t {tt}");
                    }
                }
            }
        }
        assert!(cache.read_block(50, 54, &mut [0f32; 48]).is_err());
    }

    /// A folder of 2 lights × 3 views of 7 × 5 PNGs: RGBA 8-bit, or RGB 16-bit (`wide`), with varied codes.
    fn png_folder(dir: &Path, wide: bool) -> PathBuf {
        let set = dir.join(if wide { "png16" } else { "png8" });
        std::fs::create_dir(&set).unwrap();
        for (il, tl) in [0, 45].into_iter().enumerate() {
            for (iv, pv) in [0, 90, 180].into_iter().enumerate() {
                let name = set.join(format!("tl{tl:03} pl000 tv030 pv{pv:03}.png"));
                let code = |x: u32, y: u32, c: u32| (x * 37 + y * 101 + c * 59 + il as u32 * 13 + iv as u32 * 29) * 997;
                if wide {
                    let img = image::ImageBuffer::<image::Rgb<u16>, _>::from_fn(7, 5, |x, y| {
                        image::Rgb(std::array::from_fn(|c| (code(x, y, c as u32) % 65536) as u16))
                    });
                    img.save(&name).unwrap();
                } else {
                    let img = image::RgbaImage::from_fn(7, 5, |x, y| {
                        image::Rgba(std::array::from_fn(|c| (code(x, y, c as u32) % 256) as u8))
                    });
                    img.save(&name).unwrap();
                }
            }
        }
        set
    }

    #[test]
    fn a_built_cache_holds_the_codes_and_reads_back_the_loaded_tensor_exactly() {
        let t = tempfile::tempdir().unwrap();
        for (wide, bytes) in [(false, 1u64), (true, 2)] {
            let set = png_folder(t.path(), wide);
            for linearize in [false, true] {
                let ds =
                    super::super::load(&set, &super::super::LoadOptions { linearize, ..Default::default() }).unwrap();
                // Groups of 4 of the 6 images: the last group is short.
                let opts = CacheOptions {
                    dir: t.path(),
                    block: 16,
                    gather_bytes: 4 * 105 * bytes,
                    linearize,
                    progress: None,
                    budget: Default::default(),
                };
                let cd = build(&set, &opts).unwrap();
                let texels = ds.tensor.texels();
                assert_eq!((texels, cd.cache.bytes()), (105, 105 * 6 * bytes), "wide {wide}");
                let mut out = vec![f32::NAN; 6 * texels];
                cd.cache.read_block(0, texels, &mut out).unwrap();
                let d = ds.tensor.as_slice();
                for f in 0..6 {
                    for tx in 0..texels {
                        let (a, b) = (d[f * texels + tx], out[f * texels + tx]);
                        assert_eq!(a.to_bits(), b.to_bits(), "wide {wide}, linear {linearize}, image {f}, texel {tx}");
                    }
                }
            }
        }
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

//! The memory budget: every allocation sized by input data is checked against it before it is made.
//!
//! Sizes in headers come from strangers: four small PNGs whose headers claim 40000 × 40000 pixels ask for a
//! 71.5 GiB data tensor. Two lines of defence stand before any such allocation:
//!
//! 1. what the input itself can justify: the image decoders run under [`image::Limits`] (built by
//!    [`MemoryBudget::image_limits`]) and the exr crate's own header checks; a model file's tensors cannot need
//!    more bytes than the (memory-mapped) file holds, which the safetensors header check enforces;
//! 2. the memory budget ([`MemoryBudget`]): the bytes an input asks for are compared with it *before* the
//!    allocation, and an input over budget gets one [`BudgetError`] saying what needs how much, how much the
//!    budget is, and that `--memory` raises it.
//!
//! The budget is process-wide: `tt --memory SIZE` sets it once ([`set_process_budget`]); when it is not set,
//! [`process_budget`] is the machine's available memory (`MemAvailable` in `/proc/meminfo`). The whole available
//! memory, not half of it, is the default because every check compares a *peak* estimate with it (the fit's
//! peak is its data tensor and more, [`FitNeed::peak`]), so a half budget would refuse fits that run today. Where
//! `/proc/meminfo` cannot be read, the budget is unlimited and only the decoders' own checks apply.
//!
//! ```
//! use tt_io::budget::{parse_size, MemoryBudget};
//! assert_eq!(parse_size("1.5GiB").unwrap(), 3 << 29);
//! let b = MemoryBudget::new(parse_size("512M").unwrap());
//! assert!(b.check(100 << 20, || "a small tensor".into()).is_ok());
//! let e = b.check(4 << 30, || "a 4 GiB tensor".into()).unwrap_err();
//! assert!(e.to_string().contains("--memory"), "{e}");
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use crate::dataset::{self, DatasetError, ImageInfo};

/// The in-memory TensorTextures fit's peak resident memory, besides the basis pieces it holds while writing them
/// ([`MAX_BASIS_PIECE`]), as a multiple of its data tensor (texels × images × 4 bytes): the tensor, and room for
/// the decoders, the passes' scratch and the allocator (docs/benchmarks.md measured 1.06 × in all at the Bonn shape,
/// at 27 × 61 and at full rank).
pub const FIT_PEAK_FACTOR: f64 = 1.1;

/// The PCA fit's peak as a multiple of its data tensor: it holds its basis images, up to the tensor's size, beside
/// the tensor (2.02 × measured at full rank, docs/benchmarks.md "Other measurements").
pub const PCA_PEAK_FACTOR: f64 = 2.1;

/// The most bytes of the basis a fit computes and writes to the model file at a time ([`basis_piece_bytes`]).
pub const MAX_BASIS_PIECE: u64 = 256 << 20;

/// Where a budget's size came from (said in the error message).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Given with `--memory`.
    Flag,
    /// The machine's available memory (`MemAvailable`).
    Available,
    /// Unknown (no `/proc/meminfo`): no limit.
    Unlimited,
}

/// A memory budget in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryBudget {
    bytes: u64,
    origin: Origin,
}

/// An input needs more memory than the budget allows.
#[derive(thiserror::Error, Debug, Clone, PartialEq)]
#[error(
    "{what} needs {}, but the memory budget is {} ({}); --memory SIZE raises the budget",
    human(*need),
    human(*budget),
    origin_text(*origin)
)]
pub struct BudgetError {
    /// What needs the memory (names the file or folder).
    pub what: String,
    /// Bytes needed.
    pub need: u64,
    /// Bytes the budget allows.
    pub budget: u64,
    /// Where the budget came from.
    pub origin: Origin,
}

fn origin_text(o: Origin) -> &'static str {
    match o {
        Origin::Flag => "set by --memory",
        Origin::Available => "the machine's available memory",
        Origin::Unlimited => "unlimited",
    }
}

/// A byte count for messages: `812 B`, `3.5 KiB`, `71.5 GiB`.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// Parses a memory size: a number (decimals allowed) and an optional unit `K`, `M`, `G`, `T`, each optionally
/// followed by `i` and/or `B` (any case). All units are binary: `512M`, `512MB` and `512MiB` are 512 × 2²⁰ bytes;
/// a bare number or `B` is bytes. Zero, negative, non-finite and overflowing sizes are errors.
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let unit = unit.trim().to_ascii_lowercase();
    let shift = match unit.as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" | "ki" => 10,
        "m" | "mb" | "mib" | "mi" => 20,
        "g" | "gb" | "gib" | "gi" => 30,
        "t" | "tb" | "tib" | "ti" => 40,
        _ => return Err(format!("unknown unit in \"{s}\" (expected a size such as 512M, 4G or 1.5GiB)")),
    };
    let v: f64 = num.parse().map_err(|_| format!("\"{s}\" is not a size (expected e.g. 512M, 4G or 1.5GiB)"))?;
    let bytes = v * (1u64 << shift) as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("size \"{s}\" must be at least 1 byte and below 16 EiB"));
    }
    Ok(bytes.round() as u64)
}

impl MemoryBudget {
    /// A budget of `bytes`, as given by the user.
    pub fn new(bytes: u64) -> Self {
        Self { bytes, origin: Origin::Flag }
    }

    /// No limit.
    pub fn unlimited() -> Self {
        Self { bytes: u64::MAX, origin: Origin::Unlimited }
    }

    /// The machine's available memory (`MemAvailable` in `/proc/meminfo`), or [`MemoryBudget::unlimited`] where
    /// it cannot be read.
    pub fn available() -> Self {
        std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|s| mem_available(&s))
            .map_or_else(Self::unlimited, |bytes| Self { bytes, origin: Origin::Available })
    }

    /// The budget in bytes.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Where the budget came from.
    pub fn origin(&self) -> Origin {
        self.origin
    }

    /// `Ok` when `need` bytes fit the budget; else a [`BudgetError`] naming `what()`.
    pub fn check(&self, need: u64, what: impl FnOnce() -> String) -> Result<(), BudgetError> {
        if need <= self.bytes {
            Ok(())
        } else {
            Err(BudgetError { what: what(), need, budget: self.bytes, origin: self.origin })
        }
    }

    /// The image crate's decoder limits under this budget: one decoder may allocate at most the budget (the
    /// crate's own default is 512 MiB, too small for a 16k × 16k RGB image).
    pub fn image_limits(&self) -> image::Limits {
        let mut l = image::Limits::default();
        l.max_alloc = Some(self.bytes);
        l
    }
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// The process budget in bytes, 0 while unset.
static PROCESS_BUDGET: AtomicU64 = AtomicU64::new(0);

/// Sets the process-wide budget (`tt --memory`), used by [`dataset::load`] and [`crate::model_file::load_model`].
pub fn set_process_budget(bytes: u64) {
    PROCESS_BUDGET.store(bytes.max(1), Ordering::Relaxed);
}

/// The process-wide budget: the one set by [`set_process_budget`], else [`MemoryBudget::available`] as read the
/// first time it is asked for (once per process: the per-image checks must not read `/proc/meminfo` per image, and
/// memory the process itself fills must not shrink its own budget).
pub fn process_budget() -> MemoryBudget {
    static AVAILABLE: OnceLock<MemoryBudget> = OnceLock::new();
    match PROCESS_BUDGET.load(Ordering::Relaxed) {
        0 => *AVAILABLE.get_or_init(MemoryBudget::available),
        b => MemoryBudget::new(b),
    }
}

/// Bytes of the data tensor of `images` images of `info` (f32 values), saturating.
pub fn tensor_bytes(info: &ImageInfo, images: usize) -> u64 {
    (info.texels() as u64).saturating_mul(images as u64).saturating_mul(4)
}

/// Checks that loading `images` images of `info` (the first being `first`) fits `budget`, before allocating.
pub fn check_tensor(budget: &MemoryBudget, first: &Path, info: &ImageInfo, images: usize) -> Result<(), BudgetError> {
    budget
        .check(tensor_bytes(info, images), || format!("the data tensor of {images} images of {info} (first {first:?})"))
}

/// What a fit of a folder needs, found from the folder's names and one image header.
#[derive(Debug, Clone, PartialEq)]
pub struct FitNeed {
    /// The folder.
    pub dir: PathBuf,
    /// The first image of the grid.
    pub first: PathBuf,
    /// Its header.
    pub info: ImageInfo,
    /// Images in the grid.
    pub images: usize,
    /// The factor dims `[lights, views]`.
    pub dims: [usize; 2],
    /// The data tensor's bytes.
    pub tensor: u64,
    /// The in-memory TensorTextures fit's estimated peak bytes: [`FIT_PEAK_FACTOR`] × the tensor, and the basis
    /// pieces it holds while writing them to the model file (at most [`MAX_BASIS_PIECE`], and no more than the
    /// tensor, which no basis exceeds).
    pub peak: u64,
    /// The in-memory PCA fit's estimated peak bytes ([`PCA_PEAK_FACTOR`] × the tensor: its basis is held).
    pub pca_peak: u64,
}

/// Why a fit cannot start: the folder is not a dataset, or it fits neither the budget nor the cache's disk.
#[derive(thiserror::Error, Debug)]
pub enum FitBudgetError {
    /// The folder cannot be read as a dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The fit needs more than the budget.
    #[error(transparent)]
    Budget(#[from] BudgetError),
    /// The in-memory fit is over budget and the streamed fit needs more than the cache's disk holds.
    #[error(
        "{what} needs {} in memory (over the memory budget of {}, {}), or an on-disk cache of {} in {dir:?}, \
         which has only {} free; --memory SIZE raises the budget, TT_CACHE_DIR or --cache-dir puts the cache on \
         another disk",
        human(*in_memory),
        human(*budget),
        origin_text(*origin),
        human(*cache),
        human(*free)
    )]
    Space {
        /// What needs the space (names the folder and its first image).
        what: String,
        /// The in-memory fit's peak bytes.
        in_memory: u64,
        /// The budget.
        budget: u64,
        /// Where the budget came from.
        origin: Origin,
        /// The cache file's bytes.
        cache: u64,
        /// The folder the cache would be written in.
        dir: PathBuf,
        /// Its disk's free bytes.
        free: u64,
    },
}

/// Checks, before any pixel is decoded, that the PCA fit of `dir` (which has no streamed path) fits `budget`:
/// discovery and the grid check run, the first image's header is read, and the fit's peak ([`FitNeed::pca_peak`])
/// is compared with the budget. [`dataset::load`] later checks that every image agrees with the first.
pub fn check_pca_fit(dir: &Path, budget: &MemoryBudget) -> Result<FitNeed, FitBudgetError> {
    let need = fit_need(dir)?;
    budget.check(need.pca_peak, || need.what())?;
    Ok(need)
}

/// What a fit of `dir` needs, from discovery, the grid check and the first image's header (no pixel decoded).
pub fn fit_need(dir: &Path) -> Result<FitNeed, DatasetError> {
    let scan = dataset::scan(dir)?;
    let grid = dataset::grid(&scan)?;
    let first = grid.files.first().cloned().ok_or_else(|| DatasetError::NoImages { dir: dir.into(), ignored: 0 })?;
    let info = dataset::probe_image(&first)?;
    let images = grid.files.len();
    let tensor = tensor_bytes(&info, images);
    let (peak, pca_peak) = fit_peaks(tensor);
    let dims = [grid.lights.len(), grid.views.len()];
    Ok(FitNeed { dir: dir.to_path_buf(), first, info, images, dims, tensor, peak, pca_peak })
}

/// The in-memory fits' peaks for a data tensor of `tensor` bytes: TensorTextures ([`FitNeed::peak`]) and PCA
/// ([`FitNeed::pca_peak`]).
fn fit_peaks(tensor: u64) -> (u64, u64) {
    let times = |f: f64| (tensor as f64 * f).min(u64::MAX as f64) as u64;
    (times(FIT_PEAK_FACTOR).saturating_add(tensor.min(MAX_BASIS_PIECE)), times(PCA_PEAK_FACTOR))
}

impl FitNeed {
    /// "fitting DIR (N images of INFO, first FILE: a data tensor of SIZE)", for messages.
    fn what(&self) -> String {
        format!(
            "fitting {:?} ({} images of {}, first {:?}: a data tensor of {})",
            self.dir,
            self.images,
            self.info,
            self.first,
            human(self.tensor)
        )
    }
}

/// The path a fit takes: the data tensor in memory, or streamed from a texel-blocked cache on disk
/// ([`dataset::cache`]).
#[derive(Debug, Clone, PartialEq)]
pub enum FitPath {
    /// The in-memory fit's peak fits the budget: [`dataset::load`].
    InMemory,
    /// Streamed from an on-disk cache ([`dataset::cache::build`]).
    Cache(CachePlan),
}

/// How a streamed fit uses memory and disk.
#[derive(Debug, Clone, PartialEq)]
pub struct CachePlan {
    /// The folder of the cache file.
    pub dir: PathBuf,
    /// The cache file's bytes ([`dataset::cache::cache_bytes`]).
    pub bytes: u64,
    /// Bytes of decoded images held at once while the cache is written.
    pub gather: u64,
    /// The streamed fit's estimated peak bytes: the larger of the cache write (the gathered images and the
    /// decoders' buffers) and the fit (every thread's texel block, and one piece of the basis, which is written to
    /// the model file as it is computed).
    pub peak: u64,
    /// The basis (texels × basis vectors per texel × 4), written to the model file piece by piece.
    pub basis: u64,
    /// Bytes of the basis computed and written at a time ([`basis_piece_bytes`]).
    pub piece: u64,
}

/// Bytes of the basis a fit computes and writes to the model file at a time: an eighth of the memory budget,
/// between 1 MiB and [`MAX_BASIS_PIECE`].
pub fn basis_piece_bytes(budget: &MemoryBudget) -> u64 {
    (budget.bytes() / 8).clamp(1 << 20, MAX_BASIS_PIECE)
}

/// The texels per block of a Gram pass over a streamed source, which sizes each thread's block buffer.
const STREAM_CHUNK_TEXELS: u64 = 4096;

/// The scratch per thread of a projected pass over a streamed source (HOOI's Grams, the basis).
const STREAM_SCRATCH_BYTES: u64 = 16 << 20;

/// Chooses the fit's path before any pixel is decoded: in memory when its peak fits `budget`, else streamed from
/// a cache in `cache_dir` when the streamed fit's peak ([`CachePlan::peak`], with one piece of the basis of
/// `basis_per_texel` vectors per texel) fits the budget and the cache fits `free` bytes (the disk's free space, `None`
/// when unknown: not checked). Otherwise one error saying what needs how much.
pub fn choose_fit_path(
    need: &FitNeed,
    basis_per_texel: usize,
    budget: &MemoryBudget,
    cache_dir: &Path,
    free: Option<u64>,
) -> Result<FitPath, FitBudgetError> {
    if need.peak <= budget.bytes() {
        return Ok(FitPath::InMemory);
    }
    let threads = rayon::current_num_threads().max(1) as u64;
    let (texels, images) = (need.info.texels() as u64, need.images as u64);
    let image = texels.saturating_mul(4);
    // The cache write: half the budget of gathered images (at least one), one decoder buffer and one converted
    // image per thread beside them.
    // The cache holds 8/16-bit images' sample codes, not f32 values (dataset::cache).
    let cache = dataset::cache::cache_bytes(&need.info, need.images);
    let gather = (budget.bytes() / 2).clamp(image, cache.max(image));
    let write = gather.saturating_add(threads.saturating_mul(2).saturating_mul(image));
    // The fit: one piece of the basis, and per thread a Gram chunk of all images with the cache's read buffer
    // beside it, plus the projected passes' scratch (at most 16 MiB per thread in tt-core, and no more than the
    // data).
    let basis = texels.saturating_mul(basis_per_texel as u64).saturating_mul(4);
    let piece = basis.min(basis_piece_bytes(budget));
    let block = images.saturating_mul(texels.min(STREAM_CHUNK_TEXELS)).saturating_mul(4);
    let scratch = STREAM_SCRATCH_BYTES.min(need.tensor);
    let per_thread = block.saturating_mul(2).saturating_add(scratch);
    let fit = piece.saturating_add(threads.saturating_mul(per_thread));
    let peak = write.max(fit);
    if peak > budget.bytes() {
        return Err(BudgetError {
            what: format!(
                "{} needs {} in memory, and streamed from an on-disk cache (its basis of {} written as computed) it",
                need.what(),
                human(need.peak),
                human(basis)
            ),
            need: peak,
            budget: budget.bytes(),
            origin: budget.origin(),
        }
        .into());
    }
    if let Some(free) = free.filter(|&f| f < cache) {
        return Err(FitBudgetError::Space {
            what: need.what(),
            in_memory: need.peak,
            budget: budget.bytes(),
            origin: budget.origin(),
            cache,
            dir: cache_dir.to_path_buf(),
            free,
        });
    }
    Ok(FitPath::Cache(CachePlan { dir: cache_dir.to_path_buf(), bytes: cache, gather, peak, basis, piece }))
}

/// The bytes an unprivileged process may still write on the disk of `dir` (`statvfs`: available blocks × fragment
/// size), or `None` where it cannot be found.
pub fn free_space(dir: &Path) -> Option<u64> {
    #[cfg(unix)]
    {
        let s = rustix::fs::statvfs(dir).ok()?;
        Some(s.f_bavail.saturating_mul(s.f_frsize))
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        None
    }
}

impl fmt::Display for FitNeed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} images of {}: tensor {}, peak about {}",
            self.images,
            self.info,
            human(self.tensor),
            human(self.peak)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("4G"), Ok(4 << 30));
        assert_eq!(parse_size("4gb"), Ok(4 << 30));
        assert_eq!(parse_size("1.5GiB"), Ok(3 << 29));
        assert_eq!(parse_size(" 2 KiB "), Ok(2048));
        assert_eq!(parse_size("1000"), Ok(1000));
        assert_eq!(parse_size("1T"), Ok(1 << 40));
        for bad in ["", "G", "4X", "-1G", "0", "0.0001", "1e3", "nanG", "1.2.3M", "99999999999T"] {
            assert!(parse_size(bad).is_err(), "{bad:?} parsed");
        }
    }

    #[test]
    fn meminfo_available_line() {
        let s = "MemTotal:       32768000 kB\nMemFree:  100 kB\nMemAvailable:   16000000 kB\n";
        assert_eq!(mem_available(s), Some(16_000_000 * 1024));
        assert_eq!(mem_available("MemTotal: 5 kB\n"), None);
    }

    #[test]
    fn check_compares_need_with_budget() {
        let b = MemoryBudget::new(1000);
        assert!(b.check(1000, String::new).is_ok());
        let e = b.check(1001, || "x.png".into()).unwrap_err();
        assert_eq!((e.need, e.budget), (1001, 1000));
        let msg = e.to_string();
        assert!(msg.starts_with("x.png needs 1001 B, but the memory budget is 1000 B (set by --memory)"), "{msg}");
        assert_eq!(human(3 << 29), "1.5 GiB");
    }

    #[test]
    fn fit_peaks_hold_the_tensor_and_what_each_fit_holds_beside_it() {
        // A small tensor: the TensorTextures fit may hold a basis as large as the tensor (full rank, one piece).
        assert_eq!(fit_peaks(1000), (2100, 2100));
        // The Bonn shape (196608 texels × 6561 images): the tensor and a tenth, one piece of at most 256 MiB; the PCA
        // holds its basis beside the tensor.
        let bonn = 196_608 * 6561 * 4;
        let (tt, pca) = fit_peaks(bonn);
        assert_eq!(tt, (bonn as f64 * 1.1) as u64 + (256 << 20));
        assert_eq!(pca, (bonn as f64 * 2.1) as u64);
        assert_eq!(fit_peaks(u64::MAX), (u64::MAX, u64::MAX));
    }
}

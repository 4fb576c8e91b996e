//! Which path a fit takes, chosen before any pixel is decoded: the data tensor in memory when the fit's estimated
//! peak fits the memory budget, else streamed from an on-disk cache of the decoded images ([`dataset::cache`]) when
//! that path's peak fits the budget and the cache fits its disk; otherwise one error saying what needs how much.
//! The planning sits above the dataset reader and the budget, and below the jobs that run the fits.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::budget::{human, origin_text, BudgetError, MemoryBudget, Origin};
use crate::dataset::{self, tensor_bytes, DatasetError, ImageInfo};

/// The in-memory TensorTextures fit's peak resident memory, besides the basis pieces it holds while writing them
/// ([`MAX_BASIS_PIECE`]), as a multiple of its data tensor (texels × images × 4 bytes): the tensor, and room for
/// the decoders, the passes' scratch and the allocator, a little above the peak docs/benchmarks.md records for the
/// Bonn shape.
pub const FIT_PEAK_FACTOR: f64 = 1.1;

/// The PCA fit's peak as a multiple of its data tensor: it holds its basis images, up to the tensor's size, beside
/// the tensor, a little above its full-rank peak in docs/benchmarks.md ("Other measurements").
pub const PCA_PEAK_FACTOR: f64 = 2.1;

/// The most bytes of the basis a fit computes and writes to the model file at a time ([`basis_piece_bytes`]).
pub const MAX_BASIS_PIECE: u64 = 256 << 20;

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
    let need = fit_need(dir, budget)?;
    budget.check(need.pca_peak, || need.what())?;
    Ok(need)
}

/// What a fit of `dir` needs, from discovery, the grid check and the first image's header (no pixel decoded; the
/// header's decoder runs under `budget`'s limits).
pub fn fit_need(dir: &Path, budget: &MemoryBudget) -> Result<FitNeed, DatasetError> {
    let scan = dataset::scan(dir)?;
    let grid = dataset::grid(&scan)?;
    let first = grid.files.first().cloned().ok_or_else(|| DatasetError::NoImages { dir: dir.into(), ignored: 0 })?;
    let info = dataset::probe_image(&first, budget)?;
    let images = grid.files.len();
    let tensor = tensor_bytes(&info, images);
    let (peak, pca_peak) = fit_peaks(tensor);
    let dims = [grid.lights.len(), grid.views.len()];
    Ok(FitNeed { dir: dir.to_path_buf(), first, info, images, dims, tensor, peak, pca_peak })
}

/// The in-memory TensorTextures fit's estimated peak for a data tensor of `tensor` bytes ([`FitNeed::peak`]), for
/// sources other than a folder (a `.btf` file decoded into memory).
pub fn in_memory_peak(tensor: u64) -> u64 {
    fit_peaks(tensor).0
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

//! The choice of a folder fit's path, before any pixel is decoded: the data tensor in memory, or an on-disk cache.

use std::path::{Path, PathBuf};
use std::time::Instant;

use tt_io::budget;
use tt_io::dataset::Dataset;
use tt_io::fit_plan::{self, FitPath};

use super::cached::fit_cached;
use super::job::FitJob;
use super::memory::fit_in_memory;
use super::ranks::data_ranks;
use super::summary::ModelSummary;
use crate::error::Result;
use crate::progress::Progress;

/// The folder of a job's on-disk cache: [`FitJob::cache_dir`], else the output's folder. Not `$TMPDIR`: it is
/// often a RAM-backed tmpfs, whose pages would count against the very memory the cache saves, and it is often
/// small; the output's disk is where the user already expects a large file.
pub fn cache_dir(job: &FitJob) -> PathBuf {
    job.cache_dir.clone().unwrap_or_else(|| match job.output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    })
}

/// Fits a TensorTexture to a folder of images (§3: Grams, N-mode SVD, HOOI, the basis of eq. 7) and saves it.
///
/// The path is chosen before any pixel is decoded ([`fit_plan::choose_fit_path`]): the data tensor in memory when
/// the fit's peak fits the memory budget, else streamed from a texel-blocked cache on disk ([`tt_io::dataset::cache::build`]) in
/// [`cache_dir`]; data that fits neither is refused. Both paths give the same model.
pub fn fit_folder(job: &FitJob, progress: &dyn Progress) -> Result<ModelSummary> {
    let dir = cache_dir(job);
    fit_folder_with(job, &dir, fit_plan::free_space(&dir), progress)
}

/// [`fit_folder`] with the cache folder's free bytes given (`None`: unknown, not checked), for tests.
#[doc(hidden)]
pub fn fit_folder_with(
    job: &FitJob,
    cache_dir: &Path,
    free: Option<u64>,
    progress: &dyn Progress,
) -> Result<ModelSummary> {
    let start = Instant::now();
    let budget = job.memory;
    // The fit's needs from the names and one header, the ranks checked, and the path chosen, before any pixel is
    // decoded.
    let need = fit_plan::fit_need(&job.dir, &budget)?;
    let ranks = data_ranks(&Dataset::MODES, &need.dims, &job.ranks)?;
    let per_texel = ranks.resolve(&Dataset::MODES, &need.dims)?.iter().product();
    match fit_plan::choose_fit_path(&need, per_texel, &budget, cache_dir, free)? {
        FitPath::InMemory => {
            let mut s = fit_in_memory(job, ranks, start, progress)?;
            s.data_path = Some(format!("in memory (peak about {})", budget::human(need.peak)));
            Ok(s)
        }
        FitPath::Cache(plan) => fit_cached(job, ranks, &plan, start, progress),
    }
}

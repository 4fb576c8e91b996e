//! The cached fit: the folder decoded once into a texel-blocked file on disk, the fit's passes reading it back.

use std::time::Instant;

use tt_core::fit::FitOptions;
use tt_core::source::BlockSource;
use tt_core::{Ranks, Source};
use tt_io::budget;
use tt_io::dataset::cache::{self, CacheOptions};
use tt_io::dataset::Dataset;
use tt_io::fit_plan::CachePlan;

use super::job::FitJob;
use super::streamed::{fit_to_file, Timed};
use super::summary::{ModelSummary, StageSeconds};
use crate::error::Result;
use crate::progress::Progress;
use crate::{ILLUM, VIEW};

/// The streamed fit: the folder decoded once into a texel-blocked cache file, the fit's passes reading it block by
/// block; the file is gone when this returns, whatever the outcome (see [`cache`]).
pub(super) fn fit_cached(
    job: &FitJob,
    ranks: Ranks,
    plan: &CachePlan,
    start: Instant,
    progress: &dyn Progress,
) -> Result<ModelSummary> {
    progress.begin("decoding into the on-disk cache", Some(0));
    let cb = |done: usize, total: usize| progress.count(done, total);
    let opts = CacheOptions {
        dir: &plan.dir,
        block: cache::DEFAULT_BLOCK,
        gather_bytes: plan.gather,
        linearize: job.linearize,
        progress: Some(&cb),
        budget: job.memory,
    };
    let built = cache::build(&job.dir, &opts);
    progress.end();
    let cd = built?;
    let cache_path = cd.cache.path().to_path_buf();
    let load_s = start.elapsed().as_secs_f64();
    let timed = Timed::new(&cd.cache);
    let blocks = BlockSource::new(&timed);
    let opts = FitOptions { ranks, max_iter: job.hooi.max_iter, tol: job.hooi.tol };
    progress.begin("Gram matrices and N-mode SVD (streamed from the on-disk cache)", None);
    let cache::CachedDataset { lights, views, format, ignored, colour_space, .. } = &cd;
    let extra = vec![
        ("ignored_files".into(), ignored.to_string()),
        (tt_io::colour::COLOUR_SPACE_KEY.into(), colour_space.name().into()),
    ];
    let directions = vec![(ILLUM.to_string(), lights.clone()), (VIEW.to_string(), views.clone())];
    // The basis (eq. 7) is computed from the cache and written to the model file piece by piece, so neither the
    // data nor the basis is ever held; the cache is deleted when `cd` drops, after the basis.
    let fit =
        fit_to_file(Source::Blocks(&blocks), &Dataset::MODES, &opts, *format, directions, job, start, extra, progress);
    let fit = fit?;
    let decode_threads = timed.thread_seconds();
    let ignored = *ignored;
    drop(blocks);
    drop(cd);
    let stages = StageSeconds {
        load: Some(load_s),
        decompose: fit.decompose,
        basis: Some(fit.basis),
        grams: fit.grams,
        decode_threads: Some(decode_threads),
    };
    let mut s = fit.summary(&job.output, start.elapsed().as_secs_f64(), stages);
    s.ignored_files = Some(ignored);
    s.data_path = Some(format!(
        "streamed from an on-disk cache at {} ({}, deleted after the fit), the basis ({}) written as computed; \
         streamed peak about {}",
        cache_path.display(),
        budget::human(plan.bytes),
        budget::human(plan.basis),
        budget::human(plan.peak)
    ));
    Ok(s)
}

//! The in-memory fit: the folder decoded into one data tensor, the basis streamed into the model file.

use std::time::Instant;

use tt_core::fit::FitOptions;
use tt_core::{Ranks, Source};
use tt_io::dataset::{self, Dataset, LoadOptions};

use super::job::FitJob;
use super::streamed::fit_to_file;
use super::summary::{ModelSummary, StageSeconds};
use crate::error::Result;
use crate::progress::Progress;
use crate::{ILLUM, VIEW};

pub(super) fn fit_in_memory(
    job: &FitJob,
    ranks: Ranks,
    start: Instant,
    progress: &dyn Progress,
) -> Result<ModelSummary> {
    progress.begin("decoding", Some(0));
    let cb = |done: usize, total: usize| progress.count(done, total);
    let ds =
        dataset::load(&job.dir, &LoadOptions { linearize: job.linearize, progress: Some(&cb), budget: job.memory });
    progress.end();
    let ds = ds?;
    let load_s = start.elapsed().as_secs_f64();
    progress.begin("Gram matrices and N-mode SVD", None);
    let opts = FitOptions { ranks, max_iter: job.hooi.max_iter, tol: job.hooi.tol };
    let extra = vec![
        ("ignored_files".into(), ds.ignored.to_string()),
        (tt_io::colour::COLOUR_SPACE_KEY.into(), ds.colour_space.name().into()),
    ];
    let directions = vec![(ILLUM.to_string(), ds.lights), (VIEW.to_string(), ds.views)];
    // The basis goes into the model file piece by piece, as in the streamed fit: it is never held beside the data
    // tensor, and its pages are written once (into the file) instead of twice (a buffer, then the file).
    let fit = fit_to_file(
        Source::Data(&ds.tensor),
        &Dataset::MODES,
        &opts,
        ds.format,
        directions,
        job,
        start,
        extra,
        progress,
    )?;
    drop(ds.tensor);
    let stages = StageSeconds {
        load: Some(load_s),
        decompose: fit.decompose,
        basis: Some(fit.basis),
        grams: fit.grams,
        ..Default::default()
    };
    let mut s = fit.summary(&job.output, start.elapsed().as_secs_f64(), stages);
    s.ignored_files = Some(ds.ignored);
    Ok(s)
}

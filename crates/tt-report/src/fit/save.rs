//! Saving a fitted model held whole in memory (the PCA fit's end): the basis in the precision the job asks for and
//! the model's provenance.

use std::time::Instant;

use tt_core::TensorTexture;
use tt_io::model_file::{save_model, ModelMeta};

use super::job::FitJob;
use super::stages::fit_seconds;
use super::summary::{ModelSummary, StageSeconds};
use crate::error::Result;
use crate::progress::Progress;
use crate::TOOL_VERSION;

/// The last step of a fit: the basis stored in half precision when `job.f16` asks, and the model saved to
/// `job.output` with its provenance (`fit_seconds` from `start` when `job.record_time` asks, then
/// `extra`); the progress display ends either way.
pub(crate) fn save_fit(
    model: &mut TensorTexture,
    job: &FitJob,
    start: Instant,
    extra: Vec<(String, String)>,
    progress: &dyn Progress,
) -> Result<()> {
    if job.f16 {
        model.basis = model.basis.to_f16();
    }
    let mut meta = ModelMeta {
        tool_version: TOOL_VERSION.to_string(),
        source: Some(job.dir.display().to_string()),
        extra: fit_seconds(job, start),
    };
    meta.extra.extend(extra);
    let saved = save_model(model, &job.output, &meta);
    progress.end();
    Ok(saved?)
}

/// The end of an in-memory folder fit (TensorTextures or PCA): the model saved by [`save_fit`] with the folder's
/// ignored-file count, colour space and `extra`, and its summary.
pub(crate) fn finish_folder_fit(
    mut model: TensorTexture,
    job: &FitJob,
    start: Instant,
    (load_s, timings): (f64, tt_core::fit::Timings),
    (ignored, colour): (usize, tt_io::colour::ColourSpace),
    extra: Vec<(String, String)>,
    progress: &dyn Progress,
) -> Result<ModelSummary> {
    let mut meta = vec![
        ("ignored_files".into(), ignored.to_string()),
        (tt_io::colour::COLOUR_SPACE_KEY.into(), colour.name().into()),
    ];
    meta.extend(extra);
    save_fit(&mut model, job, start, meta, progress)?;
    let stages = StageSeconds {
        load: Some(load_s),
        decompose: timings.decompose,
        basis: Some(timings.basis),
        ..Default::default()
    };
    let mut s = ModelSummary::of(&model, &job.output, start.elapsed().as_secs_f64(), stages);
    s.ignored_files = Some(ignored);
    Ok(s)
}

//! PCA as a renderable model (`tt fit --method pca`, `tt compress --method pca`): the one-joint-mode model of
//! [`tt_core::pca::fit_pca`] and [`tt_core::pca::pca_model`], with the same summary, saving and budget checks as
//! the TensorTextures paths of [`crate::fit`].

use std::time::Instant;

use tt_core::mode::joint_name;
use tt_core::pca::{fit_pca, pca_model};
use tt_core::MergedMode;
use tt_io::dataset::{self, Dataset, LoadOptions};
use tt_io::model_file::load_model_within;

use crate::compress::{save_compressed, CompressJob};
use crate::error::{ReportError, Result};
use crate::fit::{ended, finish_folder_fit, stage_message, FitJob, ModelSummary, StageSeconds};
use crate::metrics::images;
use crate::progress::Progress;
use crate::{ILLUM, VIEW};

/// The joint mode of a BTF's PCA model, `illum*view`.
pub fn joint_mode() -> String {
    joint_name(&Dataset::MODES)
}

/// Checks a PCA basis count `k` against the `max` that `limit` describes; ranks by mode name have no meaning for
/// one joint mode and are refused.
fn check_basis(k: usize, max: usize, ranks: &[(String, usize)], limit: impl FnOnce() -> String) -> Result<()> {
    let mode = joint_mode();
    if let Some((name, _)) = ranks.first() {
        return Err(ReportError::UnknownMode { mode: name.clone(), modes: mode });
    }
    match k {
        0 => Err(ReportError::RankZero { mode }),
        k if k > max => Err(ReportError::RankTooLarge { mode, rank: k, limit: limit() }),
        _ => Ok(()),
    }
}

/// Fits the PCA of a folder's images with `k` basis images (all of them when `None`) and saves it as a model with
/// one joint `illum*view` mode. `k` is checked against the folder's image count before any pixel is decoded;
/// `job.ranks` must be empty.
pub fn fit_folder_pca(job: &FitJob, k: Option<usize>, progress: &dyn Progress) -> Result<ModelSummary> {
    let start = Instant::now();
    let need = tt_io::fit_plan::check_pca_fit(&job.dir, &job.memory)?;
    let k = k.unwrap_or(need.images);
    check_basis(k, need.images, &job.ranks, || format!("the {} images of the data", need.images))?;
    progress.begin("decoding", Some(0));
    let cb = |done: usize, total: usize| progress.count(done, total);
    let ds =
        dataset::load(&job.dir, &LoadOptions { linearize: job.linearize, progress: Some(&cb), budget: job.memory })?;
    progress.end();
    let load_s = start.elapsed().as_secs_f64();
    progress.begin("image Gram and its eigenvectors", None);
    let merges = vec![
        MergedMode { name: ILLUM.to_string(), directions: ds.lights },
        MergedMode { name: VIEW.to_string(), directions: ds.views },
    ];
    let fit = fit_pca(ds.tensor, merges, ds.format, k, &|s| progress.message(&stage_message(s)));
    let (model, timings) = ended(progress, fit)?;
    let extra = vec![("method".into(), "pca".into())];
    finish_folder_fit(model, job, start, (load_s, timings), (ds.ignored, ds.colour_space), extra, progress)
}

/// The PCA with `k` basis images (when `None`, as many as the model's basis holds) of the images a stored model
/// represents (a TensorTextures or a PCA model), saved as a one-joint-mode model. `job.ranks` must be empty and
/// `job.report` unset.
pub fn compress_model_pca(job: &CompressJob, k: Option<usize>, progress: &dyn Progress) -> Result<ModelSummary> {
    let start = Instant::now();
    let lm = load_model_within(&job.model, &job.memory)?;
    let m = &lm.model;
    let (p, samples) = (m.basis.per_texel(), images(m));
    let max = p.min(samples);
    let k = k.unwrap_or(max);
    check_basis(k, max, &job.ranks, || format!("the {p} basis images of the model"))?;
    if job.report.is_some() {
        return Err(ReportError::Modes { path: job.model.clone() });
    }
    let basis_f32 = (m.basis.texels() as u64).saturating_mul(p as u64).saturating_mul(4);
    job.memory.check(basis_f32.saturating_mul(2), || format!("compressing {}", job.model.display()))?;
    progress.begin("SVD of the basis", None);
    let t = Instant::now();
    let out = pca_model(m, k, &job.hooi, &|s| progress.message(&stage_message(s)));
    let mut out = ended(progress, out)?;
    let decompose = t.elapsed().as_secs_f64();
    save_compressed(&mut out, &lm.meta, job, &[("method", "pca")], progress)?;
    let stages = StageSeconds { decompose, ..Default::default() };
    Ok(ModelSummary::of(&out, &job.output, start.elapsed().as_secs_f64(), stages))
}

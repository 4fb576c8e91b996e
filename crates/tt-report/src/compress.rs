//! Compressing a stored model (`tt compress`): HOOI on its basis to lower ranks, without the original images, and
//! the Fig. 8 comparison when asked.

use std::path::PathBuf;
use std::time::Instant;

use tt_core::fit::compress;
use tt_core::hooi::HooiOptions;
use tt_core::{Ranks, TensorTexture};
use tt_io::budget::MemoryBudget;
use tt_io::model_file::{load_model_within, save_model, ModelMeta};
use tt_render::Interp;

use crate::error::{ReportError, Result};
use crate::fig8;
use crate::fit::{ended, ranks_by_name, stage_message, ModelSummary, StageSeconds};
use crate::progress::Progress;
use crate::{ILLUM, TOOL_VERSION, VIEW};

/// `compress_model`'s options.
#[derive(Debug, Clone)]
pub struct CompressJob {
    /// Input model file.
    pub model: PathBuf,
    /// Output model file.
    pub output: PathBuf,
    /// New ranks by mode name; a mode not named keeps the model's rank.
    pub ranks: Vec<(String, usize)>,
    /// HOOI's stopping rule.
    pub hooi: HooiOptions,
    /// Store the basis in half precision.
    pub f16: bool,
    /// Write the Fig. 8 comparison with PCA into this folder.
    pub report: Option<PathBuf>,
    /// Held-out images at novel directions for the report's held-out columns.
    pub heldout: Option<PathBuf>,
    /// The hemisphere interpolation of both methods at the held-out directions ([`fig8::HELDOUT_INTERP`] by
    /// default).
    pub heldout_interp: Interp,
    /// What the compression may hold in memory (`tt --memory`; [`MemoryBudget::default`] is the machine's
    /// available memory).
    pub memory: MemoryBudget,
}

/// Reduces the ranks of a stored model without the original images (HOOI on its basis), saves it, and writes the
/// Fig. 8 comparison when the job names a report folder.
pub fn compress_model(job: &CompressJob, progress: &dyn Progress) -> Result<ModelSummary> {
    let start = Instant::now();
    let lm = load_model_within(&job.model, &job.memory)?;
    let m = &lm.model;
    // HOOI on the basis holds an f32 copy of it and the core products: about twice the f32 basis.
    let basis_f32 = (m.basis.texels() as u64).saturating_mul(m.basis.per_texel() as u64).saturating_mul(4);
    job.memory.check(basis_f32.saturating_mul(2), || format!("compressing {}", job.model.display()))?;
    let (ni, nv) = (m.mode(ILLUM).map_or(0, |x| x.rank()), m.mode(VIEW).map_or(0, |x| x.rank()));
    if m.modes.len() != 2 || ni == 0 || nv == 0 {
        return Err(ReportError::Modes { path: job.model.clone() });
    }
    // Ranks in the model's own mode order, looked up by name.
    let names: Vec<&str> = m.modes.iter().map(|x| x.name.as_str()).collect();
    let full: Vec<usize> = m.modes.iter().map(|x| x.rank()).collect();
    let ranks = ranks_by_name(&names, &full, &job.ranks, |mode, max| match mode {
        ILLUM => format!("the model's illumination rank {max}"),
        m => format!("the model's {m} rank {max}"),
    })?;
    let ranks: Ranks = names.iter().zip(ranks).map(|(&n, r)| (n, r)).collect();
    progress.begin("N-mode SVD of the basis", None);
    let t = Instant::now();
    let out = compress(m, &ranks, &job.hooi, &|s| progress.message(&stage_message(s)));
    let mut out = ended(progress, out)?;
    let decompose = t.elapsed().as_secs_f64();
    save_compressed(&mut out, &lm.meta, job, &[], progress)?;
    let report = match &job.report {
        Some(dir) => {
            let heldout = job.heldout.as_deref().map(|dir| fig8::Heldout {
                dir,
                interp: job.heldout_interp,
                budget: &job.memory,
            });
            Some(fig8::write_report(m, &out, dir, &job.hooi, heldout, progress)?)
        }
        None => None,
    };
    let stages = StageSeconds { decompose, ..Default::default() };
    let mut s = ModelSummary::of(&out, &job.output, start.elapsed().as_secs_f64(), stages);
    s.report = report;
    Ok(s)
}

/// The last step of a compression: the basis stored in half precision when `job.f16` asks, and the model saved to
/// `job.output` with the input's provenance, `compressed_from` and `extra` (replacing earlier values of their keys);
/// the progress display ends either way.
pub(crate) fn save_compressed(
    out: &mut TensorTexture,
    input: &ModelMeta,
    job: &CompressJob,
    extra: &[(&str, &str)],
    progress: &dyn Progress,
) -> Result<()> {
    if job.f16 {
        out.basis = out.basis.to_f16();
    }
    let mut meta = input.clone();
    meta.tool_version = TOOL_VERSION.to_string();
    let source = job.model.display().to_string();
    let added: Vec<(&str, &str)> =
        [("compressed_from", source.as_str())].into_iter().chain(extra.iter().copied()).collect();
    meta.extra.retain(|(k, _)| !added.iter().any(|(a, _)| a == k));
    meta.extra.extend(added.iter().map(|&(k, v)| (k.to_string(), v.to_string())));
    let saved = save_model(out, &job.output, &meta);
    progress.end();
    Ok(saved?)
}

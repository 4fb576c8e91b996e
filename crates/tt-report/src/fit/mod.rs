//! Fitting a folder of images (§3): the jobs' options and the summaries `tt fit` and `tt compress` report, the
//! ranks by mode name, and the fit paths in their own files: the choice of path ([`folder`]), the data tensor in
//! memory (`memory`), the on-disk cache (`cached`), the basis streamed into the model file that every path ends
//! with ([`streamed`], also behind the `.btf` fit of [`crate::btf`]), and saving a model held whole (`save`).

use std::path::{Path, PathBuf};
use std::time::Instant;
use tt_io::budget::MemoryBudget;

use tt_core::fit::FitStage;
use tt_core::hooi::HooiOptions;
use tt_core::{Ranks, TensorTexture};
use tt_io::model_file::ModelHead;

use crate::error::{ReportError, Result};
use crate::fig8::Fig8Report;
use crate::metrics::{basis_precision, compression_of, dtype_name, psnr, raw_bytes_of};
use crate::progress::Progress;
use crate::{ILLUM, VIEW};

mod cached;
pub mod folder;
mod memory;
pub(crate) mod save;
pub mod streamed;

pub use folder::{cache_dir, fit_folder, fit_folder_with};
pub(crate) use save::finish_folder_fit;
pub(crate) use streamed::Timed;
pub use streamed::{fit_to_file, StreamedFit};

/// `fit_folder`'s options.
#[derive(Debug, Clone)]
pub struct FitJob {
    /// Folder of rectified images (manifest.csv, or angles in the file names).
    pub dir: PathBuf,
    /// Output model file.
    pub output: PathBuf,
    /// Ranks by mode name ([`ILLUM`], [`VIEW`]); a mode not named keeps its full rank.
    pub ranks: Vec<(String, usize)>,
    /// HOOI's stopping rule.
    pub hooi: HooiOptions,
    /// Convert sRGB-encoded 8/16-bit images to linear light before fitting.
    pub linearize: bool,
    /// Store the basis in half precision.
    pub f16: bool,
    /// The folder of the on-disk cache when the data does not fit the memory budget (`None`: the output's folder).
    pub cache_dir: Option<PathBuf>,
    /// Record the fit's wall-clock seconds in the model file (`x.fit_seconds`). Off by default, so that the same
    /// inputs and options give a byte-identical file; the summary's [`ModelSummary::seconds`] holds the time.
    pub record_time: bool,
    /// What the fit may hold in memory (`tt --memory`); it chooses the fit's path. The default is the machine's
    /// available memory when the job is made.
    pub memory: MemoryBudget,
}

impl FitJob {
    /// A full-rank f32 fit with HOOI's default stopping rule.
    pub fn new(dir: impl Into<PathBuf>, output: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            output: output.into(),
            ranks: Vec::new(),
            hooi: HooiOptions::default(),
            linearize: false,
            f16: false,
            cache_dir: None,
            record_time: false,
            memory: MemoryBudget::default(),
        }
    }
}

/// Seconds of the stages of a fit or compression.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageSeconds {
    /// Decoding the images (`fit` only).
    pub load: Option<f64>,
    /// Grams, N-mode SVD and HOOI.
    pub decompose: f64,
    /// The basis product, eq. (7) (`fit` only).
    pub basis: Option<f64>,
    /// Of `decompose`, the first Gram pass and N-mode SVD (streamed fits only).
    pub grams: Option<f64>,
    /// Thread-seconds spent decoding blocks within the passes (streamed fits only).
    pub decode_threads: Option<f64>,
}

/// One mode's rank.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeRank {
    /// The mode's name.
    pub name: String,
    /// Its rank R_n.
    pub rank: usize,
    /// Its sample count I_n (directions).
    pub samples: usize,
}

/// What a fit or a compression produced.
#[derive(Debug, Clone)]
pub struct ModelSummary {
    /// Ranks per mode, in the model's mode order.
    pub ranks: Vec<ModeRank>,
    /// Basis vectors per texel.
    pub basis: usize,
    /// Images represented.
    pub images: usize,
    /// The paper's compression, 1 − basis / images.
    pub compression: f64,
    /// Relative error, eq. (3).
    pub rel_error: f64,
    /// Its bound from the discarded singular values, eq. (4).
    pub error_bound: f64,
    /// RMS error on the images' scale.
    pub rms: f64,
    /// The images' scale (255 for 8-bit, 65535 for 16-bit, 1 for float).
    pub scale: f64,
    /// PSNR in dB (peak: the scale).
    pub psnr: f64,
    /// True when the fit ran in linear light.
    pub linearized: bool,
    /// HOOI sweeps.
    pub iterations: usize,
    /// Wall-clock seconds of the whole job.
    pub seconds: f64,
    /// Seconds per stage.
    pub timings: StageSeconds,
    /// The written model file.
    pub model: PathBuf,
    /// Its size in bytes.
    pub model_bytes: u64,
    /// Bytes of the raw samples at their stored depth.
    pub raw_bytes: u64,
    /// `f16` or `f32`.
    pub basis_dtype: &'static str,
    /// Files in the folder without angles (`fit` only).
    pub ignored_files: Option<usize>,
    /// How the fit read data it did not decode into memory whole (e.g. a `.btf` file streamed block by block).
    pub data_path: Option<String>,
    /// The Fig. 8 comparison (`compress` with a report folder).
    pub report: Option<Fig8Report>,
}

impl ModelSummary {
    /// The rank of the mode `name` (0 when the model has no such mode).
    pub fn rank(&self, name: &str) -> usize {
        self.ranks.iter().find(|m| m.name == name).map_or(0, |m| m.rank)
    }

    pub(crate) fn of(model: &TensorTexture, out: &Path, seconds: f64, timings: StageSeconds) -> Self {
        let precision = basis_precision(model);
        let head = ModelHead { format: model.format, modes: &model.modes, stats: model.stats, precision };
        Self::of_head(&head, out, seconds, timings)
    }

    /// The summary of the model saved at `out` with `head`: everything but its basis values, which it does not read.
    pub(crate) fn of_head(head: &ModelHead<'_>, out: &Path, seconds: f64, timings: StageSeconds) -> Self {
        let c = compression_of(head.modes);
        let f = &head.format;
        let rms_unit = head.stats.rms(f.texels() * c.images);
        let scale = f.encoding.scale();
        Self {
            ranks: head
                .modes
                .iter()
                .map(|m| ModeRank { name: m.name.clone(), rank: m.rank(), samples: m.samples() })
                .collect(),
            basis: c.basis,
            images: c.images,
            compression: c.ratio,
            rel_error: head.stats.rel_error(),
            error_bound: head.stats.rel_error_bound(),
            rms: rms_unit * scale,
            scale,
            psnr: psnr(rms_unit),
            linearized: f.linearized,
            iterations: head.stats.iterations,
            seconds,
            timings,
            model: out.to_path_buf(),
            model_bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
            raw_bytes: raw_bytes_of(f, c.images),
            basis_dtype: dtype_name(head.precision),
            ignored_files: None,
            data_path: None,
            report: None,
        }
    }
}

/// The progress message for a fit stage.
pub(crate) fn stage_message(s: FitStage) -> String {
    match s {
        FitStage::NModeSvd => "HOOI".to_string(),
        FitStage::Truncated { iterations, .. } => format!("basis (after {iterations} HOOI sweeps)"),
        FitStage::Basis => "saving".to_string(),
    }
}

/// Per-mode ranks in `modes`' order: the rank `requested` names for a mode, else `full[k]`; each at least 1 and at
/// most `full[k]`, which `limit(mode, max)` describes in errors.
pub fn ranks_by_name(
    modes: &[&str],
    full: &[usize],
    requested: &[(String, usize)],
    limit: impl Fn(&str, usize) -> String,
) -> Result<Vec<usize>> {
    for (name, _) in requested {
        if !modes.contains(&name.as_str()) {
            return Err(ReportError::UnknownMode { mode: name.clone(), modes: modes.join(", ") });
        }
    }
    modes
        .iter()
        .zip(full)
        .map(|(&mode, &max)| match requested.iter().find(|(n, _)| n == mode).map(|&(_, r)| r) {
            None => Ok(max),
            Some(0) => Err(ReportError::RankZero { mode: mode.to_string() }),
            Some(r) if r > max => {
                Err(ReportError::RankTooLarge { mode: mode.to_string(), rank: r, limit: limit(mode, max) })
            }
            Some(r) => Ok(r),
        })
        .collect()
}

/// The ranks a fit of data with factor modes `names` (sizes `dims`) asks for: `requested` checked by
/// [`ranks_by_name`], a mode not named at full rank; errors name the data's directions.
pub(crate) fn data_ranks(names: &[&str], dims: &[usize], requested: &[(String, usize)]) -> Result<Ranks> {
    let ranks =
        ranks_by_name(names, dims, requested, |mode, max| format!("the {max} {} of the data", directions_word(mode)))?;
    Ok(names.iter().zip(ranks).map(|(&n, r)| (n, r)).collect())
}

/// The `x.fit_seconds` entry (the seconds since `start`) when `job.record_time` asks for it, else none.
pub(crate) fn fit_seconds(job: &FitJob, start: Instant) -> Vec<(String, String)> {
    if job.record_time {
        vec![("fit_seconds".into(), format!("{:.3}", start.elapsed().as_secs_f64()))]
    } else {
        Vec::new()
    }
}

/// A stage's result, with the progress display ended first when it failed.
pub(crate) fn ended<T>(progress: &dyn Progress, r: tt_core::Result<T>) -> Result<T> {
    r.map_err(|e| {
        progress.end();
        e.into()
    })
}

/// "light directions" / "view directions" / "`mode` directions".
fn directions_word(mode: &str) -> String {
    match mode {
        ILLUM => "light directions".to_string(),
        VIEW => "view directions".to_string(),
        m => format!("{m} directions"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_are_matched_by_name_not_position() {
        let limit = |m: &str, max: usize| format!("{m} {max}");
        let req = vec![(ILLUM.to_string(), 4)];
        // The same request against the two stored orders.
        assert_eq!(ranks_by_name(&[ILLUM, VIEW], &[21, 37], &req, limit).unwrap(), vec![4, 37]);
        assert_eq!(ranks_by_name(&[VIEW, ILLUM], &[37, 21], &req, limit).unwrap(), vec![37, 4]);
        let e = ranks_by_name(&[ILLUM, VIEW], &[21, 37], &[(VIEW.into(), 38)], limit).unwrap_err();
        assert!(matches!(e, ReportError::RankTooLarge { ref mode, rank: 38, .. } if mode == VIEW), "{e}");
        let e = ranks_by_name(&[ILLUM, VIEW], &[21, 37], &[(ILLUM.into(), 0)], limit).unwrap_err();
        assert!(matches!(e, ReportError::RankZero { .. }), "{e}");
        assert!(ranks_by_name(&[ILLUM, VIEW], &[21, 37], &[("time".into(), 1)], limit).is_err());
    }
}

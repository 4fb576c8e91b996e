//! Fitting a folder of images (§3) and compressing a stored model (HOOI on its basis), with the figures `tt fit`
//! and `tt compress` report; and the description of a model file (`tt info`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use tt_core::fit::{compress, fit_source, FitOptions, FitStage};
use tt_core::hooi::HooiOptions;
use tt_core::{ImageFormat, Ranks, Source, TensorTexture};
use tt_io::dataset::{self, Dataset, LoadOptions};
use tt_io::model_file::{load_model, save_model, ModelMeta};

use crate::error::{ReportError, Result};
use crate::fig8::{self, Fig8Report};
use crate::metrics::{basis_dtype, compression, model_rms_unit, psnr, raw_bytes};
use crate::progress::Progress;
use crate::{ILLUM, TOOL_VERSION, VIEW};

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
        }
    }
}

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
        let c = compression(model);
        let rms_unit = model_rms_unit(model);
        let scale = model.format.encoding.scale();
        Self {
            ranks: model
                .modes
                .iter()
                .map(|m| ModeRank { name: m.name.clone(), rank: m.rank(), samples: m.samples() })
                .collect(),
            basis: c.basis,
            images: c.images,
            compression: c.ratio,
            rel_error: model.stats.rel_error(),
            error_bound: model.stats.rel_error_bound(),
            rms: rms_unit * scale,
            scale,
            psnr: psnr(rms_unit),
            linearized: model.format.linearized,
            iterations: model.stats.iterations,
            seconds,
            timings,
            model: out.to_path_buf(),
            model_bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
            raw_bytes: raw_bytes(model),
            basis_dtype: basis_dtype(model),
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

/// The last step of a fit: the basis stored in half precision when `job.f16` asks, and the model saved to
/// `job.output` with its provenance (`fit_seconds` from `start`, then `extra`); the progress display ends either way.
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
        extra: vec![("fit_seconds".into(), format!("{:.3}", start.elapsed().as_secs_f64()))],
    };
    meta.extra.extend(extra);
    let saved = save_model(model, &job.output, &meta);
    progress.end();
    Ok(saved?)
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

/// Fits a TensorTexture to a folder of images (§3: Grams, N-mode SVD, HOOI, the basis of eq. 7) and saves it.
pub fn fit_folder(job: &FitJob, progress: &dyn Progress) -> Result<ModelSummary> {
    let start = Instant::now();
    // The fit's peak memory against the budget, from the names and one header, before any pixel is decoded.
    tt_io::budget::check_fit(&job.dir, &tt_io::budget::process_budget())?;
    progress.begin("decoding", Some(0));
    let cb = |done: usize, total: usize| progress.count(done, total);
    let ds = dataset::load(&job.dir, &LoadOptions { linearize: job.linearize, progress: Some(&cb) })?;
    progress.end();
    let load_s = start.elapsed().as_secs_f64();
    // The data tensor's factor modes are (illum, view).
    let ranks = data_ranks(&Dataset::MODES, &[ds.lights.len(), ds.views.len()], &job.ranks)?;
    progress.begin("Gram matrices and N-mode SVD", None);
    let opts = FitOptions { ranks, max_iter: job.hooi.max_iter, tol: job.hooi.tol };
    let fit = fit_source(Source::Data(&ds.tensor), &Dataset::MODES, &opts, &|s| progress.message(&stage_message(s)));
    let fit = ended(progress, fit)?;
    let timings = fit.timings;
    let format: ImageFormat = ds.format;
    let mut model = fit.into_model(format, vec![(ILLUM.to_string(), ds.lights), (VIEW.to_string(), ds.views)])?;
    drop(ds.tensor);
    let extra = vec![
        ("ignored_files".into(), ds.ignored.to_string()),
        (tt_io::colour::COLOUR_SPACE_KEY.into(), ds.colour_space.name().into()),
    ];
    save_fit(&mut model, job, start, extra, progress)?;
    let stages = StageSeconds {
        load: Some(load_s),
        decompose: timings.decompose,
        basis: Some(timings.basis),
        ..Default::default()
    };
    let mut s = ModelSummary::of(&model, &job.output, start.elapsed().as_secs_f64(), stages);
    s.ignored_files = Some(ds.ignored);
    Ok(s)
}

/// Reduces the ranks of a stored model without the original images (HOOI on its basis), saves it, and writes the
/// Fig. 8 comparison when the job names a report folder.
pub fn compress_model(job: &CompressJob, progress: &dyn Progress) -> Result<ModelSummary> {
    let start = Instant::now();
    let lm = load_model(&job.model)?;
    let m = &lm.model;
    // HOOI on the basis holds an f32 copy of it and the core products: about twice the f32 basis.
    let basis_f32 = (m.basis.texels() as u64).saturating_mul(m.basis.per_texel() as u64).saturating_mul(4);
    tt_io::budget::process_budget()
        .check(basis_f32.saturating_mul(2), || format!("compressing {}", job.model.display()))?;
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
    if job.f16 {
        out.basis = out.basis.to_f16();
    }
    let mut meta = lm.meta.clone();
    meta.tool_version = TOOL_VERSION.to_string();
    meta.extra.retain(|(k, _)| k != "compressed_from");
    meta.extra.push(("compressed_from".into(), job.model.display().to_string()));
    let saved = save_model(&out, &job.output, &meta);
    progress.end();
    saved?;
    let report = match &job.report {
        Some(dir) => Some(fig8::write_report(m, &out, dir, &job.hooi, progress)?),
        None => None,
    };
    let stages = StageSeconds { decompose, ..Default::default() };
    let mut s = ModelSummary::of(&out, &job.output, start.elapsed().as_secs_f64(), stages);
    s.report = report;
    Ok(s)
}

/// One mode of a described model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeInfo {
    /// The mode's name.
    pub name: String,
    /// Its sample directions I_n.
    pub directions: usize,
    /// Its rank R_n.
    pub rank: usize,
    /// Its singular values, largest first.
    pub sigma: Vec<f64>,
    /// For a joint mode (PCA), the modes it merges with their direction counts; empty otherwise.
    pub merges: Vec<(String, usize)>,
}

/// A model file's description (`tt info`).
#[derive(Debug, Clone)]
pub struct ModelInfo {
    /// The file.
    pub file: PathBuf,
    /// Its size in bytes.
    pub file_bytes: u64,
    /// Its format version.
    pub format_version: u32,
    /// The program that wrote it.
    pub tool_version: String,
    /// Where its data came from, when known.
    pub source: Option<String>,
    /// The images' geometry and encoding.
    pub format: ImageFormat,
    /// Basis vectors per texel.
    pub basis: usize,
    /// `f16` or `f32`.
    pub basis_dtype: &'static str,
    /// Images represented.
    pub images: usize,
    /// The paper's compression.
    pub compression: f64,
    /// Relative error, eq. (3).
    pub rel_error: f64,
    /// Its bound, eq. (4).
    pub error_bound: f64,
    /// RMS error on the images' scale.
    pub rms: f64,
    /// HOOI sweeps of the fit.
    pub iterations: usize,
    /// `tensortextures`, or `pca` for a model of one joint mode.
    pub method: &'static str,
    /// The modes, in stored order.
    pub modes: Vec<ModeInfo>,
    /// The colour space recorded at fit time (`None` for files written before it was recorded).
    pub colour_space: Option<String>,
}

/// Loads, validates and describes a model file.
pub fn describe(path: &Path) -> Result<ModelInfo> {
    let lm = load_model(path)?;
    let m = &lm.model;
    let c = compression(m);
    Ok(ModelInfo {
        file: path.to_path_buf(),
        file_bytes: lm.file_size,
        format_version: lm.format_version,
        tool_version: lm.meta.tool_version.clone(),
        source: lm.meta.source.clone(),
        format: m.format,
        basis: c.basis,
        basis_dtype: basis_dtype(m),
        images: c.images,
        compression: c.ratio,
        rel_error: m.stats.rel_error(),
        error_bound: m.stats.rel_error_bound(),
        rms: model_rms_unit(m) * m.format.encoding.scale(),
        iterations: m.stats.iterations,
        method: if m.is_pca() { "pca" } else { "tensortextures" },
        colour_space: lm.meta.extra.iter().find(|(k, _)| k == tt_io::colour::COLOUR_SPACE_KEY).map(|(_, v)| v.clone()),
        modes: m
            .modes
            .iter()
            .map(|md| ModeInfo {
                name: md.name.clone(),
                directions: md.samples(),
                rank: md.rank(),
                sigma: md.sigma.clone(),
                merges: md.merges.iter().map(|x| (x.name.clone(), x.directions.len())).collect(),
            })
            .collect(),
    })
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

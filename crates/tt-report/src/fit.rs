//! Fitting a folder of images (§3) and compressing a stored model (HOOI on its basis), with the figures `tt fit`
//! and `tt compress` report; and the description of a model file (`tt info`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use tt_core::fit::{compress, decompose_source, FitOptions, FitStage};
use tt_core::hooi::HooiOptions;
use tt_core::source::{BlockSource, TexelBlocks};
use tt_core::{ImageFormat, Ranks, Source, TensorTexture};
use tt_io::budget::{self, CachePlan, FitPath};
use tt_io::dataset::cache::{self, CacheOptions};
use tt_io::dataset::{self, Dataset, LoadOptions};
use tt_io::model_file::{load_model, save_model, BasisPrecision, ModelHead, ModelMeta, ModelWriter};
use tt_render::Interp;

use crate::error::{ReportError, Result};
use crate::fig8::{self, Fig8Report};
use crate::metrics::{
    basis_dtype, basis_precision, compression, compression_of, dtype_name, model_rms_unit, psnr, raw_bytes_of,
};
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
    /// The folder of the on-disk cache when the data does not fit the memory budget (`None`: the output's folder).
    pub cache_dir: Option<PathBuf>,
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
    /// Held-out images at novel directions for the report's held-out columns.
    pub heldout: Option<PathBuf>,
    /// The hemisphere interpolation of both methods at the held-out directions ([`fig8::HELDOUT_INTERP`] by
    /// default).
    pub heldout_interp: Interp,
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

/// Bytes of the basis a streamed fit computes and writes at a time: an eighth of the memory budget, at most
/// 256 MiB (the tensortextures_basis_into piece).
fn basis_piece_bytes() -> usize {
    budget::basis_piece_bytes(&budget::process_budget()) as usize
}

/// A fit whose basis went straight into the model file: what the file holds besides the basis, and the stage
/// seconds.
pub struct StreamedFit {
    /// The saved model's factor modes.
    pub modes: Vec<tt_core::FactorMode>,
    /// Its fit statistics.
    pub stats: tt_core::FitStats,
    /// Its image format.
    pub format: ImageFormat,
    /// The basis's stored precision.
    pub precision: BasisPrecision,
    /// Seconds to the end of the Gram pass and N-mode SVD.
    pub grams: Option<f64>,
    /// Grams, N-mode SVD and HOOI, in seconds.
    pub decompose: f64,
    /// The basis computed and written, in seconds.
    pub basis: f64,
    /// Bytes of the basis, written as computed.
    pub basis_bytes: u64,
}

impl StreamedFit {
    /// The summary of the model saved at `out` (its basis is not read back).
    pub(crate) fn summary(&self, out: &Path, seconds: f64, timings: StageSeconds) -> ModelSummary {
        let head = ModelHead { format: self.format, modes: &self.modes, stats: self.stats, precision: self.precision };
        ModelSummary::of_head(&head, out, seconds, timings)
    }
}

/// A fit of any [`Source`] whose basis (eq. 7) is written to `job.output` as it is computed, piece by piece
/// ([`tt_core::basis::tensortextures_basis_into`] into a [`ModelWriter`]), so a model larger than memory is never
/// held: Grams, N-mode SVD and HOOI as [`tt_core::fit::fit_source`], then the basis, then the header with `fit_seconds` (from
/// `start`) and `extra`. The progress display ends either way; on any error nothing is left at the output.
#[allow(clippy::too_many_arguments)]
pub fn fit_to_file(
    src: Source<'_>,
    names: &[&str],
    opts: &FitOptions,
    format: ImageFormat,
    directions: Vec<(String, Vec<tt_core::Direction>)>,
    job: &FitJob,
    start: Instant,
    extra: Vec<(String, String)>,
    progress: &dyn Progress,
) -> Result<StreamedFit> {
    let fit_start = Instant::now();
    let grams = std::sync::Mutex::new(None);
    let stage = |s: FitStage| {
        if matches!(s, FitStage::NModeSvd) {
            if let Ok(mut g) = grams.lock() {
                *g = Some(fit_start.elapsed().as_secs_f64());
            }
        }
        progress.message(&stage_message(s));
    };
    let d = ended(progress, decompose_source(src, names, opts, &stage))?;
    let grams = grams.into_inner().unwrap_or(None);
    let decompose = d.decompose_seconds;
    let stats = d.stats;
    let u = d.u.clone();
    let modes = ended(progress, d.into_modes(directions))?;
    let precision = if job.f16 { BasisPrecision::F16 } else { BasisPrecision::F32 };
    let head = ModelHead { format, modes: &modes, stats, precision };
    let meta = ModelMeta { tool_version: TOOL_VERSION.to_string(), source: Some(job.dir.display().to_string()), extra };
    let basis_start = Instant::now();
    let written = (|| -> Result<u64> {
        let mut w = ModelWriter::create(&job.output, &head, &meta)?;
        let basis_bytes = w.remaining() as u64;
        let mut sink = Sink { writer: &mut w, error: None };
        let r = tt_core::basis::tensortextures_basis_into(src, &u, &mut sink, basis_piece_bytes());
        if let Some(e) = sink.error.take() {
            return Err(e.into());
        }
        r?;
        progress.message(&stage_message(FitStage::Basis));
        w.finish(&[("fit_seconds".into(), format!("{:.3}", start.elapsed().as_secs_f64()))])?;
        Ok(basis_bytes)
    })();
    let basis = basis_start.elapsed().as_secs_f64();
    progress.end();
    let basis_bytes = written?;
    Ok(StreamedFit { modes, stats, format, precision, grams, decompose, basis, basis_bytes })
}

/// A [`ModelWriter`] as the basis's sink, keeping its typed error.
struct Sink<'a> {
    writer: &'a mut ModelWriter,
    error: Option<tt_io::model_file::ModelFileError>,
}

impl tt_core::BasisSink for Sink<'_> {
    fn write(&mut self, _t0: usize, values: &[f32]) -> tt_core::Result<()> {
        self.writer.write_f32(values).map_err(|e| {
            let detail = e.to_string();
            self.error = Some(e);
            tt_core::TtError::Read { what: "the model file".into(), detail }
        })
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
/// The path is chosen before any pixel is decoded ([`budget::choose_fit_path`]): the data tensor in memory when
/// the fit's peak fits the memory budget, else streamed from a texel-blocked cache on disk ([`cache::build`]) in
/// [`cache_dir`]; data that fits neither is refused. Both paths give the same model.
pub fn fit_folder(job: &FitJob, progress: &dyn Progress) -> Result<ModelSummary> {
    let dir = cache_dir(job);
    fit_folder_with(job, &dir, budget::free_space(&dir), progress)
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
    let budget = budget::process_budget();
    // The fit's needs from the names and one header, the ranks checked, and the path chosen, before any pixel is
    // decoded.
    let need = budget::fit_need(&job.dir)?;
    let ranks = data_ranks(&Dataset::MODES, &need.dims, &job.ranks)?;
    let per_texel = ranks.resolve(&Dataset::MODES, &need.dims)?.iter().product();
    match budget::choose_fit_path(&need, per_texel, &budget, cache_dir, free)? {
        FitPath::InMemory => {
            let mut s = fit_in_memory(job, ranks, start, progress)?;
            s.data_path = Some(format!("in memory (peak about {})", budget::human(need.peak)));
            Ok(s)
        }
        FitPath::Cache(plan) => fit_cached(job, ranks, &plan, start, progress),
    }
}

fn fit_in_memory(job: &FitJob, ranks: Ranks, start: Instant, progress: &dyn Progress) -> Result<ModelSummary> {
    progress.begin("decoding", Some(0));
    let cb = |done: usize, total: usize| progress.count(done, total);
    let ds = dataset::load(&job.dir, &LoadOptions { linearize: job.linearize, progress: Some(&cb) });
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

/// A block producer with the thread-seconds spent in its reads.
pub(crate) struct Timed<'a> {
    blocks: &'a dyn TexelBlocks,
    nanos: AtomicU64,
}

impl<'a> Timed<'a> {
    /// Wraps `blocks`, with no time spent yet.
    pub(crate) fn new(blocks: &'a dyn TexelBlocks) -> Self {
        Self { blocks, nanos: AtomicU64::new(0) }
    }

    /// Thread-seconds spent in `read_block` so far.
    pub(crate) fn thread_seconds(&self) -> f64 {
        self.nanos.load(Ordering::Relaxed) as f64 / 1e9
    }
}

impl TexelBlocks for Timed<'_> {
    fn texels(&self) -> usize {
        self.blocks.texels()
    }
    fn factor_dims(&self) -> &[usize] {
        self.blocks.factor_dims()
    }
    fn chunk_floats(&self) -> Option<usize> {
        self.blocks.chunk_floats()
    }
    fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        let start = Instant::now();
        let r = self.blocks.read_block(t0, t1, out);
        self.nanos.fetch_add(start.elapsed().as_nanos() as u64, Ordering::Relaxed);
        r
    }
}

/// The streamed fit: the folder decoded once into a texel-blocked cache file, the fit's passes reading it block by
/// block; the file is gone when this returns, whatever the outcome (see [`cache`]).
fn fit_cached(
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
    save_compressed(&mut out, &lm.meta, job, &[], progress)?;
    let report = match &job.report {
        Some(dir) => {
            Some(fig8::write_report(m, &out, dir, &job.hooi, job.heldout.as_deref(), job.heldout_interp, progress)?)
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

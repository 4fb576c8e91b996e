//! The basis streamed into the model file as it is computed, the end of every fit path (in memory, the on-disk
//! cache, a `.btf` file): [`fit_to_file`], and `Timed`, the block producer that counts its read time.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use tt_core::fit::{decompose_source, FitOptions, FitStage};
use tt_core::source::TexelBlocks;
use tt_core::{ImageFormat, Source};
use tt_io::budget::MemoryBudget;
use tt_io::fit_plan;
use tt_io::model_file::{BasisPrecision, ModelHead, ModelMeta, ModelWriter};

use super::job::FitJob;
use super::stages::{ended, fit_seconds, stage_message};
use super::summary::{ModelSummary, StageSeconds};
use crate::error::Result;
use crate::progress::Progress;
use crate::TOOL_VERSION;

/// Bytes of the basis a streamed fit computes and writes at a time: an eighth of the memory budget, at most
/// 256 MiB (the tensortextures_basis_into piece).
fn basis_piece_bytes(budget: &MemoryBudget) -> usize {
    fit_plan::basis_piece_bytes(budget) as usize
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
/// held: Grams, N-mode SVD and HOOI as [`tt_core::fit::fit_source`], then the basis, then the header with `extra`
/// (and `fit_seconds` from `start` when `job.record_time` asks). The progress display ends either way; on any error
/// nothing is left at the output.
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
        let r = tt_core::basis::tensortextures_basis_into(src, &u, &mut sink, basis_piece_bytes(&job.memory));
        if let Some(e) = sink.error.take() {
            return Err(e.into());
        }
        r?;
        progress.message(&stage_message(FitStage::Basis));
        w.finish(&fit_seconds(job, start))?;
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

/// A block producer with the thread-seconds spent in its reads, and optionally told the texels of each read (for a
/// progress bar).
pub(crate) struct Timed<'a> {
    blocks: &'a dyn TexelBlocks,
    nanos: AtomicU64,
    on_read: Option<&'a (dyn Fn(usize) + Sync)>,
}

impl<'a> Timed<'a> {
    /// Wraps `blocks`, with no time spent yet.
    pub(crate) fn new(blocks: &'a dyn TexelBlocks) -> Self {
        Self { blocks, nanos: AtomicU64::new(0), on_read: None }
    }

    /// Calls `on_read(texels)` after each block read.
    pub(crate) fn counting(self, on_read: &'a (dyn Fn(usize) + Sync)) -> Self {
        Self { on_read: Some(on_read), ..self }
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
        if let Some(f) = self.on_read {
            f(t1 - t0);
        }
        r
    }
}

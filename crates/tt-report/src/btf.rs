//! Jobs on Bonn `.btf` files: the fit works from the file's own factors where its decoding is linear in them
//! ([`Source::Factored`]), else streams the file block by block ([`Source::Blocks`]), so the decoded data (44 GB
//! for a UBO2014 material) is never held; `evaluate_btf` compares a model with every sample it holds, or with an
//! evenly spaced subset of them.

use std::num::NonZeroUsize;
use std::path::Path;
use std::time::Instant;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use tt_core::fit::FitOptions;
use tt_core::source::BlockSource;
use tt_core::{FactoredSource, Source, TexelFactors};
use tt_io::btf::BtfFile;
use tt_io::budget::MemoryBudget;
use tt_io::model_file::load_model_within;
use tt_render::{Interp, Renderer};

use crate::error::{ReportError, Result};
use crate::eval::{EvalSummary, Tally};
use crate::fit::{data_ranks, fit_to_file, FitJob, ModelSummary, StageSeconds, Timed};
use crate::progress::Progress;
use crate::stored::to_stored;
use crate::{ILLUM, VIEW};

/// Fits a TensorTexture to the samples of a `.btf` file (`job.dir` is the file) and saves it, the basis written to
/// the model file as it is computed. `job.linearize` is refused: a `.btf` file holds linear float values.
///
/// A file whose decoding is linear in its factors (colour model 0, FMF without the dynamic range reduction) is
/// fitted from the factors themselves ([`Source::Factored`]: no texel is decoded; one pass over the pixel factors
/// for the Grams, one for the basis); any other is decoded once into memory where its data tensor fits the memory
/// budget, else block by block in every pass ([`Source::Blocks`]). All give the same model. Each pass over the file
/// is a counted progress stage.
pub fn fit_btf(job: &FitJob, progress: &dyn Progress) -> Result<ModelSummary> {
    if job.linearize {
        return Err(ReportError::BtfLinearize { path: job.dir.clone() });
    }
    let start = Instant::now();
    let file = BtfFile::open(&job.dir)?;
    let info = file.info().clone();
    let decoded_gb = info.decoded_bytes() as f64 / 1e9;
    let load_s = start.elapsed().as_secs_f64();
    // A .btf file's data tensor has the factor modes (illum, view), as an image folder's.
    let names = [ILLUM, VIEW];
    let ranks = data_ranks(&names, &[info.lights.len(), info.views.len()], &job.ranks)?;
    let opts = FitOptions { ranks, max_iter: job.hooi.max_iter, tol: job.hooi.tol };
    let dirs = vec![(ILLUM.into(), info.lights.clone()), (VIEW.into(), info.views.clone())];
    let fmt = info.image_format();
    match file.factors() {
        Ok(factors) => {
            let passes = PassBars::new(progress, factors.pixels() * factors.channels(), "pixel factors");
            let counted = CountedFactors { factors: &factors, bars: &passes };
            passes.begin_pass();
            let t = Instant::now();
            let fs = FactoredSource::new(&counted).map_err(|e| {
                progress.end();
                ReportError::from(e)
            })?;
            let factor_s = t.elapsed().as_secs_f64();
            let rows = fs.whitened().texels();
            let fit = fit_to_file(Source::Factored(&fs), &names, &opts, fmt, dirs, job, start, Vec::new(), &passes)?;
            let stages = StageSeconds {
                load: Some(load_s),
                decompose: factor_s + fit.decompose,
                basis: Some(fit.basis),
                grams: fit.grams.map(|g| g + factor_s),
                decode_threads: None,
            };
            let mut s = fit.summary(&job.output, start.elapsed().as_secs_f64(), stages);
            s.data_path = Some(format!(
                "from the file's own factors ({}: its decoding is linear in them, so the Grams and HOOI ran on {rows} \
                 whitened factor rows and no texel was decoded); basis in one pass over the pixel factors, written \
                 to the model file as computed ({:.2} GB)",
                job.dir.display(),
                fit.basis_bytes as f64 / 1e9
            ));
            Ok(s)
        }
        // Decoded once into memory when the fit's peak (the tensor and the basis pieces beside it) fits the budget,
        // so that no pass decodes again.
        Err(why) if tt_io::fit_plan::in_memory_peak(info.decoded_bytes()) <= job.memory.bytes() => {
            progress.begin("decoding into memory", None);
            let d = file.to_tensor();
            progress.end();
            let d = d?;
            let decode_s = start.elapsed().as_secs_f64() - load_s;
            progress.begin("Gram matrices and N-mode SVD", None);
            let fit = fit_to_file(Source::Data(&d), &names, &opts, fmt, dirs, job, start, Vec::new(), progress)?;
            let stages = StageSeconds {
                load: Some(load_s + decode_s),
                decompose: fit.decompose,
                basis: Some(fit.basis),
                grams: fit.grams,
                decode_threads: None,
            };
            let mut s = fit.summary(&job.output, start.elapsed().as_secs_f64(), stages);
            s.data_path = Some(format!(
                "decoded once into memory ({why}; {decoded_gb:.2} GB decoded fits the memory budget of {}), basis \
                 written to the model file as computed ({:.2} GB)",
                tt_io::budget::human(job.memory.bytes()),
                fit.basis_bytes as f64 / 1e9
            ));
            Ok(s)
        }
        Err(why) => {
            let passes = PassBars::new(progress, info.texels(), "decoded");
            let count = |n: usize| passes.add(n);
            let timed = Timed::new(&file).counting(&count);
            let blocks = BlockSource::new(&timed);
            passes.begin_pass();
            let fit = fit_to_file(Source::Blocks(&blocks), &names, &opts, fmt, dirs, job, start, Vec::new(), &passes)?;
            let stages = StageSeconds {
                load: Some(load_s),
                decompose: fit.decompose,
                basis: Some(fit.basis),
                grams: fit.grams,
                decode_threads: Some(timed.thread_seconds()),
            };
            let mut s = fit.summary(&job.output, start.elapsed().as_secs_f64(), stages);
            s.data_path = Some(format!(
                "decoded block by block in every pass ({why}), streamed from {} ({decoded_gb:.2} GB decoded, never \
                 held whole); basis written to the model file as computed ({:.2} GB, never held)",
                job.dir.display(),
                fit.basis_bytes as f64 / 1e9
            ));
            Ok(s)
        }
    }
}

/// A counted progress stage per pass over the data (`per_pass` items each): the fit's own stage messages
/// ([`crate::fit::stage_message`]) name what the next pass is for.
struct PassBars<'a> {
    inner: &'a dyn Progress,
    per_pass: usize,
    what: &'static str,
    done: AtomicUsize,
    stage: Mutex<String>,
}

impl<'a> PassBars<'a> {
    fn new(inner: &'a dyn Progress, per_pass: usize, what: &'static str) -> Self {
        Self { inner, per_pass, what, done: AtomicUsize::new(0), stage: Mutex::new("Grams".into()) }
    }

    /// Starts the bar of the pass that begins at the current count.
    fn begin_pass(&self) {
        let pass = self.done.load(Ordering::Relaxed) / self.per_pass.max(1) + 1;
        let stage = self.stage.lock().map(|s| s.clone()).unwrap_or_default();
        self.inner.begin(&format!("pass {pass} ({}): {stage}", self.what), Some(self.per_pass));
    }

    /// `n` more items read; a pass that ends starts the next one's bar.
    fn add(&self, n: usize) {
        let before = self.done.fetch_add(n, Ordering::Relaxed);
        let p = self.per_pass.max(1);
        let now = before + n;
        if now / p > before / p {
            self.begin_pass();
        }
        self.inner.count(now % p, p);
    }
}

impl Progress for PassBars<'_> {
    fn begin(&self, what: &str, total: Option<usize>) {
        self.inner.begin(what, total);
    }
    fn count(&self, done: usize, total: usize) {
        self.inner.count(done, total);
    }
    /// The fit's stage messages: the stage the following passes belong to.
    fn message(&self, text: &str) {
        if let Ok(mut s) = self.stage.lock() {
            *s = text.to_string();
        }
        // The pass under way keeps its bar; between passes (the factor path's HOOI) the new stage shows at once.
        if self.done.load(Ordering::Relaxed).is_multiple_of(self.per_pass.max(1)) {
            self.begin_pass();
        }
    }
    fn end(&self) {
        self.inner.end();
    }
}

/// Pixel factors that count their reads (pixels × channels) into [`PassBars`].
struct CountedFactors<'a> {
    factors: &'a dyn TexelFactors,
    bars: &'a PassBars<'a>,
}

impl TexelFactors for CountedFactors<'_> {
    fn pixels(&self) -> usize {
        self.factors.pixels()
    }
    fn channels(&self) -> usize {
        self.factors.channels()
    }
    fn factor_dims(&self) -> &[usize] {
        self.factors.factor_dims()
    }
    fn components(&self, c: usize) -> usize {
        self.factors.components(c)
    }
    fn factor_rows(&self, c: usize) -> &[f32] {
        self.factors.factor_rows(c)
    }
    fn read_pixel_factors(&self, c: usize, p0: usize, p1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        let r = self.factors.read_pixel_factors(c, p0, p1, out);
        self.bars.add(p1 - p0);
        r
    }
}

/// Renders `model` at the (light, view) samples of a `.btf` file and compares each with the decoded sample: all of
/// them, or with `samples = Some(n)` n evenly spaced over the flat index `l·n_view + v` (a UBO2014 file holds 22801
/// images of 480000 values). The model is loaded under `budget`.
pub fn evaluate_btf(
    model: &Path,
    btf: &Path,
    interp: Interp,
    samples: Option<NonZeroUsize>,
    budget: &MemoryBudget,
    progress: &dyn Progress,
) -> Result<EvalSummary> {
    let lm = load_model_within(model, budget)?;
    let model = &lm.model;
    let file = BtfFile::open(btf)?;
    let info = file.info();
    let fmt = model.format;
    let got = (info.width, info.height, info.channel_names.len());
    if got != (fmt.width, fmt.height, fmt.channels) {
        return Err(ReportError::ReferenceSize {
            file: btf.to_path_buf(),
            got,
            model: (fmt.width, fmt.height, fmt.channels),
        });
    }
    let (nl, nv) = (info.lights.len(), info.views.len());
    let all = nl * nv;
    let n = samples.map_or(all, |n| n.get().min(all));
    let r = crate::render::releasing(Renderer::new(model, interp)?, &lm, budget);
    progress.begin("eval", Some(n));
    let result = (|| -> Result<EvalSummary> {
        let (mut reference, mut out) = (vec![0f32; info.texels()], vec![0f32; info.texels()]);
        let mut tally = Tally::new(fmt);
        for k in 0..n {
            let (l, v) = ((k * all / n) / nv, (k * all / n) % nv);
            file.decode_image(l, v, &mut reference)?;
            r.render_plane_into(info.views[v], info.lights[l], &mut out)?;
            to_stored(model, &mut out);
            tally.add(btf, format!("light {l} view {v}"), &out, &reference);
            progress.count(k + 1, n);
        }
        Ok(tally.summary(interp))
    })();
    progress.end();
    result
}

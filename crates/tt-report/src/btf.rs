//! Jobs on Bonn `.btf` files: the fit streams the file block by block through [`Source::Blocks`], so the decoded
//! data (44 GB for a UBO2014 material) is never held; `evaluate_btf` compares a model with every sample it holds, or
//! with an evenly spaced subset of them.

use std::num::NonZeroUsize;
use std::path::Path;
use std::time::Instant;

use tt_core::fit::FitOptions;
use tt_core::source::BlockSource;
use tt_core::Source;
use tt_io::btf::BtfFile;
use tt_io::model_file::load_model;
use tt_render::{Interp, Renderer};

use crate::error::{ReportError, Result};
use crate::eval::{EvalSummary, Tally};
use crate::fit::{data_ranks, fit_to_file, FitJob, ModelSummary, StageSeconds, Timed};
use crate::metrics::to_stored;
use crate::progress::Progress;
use crate::{ILLUM, VIEW};

/// Fits a TensorTexture to the samples of a `.btf` file (`job.dir` is the file), streamed block by block, and
/// saves it. `job.linearize` is refused: a `.btf` file holds linear float values.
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
    let timed = Timed::new(&file);
    let blocks = BlockSource::new(&timed);
    let opts = FitOptions { ranks, max_iter: job.hooi.max_iter, tol: job.hooi.tol };
    progress.begin("Gram matrices and N-mode SVD (streamed)", None);
    let dirs = vec![(ILLUM.into(), info.lights.clone()), (VIEW.into(), info.views.clone())];
    let fmt = info.image_format();
    let fit = fit_to_file(Source::Blocks(&blocks), &names, &opts, fmt, dirs, job, start, Vec::new(), progress)?;
    let stages = StageSeconds {
        load: Some(load_s),
        decompose: fit.decompose,
        basis: Some(fit.basis),
        grams: fit.grams,
        decode_threads: Some(timed.thread_seconds()),
    };
    let mut s = fit.summary(&job.output, start.elapsed().as_secs_f64(), stages);
    s.data_path = Some(format!(
        "streamed block by block from {} ({:.2} GB decoded, never held whole); basis written to the model file as \
         computed ({:.2} GB, never held)",
        job.dir.display(),
        decoded_gb,
        fit.basis_bytes as f64 / 1e9
    ));
    Ok(s)
}

/// Renders `model` at the (light, view) samples of a `.btf` file and compares each with the decoded sample: all of
/// them, or with `samples = Some(n)` n evenly spaced over the flat index `l·n_view + v` (a UBO2014 file holds 22801
/// images of 480000 values).
pub fn evaluate_btf(
    model: &Path,
    btf: &Path,
    interp: Interp,
    samples: Option<NonZeroUsize>,
    progress: &dyn Progress,
) -> Result<EvalSummary> {
    let lm = load_model(model)?;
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
    let r = crate::render::releasing(Renderer::new(model, interp)?, &lm);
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

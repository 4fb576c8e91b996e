//! `tt compress MODEL -o OUT`: reduce a stored model's ranks (HOOI on its basis), optionally with the Fig. 8 report.

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::{bail, Result};
use clap::Args;
use tt_report::compress::{compress_model, CompressJob};
use tt_report::pca::compress_model_pca;

use super::args::check_output_parent;
use super::job_error::job_error;
use super::options::{interp, InterpArg, Method, ModelOptions};
use crate::progress::Bars;

/// `tt compress`.
#[derive(Debug, Args)]
pub struct CompressArgs {
    /// Input model file.
    pub model: PathBuf,
    /// Output, ranks, HOOI and storage.
    #[command(flatten)]
    pub opts: ModelOptions,
    /// Write a Fig. 8-style comparison with PCA (table, image sheet, spectra plot) into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// With --report: held-out images at novel directions (manifest.csv or angles in names, e.g. `tt synth`'s
    /// heldout folder); the table gains held-out RMS, PSNR, SSIM and ꟻLIP for both methods.
    #[arg(long, requires = "report")]
    pub heldout: Option<PathBuf>,
    /// With --heldout: the hemisphere interpolation of both methods at the held-out directions (see `tt render`;
    /// default: barycentric, the paper's blend).
    #[arg(long, value_enum, requires = "heldout")]
    pub interp: Option<InterpArg>,
}

/// Checks the arguments, compresses, and prints the summary.
pub fn run(a: &CompressArgs, bars: &Bars, memory: MemoryBudget) -> Result<()> {
    let o = &a.opts;
    let method = o.method()?;
    if method != Method::TensorTextures && a.report.is_some() {
        bail!("--report compares TensorTextures with PCA itself; drop --method pca to write it");
    }
    check_output_parent(&o.output, "-o")?;
    if let Some(r) = &a.report {
        if r.exists() && !r.is_dir() {
            bail!("report path exists and is not a folder (--report {})", r.display());
        }
    }
    if let Some(h) = &a.heldout {
        if !h.is_dir() {
            bail!("held-out folder not found or not a folder (--heldout {})", h.display());
        }
    }
    let job = CompressJob {
        model: a.model.clone(),
        output: o.output.clone(),
        ranks: o.ranks(),
        hooi: o.hooi()?,
        f16: o.f16,
        report: a.report.clone(),
        heldout: a.heldout.clone(),
        heldout_interp: a.interp.map_or(tt_report::fig8::HELDOUT_INTERP, |i| interp(Some(i))),
        memory,
    };
    let s = match method {
        Method::Pca(k) => compress_model_pca(&job, k, bars),
        Method::TensorTextures => compress_model(&job, bars),
    };
    let s = s.map_err(job_error)?;
    let heading = format!("compressed {} → {}", a.model.display(), o.output.display());
    crate::present::model_summary(&s, &heading, o.json);
    Ok(())
}

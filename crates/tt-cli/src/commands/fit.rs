//! `tt fit DIR -o MODEL`: fit a TensorTexture to a folder of images.

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::{bail, Result};
use clap::Args;
use tt_report::btf::fit_btf;
use tt_report::fit::{fit_folder, FitJob};
use tt_report::pca::fit_folder_pca;

use super::args::check_output_parent;
use super::job_error::job_error;
use super::options::{Method, ModelOptions};
use crate::progress::Bars;

/// `tt fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// Folder of rectified images (manifest.csv, or tv/pv/tl/pl angles in the file names), or a Bonn `.btf` file
    /// (streamed block by block).
    pub dir: PathBuf,
    /// Output, ranks, HOOI and storage.
    #[command(flatten)]
    pub opts: ModelOptions,
    /// Convert sRGB-encoded 8/16-bit images to linear light before fitting (renders are re-encoded).
    #[arg(long)]
    pub linearize: bool,
    /// Folder for the on-disk cache of a folder too large for the memory budget (default: $TT_CACHE_DIR, else the
    /// output's folder; the cache is deleted after the fit).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// Record the fit's wall-clock seconds in the model file (`x.fit_seconds`); without it the same inputs and
    /// options give a byte-identical file.
    #[arg(long)]
    pub record_time: bool,
}

/// Checks the arguments, fits, and prints the summary.
pub fn run(a: &FitArgs, bars: &Bars, memory: MemoryBudget) -> Result<()> {
    let o = &a.opts;
    let method = o.method()?;
    check_output_parent(&o.output, "-o")?;
    let job = FitJob {
        dir: a.dir.clone(),
        output: o.output.clone(),
        ranks: o.ranks(),
        hooi: o.hooi()?,
        linearize: a.linearize,
        f16: o.f16,
        cache_dir: a.cache_dir.clone().or_else(|| std::env::var_os("TT_CACHE_DIR").map(PathBuf::from)),
        record_time: a.record_time,
        memory,
    };
    let is_btf = tt_io::btf::is_btf(&a.dir);
    let s = match method {
        Method::Pca(_) if is_btf => {
            bail!("--method pca fits a folder of images; for a .btf file, fit TensorTextures and run `tt compress --method pca` on the model ({})", a.dir.display())
        }
        Method::Pca(k) => fit_folder_pca(&job, k, bars),
        Method::TensorTextures if is_btf => fit_btf(&job, bars),
        Method::TensorTextures => fit_folder(&job, bars),
    };
    let s = s.map_err(job_error)?;
    let heading = format!("fitted {} → {}", a.dir.display(), o.output.display());
    crate::present::model_summary(&s, &heading, o.json);
    Ok(())
}

//! `tt eval MODEL DIR`: compare a model's renders with reference images, possibly at novel directions.

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::{bail, Result};
use clap::Args;
use tt_report::btf::evaluate_btf;
use tt_report::eval::evaluate;

use super::job_error::job_error;
use super::options::{interp, InterpArg};
use crate::progress::Bars;

/// `tt eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Model file.
    pub model: PathBuf,
    /// Folder of reference images (manifest.csv or angles in names; no full grid needed), or a Bonn `.btf` file.
    pub dir: PathBuf,
    /// Hemisphere interpolation (see `tt render`).
    #[arg(long, value_enum, ignore_case = true)]
    pub interp: Option<InterpArg>,
    /// For a `.btf` file: compare only N of its samples, evenly spaced (default: all of them).
    #[arg(long, value_name = "N")]
    pub samples: Option<std::num::NonZeroUsize>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Evaluates and prints the per-image and overall errors.
pub fn run(a: &EvalArgs, bars: &Bars, memory: MemoryBudget) -> Result<()> {
    let s = if tt_io::btf::is_btf(&a.dir) {
        evaluate_btf(&a.model, &a.dir, interp(a.interp), a.samples, &memory, bars)
    } else if a.samples.is_some() {
        bail!("--samples applies to a .btf file; {} is a folder (tt eval compares all of its images)", a.dir.display());
    } else {
        evaluate(&a.model, &a.dir, interp(a.interp), &memory, bars)
    };
    let s = s.map_err(job_error)?;
    crate::present::eval(&s, a.json);
    Ok(())
}

//! `tt demo [OUT]`: the whole pipeline on built-in synthetic coins.

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::Result;
use clap::Args;
use tt_report::demo::{demo, DemoJob};

use super::job_error::job_error;
use crate::progress::Bars;

/// `tt demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(default_value = "tt-demo")]
    pub out: PathBuf,
    /// Texels per side of the synthetic coins set.
    #[arg(long, default_value_t = 128)]
    pub res: usize,
    /// A quick configuration (small images, few frames) for tests.
    #[arg(long)]
    pub small: bool,
}

/// Runs the pipeline and prints its summary.
pub fn run(a: &DemoArgs, bars: &Bars, memory: MemoryBudget) -> Result<()> {
    let s = demo(&DemoJob { out: a.out.clone(), res: a.res, small: a.small, memory }, bars).map_err(job_error)?;
    crate::present::demo(&s);
    Ok(())
}

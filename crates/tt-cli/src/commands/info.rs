//! `tt info MODEL`: describe a model file.

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::Result;
use clap::Args;
use tt_report::info::describe;

use super::job_error::job_error;

/// `tt info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Model file, or a Bonn `.btf` file to describe.
    pub model: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Loads the model and prints its description.
pub fn run(a: &InfoArgs, memory: MemoryBudget) -> Result<()> {
    if tt_io::btf::is_btf(&a.model) {
        let file = tt_io::btf::BtfFile::open(&a.model)?;
        crate::present::btf_info(file.info(), &a.model, a.json);
        return Ok(());
    }
    let info = describe(&a.model, &memory).map_err(job_error)?;
    crate::present::info(&info, a.json);
    Ok(())
}

//! `tt view MODEL`: serve the interactive WebGL2 viewer of a model on 127.0.0.1.

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::{bail, Result};
use clap::Args;
use tt_io::model_file::load_model_within;
use tt_view::{open_browser, serve, ViewOptions};

use super::render::SurfaceArg;

/// `tt view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// Model file.
    pub model: PathBuf,
    /// Port on 127.0.0.1 (default: a free one).
    #[arg(long)]
    pub port: Option<u16>,
    /// Open the page in the desktop's browser, when one is found.
    #[arg(long)]
    pub open: bool,
    /// The surface the page starts with.
    #[arg(long, value_enum, default_value_t = SurfaceArg::Plane)]
    pub surface: SurfaceArg,
    /// Texture repeats over the surface the page starts with.
    #[arg(long, default_value_t = 1.0)]
    pub tile: f64,
}

/// Loads the model, serves the page until the process is stopped, and prints its address.
pub fn run(a: &ViewArgs, memory: MemoryBudget) -> Result<()> {
    if !(a.tile.is_finite() && a.tile > 0.0) {
        bail!("must be a positive number (--tile {})", a.tile);
    }
    let lm = load_model_within(&a.model, &memory)?;
    let opts = ViewOptions { port: a.port, ..Default::default() };
    let server = serve(lm.model, &opts).map_err(|e| anyhow::anyhow!("{e} ({})", a.model.display()))?;
    let surface = match a.surface {
        SurfaceArg::Plane => "plane",
        SurfaceArg::Sphere => "sphere",
        SurfaceArg::Cylinder => "cylinder",
    };
    let url = format!("{}?surface={surface}&tile={}", server.url(), a.tile);
    let opened = a.open && open_browser(&url);
    crate::present::view(&url, a.open, opened);
    server.wait();
    Ok(())
}

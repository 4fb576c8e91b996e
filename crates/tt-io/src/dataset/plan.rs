//! A folder checked and probed before any pixel is decoded: what [`super::load`] and [`super::cache::build`] share.

use std::path::Path;

use tt_core::{ImageFormat, ValueEncoding};

use super::decode::probe_all;
use super::error::{corrupt, DatasetError};
use super::grid::{grid, scan};
use super::types::{Grid, ImageInfo};
use crate::budget::MemoryBudget;

/// A folder checked and probed, not yet decoded: what [`load`] and [`cache::build`] share.
pub(crate) struct Plan {
    /// The (light × view) grid.
    pub grid: Grid,
    /// The images' common header.
    pub info: ImageInfo,
    /// Values per image.
    pub texels: usize,
    /// Files seen but not used.
    pub ignored: usize,
}

/// Discovery ([`scan`]), the grid check ([`grid`]) and a header-only probe of every image, before any pixel is
/// decoded; `linearize` of float images is refused here.
pub(crate) fn plan(dir: &Path, linearize: bool, budget: &MemoryBudget) -> Result<Plan, DatasetError> {
    let scan = scan(dir)?;
    let grid = grid(&scan)?;
    let info = probe_all(&grid.files, budget)?;
    if linearize && info.encoding == ValueEncoding::Float {
        let file = grid.files.first().cloned().unwrap_or_default();
        return Err(DatasetError::LinearizeFloat { file });
    }
    let texels = info
        .width
        .checked_mul(info.height)
        .and_then(|p| p.checked_mul(info.channels))
        .ok_or_else(|| corrupt(grid.files.first().map_or(dir, |f| f.as_path()))("image size overflows".into()))?;
    Ok(Plan { grid, info, texels, ignored: scan.ignored })
}

/// The model's image format for images of `info`.
pub(crate) fn image_format(info: &ImageInfo, linearize: bool) -> ImageFormat {
    ImageFormat {
        width: info.width,
        height: info.height,
        channels: info.channels,
        encoding: info.encoding,
        linearized: linearize,
    }
}

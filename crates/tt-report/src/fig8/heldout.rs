//! The held-out folder of a report: images at novel directions, read in the input's stored encoding.

use std::path::Path;
use tt_io::budget::MemoryBudget;
use tt_render::Interp;

use tt_core::{Direction, TensorTexture};
use tt_io::dataset;

use crate::error::{ReportError, Result};

/// The held-out references: each image with its directions, in the input's stored encoding.
pub(super) struct Reference {
    pub(super) view: Direction,
    pub(super) light: Direction,
    pub(super) values: Vec<f32>,
}

/// A folder of held-out images at novel directions for the report's held-out columns, how both methods blend
/// there, and the budget its images are decoded under.
#[derive(Debug, Clone, Copy)]
pub struct Heldout<'a> {
    /// The folder.
    pub dir: &'a Path,
    /// The hemisphere interpolation of both methods ([`super::HELDOUT_INTERP`] unless the user chose).
    pub interp: Interp,
    /// What each image's decoder may allocate.
    pub budget: &'a MemoryBudget,
}

/// Reads a held-out folder, checking each image against the model's geometry.
pub(super) fn read_heldout(dir: &Path, input: &TensorTexture, budget: &MemoryBudget) -> Result<Vec<Reference>> {
    let scan = dataset::scan(dir)?;
    if scan.samples.is_empty() {
        return Err(ReportError::NoReferences { dir: dir.to_path_buf() });
    }
    let f = input.format;
    let mut refs = Vec::with_capacity(scan.samples.len());
    for s in &scan.samples {
        let (info, values) = dataset::read_image(&s.path, false, budget)?;
        if (info.width, info.height, info.channels) != (f.width, f.height, f.channels) {
            return Err(ReportError::ReferenceSize {
                file: s.path.clone(),
                got: (info.width, info.height, info.channels),
                model: (f.width, f.height, f.channels),
            });
        }
        refs.push(Reference { view: s.view, light: s.light, values });
    }
    Ok(refs)
}

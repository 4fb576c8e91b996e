//! The held-out folder of a report: images at novel directions, read in the input's stored encoding.

use std::path::Path;

use tt_core::{Direction, TensorTexture};
use tt_io::dataset;

use crate::error::{ReportError, Result};

/// The held-out references: each image with its directions, in the input's stored encoding.
pub(super) struct Reference {
    pub(super) view: Direction,
    pub(super) light: Direction,
    pub(super) values: Vec<f32>,
}

/// Reads a held-out folder, checking each image against the model's geometry.
pub(super) fn read_heldout(dir: &Path, input: &TensorTexture) -> Result<Vec<Reference>> {
    let scan = dataset::scan(dir)?;
    if scan.samples.is_empty() {
        return Err(ReportError::NoReferences { dir: dir.to_path_buf() });
    }
    let f = input.format;
    let mut refs = Vec::with_capacity(scan.samples.len());
    for s in &scan.samples {
        let (info, values) = dataset::read_image(&s.path, false)?;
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

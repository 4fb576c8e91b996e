//! The description of a model file (`tt info`).

use std::path::{Path, PathBuf};

use tt_core::ImageFormat;
use tt_io::budget::MemoryBudget;
use tt_io::model_file::load_model_within;

use crate::error::Result;
use crate::metrics::{basis_dtype, compression, model_rms_unit};

/// One mode of a described model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeInfo {
    /// The mode's name.
    pub name: String,
    /// Its sample directions I_n.
    pub directions: usize,
    /// Its rank R_n.
    pub rank: usize,
    /// Its singular values, largest first.
    pub sigma: Vec<f64>,
    /// For a joint mode (PCA), the modes it merges with their direction counts; empty otherwise.
    pub merges: Vec<(String, usize)>,
}

/// A model file's description (`tt info`).
#[derive(Debug, Clone)]
pub struct ModelInfo {
    /// The file.
    pub file: PathBuf,
    /// Its size in bytes.
    pub file_bytes: u64,
    /// Its format version.
    pub format_version: u32,
    /// The program that wrote it.
    pub tool_version: String,
    /// Where its data came from, when known.
    pub source: Option<String>,
    /// The images' geometry and encoding.
    pub format: ImageFormat,
    /// Basis vectors per texel.
    pub basis: usize,
    /// `f16` or `f32`.
    pub basis_dtype: &'static str,
    /// Images represented.
    pub images: usize,
    /// The paper's compression.
    pub compression: f64,
    /// Relative error, eq. (3).
    pub rel_error: f64,
    /// Its bound, eq. (4).
    pub error_bound: f64,
    /// RMS error on the images' scale.
    pub rms: f64,
    /// HOOI sweeps of the fit.
    pub iterations: usize,
    /// `tensortextures`, or `pca` for a model of one joint mode.
    pub method: &'static str,
    /// The modes, in stored order.
    pub modes: Vec<ModeInfo>,
    /// The colour space recorded at fit time (`None` for files written before it was recorded).
    pub colour_space: Option<String>,
}

/// Loads (under `budget`), validates and describes a model file.
pub fn describe(path: &Path, budget: &MemoryBudget) -> Result<ModelInfo> {
    let lm = load_model_within(path, budget)?;
    let m = &lm.model;
    let c = compression(m);
    Ok(ModelInfo {
        file: path.to_path_buf(),
        file_bytes: lm.file_size,
        format_version: lm.format_version,
        tool_version: lm.meta.tool_version.clone(),
        source: lm.meta.source.clone(),
        format: m.format,
        basis: c.basis,
        basis_dtype: basis_dtype(m),
        images: c.images,
        compression: c.ratio,
        rel_error: m.stats.rel_error(),
        error_bound: m.stats.rel_error_bound(),
        rms: model_rms_unit(m) * m.format.encoding.scale(),
        iterations: m.stats.iterations,
        method: if m.is_pca() { "pca" } else { "tensortextures" },
        colour_space: lm.meta.extra.iter().find(|(k, _)| k == tt_io::colour::COLOUR_SPACE_KEY).map(|(_, v)| v.clone()),
        modes: m
            .modes
            .iter()
            .map(|md| ModeInfo {
                name: md.name.clone(),
                directions: md.samples(),
                rank: md.rank(),
                sigma: md.sigma.clone(),
                merges: md.merges.iter().map(|x| (x.name.clone(), x.directions.len())).collect(),
            })
            .collect(),
    })
}

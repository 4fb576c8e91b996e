//! What a fit or a compression reports ([`ModelSummary`]), with its stages' seconds and its ranks.

use std::path::{Path, PathBuf};

use tt_core::TensorTexture;
use tt_io::model_file::ModelHead;

use crate::fig8::Fig8Report;
use crate::metrics::{basis_precision, compression_of, dtype_name, psnr, raw_bytes_of};

/// Seconds of the stages of a fit or compression.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageSeconds {
    /// Decoding the images (`fit` only).
    pub load: Option<f64>,
    /// Grams, N-mode SVD and HOOI.
    pub decompose: f64,
    /// The basis product, eq. (7) (`fit` only).
    pub basis: Option<f64>,
    /// Of `decompose`, the first Gram pass and N-mode SVD (streamed fits only).
    pub grams: Option<f64>,
    /// Thread-seconds spent decoding blocks within the passes (streamed fits only).
    pub decode_threads: Option<f64>,
}

/// One mode's rank.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeRank {
    /// The mode's name.
    pub name: String,
    /// Its rank R_n.
    pub rank: usize,
    /// Its sample count I_n (directions).
    pub samples: usize,
}

/// What a fit or a compression produced.
#[derive(Debug, Clone)]
pub struct ModelSummary {
    /// Ranks per mode, in the model's mode order.
    pub ranks: Vec<ModeRank>,
    /// Basis vectors per texel.
    pub basis: usize,
    /// Images represented.
    pub images: usize,
    /// The paper's compression, 1 − basis / images.
    pub compression: f64,
    /// Relative error, eq. (3).
    pub rel_error: f64,
    /// Its bound from the discarded singular values, eq. (4).
    pub error_bound: f64,
    /// RMS error on the images' scale.
    pub rms: f64,
    /// The images' scale (255 for 8-bit, 65535 for 16-bit, 1 for float).
    pub scale: f64,
    /// PSNR in dB (peak: the scale).
    pub psnr: f64,
    /// True when the fit ran in linear light.
    pub linearized: bool,
    /// HOOI sweeps.
    pub iterations: usize,
    /// Wall-clock seconds of the whole job.
    pub seconds: f64,
    /// Seconds per stage.
    pub timings: StageSeconds,
    /// The written model file.
    pub model: PathBuf,
    /// Its size in bytes.
    pub model_bytes: u64,
    /// Bytes of the raw samples at their stored depth.
    pub raw_bytes: u64,
    /// `f16` or `f32`.
    pub basis_dtype: &'static str,
    /// Files in the folder without angles (`fit` only).
    pub ignored_files: Option<usize>,
    /// How the fit read data it did not decode into memory whole (e.g. a `.btf` file streamed block by block).
    pub data_path: Option<String>,
    /// The Fig. 8 comparison (`compress` with a report folder).
    pub report: Option<Fig8Report>,
}

impl ModelSummary {
    /// The rank of the mode `name` (0 when the model has no such mode).
    pub fn rank(&self, name: &str) -> usize {
        self.ranks.iter().find(|m| m.name == name).map_or(0, |m| m.rank)
    }

    pub(crate) fn of(model: &TensorTexture, out: &Path, seconds: f64, timings: StageSeconds) -> Self {
        let precision = basis_precision(model);
        let head = ModelHead { format: model.format, modes: &model.modes, stats: model.stats, precision };
        Self::of_head(&head, out, seconds, timings)
    }

    /// The summary of the model saved at `out` with `head`: everything but its basis values, which it does not read.
    pub(crate) fn of_head(head: &ModelHead<'_>, out: &Path, seconds: f64, timings: StageSeconds) -> Self {
        let c = compression_of(head.modes);
        let f = &head.format;
        let rms_unit = head.stats.rms(f.texels() * c.images);
        let scale = f.encoding.scale();
        Self {
            ranks: head
                .modes
                .iter()
                .map(|m| ModeRank { name: m.name.clone(), rank: m.rank(), samples: m.samples() })
                .collect(),
            basis: c.basis,
            images: c.images,
            compression: c.ratio,
            rel_error: head.stats.rel_error(),
            error_bound: head.stats.rel_error_bound(),
            rms: rms_unit * scale,
            scale,
            psnr: psnr(rms_unit),
            linearized: f.linearized,
            iterations: head.stats.iterations,
            seconds,
            timings,
            model: out.to_path_buf(),
            model_bytes: std::fs::metadata(out).map(|m| m.len()).unwrap_or(0),
            raw_bytes: raw_bytes_of(f, c.images),
            basis_dtype: dtype_name(head.precision),
            ignored_files: None,
            data_path: None,
            report: None,
        }
    }
}

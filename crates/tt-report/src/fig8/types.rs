//! The comparison's rows ([`Fig8Row`]), its methods and held-out figures, and the written report.

use std::path::PathBuf;

/// The compared methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The multilinear model at an (illumination, view) rank pair.
    TensorTextures,
    /// PCA of the images with as many eigentextures as the TensorTexture has basis vectors.
    Pca,
}

impl Method {
    /// The name in the table.
    pub fn name(self) -> &'static str {
        match self {
            Method::TensorTextures => "TensorTextures",
            Method::Pca => "PCA",
        }
    }
}

/// Figures against held-out images at novel directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOut {
    /// RMS error on the images' scale, over all held-out values.
    pub rms: f64,
    /// The PSNR of that RMS in dB.
    pub psnr: f64,
    /// The mean SSIM over the held-out images.
    pub ssim: f64,
    /// The mean ꟻLIP over the held-out images.
    pub flip: f64,
}

/// One row of the comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fig8Row {
    /// The method.
    pub method: Method,
    /// (illumination, view) ranks; `None` for PCA.
    pub ranks: Option<(usize, usize)>,
    /// Basis vectors.
    pub basis: usize,
    /// The paper's compression, 1 − basis / images.
    pub compression: f64,
    /// Bytes of the model's tensors ([`tt_bytes`](super::tt_bytes), [`pca_bytes`](super::pca_bytes)).
    pub bytes: u64,
    /// RMS error on the images' scale, over all samples.
    pub rms: f64,
    /// The mean SSIM over the [`TRAINING_SUBSET`](super::TRAINING_SUBSET) samples, against the input model's images.
    pub ssim: f64,
    /// The mean ꟻLIP over the same samples.
    pub flip: f64,
    /// The figures at the held-out directions, when a held-out folder was given.
    pub heldout: Option<HeldOut>,
}

/// A written report.
#[derive(Debug, Clone)]
pub struct Fig8Report {
    /// The report folder.
    pub dir: PathBuf,
    /// The table, TensorTextures and PCA alternating by basis size.
    pub rows: Vec<Fig8Row>,
}

//! Evaluating a model against reference images, which may lie at novel (held-out) directions: each image is
//! rendered at its (view, light) pair (eq. 8) and compared in the model's stored encoding: RMS and PSNR on the
//! stored values, SSIM and ꟻLIP on the images as displayed ([`crate::metrics::Rgb8`]).

use std::path::{Path, PathBuf};

use tt_core::ImageFormat;
use tt_io::budget::MemoryBudget;
use tt_io::dataset;
use tt_io::model_file::load_model_within;
use tt_render::{Interp, Renderer};

use crate::error::{ReportError, Result};
use crate::metrics::{mean, perceptual, psnr, relative_rms, rms, squared_error, squared_norm};
use crate::progress::Progress;
use crate::stored::to_stored;

/// One reference image's result.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalImage {
    /// The reference file.
    pub file: PathBuf,
    /// Its path relative to the evaluated folder.
    pub name: String,
    /// RMS error on the images' scale.
    pub rms: f64,
    /// PSNR in dB.
    pub psnr: f64,
    /// SSIM ([`crate::metrics::ssim`]; 1 for a perfect render).
    pub ssim: f64,
    /// Mean ꟻLIP ([`crate::metrics::flip`]; 0 for a perfect render).
    pub flip: f64,
}

/// An evaluation's result.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalSummary {
    /// RMS error over all values of all images, on the images' scale.
    pub rms: f64,
    /// The PSNR of that RMS in dB.
    pub psnr: f64,
    /// The mean of the images' SSIM.
    pub ssim: f64,
    /// The mean of the images' mean ꟻLIP.
    pub flip: f64,
    /// The relative RMS error ‖d − d̂‖ / ‖d‖ over all reference values: meaningful whatever the data's range
    /// (HDR radiance included, where PSNR's peak of 1.0 is arbitrary).
    pub rel_rms: f64,
    /// The interpolation used.
    pub interp: Interp,
    /// The images' scale (255 for 8-bit).
    pub scale: f64,
    /// Per image, in the folder's order.
    pub images: Vec<EvalImage>,
}

/// The running sums of an evaluation, image by image, in the model's stored encoding (scale `scale`).
pub(crate) struct Tally {
    format: ImageFormat,
    scale: f64,
    /// Σ (d − d̂)², Σ d² and the count of values over the images so far.
    sum_sq: f64,
    ref_sq: f64,
    count: usize,
    images: Vec<EvalImage>,
}

impl Tally {
    /// An empty tally for images of `format`, compared in its stored encoding.
    pub(crate) fn new(format: ImageFormat) -> Self {
        Self { format, scale: format.encoding.scale(), sum_sq: 0.0, ref_sq: 0.0, count: 0, images: Vec::new() }
    }

    /// Adds one rendered image `out` against its `reference`.
    pub(crate) fn add(&mut self, file: &Path, name: String, out: &[f32], reference: &[f32]) {
        let se = squared_error(out, reference);
        self.sum_sq += se;
        self.ref_sq += squared_norm(reference);
        self.count += out.len();
        let rms_unit = rms(se, out.len());
        let p = perceptual(reference, out, &self.format);
        self.images.push(EvalImage {
            file: file.to_path_buf(),
            name,
            rms: rms_unit * self.scale,
            psnr: psnr(rms_unit),
            ssim: p.ssim,
            flip: p.flip,
        });
    }

    /// The overall figures.
    pub(crate) fn summary(self, interp: Interp) -> EvalSummary {
        let rms_unit = rms(self.sum_sq, self.count);
        EvalSummary {
            rms: rms_unit * self.scale,
            psnr: psnr(rms_unit),
            ssim: mean(self.images.iter().map(|i| i.ssim)),
            flip: mean(self.images.iter().map(|i| i.flip)),
            rel_rms: relative_rms(self.sum_sq, self.ref_sq),
            interp,
            scale: self.scale,
            images: self.images,
        }
    }
}

/// Renders `model` at each reference image's directions and compares; the model and the images are read under
/// `budget`.
pub fn evaluate(
    model: &Path,
    dir: &Path,
    interp: Interp,
    budget: &MemoryBudget,
    progress: &dyn Progress,
) -> Result<EvalSummary> {
    let lm = load_model_within(model, budget)?;
    let model = &lm.model;
    let scan = dataset::scan(dir)?;
    if scan.samples.is_empty() {
        return Err(ReportError::NoReferences { dir: dir.to_path_buf() });
    }
    let r = Renderer::new(model, interp)?;
    let fmt = model.format;
    progress.begin("eval", Some(scan.samples.len()));
    let result = (|| -> Result<EvalSummary> {
        let mut tally = Tally::new(fmt);
        let mut out = vec![0f32; fmt.texels()];
        for (k, s) in scan.samples.iter().enumerate() {
            let (info, reference) = dataset::read_image(&s.path, false, budget)?;
            if (info.width, info.height, info.channels) != (fmt.width, fmt.height, fmt.channels) {
                return Err(ReportError::ReferenceSize {
                    file: s.path.clone(),
                    got: (info.width, info.height, info.channels),
                    model: (fmt.width, fmt.height, fmt.channels),
                });
            }
            r.render_plane_into(s.view, s.light, &mut out)?;
            to_stored(model, &mut out);
            let name = s.path.strip_prefix(dir).unwrap_or(&s.path).display().to_string();
            tally.add(&s.path, name, &out, &reference);
            progress.count(k + 1, scan.samples.len());
        }
        Ok(tally.summary(interp))
    })();
    progress.end();
    result
}

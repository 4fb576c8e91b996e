//! BTF image folders into the data tensor D (paper §3, eq. 5: texels × illuminations × views).
//!
//! A BTF measurement is a folder of rectified images, one per (view, light) pair. This module
//!
//! 1. **discovers** the images ([`scan`]): a `manifest.csv` at the top of the folder wins when present (columns
//!    `file,theta_v,phi_v,theta_l,phi_l`, degrees, paths relative to the manifest); otherwise the folder is searched
//!    recursively (paths sorted) and the angles are read from each file *stem* ([`parse_angles_from_name`]): the
//!    tokens `tv`, `pv`, `tl`, `pl` (any case) followed by digits, e.g. UBO2003
//!    `tv030_pv030/00008 tl000 pl000 tv030 pv030.jpg` or UTIA `tl000_pl000_tv000_pv000.png`;
//! 2. **validates** the set before any pixel is decoded ([`grid`], [`probe_image`]): the full (view × light) grid
//!    exactly once, one size, channel count and encoding for all images;
//! 3. **decodes** the images in parallel (rayon) straight into the image slices of a [`DataTensor`] with factor
//!    dims `[lights, views]`: image `(il, iv)` is the contiguous run at flat index `il·V + iv` ([`load`]).
//!
//! Formats: JPEG and PNG (8/16-bit grey, grey-alpha, RGB, RGBA) through the `image` crate, samples scaled to
//! `[0, 1]`; OpenEXR (half/float `R,G,B[,A]`, CIE `X,Y,Z` converted to linear sRGB ([`crate::colour`]), or
//! luminance-only `Y`) through the `exr` crate, values as stored.
//! Alpha is dropped: grey(-alpha) gives 1 channel, RGB(A) gives 3. With `linearize`, 8/16-bit samples are decoded
//! from sRGB to linear (IEC 61966-2-1); for OpenEXR, which is linear already, `linearize` is an **error**
//! ([`DatasetError::LinearizeFloat`]) so that a wrong flag is never silently ignored.
//!
//! Directions: φ is normalised to `[0°, 360°)`; θ must lie in `[0°, 90°)`; θ = 0 is one direction whatever φ the
//! name gives (so `tv000 pv000` and `tv000 pv090` under the same light are a duplicate pair). Directions are
//! compared after rounding to 1e-6° and sorted by (θ, φ).

pub mod cache;
mod decode;
mod error;
mod files;
mod grid;
mod manifest;
mod names;
mod plan;
mod types;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use tt_core::{DataTensor, Direction, ImageFormat};

pub use decode::{probe_image, read_image, read_image_into};
pub use error::{DatasetError, Location};
pub use grid::{grid, scan, IMAGE_EXTENSIONS};
pub use manifest::{MANIFEST_COLUMNS, MANIFEST_NAME};
pub use names::parse_angles_from_name;

use plan::{image_format, plan, Plan};
pub use types::{Grid, ImageInfo, Sample, Scan};

use crate::budget::{BudgetError, MemoryBudget};

/// Options of [`load`].
#[derive(Clone, Copy, Default)]
pub struct LoadOptions<'a> {
    /// Decode 8/16-bit samples from sRGB to linear before fitting. An error for OpenEXR datasets.
    pub linearize: bool,
    /// Called as `progress(done, total)` after each decoded image, from the decoding threads (so `done` values
    /// may arrive slightly out of order).
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
    /// What the data tensor and each image's decoder may allocate (the default: the machine's available memory).
    pub budget: MemoryBudget,
}

impl fmt::Debug for LoadOptions<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LoadOptions")
            .field("linearize", &self.linearize)
            .field("progress", &self.progress.map(|_| "Fn(done, total)"))
            .field("budget", &self.budget)
            .finish()
    }
}

/// A loaded BTF: the data tensor and the directions of its factor modes.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// D with texels `width·height·channels` and factor dims `[lights.len(), views.len()]` (mode order
    /// [`Dataset::MODES`]).
    pub tensor: DataTensor,
    /// The sorted unique light directions (rows of the illumination mode).
    pub lights: Vec<Direction>,
    /// The sorted unique view directions (rows of the view mode).
    pub views: Vec<Direction>,
    /// The images' geometry and encoding.
    pub format: ImageFormat,
    /// The image file of each flat index `il·V + iv`.
    pub files: Vec<PathBuf>,
    /// Files seen but not used (see [`Scan::ignored`]).
    pub ignored: usize,
    /// What the values are (OpenEXR X, Y, Z channels are converted to linear sRGB on reading).
    pub colour_space: crate::colour::ColourSpace,
}

impl Dataset {
    /// The names of the tensor's factor modes, in its order: illumination (the rows of `lights`), then view.
    pub const MODES: [&'static str; 2] = [tt_core::mode::ILLUM, tt_core::mode::VIEW];
}

/// Loads a BTF folder into the data tensor D (texels × lights × views; paper §3).
///
/// Discovery ([`scan`]), grid check ([`grid`]) and a header-only probe of every image (sizes, channels, encodings)
/// all run before any pixel is decoded; then the images are decoded in parallel, each straight into its slice of
/// the tensor (flat index `il·V + iv`). NaN/Inf in an EXR aborts with [`DatasetError::NonFinite`].
pub fn load(dir: &Path, opts: &LoadOptions) -> Result<Dataset, DatasetError> {
    let Plan { grid: Grid { lights, views, files }, info, texels, ignored } = plan(dir, opts.linearize, &opts.budget)?;
    let first = files.first().map_or(dir, |f| f.as_path());
    check_tensor(&opts.budget, first, &info, files.len())?;
    let mut tensor = DataTensor::zeros(texels, &[lights.len(), views.len()])?;
    let total = files.len();
    let done = AtomicUsize::new(0);
    tensor.as_mut_slice().par_chunks_mut(texels).zip(files.par_iter()).try_for_each(|(chunk, file)| {
        read_image_into(file, &info, opts.linearize, &opts.budget, chunk)?;
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(cb) = opts.progress {
            cb(d, total);
        }
        Ok::<(), DatasetError>(())
    })?;
    let format = image_format(&info, opts.linearize);
    let colour_space = decode::colour_space(files.first(), &info, opts.linearize);
    Ok(Dataset { tensor, lights, views, format, files, ignored, colour_space })
}

/// Bytes of the data tensor of `images` images of `info` (f32 values), saturating.
pub fn tensor_bytes(info: &ImageInfo, images: usize) -> u64 {
    (info.texels() as u64).saturating_mul(images as u64).saturating_mul(4)
}

/// Checks that loading `images` images of `info` (the first being `first`) fits `budget`, before allocating.
pub fn check_tensor(budget: &MemoryBudget, first: &Path, info: &ImageInfo, images: usize) -> Result<(), BudgetError> {
    budget
        .check(tensor_bytes(info, images), || format!("the data tensor of {images} images of {info} (first {first:?})"))
}

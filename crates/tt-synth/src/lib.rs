//! # tt-synth: a procedural BTF that behaves like a measured one
//!
//! TensorTextures (Vasilescu & Terzopoulos 2004) learns from rectified photographs of a surface under many view
//! and light directions. This crate manufactures such data without a gantry: a periodic heightfield with real
//! mesostructure (embossed coins on a basket weave, rows of corn kernels, or glossy lacquered tiles) and per-texel
//! albedo and gloss, ray-cast under an orthographic camera with shadow rays, so the images show the effects the
//! model has to capture — parallax, self-occlusion, cast shadows, and spatially varying highlights.
//!
//! - [`Synth`]: the surface, built once from [`SynthOptions`]; [`Synth::render`] gives one rectified sample image
//!   and [`Synth::tensor`] the whole data tensor D (illum × view, eq. 5 of the paper) in memory.
//! - [`paper_directions`], [`bonn_directions`], [`read_direction_file`]: direction sets.
//! - [`write_set`]: a folder of images (UBO2003, UTIA or plain names, `manifest.csv`) plus held-out pairs.
//!
//! Images are in texture coordinates: image column `c` is x = (c + ½)/N, image row `r` is y = 1 − (r + ½)/N
//! (row 0 is the top, texture +y points up the image), φ is counter-clockwise from +x. A light at φ = 0 therefore
//! casts shadows to the left of raised features, a light at φ = 90° casts them downward in the image.
//!
//! Values come in two [`Radiance`] kinds. [`Radiance::Display`] (the default, and what PNG and JPEG files hold) is
//! display-encoded RGB in [0, 1], like a camera's images: the linear radiance passes a soft highlight shoulder
//! (identity up to 0.8, then approaching 1) and the sRGB transfer curve ([`tt_io::write::srgb_encode`]).
//! [`Radiance::Linear`] (what EXR files hold) is the linear radiance itself, unclipped, with the specular lobe at
//! twice its display gain: a white Lambertian texel facing the light is 1, and the glossy presets' specular peaks
//! reach several times that (about 6 for coins, 3 for corn, and about 25 for the much sharper lacquer).
//!
//! ```
//! use tt_core::Direction;
//! use tt_synth::{Preset, Synth, SynthOptions};
//!
//! let synth = Synth::new(SynthOptions { preset: Preset::Coins, res: 16, seed: 7 }).unwrap();
//! let view = Direction::from_degrees(30.0, 0.0).unwrap();
//! let light = Direction::from_degrees(45.0, 90.0).unwrap();
//! let img = synth.render(view, light);
//! assert_eq!(img.len(), 16 * 16 * 3);
//! assert!(img.iter().all(|v| (0.0..=1.0).contains(v)));
//! // The same options always give the same image.
//! let again = Synth::new(SynthOptions { preset: Preset::Coins, res: 16, seed: 7 }).unwrap();
//! assert_eq!(again.render(view, light), img);
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use std::path::PathBuf;

use rayon::prelude::*;
use thiserror::Error;
use tt_core::{DataTensor, Direction};

pub mod dfmf;
mod directions;
mod render;
mod rng;
mod set;
mod surface;

pub use directions::{bonn_directions, paper_directions, read_direction_file};
pub use set::{heldout_pairs, write_set, Naming, WriteOptions, WriteSummary};
pub use surface::Preset;

/// Which values a render produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Radiance {
    /// Tone-mapped (soft shoulder into [0, 1]) and sRGB-encoded: what 8/16-bit PNG and JPEG files hold.
    #[default]
    Display,
    /// Linear radiance, unclipped (highlights above 1): what OpenEXR files hold.
    Linear,
}

impl Radiance {
    /// The kind a file format holds: [`Radiance::Linear`] for OpenEXR, [`Radiance::Display`] otherwise.
    pub fn for_format(format: tt_io::write::ImageFileFormat) -> Self {
        use tt_io::write::ImageFileFormat as F;
        match format {
            F::Exr | F::ExrHalf { .. } => Self::Linear,
            F::Png8 | F::Png16 | F::Jpeg { .. } => Self::Display,
        }
    }
}

/// The seed used when none is given.
pub const DEFAULT_SEED: u64 = 2004;

/// The largest accepted resolution (texels per side).
pub const MAX_RES: usize = 8192;

/// Everything that can go wrong in this crate; file errors name the file (and line, for direction files).
#[derive(Debug, Error)]
pub enum SynthError {
    /// A preset name that is not `coins`, `corn` or `lacquer`.
    #[error("unknown preset {name:?} (expected coins, corn or lacquer)")]
    UnknownPreset {
        /// The name given.
        name: String,
    },
    /// An option is out of range.
    #[error("invalid option `{arg}`: {detail}")]
    Options {
        /// The option at fault.
        arg: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// A direction file line could not be used (`line` 0: the file as a whole).
    #[error("{}:{line}: {detail}", path.display())]
    DirectionFile {
        /// The file.
        path: PathBuf,
        /// The 1-based line number, 0 for the whole file.
        line: usize,
        /// What is wrong.
        detail: String,
    },
    /// A file or folder operation failed.
    #[error("{what} {}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operation that failed.
        what: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// Writing an image or manifest failed.
    #[error(transparent)]
    Write(#[from] tt_io::write::WriteError),
    /// The core rejected a tensor shape (for example an empty direction list).
    #[error(transparent)]
    Core(#[from] tt_core::TtError),
}

/// What to generate: the preset, the resolution (N × N texels over the unit square of texture space) and the
/// seed of the random layout and colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SynthOptions {
    /// The surface.
    pub preset: Preset,
    /// Texels per side, 4..=[`MAX_RES`].
    pub res: usize,
    /// Seed of the procedural layout; the same seed gives bit-identical images.
    pub seed: u64,
}

impl Default for SynthOptions {
    /// Coins at 128 × 128 with [`DEFAULT_SEED`].
    fn default() -> Self {
        Self { preset: Preset::Coins, res: 128, seed: DEFAULT_SEED }
    }
}

/// A generated surface, ready to render under any (view, light) pair.
#[derive(Debug, Clone)]
pub struct Synth {
    opts: SynthOptions,
    surface: surface::Surface,
}

impl Synth {
    /// Generates the heightfield, normals, reflectance and ambient occlusion (once; renders reuse them).
    pub fn new(opts: SynthOptions) -> Result<Self, SynthError> {
        if !(4..=MAX_RES).contains(&opts.res) {
            return Err(SynthError::Options {
                arg: "res",
                detail: format!("{} texels per side (must be 4..={MAX_RES})", opts.res),
            });
        }
        Ok(Self { opts, surface: surface::Surface::generate(opts.preset, opts.res, opts.seed) })
    }

    /// The options this surface was built from.
    pub fn options(&self) -> SynthOptions {
        self.opts
    }

    /// Texels per side N.
    pub fn res(&self) -> usize {
        self.opts.res
    }

    /// Values per image: N·N·3 (RGB interleaved).
    pub fn texels(&self) -> usize {
        self.opts.res * self.opts.res * 3
    }

    /// The largest height, in texture widths (the lowest point is at height 0).
    pub fn max_height(&self) -> f32 {
        self.surface.hmax
    }

    /// The heightfield (texture widths) in image order: `res × res`, row 0 at the top.
    pub fn heightfield(&self) -> Vec<f32> {
        let n = self.opts.res;
        (0..n * n).map(|k| self.surface.height[(n - 1 - k / n) * n + k % n]).collect()
    }

    /// Renders the rectified sample image for a (view, light) pair: `res × res × 3` sRGB-encoded values in [0, 1],
    /// row-major with row 0 at the top. Parallel over rows. Views within 3° of the horizon are clamped to 87°;
    /// lights at or below the horizon leave only the ambient fill.
    pub fn render(&self, view: Direction, light: Direction) -> Vec<f32> {
        self.render_as(view, light, Radiance::Display)
    }

    /// [`Synth::render`] with the chosen kind of values.
    pub fn render_as(&self, view: Direction, light: Direction, radiance: Radiance) -> Vec<f32> {
        let n = self.opts.res;
        let p = self.params(view, light, radiance);
        let mut out = vec![0f32; self.texels()];
        out.par_chunks_mut(3 * n).enumerate().for_each(|(r, line)| self.surface.render_rows(&p, r, line));
        out
    }

    /// Renders one image into `out` on the calling thread (no parallelism; for callers that parallelise over
    /// images). `out` must hold [`Synth::texels`] values.
    pub fn render_into(&self, view: Direction, light: Direction, out: &mut [f32]) -> Result<(), SynthError> {
        self.render_into_as(view, light, Radiance::Display, out)
    }

    /// [`Synth::render_into`] with the chosen kind of values.
    pub fn render_into_as(
        &self,
        view: Direction,
        light: Direction,
        radiance: Radiance,
        out: &mut [f32],
    ) -> Result<(), SynthError> {
        if out.len() != self.texels() {
            return Err(SynthError::Options {
                arg: "out",
                detail: format!("{} values for a {}² RGB image ({} values)", out.len(), self.res(), self.texels()),
            });
        }
        let p = self.params(view, light, radiance);
        self.surface.render_rows(&p, 0, out);
        Ok(())
    }

    /// Renders image row `row` (0 at the top) of the sample image into `out` (`3·res` values) on the calling
    /// thread, as [`Synth::render_into_as`] renders it within the whole image. A row past the image is an error.
    pub fn render_row_into_as(
        &self,
        view: Direction,
        light: Direction,
        radiance: Radiance,
        row: usize,
        out: &mut [f32],
    ) -> Result<(), SynthError> {
        let n = self.res();
        if row >= n || out.len() != 3 * n {
            return Err(SynthError::Options {
                arg: "row",
                detail: format!("row {row} into {} values of a {n}² RGB image ({} per row)", out.len(), 3 * n),
            });
        }
        let p = self.params(view, light, radiance);
        self.surface.render_rows(&p, row, out);
        Ok(())
    }

    fn params(&self, view: Direction, light: Direction, radiance: Radiance) -> render::Params {
        let mut p = render::Params::new(&self.surface, view, light);
        p.linear = radiance == Radiance::Linear;
        p
    }

    /// The data tensor D for every (light, view) pair: factor modes `[lights.len(), views.len()]` (the paper's
    /// I × V order), `texels` = N·N·3, image `i_l·V + i_v` rendered under `lights[i_l]`, `views[i_v]`
    /// (the layout of [`tt_core::tensor`]). Rendered in parallel straight into the tensor.
    ///
    /// Errors when either list is empty.
    pub fn tensor(&self, views: &[Direction], lights: &[Direction]) -> Result<DataTensor, SynthError> {
        self.tensor_as(views, lights, Radiance::Display)
    }

    /// [`Synth::tensor`] with the chosen kind of values.
    pub fn tensor_as(
        &self,
        views: &[Direction],
        lights: &[Direction],
        radiance: Radiance,
    ) -> Result<DataTensor, SynthError> {
        let n = self.opts.res;
        let mut d = DataTensor::zeros(self.texels(), &[lights.len(), views.len()])?;
        let nv = views.len();
        d.as_mut_slice().par_chunks_mut(3 * n).enumerate().for_each(|(c, line)| {
            let (img, row) = (c / n, c % n);
            if let (Some(&l), Some(&v)) = (lights.get(img / nv), views.get(img % nv)) {
                let p = self.params(v, l, radiance);
                self.surface.render_rows(&p, row, line);
            }
        });
        Ok(d)
    }
}

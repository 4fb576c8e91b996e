//! # tt-render: rendering TensorTextures (paper §4, eqs. 8–9)
//!
//! A fitted [`tt_core::TensorTexture`] holds the basis T and the mode matrices Û_illum, Û_view whose rows are the
//! representation vectors of the sampled directions. Rendering a new (view, light) pair needs two steps:
//!
//! 1. [`hemisphere`]: locate each query direction on its mode's triangulated hemisphere (spade Delaunay after a
//!    stereographic projection) and blend the rows of Û at the enclosing samples — barycentrically as in the paper,
//!    or with a smooth natural-neighbour or thin-plate-spline interpolant ([`Interp`], default thin plate);
//! 2. [`render`]: contract the basis, d = T ×₂ lᵀ ×₃ vᵀ (eq. 8), for a plane; or [`surface`]: give every pixel of a
//!    sphere, cylinder or plane its own local directions and texel (eq. 9), with bilinear texel filtering.
//!
//! [`animation`] makes orbits of directions for frame sequences.
//!
//! ```
//! use nalgebra::DMatrix;
//! use tt_core::mode::{ILLUM, VIEW};
//! use tt_core::{Basis, Direction, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
//! use tt_render::{Interp, Renderer};
//!
//! // A full-rank model with identity mode matrices: the basis is the data itself, T[t, i, v] = D[t, i, v].
//! let dirs: Vec<Direction> = [(0.0, 0.0), (45.0, 0.0), (45.0, 120.0), (45.0, 240.0)]
//!     .iter()
//!     .map(|&(t, p)| Direction::from_degrees(t, p).unwrap())
//!     .collect();
//! let (texels, n) = (2 * 2, dirs.len());
//! let value = |t: usize, i: usize, v: usize| (t + 10 * i + 100 * v) as f32;
//! let mut values = Vec::new();
//! for t in 0..texels {
//!     for i in 0..n {
//!         for v in 0..n {
//!             values.push(value(t, i, v));
//!         }
//!     }
//! }
//! let mode = |name: &str| FactorMode {
//!     name: name.into(),
//!     directions: dirs.clone(),
//!     u: DMatrix::identity(n, n),
//!     sigma: vec![1.0; n],
//!     merges: vec![],
//! };
//! let model = TensorTexture {
//!     format: ImageFormat { width: 2, height: 2, channels: 1, encoding: ValueEncoding::Float, linearized: false },
//!     modes: vec![mode(ILLUM), mode(VIEW)],
//!     basis: Basis::from_f32(texels, vec![n, n], values).unwrap(),
//!     stats: FitStats::default(),
//! };
//! let r = Renderer::new(&model, Interp::Barycentric).unwrap();
//! // At sampled directions the render is the sample image (light 2, view 1).
//! let img = r.render_plane(dirs[1], dirs[2]).unwrap();
//! assert_eq!(img, (0..texels).map(|t| value(t, 2, 1)).collect::<Vec<_>>());
//! // Halfway (in the stereographic plane) along an edge of the triangulation it is the average of the two images.
//! let mid = Direction::new(2.0 * (22.5f64.to_radians().tan() / 2.0).atan(), 0.0).unwrap();
//! let img = r.render_plane(mid, dirs[0]).unwrap();
//! assert!((img[3] - 0.5 * (value(3, 0, 0) + value(3, 0, 1))).abs() < 1e-3);
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod animation;
pub mod choose;
pub mod error;
pub mod hemisphere;
pub mod joint;
mod kdtree;
mod pair_sum;
pub mod render;
pub mod surface;

pub use animation::{orbit, sweep};
pub use choose::Resolved;
pub use error::{HemisphereError, RenderError, Result};
pub use hemisphere::{Hemisphere, Hint, Interp, Weights};
pub use joint::{JointParams, Kernel, PairSpace};
pub use render::Renderer;
pub use surface::{render_surface, RenderImage, Surface, SurfaceRender};

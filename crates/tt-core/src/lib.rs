//! # tt-core: the multilinear algebra of TensorTextures
//!
//! This crate implements the numerical core of *TensorTextures: Multilinear Image-Based Rendering*
//! (Vasilescu & Terzopoulos, SIGGRAPH 2004):
//!
//! - [`tensor`]: the data tensor D (texels × factor modes, eq. 5) and its memory layout;
//! - [`unfold`]: mode-n flattening D_(n) (Fig. 2), folding, and the mode-n product `mode_dot` (§2);
//! - [`gram`]: the Gram matrices G_n = D_(n) D_(n)ᵀ, streamed over texel blocks (footnote 3);
//! - [`hosvd`]: the N-mode SVD (eq. 1) from the Grams;
//! - [`hooi`]: truncation refined by alternating least squares, with the exact error (eq. 3) and its bound (eq. 4);
//! - [`factored`]: data stored factorised per channel (a `.btf` file's own factors): its Grams, HOOI and basis
//!   without decoding a texel;
//! - [`basis`]: the TensorTextures basis T = D ×₂ Û_illumᵀ ×₃ Û_viewᵀ (eq. 7);
//! - [`contract`]: the rendering kernel d = T ×₂ lᵀ ×₃ vᵀ (eqs. 8 and 9);
//! - [`dfmf`]: decoding three channels stored as low-rank products (a DFMF `.btf` block) into RGB texel rows;
//! - [`pca`]: the eigentextures baseline (Fig. 8);
//! - [`fit`]: the whole offline stage, and `compress` for stored models;
//! - [`model`]: the fitted TensorTexture (basis, mode matrices, directions);
//! - [`mode`]: the mode names [`mode::ILLUM`] and [`mode::VIEW`], and ranks keyed by name ([`Ranks`]).
//!
//! The view/light pair is the common case, not a special case: every routine takes any number of factor modes.
//! Modes are known by name: ranks are given as `(mode, rank)` pairs and resolved against the modes' names, so the
//! order in which a tensor or a model file stores its modes never changes what a rank means.
//!
//! **Mode indices.** Below the names, a mode index `n` counts the *factor* modes from 0, in the data tensor's order
//! ([`DataTensor::factor_dims`]`[n]`; for a BTF 0 = illumination, 1 = view): the `n` of the Grams, HOOI's factors,
//! `Fit::u[n]`, the basis's ranks and [`TensorTexture::modes`]. The texel mode has no number; it is named, as
//! [`unfold::TensorMode::Texel`] beside [`unfold::TensorMode::Factor`]`(n)` where an operation takes either. Only
//! the paper's equations count the texel mode as mode 1 (so its `×₂` is factor mode 0), and an ndarray view puts
//! it on axis 0 ([`unfold::TensorMode::axis`]).
//!
//! The SIMD kernels (AVX2 with FMA and F16C, AVX-512) are chosen once per process from the CPU ([`Isa::active`]);
//! the `force-scalar` feature makes every routine take its portable path instead, with the same results up to f32
//! rounding.
//!
//! ```
//! use tt_core::{fit::{fit, FitOptions}, mode::{ILLUM, VIEW}, tensor::DataTensor, Ranks};
//! // 64 texels under 4 illuminations × 5 views.
//! let d = DataTensor::from_fn(64, &[4, 5], |t, i| ((t * 7 + i[0] * 3 + i[1] * 11) % 13) as f32 / 13.0).unwrap();
//! let opts = FitOptions { ranks: Ranks::new().with(ILLUM, 2).with(VIEW, 3), ..Default::default() };
//! let f = fit(&d, &[ILLUM, VIEW], &opts).unwrap();
//! assert_eq!(f.basis.ranks(), &[2, 3]);
//! // Eq. (3) never exceeds the eq. (4) bound.
//! assert!(f.stats.error_sq <= f.stats.error_bound_sq * (1.0 + 1e-9));
//! ```
//!
//! ## Your own arrays
//!
//! The data tensor, the basis and the mode matrices convert to and from [`ndarray`] (re-exported as
//! `tt_core::ndarray`) over the same memory. Axes follow the paper: texels first, then the factor modes.
//!
//! ```
//! use tt_core::ndarray::Array3;
//! use tt_core::{fit::{fit, FitOptions}, model::matrix_view, mode::{ILLUM, VIEW}, DataTensor, Ranks};
//! // A stack of 4 × 5 images of 64 texels each, in standard (row-major) layout: [illum, view, texel].
//! let stack = Array3::from_shape_fn((4, 5, 64), |(i, v, t)| ((t * 7 + i * 3 + v * 11) % 13) as f32 / 13.0);
//! let buffer = stack.as_ptr();
//! // As texels × illum × view (a free axis permutation), it is the tensor's own layout: no copy is made.
//! let d = DataTensor::from_array(stack.permuted_axes([2, 0, 1])).unwrap();
//! assert_eq!(d.as_slice().as_ptr(), buffer);
//! assert_eq!(d.view()[[10, 3, 4]], d.get(10, &[3, 4]));
//!
//! let opts = FitOptions { ranks: Ranks::from([(VIEW, 3), (ILLUM, 2)]), ..Default::default() };
//! let f = fit(&d, &[ILLUM, VIEW], &opts).unwrap();
//! // The basis T (eq. 7) as texels × R_illum × R_view, and Û_view (views × R_view), both views without a copy.
//! let t = f.basis.view().unwrap();
//! assert_eq!(t.shape(), &[64, 2, 3]);
//! let u_view = matrix_view(&f.u[1]);
//! assert_eq!(u_view.dim(), (5, 3));
//! assert_eq!(u_view.as_ptr(), f.u[1].as_ptr());
//! ```
#![deny(missing_docs)]

pub mod basis;
mod block;
mod buffer;
pub mod contract;
pub mod dfmf;
pub mod direction;
pub mod eig;
pub mod error;
pub mod factored;
pub mod fit;
pub mod gram;
pub mod hooi;
pub mod hosvd;
pub(crate) mod kernels;
pub mod mode;
pub mod model;
pub mod pca;
pub mod source;
pub mod tensor;
pub mod tuning;
pub mod unfold;

pub use basis::BasisSink;
pub use direction::Direction;
pub use error::{Result, TtError};
pub use factored::{FactoredSource, TexelFactors};
pub use kernels::Isa;
pub use mode::Ranks;
pub use model::{Basis, BasisValues, FactorMode, FitStats, ImageFormat, MergedMode, TensorTexture, ValueEncoding};
/// The ndarray version the array conversions use.
pub use ndarray;
pub use source::{BlockSource, Source, TexelBlocks};
pub use tensor::DataTensor;
#[doc(hidden)]
pub use tuning::Tuning;

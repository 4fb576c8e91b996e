//! # tt-core: the multilinear algebra of TensorTextures
//!
//! This crate implements the numerical core of *TensorTextures: Multilinear Image-Based Rendering*
//! (Vasilescu & Terzopoulos, SIGGRAPH 2004):
//!
//! - [`tensor`]: the data tensor D (texels × factor modes, eq. 5) and its layout;
//! - [`unfold`]: mode-n flattening D_(n), folding, and the mode-n product `mode_dot` (§2);
//! - [`contract`]: the eq. (8)/(9) rendering kernel d = T ×₂ lᵀ ×₃ vᵀ;
//! - [`model`]: the fitted TensorTexture (basis, mode matrices, directions).
//!
//! The view/light pair is the common case, not a special case: every routine takes any number of factor modes.
//!
//! ```
//! use tt_core::tensor::DataTensor;
//! // 4 texels, 2 illuminations, 3 views.
//! let d = DataTensor::from_fn(4, &[2, 3], |t, idx| (t + idx[0] * 10 + idx[1] * 100) as f32).unwrap();
//! assert_eq!(d.get(3, &[1, 2]), 213.0);
//! ```
#![deny(missing_docs)]

pub mod contract;
pub mod direction;
pub mod error;
pub mod model;
pub mod tensor;

pub use direction::Direction;
pub use error::{Result, TtError};
pub use model::{Basis, BasisValues, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
pub use tensor::DataTensor;

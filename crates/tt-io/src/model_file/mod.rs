//! The model file: a fitted [`TensorTexture`](tt_core::TensorTexture) in the
//! [safetensors](https://github.com/huggingface/safetensors) format, loaded through a memory map and validated
//! before use.
//!
//! The layout, the metadata entries and the checksum are described in [`spec`]; [`save_model`] writes the file and
//! [`load_model`] reads and validates it.
//!
//! # Safety of the memory map
//!
//! [`load_model`] maps the file read-only and the loaded basis may keep borrowing the mapping. This assumes the
//! file is not modified (truncated or rewritten in place) while a model loaded from it is alive, as with any
//! memory-mapped file. [`save_model`] never rewrites a file in place: it writes a temporary file in the target
//! folder and renames it over the target, so saving over a mapped model is safe.

mod checksum;
mod error;
mod header;
mod load;
mod pages;
mod save;
pub mod spec;
mod types;

pub use error::ModelFileError;
pub use load::{load_model, load_model_within};
pub use pages::BasisPages;
pub use save::{save_model, BasisPrecision, ModelHead, ModelWriter};
pub use spec::{FORMAT_TAG, FORMAT_VERSION, META_ROOM};
pub use types::{LoadedModel, ModelMeta};

//! The model file: a fitted [`TensorTexture`] in the [safetensors](https://github.com/huggingface/safetensors)
//! format, loaded through a memory map and validated before use.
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
mod save;
pub mod spec;

use tt_core::TensorTexture;

pub use error::ModelFileError;
pub use load::{load_model, load_model_within};
pub use save::{save_model, BasisPrecision, ModelHead, ModelWriter};
pub use spec::{FORMAT_TAG, FORMAT_VERSION, META_ROOM};

/// Descriptive metadata stored with a model, next to what [`TensorTexture`] itself holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelMeta {
    /// Version of the program that wrote the file (for example `tt 0.1.0`).
    pub tool_version: String,
    /// Where the data came from (for example the input folder), when known.
    pub source: Option<String>,
    /// Free-form extra entries (for example fit seconds or RMS error), stored as `x.KEY`. Keys must be unique;
    /// [`load_model`] returns them sorted by key.
    pub extra: Vec<(String, String)>,
}

/// A model read by [`load_model`].
#[derive(Debug, Clone)]
pub struct LoadedModel {
    /// The model; its basis borrows the file's memory map when the stored values are aligned (always, for files
    /// written by [`save_model`] on little-endian machines).
    pub model: TensorTexture,
    /// The descriptive metadata.
    pub meta: ModelMeta,
    /// Size of the file in bytes.
    pub file_size: u64,
    /// The file's format version (currently always [`FORMAT_VERSION`]).
    pub format_version: u32,
    /// True when the basis borrows the memory map (no copy); false when it was copied because its data was not
    /// aligned for its dtype in the file (or on big-endian machines).
    pub basis_mapped: bool,
    /// The mapped basis's pages (when `basis_mapped`), which a reader of a basis larger than its memory budget drops
    /// window by window after use ([`BasisPages::release`]): mapped pages count in the process's memory.
    pub pages: Option<BasisPages>,
}

/// The memory-mapped pages of a loaded model's basis.
#[derive(Clone)]
pub struct BasisPages {
    pub(super) map: std::sync::Arc<memmap2::Mmap>,
    /// Offset of the basis in the map.
    pub(super) offset: usize,
    /// Bytes per texel (`per_texel` values).
    pub(super) texel_bytes: usize,
    pub(super) texels: usize,
}

impl std::fmt::Debug for BasisPages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BasisPages({} texels of {} bytes)", self.texels, self.texel_bytes)
    }
}

impl BasisPages {
    /// Drops the resident pages of texels `t0..t1` of the basis (clamped to the basis); they are read from the
    /// file again when next touched, so the values never change.
    pub fn release(&self, t0: usize, t1: usize) {
        let (t0, t1) = (t0.min(self.texels), t1.min(self.texels));
        if t0 < t1 {
            load::drop_pages(&self.map, self.offset + t0 * self.texel_bytes, (t1 - t0) * self.texel_bytes);
        }
    }
}

//! What [`load_model`](super::load_model) returns: the model with its descriptive metadata ([`ModelMeta`], which
//! [`save_model`](super::save_model) writes too).

use tt_core::TensorTexture;

use super::pages::BasisPages;

/// Descriptive metadata stored with a model, next to what [`TensorTexture`] itself holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelMeta {
    /// Version of the program that wrote the file (for example `tt 0.1.0`).
    pub tool_version: String,
    /// Where the data came from (for example the input folder), when known.
    pub source: Option<String>,
    /// Free-form extra entries (for example fit seconds or RMS error), stored as `x.KEY`. Keys must be unique;
    /// [`load_model`](super::load_model) returns them sorted by key.
    pub extra: Vec<(String, String)>,
}

/// A model read by [`load_model`](super::load_model).
#[derive(Debug, Clone)]
pub struct LoadedModel {
    /// The model; its basis borrows the file's memory map when the stored values are aligned (always, for files
    /// written by [`save_model`](super::save_model) on little-endian machines).
    pub model: TensorTexture,
    /// The descriptive metadata.
    pub meta: ModelMeta,
    /// Size of the file in bytes.
    pub file_size: u64,
    /// The file's format version (currently always [`FORMAT_VERSION`](super::spec::FORMAT_VERSION)).
    pub format_version: u32,
    /// True when the basis borrows the memory map (no copy); false when it was copied because its data was not
    /// aligned for its dtype in the file (or on big-endian machines).
    pub basis_mapped: bool,
    /// The mapped basis's pages (when `basis_mapped`), which a reader of a basis larger than its memory budget drops
    /// window by window after use ([`BasisPages::release`]): mapped pages count in the process's memory.
    pub pages: Option<BasisPages>,
}

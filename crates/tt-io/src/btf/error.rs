//! The `.btf` reader's errors.

use std::path::PathBuf;

use tt_core::TtError;

/// Everything that can go wrong reading a `.btf` file; each variant names the file and, where it applies, the
/// header or payload field at fault.
#[derive(thiserror::Error, Debug)]
pub enum BtfError {
    /// The file could not be opened, read or memory-mapped.
    #[error("cannot {what} {path:?}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not start with a known Bonn signature.
    #[error("{path:?}: signature {found:?} is not a Bonn BTF signature (known: {known})")]
    Signature {
        /// The file.
        path: PathBuf,
        /// The first bytes of the file, as text.
        found: String,
        /// The known signatures.
        known: String,
    },
    /// A valid field whose value (a format, version, colour model or scalar size) this reader does not support.
    #[error("{path:?}: {field}: {detail}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// The value and what is supported.
        detail: String,
    },
    /// A field that contradicts the file or another field.
    #[error("{path:?}: {field}: {detail}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// The file ends before a field's bytes.
    #[error("{path:?}: {field} needs bytes {start}..{end} but the file has {len} bytes")]
    Short {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// First byte of the field.
        start: u64,
        /// One past its last byte.
        end: u64,
        /// The file's length.
        len: u64,
    },
    /// A block request outside the data, or a core error.
    #[error("{path:?}: {source}")]
    Core {
        /// The file.
        path: PathBuf,
        /// The core's error.
        source: TtError,
    },
}

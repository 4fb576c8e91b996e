//! The writers' error ([`WriteError`]), naming the destination.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Everything that can go wrong while writing a file. Every variant names the destination path.
#[derive(Debug, Error)]
pub enum WriteError {
    /// An I/O operation failed (creating, writing, syncing or renaming the file).
    #[error("cannot write {path}: {what}: {source}")]
    Io {
        /// The destination file.
        path: PathBuf,
        /// The step that failed.
        what: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The destination's parent folder does not exist (it is not created).
    #[error("cannot write {path}: the folder {parent} does not exist")]
    MissingParent {
        /// The destination file.
        path: PathBuf,
        /// The missing folder.
        parent: PathBuf,
    },
    /// The encoder rejected the data.
    #[error("cannot encode {path}: {detail}")]
    Encode {
        /// The destination file.
        path: PathBuf,
        /// The encoder's message.
        detail: String,
    },
    /// The values do not match the stated image shape.
    #[error("cannot write {path}: {detail}")]
    Shape {
        /// The destination file.
        path: PathBuf,
        /// What is inconsistent, with the sizes involved.
        detail: String,
    },
}

impl WriteError {
    pub(super) fn io(path: &Path, what: &'static str, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), what, source }
    }
    pub(super) fn encode(path: &Path, detail: impl std::fmt::Display) -> Self {
        Self::Encode { path: path.to_path_buf(), detail: detail.to_string() }
    }
    pub(super) fn shape(path: &Path, detail: String) -> Self {
        Self::Shape { path: path.to_path_buf(), detail }
    }
}

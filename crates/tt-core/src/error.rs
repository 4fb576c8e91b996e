//! Typed errors of the core.

use thiserror::Error;

/// Everything that can go wrong in the core's API. Each variant names the argument at fault.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TtError {
    /// A shape argument is inconsistent with the data it describes.
    #[error("shape mismatch in `{arg}`: {detail}")]
    Shape {
        /// The argument at fault.
        arg: &'static str,
        /// What is wrong, with the sizes involved.
        detail: String,
    },
    /// A mode has size 0, or a tensor has no factor mode.
    #[error("empty mode in `{arg}`: {detail}")]
    EmptyMode {
        /// The argument at fault.
        arg: &'static str,
        /// Which mode.
        detail: String,
    },
    /// A requested rank is 0 or larger than its mode's size.
    #[error("invalid rank for mode {mode} ({name}): {rank} (must be 1..={max})")]
    Rank {
        /// Factor-mode index (0 = first factor mode).
        mode: usize,
        /// The mode's name (for example `illum` or `view`).
        name: String,
        /// The rank asked for.
        rank: usize,
        /// The mode's size, the largest valid rank.
        max: usize,
    },
    /// A rank or mode was asked for by a name that none of the factor modes has.
    #[error("no factor mode is named `{name}` (the modes are: {})", known.join(", "))]
    UnknownMode {
        /// The name asked for.
        name: String,
        /// The names of the factor modes, in storage order.
        known: Vec<String>,
    },
    /// A mode name was given twice (two ranks for one mode, or two modes with one name).
    #[error("factor mode `{name}` is named twice")]
    DuplicateMode {
        /// The repeated name.
        name: String,
    },
    /// Data holds NaN or Inf.
    #[error("non-finite value in `{arg}`: {count} NaN/Inf entries (first at flat index {first})")]
    NonFinite {
        /// The argument at fault.
        arg: &'static str,
        /// How many entries are not finite.
        count: usize,
        /// Flat index of the first one.
        first: usize,
    },
    /// An argument is out of its valid range.
    #[error("invalid argument `{arg}`: {detail}")]
    Invalid {
        /// The argument at fault.
        arg: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// A streamed source ([`crate::source::TexelBlocks`]) could not deliver a texel block.
    #[error("reading {what}: {detail}")]
    Read {
        /// What was being read (for a file, its path).
        what: String,
        /// What went wrong.
        detail: String,
    },
    /// The system could not start a helper thread (for example the basis writer of
    /// [`crate::basis::tensortextures_basis_into`]).
    #[error("cannot start {what}: {detail}")]
    Thread {
        /// The thread's job.
        what: &'static str,
        /// The system's error.
        detail: String,
    },
    /// A numerical routine failed (for example an eigensolver that did not converge).
    #[error("numerical failure in {what}: {detail}")]
    Numerical {
        /// The routine.
        what: &'static str,
        /// What happened.
        detail: String,
    },
}

/// The core's result type.
pub type Result<T, E = TtError> = std::result::Result<T, E>;

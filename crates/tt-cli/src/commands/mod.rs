//! The subcommands, one file each: its clap arguments beside its `run`, which checks the arguments, calls one
//! `tt_report` job and hands the summary to [`crate::present`]. What several commands share lives in its own files:
//! the clap options (`options`), the checks and parsers of arguments (`args`), and the errors' wording
//! (`job_error`).

mod args;
pub mod compress;
pub mod demo;
pub mod eval;
pub mod fit;
pub mod info;
mod job_error;
mod options;
pub mod render;
pub mod synth;
pub mod view;

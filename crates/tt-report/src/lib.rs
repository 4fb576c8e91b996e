//! TensorTextures jobs and figures: the work behind each `tt` subcommand, as library functions that return typed
//! summaries, plus the Fig. 8 comparison with PCA (Vasilescu & Terzopoulos 2004) and the small measures they share
//! (RMS, PSNR, the paper's compression figure).
//!
//! Each job takes an options struct and a [`Progress`] observer and returns a summary; nothing here prints.
//! The `tt` binary parses arguments into these structs and presents the summaries as text or JSON.
//!
//! ```
//! use tt_report::{metrics, synth, NoProgress};
//!
//! // A tiny synthetic set, fitted at full rank: the model reproduces its images up to float rounding.
//! let dir = tempfile::tempdir()?;
//! let mut job = synth::SynthJob::new(tt_synth::Preset::Coins, dir.path().join("set"));
//! job.res = 6;
//! synth::synth_set(&job, &NoProgress)?;
//! let fit = tt_report::fit::FitJob::new(dir.path().join("set"), dir.path().join("m.safetensors"));
//! let s = tt_report::fit::fit_folder(&fit, &NoProgress)?;
//! assert_eq!(s.basis, 21 * 37);
//! assert!(s.rel_error < 1e-3);
//! assert_eq!(metrics::psnr(0.1), 20.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod btf;
pub mod compress;
pub mod demo;
pub mod error;
pub mod eval;
pub mod fig8;
pub mod fit;
pub mod info;
pub mod json;
pub mod metrics;
pub mod pca;
pub mod plot;
pub mod progress;
pub mod render;
pub mod stored;
pub mod summary_json;
pub mod synth;

pub use error::{ReportError, Result};
pub use progress::{NoProgress, Progress};

pub use tt_core::mode::{ILLUM, VIEW};

/// The tool's version string, stored in model files.
pub const TOOL_VERSION: &str = concat!("tt ", env!("CARGO_PKG_VERSION"));

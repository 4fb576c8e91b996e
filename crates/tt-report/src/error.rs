//! The jobs' error type: the workspace crates' errors, and the checks the jobs make themselves.

use std::path::PathBuf;

/// A job's result.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Why a job failed. Every variant names the file, folder or mode at fault.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A decomposition failed.
    #[error(transparent)]
    Core(#[from] tt_core::TtError),
    /// An image folder could not be read.
    #[error(transparent)]
    Dataset(#[from] tt_io::dataset::DatasetError),
    /// A model file could not be read or written.
    #[error(transparent)]
    ModelFile(#[from] tt_io::model_file::ModelFileError),
    /// An output file could not be written.
    #[error(transparent)]
    Write(#[from] tt_io::write::WriteError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] tt_render::RenderError),
    /// An exposure that cannot apply to this model or output.
    #[error("{detail} (--exposure)")]
    Exposure {
        /// What is wrong.
        detail: String,
    },
    /// A fit of a folder would not fit the memory budget (or the folder is not a dataset).
    #[error(transparent)]
    FitBudget(#[from] tt_io::fit_plan::FitBudgetError),
    /// The on-disk cache of a streamed folder fit could not be written or read.
    #[error(transparent)]
    Cache(#[from] tt_io::dataset::cache::CacheError),
    /// A job needs more memory than the budget.
    #[error(transparent)]
    Budget(#[from] tt_io::budget::BudgetError),
    /// A `.btf` file could not be read.
    #[error(transparent)]
    Btf(#[from] tt_io::btf::BtfError),
    /// `--linearize` was asked of a `.btf` file.
    #[error("--linearize applies to 8/16-bit sRGB images; a .btf file holds linear float values ({})", path.display())]
    BtfLinearize {
        /// The file.
        path: std::path::PathBuf,
    },
    /// Writing a synthetic set failed.
    #[error(transparent)]
    Synth(#[from] tt_synth::SynthError),
    /// A folder could not be created.
    #[error("cannot create the {what} folder ({}): {source}", path.display())]
    CreateDir {
        /// What the folder is for (`report`, `demo`, ...).
        what: &'static str,
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A rank of zero was asked for.
    #[error("rank must be at least 1 (mode {mode})")]
    RankZero {
        /// The mode.
        mode: String,
    },
    /// A rank above what the data or model holds was asked for.
    #[error("rank {rank} is larger than {limit} (mode {mode})")]
    RankTooLarge {
        /// The mode.
        mode: String,
        /// The rank asked for.
        rank: usize,
        /// What bounds it, in words (`the 21 light directions of the data`).
        limit: String,
    },
    /// A rank was given for a mode the data or model does not have.
    #[error("no mode named {mode} (the modes are {modes})")]
    UnknownMode {
        /// The name asked for.
        mode: String,
        /// The modes there are, comma-separated.
        modes: String,
    },
    /// `compress` needs a view × light model.
    #[error("the model needs exactly the modes illum and view ({})", path.display())]
    Modes {
        /// The model file.
        path: PathBuf,
    },
    /// An evaluation folder holds no images.
    #[error("no reference images found ({})", dir.display())]
    NoReferences {
        /// The folder.
        dir: PathBuf,
    },
    /// A reference image does not match the model's geometry.
    #[error(
        "reference image is {}×{}×{} but the model renders {}×{}×{} ({})",
        got.0, got.1, got.2, model.0, model.1, model.2, file.display()
    )]
    ReferenceSize {
        /// The reference file.
        file: PathBuf,
        /// Its width, height, channels.
        got: (usize, usize, usize),
        /// The model's width, height, channels.
        model: (usize, usize, usize),
    },
}

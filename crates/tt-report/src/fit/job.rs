//! A fit's options ([`FitJob`]).

use std::path::PathBuf;

use tt_core::hooi::HooiOptions;
use tt_io::budget::MemoryBudget;

/// `fit_folder`'s options.
#[derive(Debug, Clone)]
pub struct FitJob {
    /// Folder of rectified images (manifest.csv, or angles in the file names).
    pub dir: PathBuf,
    /// Output model file.
    pub output: PathBuf,
    /// Ranks by mode name ([`ILLUM`](crate::ILLUM), [`VIEW`](crate::VIEW)); a mode not named keeps its full rank.
    pub ranks: Vec<(String, usize)>,
    /// HOOI's stopping rule.
    pub hooi: HooiOptions,
    /// Convert sRGB-encoded 8/16-bit images to linear light before fitting.
    pub linearize: bool,
    /// Store the basis in half precision.
    pub f16: bool,
    /// The folder of the on-disk cache when the data does not fit the memory budget (`None`: the output's folder).
    pub cache_dir: Option<PathBuf>,
    /// Record the fit's wall-clock seconds in the model file (`x.fit_seconds`). Off by default, so that the same
    /// inputs and options give a byte-identical file; the summary's
    /// [`ModelSummary::seconds`](super::summary::ModelSummary::seconds) holds the time.
    pub record_time: bool,
    /// What the fit may hold in memory (`tt --memory`); it chooses the fit's path. The default is the machine's
    /// available memory when the job is made.
    pub memory: MemoryBudget,
}

impl FitJob {
    /// A full-rank f32 fit with HOOI's default stopping rule.
    pub fn new(dir: impl Into<PathBuf>, output: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            output: output.into(),
            ranks: Vec::new(),
            hooi: HooiOptions::default(),
            linearize: false,
            f16: false,
            cache_dir: None,
            record_time: false,
            memory: MemoryBudget::default(),
        }
    }
}

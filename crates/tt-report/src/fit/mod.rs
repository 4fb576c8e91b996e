//! Fitting a folder of images (§3): the jobs' options (`job`) and the summaries `tt fit` and `tt compress` report
//! (`summary`), the ranks by mode name (`ranks`), the stages' messages (`stages`), and the fit paths in their own
//! files: the choice of path ([`folder`]), the data tensor in memory (`memory`), the on-disk cache (`cached`), the
//! basis streamed into the model file that every path ends with ([`streamed`], also behind the `.btf` fit of
//! [`crate::btf`]), and saving a model held whole (`save`).

mod cached;
pub mod folder;
mod job;
mod memory;
mod ranks;
pub(crate) mod save;
mod stages;
pub mod streamed;
mod summary;

pub use folder::{cache_dir, fit_folder, fit_folder_with};
pub use job::FitJob;
pub(crate) use ranks::data_ranks;
pub use ranks::ranks_by_name;
pub(crate) use save::finish_folder_fit;
pub(crate) use stages::{ended, stage_message};
pub(crate) use streamed::Timed;
pub use streamed::{fit_to_file, StreamedFit};
pub use summary::{ModeRank, ModelSummary, StageSeconds};

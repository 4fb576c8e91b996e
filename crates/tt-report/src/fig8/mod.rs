//! The Fig. 8 comparison: TensorTextures at several rank pairs against PCA with the same number of basis images,
//! computed from a stored model alone (the model's basis stands in for the data it represents), and written as a
//! report folder (`report.md`, `table.md`, `table.json`, `sheet.png`, `spectra.png`).
//!
//! Every image of the comparison is a contraction of the input model's basis T (`texels × R_illum·R_view`):
//! - the input's sample (l, v) uses w = u_l ⊗ u_v, the rows of its mode matrices;
//! - TensorTextures at ranks (r_i, r_v) uses w = (u_l Û_i Û_iᵀ) ⊗ (u_v Û_v Û_vᵀ), with Û_n the HOOI factors of T
//!   (eq. 3), which is what the compressed model `U_n Û_n`, `T ×_n Û_nᵀ` renders;
//! - PCA with k eigentextures uses w = V_k c, with c = V_kᵀ x the image's coefficients in the image Gram's
//!   eigenvectors V ([`tt_core::pca::Pca::weights`]).
//!
//! At a novel direction, TensorTextures blends the mode rows (paper §4) and PCA blends the sampled coefficient
//! vectors ([`pca_coefficients`]) with the same interpolation weights over the sampled pairs.
//!
//! The files: the experiment ([`table`]: the rows of the comparison), the rows' types (`types`), the comparison's
//! design (`design`: rank pairs, training subset, model sizes), the held-out folder it reads (`heldout`), the
//! sheet's sample and pictures ([`sheet`]), and the report's writers ([`write`](mod@write): Markdown, JSON,
//! the folder).

mod design;
mod heldout;
pub mod sheet;
pub mod table;
mod types;
pub mod write;

pub use design::{pca_bytes, rank_pairs, training_subset, tt_bytes, HELDOUT_INTERP, TRAINING_SUBSET};
pub use heldout::Heldout;
pub use sheet::{sample_images, Sample};
pub use table::{fig8_table, pca_coefficients};
pub use types::{Fig8Report, Fig8Row, HeldOut, Method};
pub use write::{table_json, table_markdown, write_report};

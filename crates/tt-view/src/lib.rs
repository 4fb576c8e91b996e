//! # tt-view: an interactive TensorTexture viewer in the browser (`tt view`)
//!
//! [`serve`] binds 127.0.0.1 (a free port unless one is given) and serves a WebGL2 page embedded in the binary
//! together with the model it was started with. The page uploads the basis T as half-float array textures
//! ([`layout`]) and evaluates eq. (8), `d = Σ_ij T[t, i, j] W_ij` (W = l ⊗ v for a separable interpolant), per
//! pixel in a fragment shader, on the same scene as `tt render --surface` (`tt_render::surface`): an orthographic
//! camera, a plane, sphere or cylinder, bilinear texel filtering, and eq. (9)'s per-pixel local directions on
//! curved surfaces.
//!
//! The interpolant is `tt render`'s default, resolved on the model file as `tt_render::Renderer::resolve` resolves
//! [`tt_render::Interp::Auto`] ([`layout::resolve`]; [`ViewOptions::interp`] picks another), and carried to the
//! model the page views (a HOOI reduction, a PCA's two-mode form: the same sampled directions) with
//! `tt_render::Renderer::with_resolved`. When it is separable, the plane's representation vectors l, v come from
//! the server per frame and curved surfaces sample each mode's interpolant baked onto a fine grid of the
//! stereographic plane ([`layout`]). When it is the joint (view, light) interpolant, which has no per-mode vectors,
//! the plane's contraction weights W come from the server per frame, and curved surfaces sample a per-frame table
//! of W over the surface's own (u, v), computed by the server for the current view and light ([`table`]).
//!
//! A model too large for the browser (texture layers, texture size, [`ViewOptions::max_basis_bytes`]) is reduced
//! with `tt_core::fit::compress` (HOOI) to the largest ranks that fit, and the page says so.
//!
//! A PCA model (one joint `illum*view` mode) is shown in the exact two-mode form of its coefficients ([`pca`]):
//! the same page and shader, the same pictures as `tt render` of the PCA model.
//!
//! ```
//! use nalgebra::DMatrix;
//! use tt_core::{Basis, Direction, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
//!
//! let dirs: Vec<Direction> = [(0.0, 0.0), (45.0, 0.0), (45.0, 120.0), (45.0, 240.0)]
//!     .iter()
//!     .map(|&(t, p)| Direction::from_degrees(t, p).unwrap())
//!     .collect();
//! let mode = |name: &str| FactorMode {
//!     name: name.into(),
//!     directions: dirs.clone(),
//!     u: DMatrix::identity(4, 4),
//!     sigma: vec![1.0; 4],
//!     merges: vec![],
//! };
//! let model = TensorTexture {
//!     format: ImageFormat { width: 2, height: 2, channels: 1, encoding: ValueEncoding::Float, linearized: false },
//!     modes: vec![mode("illum"), mode("view")],
//!     basis: Basis::from_f32(4, vec![4, 4], vec![0.5; 64]).unwrap(),
//!     stats: FitStats::default(),
//! };
//! let server = tt_view::serve(model, &tt_view::ViewOptions::default()).unwrap();
//! assert!(server.url().starts_with("http://127.0.0.1:"));
//! server.stop();
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod error;
pub mod layout;
pub mod pca;
pub mod server;
pub mod table;

pub use error::{Result, ViewError};
pub use server::{serve, Server};
use tt_render::Interp;

/// How to serve the viewer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ViewOptions {
    /// The port on 127.0.0.1; `None` picks a free one.
    pub port: Option<u16>,
    /// The most bytes of half-float basis sent to the browser; larger models are reduced (HOOI) to fit.
    pub max_basis_bytes: usize,
    /// The interpolant shown, resolved on the model as `tt render --interp` resolves it ([`layout::resolve`]).
    pub interp: Interp,
}

impl Default for ViewOptions {
    /// A free port, a 512 MiB basis cap and `tt render`'s default interpolant.
    fn default() -> Self {
        Self { port: None, max_basis_bytes: 512 << 20, interp: Interp::default() }
    }
}

/// Tries to open `url` in the desktop's browser (`xdg-open`, `sensible-browser`, `open`); returns whether a
/// launcher was started. Never an error: without a browser the URL printed by the caller is the way in.
pub fn open_browser(url: &str) -> bool {
    use std::process::{Command, Stdio};
    ["xdg-open", "sensible-browser", "open"].iter().any(|cmd| {
        Command::new(cmd).arg(url).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::null()).spawn().is_ok()
    })
}

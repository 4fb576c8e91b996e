//! Typed errors of the renderer.

use thiserror::Error;
use tt_core::TtError;

/// Why a set of sampled directions cannot be triangulated into a [`crate::Hemisphere`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HemisphereError {
    /// Fewer than three directions: no triangle can be formed.
    #[error("a hemisphere needs at least 3 sampled directions, got {count}")]
    TooFew {
        /// How many directions were given.
        count: usize,
    },
    /// A direction is not finite or not above the surface (θ outside `[0°, 90°)`).
    #[error(
        "sampled direction {index} is invalid: θ={theta_deg}°, φ={phi_deg}° (θ must be a finite angle in [0°, 90°))"
    )]
    InvalidDirection {
        /// Index of the direction in the given list.
        index: usize,
        /// Its θ in degrees.
        theta_deg: f64,
        /// Its φ in degrees.
        phi_deg: f64,
    },
    /// Two directions coincide (to within 1e-9 rad).
    #[error("sampled directions {first} and {second} coincide (θ={theta_deg:.6}°, φ={phi_deg:.6}°)")]
    Duplicate {
        /// The earlier index.
        first: usize,
        /// The later index.
        second: usize,
        /// θ of the shared direction, degrees.
        theta_deg: f64,
        /// φ of the shared direction, degrees.
        phi_deg: f64,
    },
    /// All directions project onto one line of the stereographic plane: they lie on one circle through the
    /// projection pole, for example one vertical great circle (a single φ and its opposite), so no triangle exists.
    #[error(
        "all {count} sampled directions lie on one line after stereographic projection (for example all on one \
         vertical great circle φ = const / φ + 180°): they span no triangle"
    )]
    Collinear {
        /// How many directions were given.
        count: usize,
    },
    /// The triangulation library rejected a point.
    #[error("cannot triangulate sampled direction {index}: {detail}")]
    Triangulation {
        /// Index of the direction.
        index: usize,
        /// The library's reason.
        detail: String,
    },
    /// The thin-plate-spline system is singular (numerically degenerate sample set).
    #[error("the thin-plate-spline interpolation system of {count} directions is singular")]
    Singular {
        /// How many directions were given.
        count: usize,
    },
}

/// Everything that can go wrong when rendering.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RenderError {
    /// The model lacks a factor mode the renderer needs.
    #[error("the model has no factor mode named `{name}` (it has: {available})")]
    MissingMode {
        /// The mode looked for (`illum` or `view`).
        name: &'static str,
        /// The names the model does have, comma-separated.
        available: String,
    },
    /// The view/light renderer handles models with exactly the two modes `illum` and `view`.
    #[error(
        "the view/light renderer needs exactly 2 factor modes (illum, view), the model has {count}; contract \
         other models with explicit coefficient vectors through tt_core::contract::contract"
    )]
    UnsupportedModes {
        /// How many factor modes the model has.
        count: usize,
    },
    /// A mode's sampled directions cannot be triangulated.
    #[error("cannot build the hemisphere of mode `{mode}`: {source}")]
    Hemisphere {
        /// The mode's name.
        mode: String,
        /// Why.
        #[source]
        source: HemisphereError,
    },
    /// An argument is out of range.
    #[error("invalid argument `{arg}`: {detail}")]
    Invalid {
        /// The argument at fault.
        arg: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// A name (interpolant, surface) is not known.
    #[error("unknown {what} `{value}` (expected one of: {expected})")]
    UnknownName {
        /// What kind of name.
        what: &'static str,
        /// The name given.
        value: String,
        /// The accepted names.
        expected: &'static str,
    },
    /// An error from the core (model validation, contraction shapes).
    #[error(transparent)]
    Core(#[from] TtError),
}

/// The renderer's result type.
pub type Result<T, E = RenderError> = std::result::Result<T, E>;

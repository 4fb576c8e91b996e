//! Hemisphere lookup: from a query direction to interpolation weights over the sampled directions (paper §4).
//!
//! The paper renders a novel direction with the representation vector obtained by blending, with "homogeneous
//! barycentric coordinates", the rows of Û at the three sampled directions whose triangle of the hemisphere
//! triangulation holds the query. Here:
//!
//! - Every direction is mapped by the **stereographic projection** from the south pole,
//!   `(x, y, z) ↦ (x/(1+z), y/(1+z))`, which sends the upper hemisphere into the unit disk. The projection maps
//!   circles to circles, so the planar Delaunay triangulation ([`spade`]) of the projected points is the spherical
//!   Delaunay triangulation of the directions (Bonn's btflib uses the same map).
//! - [`Interp::Barycentric`] computes the barycentric coordinates of the query **in the stereographic plane** (the
//!   standard reading of the paper's "homogeneous barycentric coordinates" of a triangle).
//! - [`Interp::NaturalNeighbor`] uses Sibson's natural-neighbour coordinates of that plane (spade's
//!   [`spade::NaturalNeighbor`]), smooth except at the samples.
//! - [`Interp::ThinPlate`] uses the cardinal functions of a thin-plate-spline RBF interpolant on the unit vectors,
//!   φ(r) = r² ln r with a linear polynomial term in (1, x, y, z); [`Interp::PositiveThinPlate`] keeps only their
//!   positive parts, renormalised.
//! - [`Interp::Auto`] (the default) picks one of barycentric, natural neighbour and thin plate per factor mode by
//!   leave-one-out cross-validation on the model's own coefficients ([`Hemisphere::choose`]): smooth data gets
//!   the spline, data whose spline overshoots (sharp highlights on HDR radiance) the convex blends.
//!
//! Conventions shared by every interpolant:
//! - A query at a sampled direction (bit-identical angles) returns that sample alone with weight exactly 1.
//! - θ ≥ [`MAX_THETA`] is clamped to [`MAX_THETA`] (just below 90°) keeping the azimuth; a non-finite query is
//!   treated as the normal (θ = 0).
//! - A query outside the convex hull of the projected samples (beyond the outermost ring) is moved to the
//!   **nearest point of the hull boundary** in the stereographic plane. Barycentric and natural-neighbour lookups then
//!   return the two end points of that hull edge with linear weights (one point when the nearest point is a hull
//!   vertex); the thin-plate spline is evaluated at the moved point.
//!
//! The files: the interpolants' names ([`Interp`]), the stereographic plane and its triangle geometry
//! ([`plane`]), the grid of triangles behind the barycentric lookup (`grid`), the thin-plate system (`tps`), and
//! the leave-one-out choice of [`Interp::Auto`] (`loo`); the triangulated [`Hemisphere`] and its lookups
//! (`triangulation`), and the weights they return (`weights`).

#[cfg(test)]
mod fixtures;
mod grid;
mod interp;
mod loo;
pub mod plane;
mod tps;
mod triangulation;
mod weights;

pub use interp::Interp;
pub use plane::{clamped_unit, inverse_stereographic, stereographic, MAX_THETA};
pub use triangulation::{Hemisphere, Hint};
pub(crate) use weights::representation_into;
pub use weights::Weights;

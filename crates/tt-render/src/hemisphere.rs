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

use std::f64::consts::FRAC_PI_2;
use std::str::FromStr;

use nalgebra::{DMatrix, Matrix2};
use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, HasPosition, Point2, PositionInTriangulation, Triangulation};
use tt_core::{Direction, FactorMode};

use crate::error::{HemisphereError, RenderError};

/// The largest θ used in a lookup (90° − 1e-6 rad); larger query angles are clamped to it.
pub const MAX_THETA: f64 = FRAC_PI_2 - 1e-6;

/// Two sampled directions closer than this (as unit vectors, in radians) are duplicates.
const DUPLICATE_TOL: f64 = 1e-9;

/// Interpolation weights over the sampled directions: `(sample index, weight)` pairs.
///
/// For [`Interp::Barycentric`] there are at most 3 entries, all ≥ 0, summing to 1; natural-neighbour weights are
/// also ≥ 0 and sum to 1 but may have more entries; thin-plate weights cover every sample, sum to 1 and may be
/// negative.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Weights(pub Vec<(usize, f64)>);

impl Weights {
    /// The `(index, weight)` pairs.
    pub fn entries(&self) -> &[(usize, f64)] {
        &self.0
    }

    /// The sample indices with a weight.
    pub fn indices(&self) -> Vec<usize> {
        self.0.iter().map(|&(i, _)| i).collect()
    }

    /// Σ weights.
    pub fn sum(&self) -> f64 {
        self.0.iter().map(|&(_, w)| w).sum()
    }

    /// The weight of sample `index` (0 when absent).
    pub fn weight_of(&self, index: usize) -> f64 {
        self.0.iter().filter(|&&(i, _)| i == index).map(|&(_, w)| w).sum()
    }
}

/// Which interpolant turns a query direction into weights over the sampled directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Interp {
    /// The paper's convex blend of the three vertices of the Delaunay triangle holding the query (C⁰).
    Barycentric,
    /// Sibson natural-neighbour coordinates in the stereographic plane (C¹ except at the samples).
    NaturalNeighbor,
    /// Thin-plate-spline RBF cardinal functions on the unit vectors (C¹, smooth); weights may be negative.
    ThinPlate,
    /// A choice per factor mode among barycentric, natural neighbour and thin plate, made by leave-one-out
    /// cross-validation on the model's own coefficients ([`Hemisphere::choose`]; no images needed): each interior
    /// sample's representation vector is predicted from the others, and the interpolant with the least
    /// σ²-weighted error wins. Resolved by [`crate::Renderer::new`]; a bare [`Hemisphere`] lookup, which has no
    /// coefficients to score, uses the thin plate. The default (docs/interpolation.md has the measurements).
    #[default]
    Auto,
    /// The thin-plate cardinal functions with their negative lobes cut off and the rest renormalised to sum 1:
    /// a convex blend (weights ≥ 0) that is still exact at the samples.
    PositiveThinPlate,
    /// The joint (view, light) interpolant over the sampled pairs in half-vector space ([`crate::joint`]), its
    /// parameters chosen by cross-validation on the model ([`crate::choose`]). Not separable: resolved by
    /// [`crate::Renderer`]; a bare [`Hemisphere`] lookup, which sees one mode only, uses the thin plate.
    HalfVector,
}

impl Interp {
    /// Every interpolant, in the order of the docs' tables.
    pub const ALL: &'static [Interp] = &[
        Interp::Barycentric,
        Interp::NaturalNeighbor,
        Interp::ThinPlate,
        Interp::PositiveThinPlate,
        Interp::HalfVector,
        Interp::Auto,
    ];

    /// The interpolants [`Interp::Auto`] chooses from.
    pub const AUTO_CANDIDATES: &'static [Interp] = &[Interp::Barycentric, Interp::NaturalNeighbor, Interp::ThinPlate];

    /// The canonical name (`barycentric`, `natural`, `tps`), as accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            Interp::Barycentric => "barycentric",
            Interp::NaturalNeighbor => "natural",
            Interp::ThinPlate => "tps",
            Interp::PositiveThinPlate => "tps-positive",
            Interp::HalfVector => "halfvector",
            Interp::Auto => "auto",
        }
    }
}

impl std::fmt::Display for Interp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Interp {
    type Err = RenderError;

    /// Accepts `barycentric` (`bary`), `natural` (`nn`, `sibson`), `rbf` / `tps` (`thinplate`), case-insensitive.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "barycentric" | "bary" => Ok(Interp::Barycentric),
            "natural" | "nn" | "sibson" | "natural-neighbor" | "natural-neighbour" => Ok(Interp::NaturalNeighbor),
            "rbf" | "tps" | "thinplate" | "thin-plate" => Ok(Interp::ThinPlate),
            "tps-positive" | "tps+" => Ok(Interp::PositiveThinPlate),
            "halfvector" | "half-vector" | "joint" => Ok(Interp::HalfVector),
            "auto" | "loo" => Ok(Interp::Auto),
            _ => Err(RenderError::UnknownName {
                what: "interpolant",
                value: s.to_string(),
                expected: "auto, barycentric, halfvector, natural, rbf, tps, tps-positive",
            }),
        }
    }
}

/// A locate hint: the last vertex found, reused to start the next point location near it (curved renders query
/// neighbouring directions pixel after pixel). Start with `Hint::default()`; use one hint per hemisphere.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Hint(Option<FixedVertexHandle>);

/// A vertex of the triangulation: the projected position and the sample index it stands for (the map from spade
/// vertex handles to sample indices).
#[derive(Debug, Clone, Copy)]
struct Sample {
    pos: Point2<f64>,
    index: usize,
}

impl HasPosition for Sample {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

/// The stereographic projection from the south pole of a unit vector with z > −1: `(x/(1+z), y/(1+z))`.
pub fn stereographic(u: [f64; 3]) -> [f64; 2] {
    let s = 1.0 + u[2];
    [u[0] / s, u[1] / s]
}

/// The inverse of [`stereographic`]: the unit vector projecting to `p`.
pub fn inverse_stereographic(p: [f64; 2]) -> [f64; 3] {
    let r2 = p[0] * p[0] + p[1] * p[1];
    let s = 1.0 + r2;
    [2.0 * p[0] / s, 2.0 * p[1] / s, (1.0 - r2) / s]
}

/// The unit vector of a query direction after the clamping rules of the module docs.
pub fn clamped_unit(d: Direction) -> [f64; 3] {
    if !d.theta.is_finite() || !d.phi.is_finite() {
        return [0.0, 0.0, 1.0];
    }
    let u = d.to_unit();
    let zmin = MAX_THETA.cos();
    if u[2] >= zmin {
        return u;
    }
    let h = u[0].hypot(u[1]);
    let (c, s) = if h > 0.0 { (u[0] / h, u[1] / h) } else { (1.0, 0.0) };
    let st = MAX_THETA.sin();
    [st * c, st * s, zmin]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Barycentric coordinates of `q` in the triangle `p`, computed directly in the plane; `None` for a triangle
/// of (numerically) zero area.
fn triangle_weights(p: [[f64; 2]; 3], q: [f64; 2]) -> Option<[f64; 3]> {
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let det = cross(e1, e2);
    let scale = dot2(e1, e1).max(dot2(e2, e2));
    if det.abs().is_nan() || det.abs() <= 1e-14 * scale {
        return None;
    }
    let r = sub(q, p[0]);
    let a = cross(r, e2) / det;
    let b = cross(e1, r) / det;
    let mut w = [1.0 - a - b, a, b];
    // Rounding can leave a point on an edge a hair outside: clamp and renormalise.
    for x in &mut w {
        *x = x.max(0.0);
    }
    let s: f64 = w.iter().sum();
    if s.is_nan() || s <= 0.0 {
        return None;
    }
    Some([w[0] / s, w[1] / s, w[2] / s])
}

/// The parameter t ∈ [0, 1] of the point of segment a–b nearest to q, and the squared distance to it.
fn nearest_on_segment(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> (f64, f64) {
    let ab = sub(b, a);
    let l2 = dot2(ab, ab);
    let t = if l2 > 0.0 { (dot2(sub(q, a), ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let p = [a[0] + t * ab[0], a[1] + t * ab[1]];
    let d = sub(q, p);
    (t, dot2(d, d))
}

fn edge_weights(ia: usize, ib: usize, t: f64) -> Weights {
    if t <= 0.0 {
        Weights(vec![(ia, 1.0)])
    } else if t >= 1.0 {
        Weights(vec![(ib, 1.0)])
    } else {
        Weights(vec![(ia, 1.0 - t), (ib, t)])
    }
}

/// Thin-plate-spline cardinal functions: `w(x) = (A⁻¹ [k(x); p(x)])[..n]` for the symmetric augmented system
/// `A = [[K, P], [Pᵀ, 0]]`, so that `Σ w_i(x) f_i` is the TPS interpolant of any data f.
#[derive(Debug, Clone)]
struct Tps {
    units: Vec<[f64; 3]>,
    /// Polynomial terms, as coefficients over (1, x, y, z); the constant is always kept, linear terms that are
    /// dependent on the samples (for example z on a single ring) are dropped.
    poly: Vec<[f64; 4]>,
    /// The first n rows of A⁻¹, n × (n + k), row-major (each cardinal function's coefficients contiguous).
    inv: Vec<f64>,
}

fn tps_kernel(r: f64) -> f64 {
    if r > 0.0 {
        r * r * r.ln()
    } else {
        0.0
    }
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn poly_eval(c: &[f64; 4], u: [f64; 3]) -> f64 {
    c[0] + c[1] * u[0] + c[2] * u[1] + c[3] * u[2]
}

impl Tps {
    fn new(units: &[[f64; 3]]) -> Result<Self, HemisphereError> {
        let n = units.len();
        // Modified Gram–Schmidt over the sample values of 1, x, y, z, tracking coefficient vectors.
        let mut poly: Vec<[f64; 4]> = Vec::new();
        let mut vals: Vec<Vec<f64>> = Vec::new();
        for j in 0..4 {
            let mut c = [0.0; 4];
            c[j] = 1.0;
            let mut v: Vec<f64> = units.iter().map(|&u| poly_eval(&c, u)).collect();
            let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            for (pc, pv) in poly.iter().zip(&vals) {
                let d: f64 = v.iter().zip(pv).map(|(a, b)| a * b).sum();
                for (a, b) in v.iter_mut().zip(pv) {
                    *a -= d * b;
                }
                for (a, b) in c.iter_mut().zip(pc) {
                    *a -= d * b;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-8 * norm0.max(1e-300) && norm > 1e-12 {
                for a in &mut v {
                    *a /= norm;
                }
                for a in &mut c {
                    *a /= norm;
                }
                poly.push(c);
                vals.push(v);
            }
        }
        let k = poly.len();
        let m = n + k;
        let mut a = DMatrix::<f64>::zeros(m, m);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = tps_kernel(dist3(units[i], units[j]));
            }
            for (q, v) in vals.iter().enumerate() {
                a[(i, n + q)] = v[i];
                a[(n + q, i)] = v[i];
            }
        }
        let inv = a.lu().try_inverse().ok_or(HemisphereError::Singular { count: n })?;
        if inv.iter().any(|x| !x.is_finite()) {
            return Err(HemisphereError::Singular { count: n });
        }
        let mut rows = Vec::with_capacity(n * m);
        for i in 0..n {
            rows.extend(inv.row(i).iter());
        }
        Ok(Self { units: units.to_vec(), poly, inv: rows })
    }

    fn weights(&self, u: [f64; 3]) -> Weights {
        let n = self.units.len();
        let mut b = Vec::with_capacity(n + self.poly.len());
        b.extend(self.units.iter().map(|&s| tps_kernel(dist3(u, s))));
        b.extend(self.poly.iter().map(|c| poly_eval(c, u)));
        let m = b.len();
        Weights(
            self.inv
                .chunks_exact(m)
                .enumerate()
                .map(|(i, row)| (i, row.iter().zip(&b).map(|(a, b)| a * b).sum()))
                .collect(),
        )
    }
}

/// The triangulated hemisphere of one factor mode's sampled directions.
#[derive(Clone)]
pub struct Hemisphere {
    directions: Vec<Direction>,
    points: Vec<[f64; 2]>,
    tri: DelaunayTriangulation<Sample>,
    /// Convex-hull edges as pairs of sample indices.
    hull: Vec<(usize, usize)>,
    /// The thin-plate system; `None` only in the leave-one-out hemispheres of [`Hemisphere::loo_weights`], which
    /// are used for the triangulation alone.
    tps: Option<Tps>,
}

impl std::fmt::Debug for Hemisphere {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hemisphere")
            .field("samples", &self.directions.len())
            .field("triangles", &self.tri.num_inner_faces())
            .field("hull_edges", &self.hull.len())
            .finish()
    }
}

impl Hemisphere {
    /// Triangulates the sampled directions (see the module docs) and prepares the thin-plate system.
    ///
    /// Errors ([`HemisphereError`]) for fewer than 3 directions, an angle that is not finite or outside
    /// `[0°, 90°)`, two coinciding directions, or directions that are collinear after projection (all on one
    /// vertical great circle, say).
    pub fn new(directions: &[Direction]) -> Result<Self, HemisphereError> {
        Self::build(directions, true)
    }

    /// [`Hemisphere::new`], with the thin-plate system only when `with_tps`.
    fn build(directions: &[Direction], with_tps: bool) -> Result<Self, HemisphereError> {
        let n = directions.len();
        if n < 3 {
            return Err(HemisphereError::TooFew { count: n });
        }
        for (index, d) in directions.iter().enumerate() {
            if !d.theta.is_finite() || !d.phi.is_finite() || !(0.0..FRAC_PI_2).contains(&d.theta) {
                return Err(HemisphereError::InvalidDirection {
                    index,
                    theta_deg: d.theta.to_degrees(),
                    phi_deg: d.phi.to_degrees(),
                });
            }
        }
        let units: Vec<[f64; 3]> = directions.iter().map(|d| d.to_unit()).collect();
        for i in 0..n {
            for j in i + 1..n {
                if dist3(units[i], units[j]) < DUPLICATE_TOL {
                    return Err(HemisphereError::Duplicate {
                        first: i,
                        second: j,
                        theta_deg: directions[i].theta_deg(),
                        phi_deg: directions[i].phi_deg(),
                    });
                }
            }
        }
        let points: Vec<[f64; 2]> = units.iter().map(|&u| stereographic(u)).collect();
        if collinear(&points) {
            return Err(HemisphereError::Collinear { count: n });
        }
        let mut tri = DelaunayTriangulation::<Sample>::new();
        for (index, p) in points.iter().enumerate() {
            tri.insert(Sample { pos: Point2::new(p[0], p[1]), index })
                .map_err(|e| HemisphereError::Triangulation { index, detail: format!("{e:?}") })?;
        }
        if tri.num_vertices() != n {
            return Err(HemisphereError::Triangulation {
                index: n - 1,
                detail: format!("{} distinct vertices for {n} directions", tri.num_vertices()),
            });
        }
        if tri.all_vertices_on_line() || tri.num_inner_faces() == 0 {
            return Err(HemisphereError::Collinear { count: n });
        }
        let hull = tri.convex_hull().map(|e| (e.from().data().index, e.to().data().index)).collect();
        let tps = if with_tps { Some(Tps::new(&units)?) } else { None };
        Ok(Self { directions: directions.to_vec(), points, tri, hull, tps })
    }

    /// Number of sampled directions.
    pub fn len(&self) -> usize {
        self.directions.len()
    }

    /// Always false: a hemisphere has at least 3 samples.
    pub fn is_empty(&self) -> bool {
        self.directions.is_empty()
    }

    /// The sampled directions, in the order given to [`Hemisphere::new`].
    pub fn directions(&self) -> &[Direction] {
        &self.directions
    }

    /// The stereographic projections of the sampled directions.
    pub fn projected(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// The Delaunay triangles as triples of sample indices.
    pub fn triangles(&self) -> Vec<[usize; 3]> {
        self.tri.inner_faces().map(|f| f.vertices().map(|v| v.data().index)).collect()
    }

    /// Sample indices on the convex hull of the projected samples, in hull order.
    pub fn hull_vertices(&self) -> Vec<usize> {
        self.hull.iter().map(|&(a, _)| a).collect()
    }

    fn locate(&self, q: [f64; 2], hint: &mut Hint) -> PositionInTriangulation {
        let p = Point2::new(q[0], q[1]);
        let pos = match hint.0.filter(|h| h.index() < self.tri.num_vertices()) {
            Some(h) => self.tri.locate_with_hint(p, h),
            None => self.tri.locate(p),
        };
        hint.0 = match pos {
            PositionInTriangulation::OnVertex(v) => Some(v),
            PositionInTriangulation::OnEdge(e) | PositionInTriangulation::OutsideOfConvexHull(e) => {
                Some(self.tri.directed_edge(e).from().fix())
            }
            PositionInTriangulation::OnFace(f) => Some(self.tri.face(f).vertices()[0].fix()),
            PositionInTriangulation::NoTriangulation => None,
        };
        pos
    }

    /// The nearest point of the convex-hull boundary: (edge start, edge end, parameter t, point).
    fn nearest_hull_point(&self, q: [f64; 2]) -> (usize, usize, f64, [f64; 2]) {
        let mut best = (0usize, 0usize, 0.0f64, f64::INFINITY);
        for &(a, b) in &self.hull {
            let (t, d2) = nearest_on_segment(self.points[a], self.points[b], q);
            if d2 < best.3 {
                best = (a, b, t, d2);
            }
        }
        let (a, b, t, _) = best;
        let pa = self.points[a];
        let pb = self.points[b];
        (a, b, t, [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])])
    }

    fn hull_weights(&self, q: [f64; 2]) -> Weights {
        let (a, b, t, _) = self.nearest_hull_point(q);
        edge_weights(a, b, t)
    }

    fn edge_weights_at(&self, e: spade::handles::FixedDirectedEdgeHandle, q: [f64; 2]) -> Weights {
        let edge = self.tri.directed_edge(e);
        let [va, vb] = edge.vertices();
        let (ia, ib) = (va.data().index, vb.data().index);
        let (t, _) = nearest_on_segment(self.points[ia], self.points[ib], q);
        edge_weights(ia, ib, t)
    }

    fn face_weights(&self, f: spade::handles::FixedFaceHandle<spade::handles::InnerTag>, q: [f64; 2]) -> Weights {
        let face = self.tri.face(f);
        let idx = face.vertices().map(|v| v.data().index);
        let p = idx.map(|i| self.points[i]);
        match triangle_weights(p, q) {
            Some(w) => Weights(vec![(idx[0], w[0]), (idx[1], w[1]), (idx[2], w[2])]),
            None => {
                // A sliver: interpolate along its nearest edge.
                let mut best = (0, 1, 0.0, f64::INFINITY);
                for (a, b) in [(0usize, 1usize), (1, 2), (2, 0)] {
                    let (t, d2) = nearest_on_segment(p[a], p[b], q);
                    if d2 < best.3 {
                        best = (a, b, t, d2);
                    }
                }
                edge_weights(idx[best.0], idx[best.1], best.2)
            }
        }
    }

    /// The unit vector of a query after the clamping rules of the module docs, moved onto the nearest point of the
    /// convex hull when it lies outside (the point the barycentric lookup interpolates at).
    pub fn clamp_to_hull(&self, d: Direction, hint: &mut Hint) -> [f64; 3] {
        let u = clamped_unit(d);
        let q = stereographic(u);
        match self.locate(q, hint) {
            PositionInTriangulation::OutsideOfConvexHull(_) | PositionInTriangulation::NoTriangulation => {
                inverse_stereographic(self.nearest_hull_point(q).3)
            }
            _ => u,
        }
    }

    /// The paper's barycentric weights of a query direction (see the module docs for clamping and outside-hull
    /// queries): up to 3 `(index, weight)` pairs, weights ≥ 0 summing to 1.
    pub fn barycentric(&self, d: Direction) -> Weights {
        self.barycentric_with_hint(d, &mut Hint::default())
    }

    /// [`Hemisphere::barycentric`], starting the point location at `hint` and updating it.
    pub fn barycentric_with_hint(&self, d: Direction, hint: &mut Hint) -> Weights {
        let q = stereographic(clamped_unit(d));
        match self.locate(q, hint) {
            PositionInTriangulation::OnVertex(v) => Weights(vec![(self.tri.vertex(v).data().index, 1.0)]),
            PositionInTriangulation::OnEdge(e) => self.edge_weights_at(e, q),
            PositionInTriangulation::OnFace(f) => self.face_weights(f, q),
            PositionInTriangulation::OutsideOfConvexHull(_) | PositionInTriangulation::NoTriangulation => {
                self.hull_weights(q)
            }
        }
    }

    /// The weights of a query direction under the chosen interpolant.
    pub fn weights(&self, d: Direction, interp: Interp) -> Weights {
        self.weights_with_hint(d, interp, &mut Hint::default())
    }

    /// [`Hemisphere::weights`], starting the point location at `hint` and updating it.
    pub fn weights_with_hint(&self, d: Direction, interp: Interp, hint: &mut Hint) -> Weights {
        match interp {
            Interp::Barycentric => self.barycentric_with_hint(d, hint),
            Interp::NaturalNeighbor => {
                let q = stereographic(clamped_unit(d));
                match self.locate(q, hint) {
                    PositionInTriangulation::OnVertex(v) => Weights(vec![(self.tri.vertex(v).data().index, 1.0)]),
                    PositionInTriangulation::OutsideOfConvexHull(_) | PositionInTriangulation::NoTriangulation => {
                        self.hull_weights(q)
                    }
                    pos => {
                        let mut res = Vec::new();
                        self.tri.natural_neighbor().get_weights(Point2::new(q[0], q[1]), &mut res);
                        let w: Vec<(usize, f64)> = res
                            .iter()
                            .filter(|(h, _)| h.index() < self.tri.num_vertices())
                            .map(|&(h, w)| (self.tri.vertex(h).data().index, w))
                            .collect();
                        if w.is_empty() {
                            match pos {
                                PositionInTriangulation::OnEdge(e) => self.edge_weights_at(e, q),
                                PositionInTriangulation::OnFace(f) => self.face_weights(f, q),
                                _ => self.hull_weights(q),
                            }
                        } else {
                            Weights(w)
                        }
                    }
                }
            }
            Interp::Auto | Interp::HalfVector => self.weights_with_hint(d, Interp::ThinPlate, hint),
            Interp::PositiveThinPlate => positive_part(self.weights_with_hint(d, Interp::ThinPlate, hint)),
            Interp::ThinPlate => {
                let u = clamped_unit(d);
                let q = stereographic(u);
                match self.locate(q, hint) {
                    PositionInTriangulation::OnVertex(v) => Weights(vec![(self.tri.vertex(v).data().index, 1.0)]),
                    PositionInTriangulation::OutsideOfConvexHull(_) | PositionInTriangulation::NoTriangulation => {
                        let (a, b, t, p) = self.nearest_hull_point(q);
                        if t <= 0.0 {
                            Weights(vec![(a, 1.0)])
                        } else if t >= 1.0 {
                            Weights(vec![(b, 1.0)])
                        } else {
                            self.tps_weights(inverse_stereographic(p), hint)
                        }
                    }
                    _ => self.tps_weights(u, hint),
                }
            }
        }
    }

    /// The thin-plate weights at u (the barycentric ones for a hemisphere built without the system).
    fn tps_weights(&self, u: [f64; 3], hint: &mut Hint) -> Weights {
        match &self.tps {
            Some(t) => t.weights(u),
            None => self
                .barycentric_with_hint(Direction::from_vector(u).unwrap_or(Direction::new_unchecked(0.0, 0.0)), hint),
        }
    }

    /// The weights with which `interp` on the hemisphere of the *other* samples predicts sample i (indices into
    /// this hemisphere's samples; `None` when the others cannot be triangulated). The thin plate's come from this
    /// hemisphere's own system by Rippa's identity — the interpolant of the others at x_i is
    /// Σ_{j≠i} −(A⁻¹)_ij / (A⁻¹)_ii · f_j — so no system is solved again; the others triangulate the rest.
    pub fn loo_weights(&self, i: usize, interp: Interp) -> Option<Weights> {
        let n = self.directions.len();
        if i >= n {
            return None;
        }
        if let (Interp::ThinPlate, Some(tps)) = (interp, &self.tps) {
            let m = n + tps.poly.len();
            let row = &tps.inv[i * m..i * m + n];
            let d = row[i];
            if d != 0.0 && d.is_finite() {
                return Some(Weights((0..n).filter(|&j| j != i).map(|j| (j, -row[j] / d)).collect()));
            }
        }
        let rest: Vec<Direction> =
            self.directions.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, &d)| d).collect();
        let needs_tps =
            matches!(interp, Interp::ThinPlate | Interp::PositiveThinPlate | Interp::Auto | Interp::HalfVector);
        let h = Hemisphere::build(&rest, needs_tps).ok()?;
        let w = h.weights(self.directions[i], interp);
        Some(Weights(w.0.into_iter().map(|(j, x)| (if j < i { j } else { j + 1 }, x)).collect()))
    }

    /// The leave-one-out error of `interp` on `mode` (whose directions must be this hemisphere's): for each
    /// sample i not on the convex hull (hull samples would test extrapolation), the hemisphere of the other
    /// samples predicts row i of Û from theirs, and the error is weighted by σ_r² per coefficient r — by the
    /// all-orthogonality of the core (paper eq. 7) the energy that coefficient error adds to a render, summed over
    /// the other mode's samples. Returns Σ_i Σ_r σ_r² (û_ir − u_ir)²; samples whose reduced set cannot be
    /// triangulated are skipped.
    pub fn loo_error(&self, mode: &FactorMode, interp: Interp) -> f64 {
        let n = self.directions.len();
        let rank = mode.u.ncols();
        if mode.u.nrows() != n || n < 4 {
            return 0.0;
        }
        let hull: std::collections::HashSet<usize> = self.hull.iter().map(|&(a, _)| a).collect();
        let mut total = 0.0;
        let mut pred = vec![0.0f64; rank];
        for i in (0..n).filter(|i| !hull.contains(i)) {
            let Some(w) = self.loo_weights(i, interp) else { continue };
            pred.iter_mut().for_each(|p| *p = 0.0);
            for &(j, wj) in w.entries() {
                for (r, p) in pred.iter_mut().enumerate() {
                    *p += wj * mode.u[(j, r)];
                }
            }
            for (r, p) in pred.iter().enumerate() {
                let sigma = mode.sigma.get(r).copied().unwrap_or(1.0);
                total += sigma * sigma * (p - mode.u[(i, r)]).powi(2);
            }
        }
        total
    }

    /// The interpolant [`Interp::Auto`] resolves to on `mode`: the one of [`Interp::AUTO_CANDIDATES`] with the least
    /// [`Hemisphere::loo_error`] (the first listed on a tie, barycentric being first).
    pub fn choose(&self, mode: &FactorMode) -> Interp {
        let mut best = (Interp::Barycentric, f64::INFINITY);
        for &c in Interp::AUTO_CANDIDATES {
            let e = self.loo_error(mode, c);
            if e < best.1 {
                best = (c, e);
            }
        }
        best.0
    }

    /// The representation vector of a query: `Σ_i w_i · Û[i, :]`, the weighted sum of rows of the mode matrix
    /// (for barycentric weights exactly the paper's convex combination). Entries whose index is not a row of
    /// `mode.u` are ignored.
    pub fn representation(&self, mode: &FactorMode, w: &Weights) -> Vec<f32> {
        let mut out = vec![0.0f32; mode.rank()];
        self.representation_into(mode, w, &mut out);
        out
    }

    /// [`Hemisphere::representation`] into `out` (its first `min(out.len(), rank)` entries are written).
    pub fn representation_into(&self, mode: &FactorMode, w: &Weights, out: &mut [f32]) {
        representation_into(mode, w, out)
    }
}

/// Σ w_i Û[i, :] accumulated in f64, starting from the first term (so a single weight of 1 reproduces the row bit
/// for bit, signed zeros included).
pub(crate) fn representation_into(mode: &FactorMode, w: &Weights, out: &mut [f32]) {
    let rows = mode.u.nrows();
    for (r, o) in out.iter_mut().enumerate().take(mode.u.ncols()) {
        let mut acc: Option<f64> = None;
        for &(i, wi) in w.entries().iter().filter(|&&(i, _)| i < rows) {
            let term = wi * mode.u[(i, r)];
            acc = Some(match acc {
                Some(a) => a + term,
                None => term,
            });
        }
        *o = acc.unwrap_or(0.0) as f32;
    }
}

/// The weights ≥ 0 of `w`, rescaled to sum 1 (`w` unchanged when none is positive, which cardinal functions
/// summing to 1 rule out).
fn positive_part(w: Weights) -> Weights {
    let s: f64 = w.0.iter().map(|&(_, x)| x.max(0.0)).sum();
    if s.is_nan() || s <= 0.0 {
        return w;
    }
    Weights(w.0.into_iter().filter(|&(_, x)| x > 0.0).map(|(i, x)| (i, x / s)).collect())
}

/// True when every point lies within 1e-9 of one line.
fn collinear(points: &[[f64; 2]]) -> bool {
    let n = points.len() as f64;
    let c = points.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
    let mut m = Matrix2::<f64>::zeros();
    for p in points {
        let d = sub(*p, c);
        m[(0, 0)] += d[0] * d[0];
        m[(0, 1)] += d[0] * d[1];
        m[(1, 1)] += d[1] * d[1];
    }
    m[(1, 0)] = m[(0, 1)];
    let e = m.symmetric_eigen();
    let k = if e.eigenvalues[0] >= e.eigenvalues[1] { 0 } else { 1 };
    let dir = [e.eigenvectors[(0, k)], e.eigenvectors[(1, k)]];
    let normal = [-dir[1], dir[0]];
    points.iter().all(|p| dot2(sub(*p, c), normal).abs() < 1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(t: f64, p: f64) -> Direction {
        Direction::from_degrees(t, p).unwrap()
    }

    fn rings() -> Vec<Direction> {
        let mut d = vec![deg(0.0, 0.0)];
        for k in 0..6 {
            d.push(deg(30.0, 60.0 * k as f64));
        }
        for k in 0..8 {
            d.push(deg(60.0, 45.0 * k as f64 + 10.0));
        }
        d
    }

    #[test]
    fn stereographic_round_trip() {
        let u = deg(70.0, 200.0).to_unit();
        let b = inverse_stereographic(stereographic(u));
        assert!(dist3(u, b) < 1e-14);
    }

    #[test]
    fn tps_cardinal_functions_are_exact_at_samples() {
        let h = Hemisphere::new(&rings()).unwrap();
        for (i, d) in rings().iter().enumerate() {
            let w = h.tps.as_ref().unwrap().weights(d.to_unit());
            for &(j, wj) in w.entries() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((wj - want).abs() < 1e-9, "sample {i}, weight {j}: {wj}");
            }
        }
        // Off-sample the weights still reproduce constants and linear functions.
        let q = deg(40.0, 77.0).to_unit();
        let w = h.tps.as_ref().unwrap().weights(q);
        assert!((w.sum() - 1.0).abs() < 1e-9);
        let units: Vec<[f64; 3]> = rings().iter().map(|d| d.to_unit()).collect();
        for c in 0..3 {
            let s: f64 = w.entries().iter().map(|&(i, wi)| wi * units[i][c]).sum();
            assert!((s - q[c]).abs() < 1e-9);
        }
    }

    #[test]
    fn tps_single_ring_keeps_constants() {
        // Six lights on one ring: z is constant on the samples, the polynomial term drops it, constants stay.
        let d: Vec<Direction> = (0..6).map(|k| deg(45.0, 60.0 * k as f64)).collect();
        let h = Hemisphere::new(&d).unwrap();
        assert_eq!(h.tps.as_ref().unwrap().poly.len(), 3);
        for q in [deg(0.0, 0.0), deg(20.0, 10.0), deg(44.0, 200.0)] {
            let w = h.weights(q, Interp::ThinPlate);
            assert!((w.sum() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn triangle_weights_reconstruct_point() {
        let p = [[0.0, 0.0], [1.0, 0.1], [0.2, 0.9]];
        let q = [0.3, 0.3];
        let w = triangle_weights(p, q).unwrap();
        let r = [0, 1].map(|c| w[0] * p[0][c] + w[1] * p[1][c] + w[2] * p[2][c]);
        assert!((r[0] - q[0]).abs() < 1e-14 && (r[1] - q[1]).abs() < 1e-14);
        assert!(triangle_weights([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], q).is_none());
    }

    /// A mode over `dirs` with rank-3 coefficients f(u) given per direction, and σ = (3, 2, 1).
    fn mode_of(dirs: &[Direction], f: impl Fn([f64; 3]) -> [f64; 3]) -> FactorMode {
        let rows: Vec<[f64; 3]> = dirs.iter().map(|d| f(d.to_unit())).collect();
        let u = DMatrix::from_fn(dirs.len(), 3, |i, r| rows[i][r]);
        FactorMode { name: "view".into(), directions: dirs.to_vec(), u, sigma: vec![3.0, 2.0, 1.0], merges: vec![] }
    }

    #[test]
    fn loo_error_matches_a_direct_leave_one_out() {
        let dirs = rings();
        let mode = mode_of(&dirs, |u| [u[0] * u[0], (3.0 * u[1]).sin(), u[2].powi(3)]);
        let h = Hemisphere::new(&dirs).unwrap();
        let hull: Vec<usize> = h.hull_vertices();
        for &interp in Interp::AUTO_CANDIDATES {
            // Reference: drop each interior sample, interpolate the known function from the rest.
            let mut want = 0.0;
            for i in (0..dirs.len()).filter(|i| !hull.contains(i)) {
                let mut rest = dirs.clone();
                rest.remove(i);
                let sub = mode_of(&rest, |u| [u[0] * u[0], (3.0 * u[1]).sin(), u[2].powi(3)]);
                let w = Hemisphere::new(&rest).unwrap().weights(dirs[i], interp);
                for r in 0..3 {
                    let p: f64 = w.entries().iter().map(|&(j, wj)| wj * sub.u[(j, r)]).sum();
                    want += [9.0, 4.0, 1.0][r] * (p - mode.u[(i, r)]).powi(2);
                }
            }
            let got = h.loo_error(&mode, interp);
            assert!(want > 0.0 && (got - want).abs() <= 1e-12 * want, "{interp}: {got} vs {want}");
        }
    }

    #[test]
    fn auto_chooses_the_least_loo_error_and_its_weights_interpolate() {
        let dirs = rings();
        let h = Hemisphere::new(&dirs).unwrap();
        // Coefficients linear in the unit vector: the thin plate reproduces them exactly, the planar blends do not.
        let smooth = mode_of(&dirs, |u| [u[0], u[1], u[2]]);
        assert!(h.loo_error(&smooth, Interp::ThinPlate) < 1e-16);
        assert_eq!(h.choose(&smooth), Interp::ThinPlate);
        // The choice is the argmin over the candidates.
        let rough = mode_of(&dirs, |u| [(9.0 * u[0]).sin().max(0.0), (7.0 * u[1]).cos().abs(), u[2].powi(8)]);
        let c = h.choose(&rough);
        for &other in Interp::AUTO_CANDIDATES {
            assert!(h.loo_error(&rough, c) <= h.loo_error(&rough, other));
        }
        // Auto's weights (as a bare hemisphere lookup) sum to 1 and are exact at the samples.
        for (i, &d) in dirs.iter().enumerate() {
            assert_eq!(h.weights(d, Interp::Auto), Weights(vec![(i, 1.0)]));
        }
        assert!((h.weights(deg(40.0, 77.0), Interp::Auto).sum() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn positive_thin_plate_weights_are_convex_and_exact() {
        let dirs = rings();
        let h = Hemisphere::new(&dirs).unwrap();
        for (i, &d) in dirs.iter().enumerate() {
            assert_eq!(h.weights(d, Interp::PositiveThinPlate), Weights(vec![(i, 1.0)]));
        }
        let mut saw_negative = false;
        for k in 0..40 {
            let q = deg(2.0 * k as f64 % 65.0, 37.0 * k as f64 % 360.0);
            saw_negative |= h.weights(q, Interp::ThinPlate).entries().iter().any(|&(_, w)| w < 0.0);
            let w = h.weights(q, Interp::PositiveThinPlate);
            assert!((w.sum() - 1.0).abs() < 1e-12, "{q:?}");
            assert!(w.entries().iter().all(|&(_, x)| x > 0.0), "{q:?}");
        }
        assert!(saw_negative, "the plain thin plate has negative lobes to cut");
    }

    #[test]
    fn interp_names_parse() {
        assert_eq!("barycentric".parse::<Interp>().unwrap(), Interp::Barycentric);
        assert_eq!("natural".parse::<Interp>().unwrap(), Interp::NaturalNeighbor);
        assert_eq!("rbf".parse::<Interp>().unwrap(), Interp::ThinPlate);
        assert_eq!("TPS".parse::<Interp>().unwrap(), Interp::ThinPlate);
        assert!("cubic".parse::<Interp>().is_err());
        assert_eq!(Interp::default(), Interp::Auto);
        assert_eq!("auto".parse::<Interp>().unwrap(), Interp::Auto);
        for &i in Interp::ALL {
            assert_eq!(i.name().parse::<Interp>().unwrap(), i);
        }
    }
}

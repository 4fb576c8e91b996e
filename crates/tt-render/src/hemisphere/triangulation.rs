//! The triangulated [`Hemisphere`] of one factor mode's sampled directions and its lookups (see the folder's docs
//! for the interpolants and the conventions they share).

use std::f64::consts::FRAC_PI_2;

use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, HasPosition, Point2, PositionInTriangulation, Triangulation};
use tt_core::{Direction, FactorMode};

use super::grid::FaceGrid;
use super::interp::Interp;
use super::plane::{
    clamped_unit, collinear, inverse_stereographic, nearest_on_segment, stereographic, triangle_weights,
};
use super::tps::{dist3, Tps};
use super::weights::{representation_into, Weights};
use crate::error::HemisphereError;

/// Two sampled directions closer than this (as unit vectors, in radians) are duplicates.
const DUPLICATE_TOL: f64 = 1e-9;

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

fn edge_weights(ia: usize, ib: usize, t: f64) -> Weights {
    if t <= 0.0 {
        Weights(vec![(ia, 1.0)])
    } else if t >= 1.0 {
        Weights(vec![(ib, 1.0)])
    } else {
        Weights(vec![(ia, 1.0 - t), (ib, t)])
    }
}

/// The triangulated hemisphere of one factor mode's sampled directions.
#[derive(Clone)]
pub struct Hemisphere {
    pub(super) directions: Vec<Direction>,
    points: Vec<[f64; 2]>,
    tri: DelaunayTriangulation<Sample>,
    /// Convex-hull edges as pairs of sample indices.
    pub(super) hull: Vec<(usize, usize)>,
    /// The thin-plate system; `None` only in the leave-one-out hemispheres of [`Hemisphere::loo_weights`], which
    /// are used for the triangulation alone.
    pub(super) tps: Option<Tps>,
    /// The triangles bucketed over the plane, for barycentric lookups without a walk.
    grid: FaceGrid,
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
    pub(super) fn build(directions: &[Direction], with_tps: bool) -> Result<Self, HemisphereError> {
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
        let triangles: Vec<[usize; 3]> = tri.inner_faces().map(|f| f.vertices().map(|v| v.data().index)).collect();
        let grid = FaceGrid::new(&points, &triangles);
        Ok(Self { directions: directions.to_vec(), points, tri, hull, tps, grid })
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
        // Certainly strictly inside a triangle: inside the hull, without the walk.
        if self.grid.weights(q).is_some() {
            return u;
        }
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
    ///
    /// A query certainly strictly inside a triangle is found in a grid over the plane without the walk (and leaves
    /// the hint as it was); the weights are the walk's bit for bit.
    pub fn barycentric_with_hint(&self, d: Direction, hint: &mut Hint) -> Weights {
        let q = stereographic(clamped_unit(d));
        if let Some(w) = self.grid.weights(q) {
            return Weights(w.to_vec());
        }
        self.barycentric_walk(q, hint)
    }

    /// The barycentric weights of the projected query q by point location (the walk from `hint`).
    fn barycentric_walk(&self, q: [f64; 2], hint: &mut Hint) -> Weights {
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

/// The weights ≥ 0 of `w`, rescaled to sum 1 (`w` unchanged when none is positive, which cardinal functions
/// summing to 1 rule out).
fn positive_part(w: Weights) -> Weights {
    let s: f64 = w.0.iter().map(|&(_, x)| x.max(0.0)).sum();
    if s.is_nan() || s <= 0.0 {
        return w;
    }
    Weights(w.0.into_iter().filter(|&(_, x)| x > 0.0).map(|(i, x)| (i, x / s)).collect())
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{deg, rings};
    use super::super::plane::{clamped_unit, inverse_stereographic, stereographic};
    use super::*;

    /// The grid's weights against the walk's on many directions: random ones over the whole hemisphere (beyond
    /// the hull too), the samples themselves, and points on the triangles' edges.
    #[test]
    fn grid_lookup_equals_the_walk() {
        let mut dirs = rings();
        dirs.push(deg(75.0, 100.0));
        dirs.push(deg(45.0, 200.0));
        let h = Hemisphere::new(&dirs).unwrap();
        let mut queries: Vec<Direction> = dirs.clone();
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20000 {
            let z: f64 = next();
            let phi = 2.0 * std::f64::consts::PI * next();
            let r = (1.0 - z * z).max(0.0).sqrt();
            queries.push(Direction::from_vector([r * phi.cos(), r * phi.sin(), z]).unwrap());
        }
        for t in h.triangles() {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                let m = [0, 1].map(|c| 0.5 * (h.points[a][c] + h.points[b][c]));
                queries.push(Direction::from_vector(inverse_stereographic(m)).unwrap());
            }
        }
        let mut hits = 0;
        for &d in &queries {
            let q = stereographic(clamped_unit(d));
            hits += usize::from(h.grid.weights(q).is_some());
            let walk = h.barycentric_walk(q, &mut Hint::default());
            assert_eq!(h.barycentric(d), walk, "{d:?}");
        }
        assert!(hits > queries.len() / 3, "the grid answers the queries inside the hull ({hits} of {})", queries.len());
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
}

//! A uniform grid over the stereographic plane whose cells list the Delaunay triangles overlapping them: the
//! barycentric lookup of a query strictly inside a triangle tests the one to three triangles of its cell instead of
//! walking the triangulation (random light directions defeat the walk's hint).
//!
//! The grid only answers when a query is *certainly* strictly inside one triangle: all three orientations exceed a
//! bound on their rounding error, so their signs are those of spade's exact predicates and the walk would return the
//! same face. On an edge, at a vertex, outside the hull, near any of those within the bound, or in a sliver, it
//! answers `None` and the caller walks. The weights are then computed from the same face, with its vertices in
//! spade's order, by the same [`triangle_weights`]: bit for bit the walk's.

use super::plane::triangle_weights;

/// Cells per side.
const SIDE: usize = 32;

/// The triangles of a triangulation bucketed by the grid cells their bounding boxes overlap.
#[derive(Debug, Clone)]
pub(super) struct FaceGrid {
    /// The lower corner of the grid.
    origin: [f64; 2],
    /// Cells per unit length, per axis.
    scale: [f64; 2],
    /// Cell c's triangles are `faces[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    /// Triangles as sample-index triples (spade's vertex order) and their projected corners.
    faces: Vec<([usize; 3], [[f64; 2]; 3])>,
}

impl FaceGrid {
    /// The grid of `triangles` (sample-index triples, in spade's vertex order) over `points`.
    pub(super) fn new(points: &[[f64; 2]], triangles: &[[usize; 3]]) -> Self {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in points {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let scale = [0, 1].map(|a| {
            let w = hi[a] - lo[a];
            if w > 0.0 && w.is_finite() {
                SIDE as f64 / w
            } else {
                0.0
            }
        });
        let mut grid = Self { origin: lo, scale, start: Vec::new(), faces: Vec::new() };
        let mut cells: Vec<Vec<usize>> = vec![Vec::new(); SIDE * SIDE];
        for (f, t) in triangles.iter().enumerate() {
            let c = t.map(|i| points[i]);
            let (x0, y0) = grid.cell_xy([c[0][0].min(c[1][0]).min(c[2][0]), c[0][1].min(c[1][1]).min(c[2][1])]);
            let (x1, y1) = grid.cell_xy([c[0][0].max(c[1][0]).max(c[2][0]), c[0][1].max(c[1][1]).max(c[2][1])]);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    cells[y * SIDE + x].push(f);
                }
            }
        }
        grid.start.push(0);
        for cell in &cells {
            for &f in cell {
                let t = triangles[f];
                grid.faces.push((t, t.map(|i| points[i])));
            }
            grid.start.push(grid.faces.len() as u32);
        }
        grid
    }

    /// The cell (column, row) holding q, clamped to the grid.
    fn cell_xy(&self, q: [f64; 2]) -> (usize, usize) {
        let c = |a: usize| {
            let x = ((q[a] - self.origin[a]) * self.scale[a]).floor();
            if x.is_nan() || x < 0.0 {
                0
            } else {
                (x as usize).min(SIDE - 1)
            }
        };
        (c(0), c(1))
    }

    /// The barycentric weights `(sample index, weight)` of q when it is certainly strictly inside one of its
    /// cell's triangles (see the module docs); `None` otherwise.
    pub(super) fn weights(&self, q: [f64; 2]) -> Option<[(usize, f64); 3]> {
        if !(q[0].is_finite() && q[1].is_finite()) {
            return None;
        }
        let (x, y) = self.cell_xy(q);
        let c = y * SIDE + x;
        let (a, b) = (*self.start.get(c)? as usize, *self.start.get(c + 1)? as usize);
        for (idx, p) in self.faces.get(a..b)? {
            if strictly_inside(p, q) {
                let w = triangle_weights(*p, q)?;
                return Some([(idx[0], w[0]), (idx[1], w[1]), (idx[2], w[2])]);
            }
        }
        None
    }
}

/// The sign of the orientation of (a, b, q), when rounding cannot have changed it: `Some(true)` for
/// counter-clockwise, `Some(false)` for clockwise, `None` when |det| is within the error bound (collinear or
/// nearly so).
fn orientation(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> Option<bool> {
    let l = (b[0] - a[0]) * (q[1] - a[1]);
    let r = (b[1] - a[1]) * (q[0] - a[0]);
    let det = l - r;
    // Shewchuk's bound for the plain evaluation is (3 + 16ε)ε · (|l| + |r|); a wide margin above it.
    let bound = 1e-12 * (l.abs() + r.abs());
    if det > bound {
        Some(true)
    } else if -det > bound {
        Some(false)
    } else {
        None
    }
}

/// True when q is certainly strictly inside the triangle p (either orientation).
fn strictly_inside(p: &[[f64; 2]; 3], q: [f64; 2]) -> bool {
    let s = [orientation(p[0], p[1], q), orientation(p[1], p[2], q), orientation(p[2], p[0], q)];
    matches!(s, [Some(true), Some(true), Some(true)] | [Some(false), Some(false), Some(false)])
}

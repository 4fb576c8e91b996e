//! Joint (view, light) interpolation over the sampled pairs, in half-vector space ([`crate::Interp::HalfVector`]).
//!
//! A separable blend w_ij = w_l(i) · w_v(j) cannot follow a specular highlight, which moves with the half vector
//! h = (v + l)/|v + l|: between samples it fades out in one place and in at another. Here the weights w_ij come
//! from the query's position among all sampled (light i, view j) pairs at once, each pair embedded as
//!
//! ```text
//! e(v, l) = [h; α·v; β·l] ∈ R⁹,
//! ```
//!
//! where pairs with the same half vector and nearby views lie close together (α weighs the view against the half
//! vector, β the light). The interpolant is Franke and Nielson's modified Shepard scheme (a partition of unity) with
//! radial-basis nodal functions:
//!
//! - every sampled pair s carries a **local interpolant** a_s(x): the cardinal functions of the polyharmonic spline
//!   φ(r) = r with a constant term, fitted at the m sampled pairs nearest to s (s among them). φ(r) = r is
//!   conditionally positive definite of order 1 in any dimension, so the system is non-singular for distinct points
//!   and has no shape parameter; its cardinal functions sum to 1 and are exact at their m pairs;
//! - a query x blends the local interpolants of its k nearest pairs with Franke–Nielson's weights
//!   ψ_s(x) = ((R − d_s)₊ / (R d_s))², d_s = |x − e_s|, R the distance to the (k+1)-th nearest pair:
//!   w(x) = Σ_s ψ̃_s a_s(x), where the shares ψ_s / Σ ψ are tapered, ψ̃_s ∝ (ψ_s / Σ ψ − τ)₊ with τ = 1 % and
//!   Σ ψ̃ = 1, so that the nodes of a negligible share are not evaluated.
//!
//! Hence: w sums to 1; at a sampled pair ψ_s → ∞ and a_s is exact there, so the pair is reproduced with weight
//! exactly 1; w is continuous everywhere (C⁰: a pair entering or leaving the k nearest has d_s = R, share 0, and
//! the taper is continuous in the shares); it is defined for every query (queries outside a mode's sampled hull
//! are first moved onto it, as for the separable interpolants); and the work per query is one k-d tree search plus
//! at most k local evaluations of m terms, independent of the number of pairs. The free parameters (α, β, m, k)
//! are chosen per model by cross-validation ([`crate::choose`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use nalgebra::DMatrix;

use crate::hemisphere::Weights;
use crate::kdtree::KdTree;

/// The share τ of the blend below which a node is tapered out (see [`blend`]; at most half of 1/k).
const TAPER: f64 = 0.01;

/// Dimension of the pair embedding [h; α·v; β·l].
pub const DIM: usize = 9;

/// The radial kernel φ of the local interpolants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// φ(r) = r (conditionally positive definite of order 1: a constant term suffices).
    Linear,
    /// φ(r) = r² ln r (order 2: needs the linear terms).
    ThinPlate,
    /// φ(r) = r³ (order 2: needs the linear terms).
    Cubic,
}

impl Kernel {
    fn phi(self, r: f64) -> f64 {
        match self {
            Kernel::Linear => r,
            Kernel::ThinPlate if r > 0.0 => r * r * r.ln(),
            Kernel::ThinPlate => 0.0,
            Kernel::Cubic => r * r * r,
        }
    }

    /// The name used in the docs' tables.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Linear => "r",
            Kernel::ThinPlate => "r²ln r",
            Kernel::Cubic => "r³",
        }
    }
}

/// The free parameters of the joint interpolant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointParams {
    /// α: the weight of the view direction against the half vector in the embedding.
    pub view_weight: f64,
    /// β: the weight of the light direction (0: half vector and view only).
    pub light_weight: f64,
    /// m: sampled pairs per local interpolant (at least 2).
    pub local: usize,
    /// k: local interpolants blended per query (at least 2, so that the blend is continuous).
    pub blend: usize,
    /// The local interpolants' kernel.
    pub kernel: Kernel,
    /// Linear polynomial terms beside the constant (always on for the order-2 kernels).
    pub linear: bool,
}

impl std::fmt::Display for JointParams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "α={}, β={}, m={}, k={}, φ={}{}",
            self.view_weight,
            self.light_weight,
            self.local,
            self.blend,
            self.kernel.name(),
            if self.linear || self.kernel != Kernel::Linear { "+lin" } else { "" }
        )
    }
}

/// The embedding e(v, l) = [h; α·v; β·l] of a (view, light) pair of unit vectors (see the module docs).
pub fn embed(p: &JointParams, v: [f64; 3], l: [f64; 3]) -> [f64; DIM] {
    let s = [v[0] + l[0], v[1] + l[1], v[2] + l[2]];
    let n = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    // v and l lie in the upper hemisphere (z > 0 after clamping), so v + l never vanishes.
    let h = if n > 0.0 { [s[0] / n, s[1] / n, s[2] / n] } else { [0.0, 0.0, 1.0] };
    let (a, b) = (p.view_weight, p.light_weight);
    [h[0], h[1], h[2], a * v[0], a * v[1], a * v[2], b * l[0], b * l[1], b * l[2]]
}

fn dist(a: &[f64; DIM], b: &[f64; DIM]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// A local interpolant: the cardinal functions of the spline fitted at a node's m nearest pairs.
#[derive(Debug, Clone)]
struct Node {
    pairs: Vec<usize>,
    /// The pairs' embedded points by coordinate (coordinate d of pair n at `d · m + n`), so that a query's m
    /// distances are computed a coordinate at a time over all pairs (vectorisable).
    coords: Vec<f64>,
    /// The pairs' squared norms |e_j|².
    norms: Vec<f64>,
    /// Polynomial terms as coefficients over (1, x₁, …, x_D), orthonormal on the node's points; the constant is
    /// always kept, linear terms dependent on the others (a coordinate constant there) are dropped.
    poly: Vec<[f64; DIM + 1]>,
    /// The first m rows of the inverse of `[[K, P], [Pᵀ, 0]]`, stored transposed ((m + q) × m, row n holding the
    /// n-th right-hand-side term's coefficient in each of the m cardinal functions), so that an evaluation is a sum
    /// of m-long rows scaled by the right-hand side (vectorisable, no horizontal sums). Stored in f32 (summed in
    /// f64): a query reads k of these, which is bound by memory; the rounding moves each weight by about 1e-7, the
    /// order of the f32 render's own rounding.
    cols: Vec<f32>,
}

fn poly_eval(c: &[f64; DIM + 1], x: &[f64; DIM]) -> f64 {
    c[0] + c[1..].iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
}

/// The augmented system `[[K, P], [Pᵀ, 0]]` of the spline on `points[idx]` and its polynomial terms.
fn local_system(points: &[[f64; DIM]], idx: &[usize], params: &JointParams) -> (DMatrix<f64>, Vec<[f64; DIM + 1]>) {
    let m = idx.len();
    let linear = params.linear || params.kernel != Kernel::Linear;
    // Modified Gram–Schmidt over the node's values of 1, x₁, …, x_D, tracking coefficient vectors.
    let mut poly: Vec<[f64; DIM + 1]> = Vec::new();
    let mut vals: Vec<Vec<f64>> = Vec::new();
    for t in 0..if linear { DIM + 1 } else { 1 } {
        let mut c = [0.0; DIM + 1];
        c[t] = 1.0;
        let mut v: Vec<f64> = idx.iter().map(|&i| poly_eval(&c, &points[i])).collect();
        let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        for (pc, pv) in poly.iter().zip(&vals) {
            let d: f64 = v.iter().zip(pv).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(pv).for_each(|(a, b)| *a -= d * b);
            c.iter_mut().zip(pc).for_each(|(a, b)| *a -= d * b);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 * norm0 && norm > 1e-12 && vals.len() + 1 < m {
            v.iter_mut().for_each(|a| *a /= norm);
            c.iter_mut().for_each(|a| *a /= norm);
            poly.push(c);
            vals.push(v);
        }
    }
    let q = poly.len();
    let mut a = DMatrix::<f64>::zeros(m + q, m + q);
    for (r, &i) in idx.iter().enumerate() {
        for (c, &j) in idx.iter().enumerate().skip(r + 1) {
            let k = params.kernel.phi(dist(&points[i], &points[j]));
            a[(r, c)] = k;
            a[(c, r)] = k;
        }
        for (t, v) in vals.iter().enumerate() {
            a[(r, m + t)] = v[r];
            a[(m + t, r)] = v[r];
        }
    }
    (a, poly)
}

/// The right-hand side `[φ(|x − e_j|); p(x)]` of a query.
fn local_rhs(
    points: &[[f64; DIM]],
    idx: &[usize],
    poly: &[[f64; DIM + 1]],
    kernel: Kernel,
    x: &[f64; DIM],
) -> Vec<f64> {
    let mut b = Vec::with_capacity(idx.len() + poly.len());
    b.extend(idx.iter().map(|&j| kernel.phi(dist(x, &points[j]))));
    b.extend(poly.iter().map(|c| poly_eval(c, x)));
    b
}

/// Pushes `(pair, scale · a_j(x))` for the cardinal functions of the spline on `points[idx]` at one query, by one
/// solve (cross-validation fits each local interpolant for a single query); the pair `s` alone when singular.
fn push_cardinals_at(
    points: &[[f64; DIM]],
    s: usize,
    idx: &[usize],
    params: &JointParams,
    x: &[f64; DIM],
    scale: f64,
    out: &mut Vec<(usize, f64)>,
) {
    let (a, poly) = local_system(points, idx, params);
    let b = nalgebra::DVector::from_vec(local_rhs(points, idx, &poly, params.kernel, x));
    match a.lu().solve(&b).filter(|y| y.iter().all(|v| v.is_finite())) {
        Some(y) => out.extend(idx.iter().zip(y.iter()).map(|(&j, &a)| (j, scale * a))),
        None => out.push((s, scale)),
    }
}

impl Node {
    /// Fits the spline on `points[idx]` (s among them); when the system is singular, the pair s alone (exact at
    /// s, still continuous in the blend).
    fn new(points: &[[f64; DIM]], s: usize, idx: &[usize], params: &JointParams) -> Self {
        let m = idx.len();
        let (a, poly) = local_system(points, idx, params);
        let q = poly.len();
        let inv = a.lu().try_inverse().filter(|inv| inv.iter().all(|x| x.is_finite()));
        match inv {
            Some(inv) => {
                let mut cols = Vec::with_capacity(m * (m + q));
                for n in 0..m + q {
                    cols.extend(inv.column(n).iter().take(m).map(|&c| c as f32));
                }
                Self {
                    pairs: idx.to_vec(),
                    coords: by_coordinate(points, idx).collect(),
                    norms: norms(points, idx).collect(),
                    poly,
                    cols,
                }
            }
            None => {
                let mut constant = [0.0; DIM + 1];
                constant[0] = 1.0;
                let idx = [s];
                Self {
                    pairs: idx.to_vec(),
                    coords: by_coordinate(points, &idx).collect(),
                    norms: norms(points, &idx).collect(),
                    poly: vec![constant],
                    cols: vec![0.0, 1.0],
                }
            }
        }
    }

    /// Adds `scale · a_j(x)` for every cardinal function a_j of the node into the query's accumulator `q`.
    fn accumulate(&self, x: &[f64; DIM], kernel: Kernel, scale: f64, q: &mut Query, out: &mut Vec<(usize, f64)>) {
        let m = self.pairs.len();
        // b = [φ(|x − e_j|); p(x)].
        let b = &mut q.b;
        b.clear();
        b.resize(m, 0.0);
        let distances = tt_core::contract::distances_f64(&self.coords, &self.norms, x, b);
        debug_assert!(distances.is_ok(), "a node's coordinates follow its pairs: {distances:?}");
        if kernel != Kernel::Linear {
            b.iter_mut().for_each(|r| *r = kernel.phi(*r));
        }
        b.extend(self.poly.iter().map(|c| poly_eval(c, x)));
        q.a.clear();
        q.a.resize(m, 0.0);
        let sum = tt_core::contract::weighted_rows_f32(&self.cols, &q.b, &mut q.a);
        debug_assert!(sum.is_ok(), "a node's rows follow its pairs and terms: {sum:?}");
        // The cardinal functions sum to 1 (the constant term); rescaled so that they do to f64 rounding despite
        // the coefficients' f32 storage, and the blend stays a partition of unity.
        let total: f64 = q.a.iter().sum();
        let scale = if total.is_finite() && total != 0.0 { scale / total } else { scale };
        for (&j, &aj) in self.pairs.iter().zip(&q.a) {
            let w = scale * aj;
            match q.slot[j] {
                NONE => {
                    q.slot[j] = out.len() as u32;
                    out.push((j, w));
                }
                at => out[at as usize].1 += w,
            }
        }
    }
}

/// The squared norms of the points `points[idx]`.
fn norms<'a>(points: &'a [[f64; DIM]], idx: &'a [usize]) -> impl Iterator<Item = f64> + 'a {
    idx.iter().map(|&j| points[j].iter().map(|v| v * v).sum())
}

/// The points `points[idx]` by coordinate (see [`Node`]'s `coords`).
fn by_coordinate<'a>(points: &'a [[f64; DIM]], idx: &'a [usize]) -> impl Iterator<Item = f64> + 'a {
    (0..DIM).flat_map(move |d| idx.iter().map(move |&j| points[j][d]))
}

/// The blend of the module docs, Σ_s ψ̃_s a_s(x): from the k + 1 nearest nodes (squared distance, pair), either
/// the pair the query sits on (`Err(s)`: weight 1 there, also when only one pair is accepted), or the blended nodes
/// with their tapered shares ψ̃_s into `nodes` (those tapered to 0 left out).
fn blend(nearest: &[(f64, usize)], nodes: &mut Vec<(usize, f64)>) -> Result<(), usize> {
    nodes.clear();
    let Some(&(d0, s0)) = nearest.first() else { return Ok(()) };
    if d0 == 0.0 || nearest.len() == 1 {
        return Err(s0);
    }
    let (blended, outer) = nearest.split_at(nearest.len() - 1);
    let r = outer[0].0.sqrt();
    let psi = |d2: f64| {
        let d = d2.sqrt();
        let t = (r - d).max(0.0) / (r * d);
        t * t
    };
    let total: f64 = blended.iter().map(|&(d2, _)| psi(d2)).sum();
    // All blended nodes as far as the next one (a tie of measure zero): an equal blend.
    if !(total > 0.0 && total.is_finite()) {
        nodes.extend(blended.iter().map(|&(_, s)| (s, 1.0 / blended.len() as f64)));
        return Ok(());
    }
    // The taper: each share less τ, cut at 0, renormalised. Continuous in x (a node fades out as its share falls
    // to τ), still a partition of unity, and the nodes of small share are not evaluated. τ < 1/k ≤ the largest
    // share, so something is kept.
    let tau = TAPER.min(0.5 / blended.len() as f64);
    let mut kept = 0.0;
    for &(d2, s) in blended {
        let share = psi(d2) / total - tau;
        if share > 0.0 {
            nodes.push((s, share));
            kept += share;
        }
    }
    nodes.iter_mut().for_each(|n| n.1 /= kept);
    Ok(())
}

/// Sorts `out` by pair and adds the weights of repeated pairs.
fn merge_sorted(out: &mut Vec<(usize, f64)>) {
    out.sort_unstable_by_key(|&(j, _)| j);
    let mut merged = 0usize;
    for t in 0..out.len() {
        if merged > 0 && out[merged - 1].0 == out[t].0 {
            out[merged - 1].1 += out[t].1;
        } else {
            out[merged] = out[t];
            merged += 1;
        }
    }
    out.truncate(merged);
}

/// The sampled pairs of a model embedded for the joint interpolant, with a k-d tree and every pair's local
/// interpolant, fitted on first use. Pair `p = i · n_view + j` stands for light i and view j.
#[derive(Clone)]
pub struct PairSpace {
    params: JointParams,
    n_view: usize,
    points: Vec<[f64; DIM]>,
    tree: KdTree<DIM>,
    /// Per pair, its local interpolant (fitted when a query first blends it).
    nodes: Vec<OnceLock<Node>>,
    /// m actually used (at most the number of pairs).
    m: usize,
    /// A number of its own (shared by clones, which hold the same pairs), so that scratch state built in one space
    /// is never read in another.
    id: u64,
}

impl std::fmt::Debug for PairSpace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PairSpace").field("params", &self.params).field("pairs", &self.points.len()).finish()
    }
}

impl PairSpace {
    /// Embeds every (light i, view j) pair of the given unit vectors (the sampled directions of the two modes).
    pub fn new(params: JointParams, lights: &[[f64; 3]], views: &[[f64; 3]]) -> Self {
        let points: Vec<[f64; DIM]> =
            lights.iter().flat_map(|&l| views.iter().map(move |&v| embed(&params, v, l))).collect();
        let tree = KdTree::new(&points);
        let m = params.local.clamp(1, points.len().max(1));
        let nodes = (0..points.len()).map(|_| OnceLock::new()).collect();
        static NEXT_ID: AtomicU64 = AtomicU64::new(1);
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        Self { params, n_view: views.len(), points, tree, nodes, m, id }
    }

    /// The parameters.
    pub fn params(&self) -> &JointParams {
        &self.params
    }

    /// Number of views per light (pair `p` is light `p / n_view`, view `p % n_view`).
    pub fn n_view(&self) -> usize {
        self.n_view
    }

    /// Number of sampled pairs.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Node s's local interpolant on the m pairs nearest to it among those `keep` accepts.
    fn fit_node(&self, s: usize, keep: &impl Fn(usize) -> bool) -> Node {
        let mut near = vec![(0.0, 0usize); self.m];
        let found = self.tree.nearest(&self.points[s], keep, &mut near);
        let idx: Vec<usize> = near[..found].iter().map(|&(_, j)| j).collect();
        Node::new(&self.points, s, &idx, &self.params)
    }

    /// The weights over pairs of a query (unit view and light vectors, already clamped onto the sampled hulls).
    pub fn weights(&self, view: [f64; 3], light: [f64; 3]) -> Weights {
        let mut out = Vec::new();
        self.weights_into(view, light, &mut JointScratch::default(), &mut out);
        Weights(out)
    }

    /// [`PairSpace::weights`] into `out` (sorted by pair), reusing `scratch`.
    pub fn weights_into(
        &self,
        view: [f64; 3],
        light: [f64; 3],
        scratch: &mut JointScratch,
        out: &mut Vec<(usize, f64)>,
    ) {
        self.weights_unsorted_into(view, light, scratch, out);
        out.sort_unstable_by_key(|&(p, _)| p);
    }

    /// [`PairSpace::weights_into`] with the pairs in no particular order (each once). Consecutive queries that are
    /// close (the pixels of a row) start their k-d tree search from the previous query's nearest pairs.
    pub(crate) fn weights_unsorted_into(
        &self,
        view: [f64; 3],
        light: [f64; 3],
        scratch: &mut JointScratch,
        out: &mut Vec<(usize, f64)>,
    ) {
        let x = embed(&self.params, view, light);
        let JointScratch { best, nodes, query, shell } = scratch;
        let found = self.nearest_blended(&x, shell, best);
        out.clear();
        if let Err(s) = blend(&best[..found], nodes) {
            out.push((s, 1.0));
            return;
        }
        query.start(self.points.len());
        for &(s, scale) in nodes.iter() {
            let node = self.nodes[s].get_or_init(|| self.fit_node(s, &|_| true));
            node.accumulate(&x, self.params.kernel, scale, query, out);
        }
        query.finish(out);
    }

    /// The k + 1 nearest pairs to `x` (the blend's nodes and its radius) into `best`, as [`KdTree::nearest`] finds
    /// them, but from `shell` when it covers them: a query close to the shell's anchor scans the shell's few pairs
    /// instead of searching the tree (the pixels of a row), and a query outside it re-anchors the shell.
    fn nearest_blended(&self, x: &[f64; DIM], shell: &mut Shell, best: &mut Vec<(f64, usize)>) -> usize {
        let k = (self.params.blend.max(2) + 1).min(self.points.len());
        if k == 0 {
            return 0;
        }
        let delta = dist(x, &shell.anchor);
        if shell.space == self.id && best.len() == k && delta < shell.radius {
            // The scan's k-th distance d bounds the true one, so every pair nearer than d lies within d + δ of the
            // anchor: inside the shell when d + δ ≤ its radius, and then the scan found the k nearest exactly.
            // Distances to every member from the coordinate rows (vectorised, off by rounding), then the exact
            // distance of each member that may be among the k best.
            let x2: f64 = x.iter().map(|v| v * v).sum();
            let d = &mut shell.d;
            d.clear();
            d.resize(shell.members.len(), 0.0);
            let sum = tt_core::contract::distances_f64(&shell.coords, &shell.norms, x, d);
            debug_assert!(sum.is_ok(), "the shell's coordinates follow its members: {sum:?}");
            let mut found = 0;
            for (&approx, &j) in d.iter().zip(&shell.members) {
                if found < k || approx * approx <= best[k - 1].0 + 1e-12 * (1.0 + x2) {
                    KdTree::<DIM>::offer(best, &mut found, (crate::kdtree::dist2(x, &self.points[j]), j));
                }
            }
            if found == k && best[k - 1].0.sqrt() + delta <= shell.radius * (1.0 - 1e-9) {
                shell.hits += 1;
                return found;
            }
        }
        let found = if best.len() == k {
            self.tree.nearest_from(x, best)
        } else {
            best.resize(k, (0.0, 0));
            self.tree.nearest(x, &|_| true, best)
        };
        // Queries that do not follow each other (a renderer's random rays): when the last shell answered none, the
        // next SKIP queries search the tree only, so building shells costs them little.
        if shell.skip > 0 {
            shell.skip -= 1;
            return found;
        }
        if shell.space == self.id && shell.hits == 0 {
            shell.space = 0;
            shell.skip = SKIP;
            return found;
        }
        // Re-anchor: every pair within twice the k-th distance, so the next queries within about that distance of
        // this one are answered from the shell.
        let radius = 2.0 * best[found - 1].0.sqrt();
        shell.members.clear();
        self.tree.within(x, radius * radius, &mut shell.members);
        shell.coords.clear();
        shell.coords.extend(by_coordinate(&self.points, &shell.members));
        shell.norms.clear();
        shell.norms.extend(norms(&self.points, &shell.members));
        shell.anchor = *x;
        shell.radius = radius;
        shell.space = self.id;
        shell.hits = 0;
        found
    }

    /// The weights the interpolant built on the pairs `keep` accepts gives a query (cross-validation: a held-out
    /// light and view left out), fitting the local interpolants it needs on the fly.
    pub(crate) fn weights_without(
        &self,
        view: [f64; 3],
        light: [f64; 3],
        keep: &impl Fn(usize) -> bool,
        out: &mut Vec<(usize, f64)>,
    ) {
        let x = embed(&self.params, view, light);
        let mut best = vec![(0.0, 0usize); self.params.blend.max(2) + 1];
        let found = self.tree.nearest(&x, keep, &mut best);
        let mut nodes = Vec::new();
        out.clear();
        if let Err(s) = blend(&best[..found], &mut nodes) {
            out.push((s, 1.0));
            return;
        }
        let mut near = vec![(0.0, 0usize); self.m];
        for (s, scale) in nodes {
            let f = self.tree.nearest(&self.points[s], keep, &mut near);
            let idx: Vec<usize> = near[..f].iter().map(|&(_, j)| j).collect();
            push_cardinals_at(&self.points, s, &idx, &self.params, &x, scale, out);
        }
        merge_sorted(out);
    }
}

/// No entry yet (see [`Query::slot`]).
const NONE: u32 = u32::MAX;

/// One query's accumulators: per pair, where its summed weight sits in the output, so that a pair shared by several
/// local interpolants is summed in place and resetting costs the output's pairs only.
#[derive(Debug, Clone, Default)]
struct Query {
    /// Per pair, its index in the output ([`NONE`] between queries).
    slot: Vec<u32>,
    /// A local interpolant's right-hand side [φ(|x − e_j|); p(x)].
    b: Vec<f64>,
    /// A local interpolant's cardinal values.
    a: Vec<f64>,
}

impl Query {
    fn start(&mut self, pairs: usize) {
        self.slot.resize(pairs, NONE);
    }

    /// Every slot back to empty, for the pairs of the finished output.
    fn finish(&mut self, out: &[(usize, f64)]) {
        for &(p, _) in out {
            self.slot[p] = NONE;
        }
    }
}

/// The pairs within `radius` of an earlier query, `anchor` (see [`PairSpace::nearest_blended`]).
#[derive(Debug, Clone, Default)]
struct Shell {
    /// The [`PairSpace::id`] of the space it was built in (0: none yet).
    space: u64,
    anchor: [f64; DIM],
    radius: f64,
    /// The pairs, and their embedded points by coordinate, with their squared norms.
    members: Vec<usize>,
    coords: Vec<f64>,
    norms: Vec<f64>,
    /// A query's distances to the members.
    d: Vec<f64>,
    /// Queries it answered since it was anchored.
    hits: usize,
    /// Queries left that search the tree without building a shell.
    skip: usize,
}

/// Queries that search the tree only after a shell answered none (see [`PairSpace::nearest_blended`]).
const SKIP: usize = 16;

/// Reusable buffers for many [`PairSpace::weights_into`] calls.
#[derive(Debug, Clone, Default)]
pub struct JointScratch {
    shell: Shell,
    /// The previous query's k + 1 nearest pairs (the next search's seed).
    best: Vec<(f64, usize)>,
    /// The blended nodes and their weights.
    nodes: Vec<(usize, f64)>,
    query: Query,
}

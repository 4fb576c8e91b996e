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
//!   w(x) = Σ_s ψ_s a_s(x) / Σ_s ψ_s.
//!
//! Hence: w sums to 1; at a sampled pair ψ_s → ∞ and a_s is exact there, so the pair is reproduced with weight
//! exactly 1; w is continuous everywhere (C⁰: a pair entering or leaving the k nearest has d_s = R, weight 0); it is
//! defined for every query (queries outside a mode's sampled hull are first moved onto it, as for the separable
//! interpolants); and the work per query is one k-d tree search plus k local evaluations of m terms, independent
//! of the number of pairs. The free parameters (α, β, m, k) are chosen per model by cross-validation
//! ([`crate::choose`]).

use std::sync::OnceLock;

use nalgebra::DMatrix;

use crate::hemisphere::Weights;
use crate::kdtree::KdTree;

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
    /// Polynomial terms as coefficients over (1, x₁, …, x_D), orthonormal on the node's points; the constant is
    /// always kept, linear terms dependent on the others (a coordinate constant there) are dropped.
    poly: Vec<[f64; DIM + 1]>,
    /// The first m rows of the inverse of `[[K, P], [Pᵀ, 0]]`, row-major (m × (m + q)).
    rows: Vec<f64>,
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
                let mut rows = Vec::with_capacity(m * (m + q));
                for r in 0..m {
                    rows.extend(inv.row(r).iter());
                }
                Self { pairs: idx.to_vec(), poly, rows }
            }
            None => {
                let mut constant = [0.0; DIM + 1];
                constant[0] = 1.0;
                Self { pairs: vec![s], poly: vec![constant], rows: vec![0.0, 1.0] }
            }
        }
    }

    /// Pushes `(pair, scale · a_j(x))` for every cardinal function a_j of the node (`b`: scratch).
    fn eval(
        &self,
        points: &[[f64; DIM]],
        x: &[f64; DIM],
        kernel: Kernel,
        scale: f64,
        b: &mut Vec<f64>,
        out: &mut Vec<(usize, f64)>,
    ) {
        let (m, q) = (self.pairs.len(), self.poly.len());
        b.clear();
        b.extend(self.pairs.iter().map(|&j| kernel.phi(dist(x, &points[j]))));
        b.extend(self.poly.iter().map(|c| poly_eval(c, x)));
        for (row, &j) in self.rows.chunks_exact(m + q).zip(&self.pairs) {
            let a: f64 = row.iter().zip(b.iter()).map(|(c, d)| c * d).sum();
            out.push((j, scale * a));
        }
    }
}

/// The terms of Σ_s ψ_s a_s(x) / Σ_s ψ_s over the blended nodes (see the module docs) into `out`, a pair possibly
/// repeated (callers merge them).
/// `nearest` holds the k + 1 nearest nodes as (squared distance, pair); `push(s, scale, out)` pushes node s's
/// cardinal functions at x, scaled.
fn blend(
    nearest: &[(f64, usize)],
    push: &mut impl FnMut(usize, f64, &mut Vec<(usize, f64)>),
    out: &mut Vec<(usize, f64)>,
) {
    out.clear();
    let Some(&(d0, s0)) = nearest.first() else { return };
    if d0 == 0.0 || nearest.len() == 1 {
        out.push((s0, 1.0));
        return;
    }
    let (blended, outer) = nearest.split_at(nearest.len() - 1);
    let r = outer[0].0.sqrt();
    let psi = |d2: f64| {
        let d = d2.sqrt();
        let t = (r - d).max(0.0) / (r * d);
        t * t
    };
    let mut total: f64 = blended.iter().map(|&(d2, _)| psi(d2)).sum();
    // All blended nodes as far as the next one (a tie of measure zero): an equal blend.
    let equal = !(total > 0.0 && total.is_finite());
    if equal {
        total = blended.len() as f64;
    }
    for &(d2, s) in blended {
        let ps = if equal { 1.0 } else { psi(d2) };
        if ps > 0.0 {
            push(s, ps / total, out);
        }
    }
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
        Self { params, n_view: views.len(), points, tree, nodes, m }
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
        let x = embed(&self.params, view, light);
        scratch.best.resize(self.params.blend.max(2) + 1, (0.0, 0));
        let found = self.tree.nearest(&x, &|_| true, &mut scratch.best);
        let JointScratch { best, raw, dense, seen, rhs } = scratch;
        let mut push = |s: usize, scale: f64, out: &mut Vec<(usize, f64)>| {
            let node = self.nodes[s].get_or_init(|| self.fit_node(s, &|_| true));
            node.eval(&self.points, &x, self.params.kernel, scale, rhs, out);
        };
        blend(&best[..found], &mut push, raw);
        // Merge repeated pairs through a dense accumulator over the pairs (cheaper than sorting every term).
        dense.resize(self.points.len(), 0.0);
        seen.resize(self.points.len(), false);
        out.clear();
        for &(p, w) in raw.iter() {
            if !seen[p] {
                seen[p] = true;
                out.push((p, 0.0));
            }
            dense[p] += w;
        }
        out.sort_unstable_by_key(|&(p, _)| p);
        for e in out.iter_mut() {
            e.1 = std::mem::take(&mut dense[e.0]);
            seen[e.0] = false;
        }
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
        let mut push = |s: usize, scale: f64, out: &mut Vec<(usize, f64)>| {
            let mut near = vec![(0.0, 0usize); self.m];
            let f = self.tree.nearest(&self.points[s], keep, &mut near);
            let idx: Vec<usize> = near[..f].iter().map(|&(_, j)| j).collect();
            push_cardinals_at(&self.points, s, &idx, &self.params, &x, scale, out);
        };
        blend(&best[..found], &mut push, out);
        merge_sorted(out);
    }
}

/// Reusable buffers for many [`PairSpace::weights_into`] calls.
#[derive(Debug, Clone, Default)]
pub struct JointScratch {
    best: Vec<(f64, usize)>,
    /// The blend's terms before repeated pairs are merged.
    raw: Vec<(usize, f64)>,
    /// Per pair, its merged weight while merging (zero between calls).
    dense: Vec<f64>,
    /// Per pair, whether it has a term in the current merge (false between calls).
    seen: Vec<bool>,
    /// A local interpolant's right-hand side.
    rhs: Vec<f64>,
}

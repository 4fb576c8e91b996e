//! The `auto` rule: the interpolant (and the joint interpolant's parameters) chosen from the model alone, by
//! cross-validation over held-out (light, view) pairs.
//!
//! A render at a novel pair is a render at a light *and* a view that were not sampled, so the rule holds both out:
//! for a held-out pair (i, j) (light i and view j both off their hemispheres' convex hulls, so that predicting them
//! is interpolation), each candidate predicts the image of pair (i, j) from the pairs of the *other* lights and
//! views only — a separable candidate from the light hemisphere without light i and the view hemisphere without
//! view j, the joint one from the pairs (i′, j′) with i′ ≠ i and j′ ≠ j. The error is measured on the model's own
//! reconstructions d̂_ij = T ×₂ Û_illum\[i\] ×₃ Û_view\[j\] (for a PCA model T c_ij) at an evenly strided subsample of
//! the texel values, ‖Σ_p w_p d̂_p − d̂_ij‖² summed over the held-out pairs; the candidate with the least error
//! wins. No image is needed, and the cost is bounded: at most [`MAX_HELD_OUT`] held-out pairs and about
//! 2²¹ reconstructed values in all.

use nalgebra::DMatrix;
use rayon::prelude::*;
use tt_core::{BasisValues, FactorMode, TensorTexture};

use crate::hemisphere::{Hemisphere, Interp, Weights};
use crate::joint::{JointParams, Kernel, PairSpace};

/// The most held-out pairs scored per candidate.
pub const MAX_HELD_OUT: usize = 256;

/// Reconstructed values held for scoring: about this many (pairs × texel values).
const PROBE_VALUES: usize = 1 << 21;

/// The joint interpolant's parameter grid cross-validated by [`Interp::HalfVector`] and [`Interp::Auto`]: the
/// weight α of the view against the half vector, β of the light, the local size m and the blend size k.
pub const JOINT_CANDIDATES: &[JointParams] = &[
    JointParams { view_weight: 0.75, light_weight: 0.0, local: 48, blend: 6, kernel: Kernel::Linear, linear: false },
    JointParams { view_weight: 0.75, light_weight: 0.5, local: 48, blend: 6, kernel: Kernel::Linear, linear: false },
    JointParams { view_weight: 1.0, light_weight: 0.0, local: 48, blend: 6, kernel: Kernel::Linear, linear: false },
    JointParams { view_weight: 1.0, light_weight: 0.5, local: 48, blend: 6, kernel: Kernel::Linear, linear: false },
];

/// What an interpolant name stands for on one model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Resolved {
    /// Separable weights w_ij = w_l(i) · w_v(j) with these interpolants on the view and light hemispheres.
    Separable {
        /// The view hemisphere's interpolant.
        view: Interp,
        /// The light hemisphere's interpolant.
        light: Interp,
    },
    /// The joint interpolant over sampled pairs ([`crate::joint`]) with these parameters.
    Joint(JointParams),
}

impl std::fmt::Display for Resolved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Resolved::Separable { view, light } if view == light => write!(f, "{view}"),
            Resolved::Separable { view, light } => write!(f, "{view} (view) × {light} (light)"),
            Resolved::Joint(p) => write!(f, "halfvector ({p})"),
        }
    }
}

/// The model's reconstructions at a texel subsample: `values[p · s + k]` is texel value k of pair p.
pub(crate) struct Probe {
    s: usize,
    values: Vec<f64>,
}

/// One texel's `per_texel` basis values as f32.
fn texel_row(values: &BasisValues, t: usize, out: &mut [f32]) {
    let p = out.len();
    match values {
        BasisValues::F32(s) => out.copy_from_slice(&s.as_ref().as_ref()[t * p..(t + 1) * p]),
        BasisValues::F16(s) => {
            for (o, x) in out.iter_mut().zip(&s.as_ref().as_ref()[t * p..(t + 1) * p]) {
                *o = x.to_f32();
            }
        }
    }
}

impl Probe {
    /// The subsampled texel values of every pair: d̂_ij = Û_illum[i]ᵀ T_t Û_view[j] per texel value t for a
    /// two-mode model, T_t · C[row(i, j)] for a PCA model.
    fn new(set: &Setting<'_>) -> Self {
        let model = set.model;
        let (nl, nv) = (set.illum.directions.len(), set.view.directions.len());
        let pairs = nl * nv;
        let texels = model.basis.texels();
        let per = model.basis.per_texel();
        let s = (PROBE_VALUES / pairs.max(1)).clamp(64, 4096).min(texels).max(1);
        let stride = texels / s;
        let picks: Vec<usize> = (0..s).map(|k| k * stride + stride / 2).collect();
        // One column of `values` (texel value k over all pairs) per pick, then transposed to pair-major.
        let columns: Vec<Vec<f64>> = picks
            .par_iter()
            .map(|&t| {
                let mut row = vec![0f32; per];
                texel_row(model.basis.values(), t, &mut row);
                let mut col = vec![0f64; pairs];
                match set.pairs {
                    PairImages::Modes { light_first } => {
                        let (ul, uv) = (&set.illum.u, &set.view.u);
                        let (rl, rv) = (ul.ncols(), uv.ncols());
                        let at = |a: usize, b: usize| if light_first { a * rv + b } else { b * rl + a };
                        // D̂ = Û_illum T_t Û_viewᵀ (nl × nv), as two matrix products.
                        let t = DMatrix::<f64>::from_fn(rl, rv, |a, b| f64::from(row[at(a, b)]));
                        let d = ul * (t * uv.transpose());
                        for i in 0..nl {
                            for j in 0..nv {
                                col[i * nv + j] = d[(i, j)];
                            }
                        }
                    }
                    PairImages::Coefficients { rows, light_stride, view_stride } => {
                        for (p, c) in col.iter_mut().enumerate() {
                            let r = (p / nv) * light_stride + (p % nv) * view_stride;
                            let w = &rows[r * per..(r + 1) * per];
                            *c = row.iter().zip(w).map(|(&a, &b)| f64::from(a) * b).sum();
                        }
                    }
                }
                col
            })
            .collect();
        let mut values = vec![0f64; pairs * s];
        for (k, col) in columns.iter().enumerate() {
            for (p, &v) in col.iter().enumerate() {
                values[p * s + k] = v;
            }
        }
        Self { s, values }
    }

    fn pair(&self, p: usize) -> &[f64] {
        &self.values[p * self.s..(p + 1) * self.s]
    }

    /// ‖Σ_p w_p d̂_p − d̂_target‖² over the subsample.
    fn error(&self, w: &[(usize, f64)], target: usize, acc: &mut [f64]) -> f64 {
        acc.copy_from_slice(self.pair(target));
        acc.iter_mut().for_each(|a| *a = -*a);
        for &(p, wp) in w {
            for (a, &d) in acc.iter_mut().zip(self.pair(p)) {
                *a += wp * d;
            }
        }
        acc.iter().map(|a| a * a).sum()
    }
}

/// How the basis gives a sampled pair's image.
#[derive(Clone, Copy)]
pub(crate) enum PairImages<'a> {
    /// A two-mode model: T ×₂ Û_illum[i] ×₃ Û_view[j], the basis holding the light mode first or second.
    Modes { light_first: bool },
    /// A PCA model: T · C[row], C row-major with the basis's rank per row, row = i · light_stride + j · view_stride.
    Coefficients { rows: &'a [f64], light_stride: usize, view_stride: usize },
}

/// The inputs of the rule: the light and view modes (a PCA model's unfoldings), their hemispheres, and how a pair's
/// image is formed.
pub(crate) struct Setting<'a> {
    pub model: &'a TensorTexture,
    pub illum: &'a FactorMode,
    pub view: &'a FactorMode,
    pub light_hemi: &'a Hemisphere,
    pub view_hemi: &'a Hemisphere,
    pub pairs: PairImages<'a>,
}

/// The scores of every candidate: `(candidate, error)` in the order tried.
pub(crate) struct Scores {
    pub scores: Vec<(Resolved, f64)>,
}

impl Scores {
    /// The candidate with the least error among those `accept` takes (the first on a tie).
    pub fn best(&self, accept: impl Fn(&Resolved) -> bool) -> Option<Resolved> {
        let mut best: Option<(Resolved, f64)> = None;
        for &(r, e) in self.scores.iter().filter(|(r, _)| accept(r)) {
            if !matches!(best, Some((_, b)) if e >= b) {
                best = Some((r, e));
            }
        }
        best.map(|(r, _)| r)
    }
}

/// A small deterministic generator for the held-out subset (xorshift64*).
fn shuffle<T>(items: &mut [T], mut seed: u64) {
    for i in (1..items.len()).rev() {
        seed ^= seed >> 12;
        seed ^= seed << 25;
        seed ^= seed >> 27;
        let r = seed.wrapping_mul(0x2545_F491_4F6C_DD1D);
        items.swap(i, (r % (i as u64 + 1)) as usize);
    }
}

/// The weights of `interp` predicting sample k, from a table of leave-one-out weights.
fn find(table: &[(Interp, usize, Option<Weights>)], interp: Interp, k: usize) -> Option<&Weights> {
    table.iter().find(|(i, kk, _)| *i == interp && *kk == k).and_then(|(_, _, w)| w.as_ref())
}

/// Cross-validates `candidates` on the model (see the module docs).
pub(crate) fn score(set: &Setting<'_>, candidates: &[Resolved]) -> Scores {
    let (nl, nv) = (set.illum.directions.len(), set.view.directions.len());
    let light_hull = set.light_hemi.hull_vertices();
    let view_hull = set.view_hemi.hull_vertices();
    let lights: Vec<usize> = (0..nl).filter(|i| !light_hull.contains(i)).collect();
    let views: Vec<usize> = (0..nv).filter(|j| !view_hull.contains(j)).collect();
    let mut held: Vec<(usize, usize)> = lights.iter().flat_map(|&i| views.iter().map(move |&j| (i, j))).collect();
    if held.is_empty() {
        return Scores { scores: candidates.iter().map(|&c| (c, 0.0)).collect() };
    }
    shuffle(&mut held, 0x9E37_79B9_7F4A_7C15);
    held.truncate(MAX_HELD_OUT);
    let probe = Probe::new(set);
    let distinct = |it: Vec<usize>| {
        let mut v = it;
        v.sort_unstable();
        v.dedup();
        v
    };
    let need_l = distinct(held.iter().map(|&(i, _)| i).collect());
    let need_v = distinct(held.iter().map(|&(_, j)| j).collect());
    let light_units: Vec<[f64; 3]> = set.illum.directions.iter().map(|d| d.to_unit()).collect();
    let view_units: Vec<[f64; 3]> = set.view.directions.iter().map(|d| d.to_unit()).collect();
    // The separable candidates' weights predicting each held-out light (view) from the others.
    let separable: Vec<(Interp, Interp)> = candidates
        .iter()
        .filter_map(|c| match *c {
            Resolved::Separable { view, light } => Some((view, light)),
            Resolved::Joint(_) => None,
        })
        .collect();
    let loo_table =
        |hemi: &Hemisphere, need: &[usize], interps: Vec<Interp>| -> Vec<(Interp, usize, Option<Weights>)> {
            let mut jobs: Vec<(Interp, usize)> = Vec::new();
            for interp in interps {
                if !jobs.iter().any(|&(i, _)| i == interp) {
                    jobs.extend(need.iter().map(|&k| (interp, k)));
                }
            }
            jobs.par_iter().map(|&(interp, k)| (interp, k, hemi.loo_weights(k, interp))).collect()
        };
    let light_loo = loo_table(set.light_hemi, &need_l, separable.iter().map(|&(_, l)| l).collect());
    let view_loo = loo_table(set.view_hemi, &need_v, separable.iter().map(|&(v, _)| v).collect());
    if !separable.is_empty() {
        // Every candidate scores the same pairs: drop those whose reduced hemispheres cannot be triangulated.
        held.retain(|&(i, j)| {
            separable.iter().all(|&(v, l)| find(&light_loo, l, i).is_some() && find(&view_loo, v, j).is_some())
        });
    }
    // Per pair, its (light, view): the held-out test below runs for every pair a search visits.
    let pair_samples: Vec<[u32; 2]> = (0..light_units.len() * nv).map(|p| [(p / nv) as u32, (p % nv) as u32]).collect();
    let scores = candidates
        .iter()
        .map(|&cand| {
            let space = match cand {
                Resolved::Joint(p) => Some(PairSpace::new(p, &light_units, &view_units)),
                Resolved::Separable { .. } => None,
            };
            let errors: Vec<f64> = held
                .par_iter()
                .map(|&(i, j)| {
                    let mut acc = vec![0f64; probe.s];
                    let mut w = Vec::new();
                    match (cand, &space) {
                        (Resolved::Separable { view, light }, _) => {
                            let (Some(wl), Some(wv)) = (find(&light_loo, light, i), find(&view_loo, view, j)) else {
                                return 0.0;
                            };
                            for &(a, x) in wl.entries() {
                                for &(b, y) in wv.entries() {
                                    w.push((a * nv + b, x * y));
                                }
                            }
                        }
                        (Resolved::Joint(_), Some(space)) => {
                            let (li, vj) = (i as u32, j as u32);
                            let keep = |p: usize| {
                                let [a, b] = pair_samples[p];
                                a != li && b != vj
                            };
                            space.weights_without(view_units[j], light_units[i], &keep, &mut w);
                        }
                        (Resolved::Joint(_), None) => return 0.0,
                    }
                    probe.error(&w, i * nv + j, &mut acc)
                })
                .collect();
            (cand, errors.iter().sum())
        })
        .collect();
    Scores { scores }
}

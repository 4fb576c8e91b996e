//! Planar rendering (eq. 8): d = T ×₂ lᵀ ×₃ vᵀ with l, v the interpolated representation vectors of the light and
//! view directions; for a PCA model (one joint `illum*view` mode), d = T c with c the blend of the sampled
//! coefficient vectors by the product of the light and view weights.

use std::borrow::Cow;
use std::sync::{Arc, OnceLock};

use nalgebra::DMatrix;
use rayon::prelude::*;
use tt_core::contract::contract_weights;
use tt_core::mode::{ILLUM, VIEW};

use tt_core::model::Storage;
use tt_core::{Basis, BasisValues, Direction, FactorMode, TensorTexture};

use crate::choose::{score, PairImages, Resolved, Scores, Setting, JOINT_CANDIDATES};
use crate::error::{RenderError, Result};
use crate::hemisphere::{representation_into, Hemisphere, Hint, Interp, Weights};
use crate::joint::{JointScratch, PairSpace};
use crate::pair_sum::{PairRows, PairSumScratch};

/// How the model's modes give the contraction weights of a (view, light) pair.
#[derive(Debug, Clone)]
enum Layout {
    /// Two modes (TensorTextures): w = l ⊗ v in the model's mode order (eq. 8); the indices of `illum` and `view`.
    Pair { illum: usize, view: usize },
    /// One joint mode merging `illum` and `view` (PCA): w = Σ_il Σ_iv w_l(il) · w_v(iv) · C[il·ls + iv·vs], with C
    /// the joint mode matrix held row-major in f64 (`rows`, `samples × rank`).
    Joint { light_stride: usize, view_stride: usize, rank: usize, rows: Vec<f64> },
}

/// A renderer for a two-mode (`illum`, `view`) TensorTexture, or for a PCA model whose one joint mode merges
/// `illum` and `view` ([`tt_core::FactorMode::merges`]): both hemispheres are triangulated once.
#[derive(Debug, Clone)]
pub struct Renderer<'a> {
    model: &'a TensorTexture,
    interp: Interp,
    layout: Layout,
    /// The light and view modes: the model's own for a pair; for a joint mode its unfoldings (see
    /// [`Renderer::illum_mode`]).
    illum_mode: Cow<'a, FactorMode>,
    view_mode: Cow<'a, FactorMode>,
    light_hemi: Hemisphere,
    view_hemi: Hemisphere,
    /// What [`Interp::Auto`] and [`Interp::HalfVector`] stand for, cross-validated on first use.
    choice: OnceLock<Choice>,
    /// The mode rows and per-pair samples that W of a blend over sampled pairs is assembled from.
    pair_rows: PairRows,
    /// Called after each window of texels is rendered (see [`Renderer::with_window_release`]).
    release: Option<Release>,
}

/// The cross-validated choices of a model ([`crate::choose`]).
#[derive(Debug, Clone)]
struct Choice {
    /// [`Interp::Auto`]'s choice.
    auto: Resolved,
    /// [`Interp::HalfVector`]'s choice (always [`Resolved::Joint`]).
    joint: Resolved,
    /// The pairs embedded with the joint choice's parameters.
    space: Arc<PairSpace>,
    /// Every candidate's cross-validation error.
    scores: Vec<(Resolved, f64)>,
}

/// A callback taking a window of texels `t0..t1` whose basis values were read.
#[derive(Clone)]
struct Release(Arc<dyn Fn(usize, usize) + Send + Sync>);

impl std::fmt::Debug for Release {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Release")
    }
}

/// Bytes of basis rendered per window when a release callback is set.
const WINDOW_BYTES: usize = 32 << 20;

/// A window of a basis's storage, `parent[start..end]`, without a copy.
struct Window<T: 'static> {
    parent: Storage<T>,
    start: usize,
    end: usize,
}

impl AsRef<[f32]> for Window<f32> {
    fn as_ref(&self) -> &[f32] {
        &self.parent.as_ref().as_ref()[self.start..self.end]
    }
}

impl AsRef<[half::f16]> for Window<half::f16> {
    fn as_ref(&self) -> &[half::f16] {
        &self.parent.as_ref().as_ref()[self.start..self.end]
    }
}

/// Texels `t0..t1` of `basis` as a basis of their own (sharing the storage).
fn window(basis: &Basis, t0: usize, t1: usize) -> tt_core::Result<Basis> {
    let p = basis.per_texel();
    let (start, end) = (t0 * p, t1 * p);
    let values = match basis.values() {
        BasisValues::F32(s) => BasisValues::F32(Arc::new(Window { parent: Arc::clone(s), start, end })),
        BasisValues::F16(s) => BasisValues::F16(Arc::new(Window { parent: Arc::clone(s), start, end })),
    };
    Basis::new(t1 - t0, basis.ranks().to_vec(), values)
}

fn find_mode(model: &TensorTexture, name: &'static str) -> Result<usize> {
    model.mode_index(name).ok_or_else(|| RenderError::MissingMode {
        name,
        available: model.modes.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", "),
    })
}

fn hemisphere(mode: &FactorMode) -> Result<Hemisphere> {
    Hemisphere::new(&mode.directions).map_err(|source| RenderError::Hemisphere { mode: mode.name.clone(), source })
}

/// The unfolding of a two-mode joint mode matrix C along merged mode `f` (0 or 1), as a plain mode named after it:
/// row i (a sample of that mode) holds C[row(i, j), k] at column `j · rank + k` for each sample j of the other
/// mode, and σ_k at that column. Its leave-one-out error ([`Hemisphere::loo_error`]) is then the render energy
/// of predicting every image of a held-out sample (the PCA basis has orthogonal columns of norm σ_k), the
/// quantity [`Interp::Auto`] minimises for TensorTextures.
fn unfolding(joint: &FactorMode, f: usize) -> FactorMode {
    let dims: Vec<usize> = joint.merges.iter().map(|m| m.directions.len()).collect();
    let (n, other, rank) = (dims[f], dims[1 - f], joint.rank());
    let row = |i: usize, j: usize| if f == 0 { i * dims[1] + j } else { j * dims[1] + i };
    let u = DMatrix::from_fn(n, other * rank, |i, c| joint.u[(row(i, c / rank), c % rank)]);
    let sigma = (0..other * rank).map(|c| joint.sigma.get(c % rank).copied().unwrap_or(1.0)).collect();
    let m = &joint.merges[f];
    FactorMode { name: m.name.clone(), directions: m.directions.clone(), u, sigma, merges: Vec::new() }
}

/// The layout of `model` and its light and view modes (see [`Layout`]).
fn layout(model: &TensorTexture) -> Result<(Layout, Cow<'_, FactorMode>, Cow<'_, FactorMode>)> {
    if let [joint] = &model.modes[..] {
        if joint.is_joint() {
            let merged = || joint.merges.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", ");
            let find = |name: &'static str| {
                joint.merges.iter().position(|m| m.name == name).ok_or_else(|| RenderError::MissingMode {
                    name,
                    available: format!("{} (merged in `{}`)", merged(), joint.name),
                })
            };
            let (il, iv) = (find(ILLUM)?, find(VIEW)?);
            if joint.merges.len() != 2 {
                return Err(RenderError::UnsupportedModes { count: joint.merges.len() });
            }
            let dims: Vec<usize> = joint.merges.iter().map(|m| m.directions.len()).collect();
            let strides = [dims[1], 1];
            let rank = joint.rank();
            let rows =
                (0..joint.samples()).flat_map(|r| (0..rank).map(move |k| (r, k))).map(|rk| joint.u[rk]).collect();
            let layout = Layout::Joint { light_stride: strides[il], view_stride: strides[iv], rank, rows };
            return Ok((layout, Cow::Owned(unfolding(joint, il)), Cow::Owned(unfolding(joint, iv))));
        }
    }
    let illum = find_mode(model, ILLUM)?;
    let view = find_mode(model, VIEW)?;
    if model.modes.len() != 2 {
        return Err(RenderError::UnsupportedModes { count: model.modes.len() });
    }
    Ok((Layout::Pair { illum, view }, Cow::Borrowed(&model.modes[illum]), Cow::Borrowed(&model.modes[view])))
}

impl<'a> Renderer<'a> {
    /// Validates the model, finds the modes named `illum` and `view` (two factor modes, or one joint mode merging
    /// them: a PCA model) and triangulates their sampled directions.
    ///
    /// Errors when the model is inconsistent, lacks either mode, has a number of factor modes other than 2 (or a
    /// joint mode merging other than these 2; use `tt_core::contract::contract` with explicit coefficient
    /// vectors for those), or a mode's directions cannot be triangulated.
    pub fn new(model: &'a TensorTexture, interp: Interp) -> Result<Self> {
        model.validate()?;
        let (layout, illum_mode, view_mode) = layout(model)?;
        let light_hemi = hemisphere(&illum_mode)?;
        let view_hemi = hemisphere(&view_mode)?;
        let modes = match layout {
            Layout::Pair { illum, view } => Some((&model.modes[..], illum < view)),
            Layout::Joint { .. } => None,
        };
        let pair_rows = PairRows::new(modes, light_hemi.len(), view_hemi.len());
        let r = Self {
            model,
            interp,
            layout,
            illum_mode,
            view_mode,
            light_hemi,
            view_hemi,
            choice: OnceLock::new(),
            pair_rows,
            release: None,
        };
        // Resolve the renderer's own interpolant now, outside any parallel render.
        r.resolve(interp);
        Ok(r)
    }

    /// A renderer whose [`Interp::Auto`] stands for `resolved` instead of the cross-validated choice (to render
    /// with a given separable pair of interpolants or given joint parameters); its interpolant is `Auto`.
    pub fn with_resolved(model: &'a TensorTexture, resolved: Resolved) -> Result<Self> {
        let r = Self::new(model, Interp::Barycentric)?;
        let params = match resolved {
            Resolved::Joint(p) => p,
            Resolved::Separable { .. } => JOINT_CANDIDATES[0],
        };
        let space = Arc::new(r.pair_space(params));
        let choice = Choice { auto: resolved, joint: Resolved::Joint(params), space, scores: Vec::new() };
        Ok(Self { interp: Interp::Auto, choice: OnceLock::from(choice), ..r })
    }

    fn pair_space(&self, params: crate::JointParams) -> PairSpace {
        let units = |m: &FactorMode| m.directions.iter().map(|d| d.to_unit()).collect::<Vec<_>>();
        PairSpace::new(params, &units(&self.illum_mode), &units(&self.view_mode))
    }

    /// The cross-validated choices, computed on first use: the separable candidates are the per-mode leave-one-out
    /// choice ([`Hemisphere::choose`]) and the paper's barycentric blend, the joint ones [`JOINT_CANDIDATES`].
    fn choice(&self) -> &Choice {
        self.choice.get_or_init(|| {
            let sep = Resolved::Separable {
                view: self.view_hemi.choose(&self.view_mode),
                light: self.light_hemi.choose(&self.illum_mode),
            };
            let mut candidates = vec![sep];
            let bary = Resolved::Separable { view: Interp::Barycentric, light: Interp::Barycentric };
            if bary != sep {
                candidates.push(bary);
            }
            candidates.extend(JOINT_CANDIDATES.iter().map(|&p| Resolved::Joint(p)));
            let scores = Scores { scores: self.cross_validate(&candidates) };
            let auto = scores.best(|_| true).unwrap_or(sep);
            let params = match scores.best(|r| matches!(r, Resolved::Joint(_))) {
                Some(Resolved::Joint(p)) => p,
                _ => JOINT_CANDIDATES[0],
            };
            let space = Arc::new(self.pair_space(params));
            Choice { auto, joint: Resolved::Joint(params), space, scores: scores.scores }
        })
    }

    /// Every candidate the `auto` rule scored, with its cross-validation error ([`crate::choose`]), in the order
    /// tried; the least wins.
    pub fn scores(&self) -> &[(Resolved, f64)] {
        &self.choice().scores
    }

    /// The cross-validation error of each of `candidates` on this model (the rule of [`crate::choose`]), in order.
    pub fn cross_validate(&self, candidates: &[Resolved]) -> Vec<(Resolved, f64)> {
        let setting = Setting {
            model: self.model,
            illum: &self.illum_mode,
            view: &self.view_mode,
            light_hemi: &self.light_hemi,
            view_hemi: &self.view_hemi,
            pairs: match &self.layout {
                &Layout::Pair { illum, view } => PairImages::Modes { light_first: illum < view },
                Layout::Joint { light_stride, view_stride, rows, .. } => {
                    PairImages::Coefficients { rows, light_stride: *light_stride, view_stride: *view_stride }
                }
            },
        };
        score(&setting, candidates).scores
    }

    /// Renders planes window by window (about 32 MiB of basis each), calling `release(t0, t1)` after each window of
    /// texels: for a memory-mapped basis larger than the memory budget, the caller drops the window's pages there
    /// (mapped pages count in the process's memory), so rendering never holds the whole basis.
    pub fn with_window_release(mut self, release: Arc<dyn Fn(usize, usize) + Send + Sync>) -> Self {
        self.release = Some(Release(release));
        self
    }

    /// True for a PCA model (one joint `illum*view` mode).
    pub fn is_joint(&self) -> bool {
        matches!(self.layout, Layout::Joint { .. })
    }

    /// The model rendered.
    pub fn model(&self) -> &'a TensorTexture {
        self.model
    }

    /// The interpolant used by [`Renderer::render_plane`].
    pub fn interp(&self) -> Interp {
        self.interp
    }

    /// What `interp` stands for on this model: [`Interp::Auto`] and [`Interp::HalfVector`] as cross-validated
    /// ([`crate::choose`]), any other interpolant separable on both modes.
    pub fn resolve(&self, interp: Interp) -> Resolved {
        match interp {
            Interp::Auto => self.choice().auto,
            Interp::HalfVector => self.choice().joint,
            i => Resolved::Separable { view: i, light: i },
        }
    }

    /// The illumination mode. For a PCA model, the joint mode matrix unfolded along the light samples (row il
    /// holds the coefficient vectors of every view under light il; its directions are the light directions).
    pub fn illum_mode(&self) -> &FactorMode {
        &self.illum_mode
    }

    /// The view mode (for a PCA model, the joint mode matrix unfolded along the view samples).
    pub fn view_mode(&self) -> &FactorMode {
        &self.view_mode
    }

    /// The hemisphere of the sampled light directions.
    pub fn light_hemisphere(&self) -> &Hemisphere {
        &self.light_hemi
    }

    /// The hemisphere of the sampled view directions.
    pub fn view_hemisphere(&self) -> &Hemisphere {
        &self.view_hemi
    }

    /// The separable interpolation weights of a (view, light) pair, `(view weights, light weights)`; `None` when
    /// `interp` resolves to the joint interpolant, whose weights are over pairs ([`Renderer::pair_weights`]).
    pub fn lookup(&self, view: Direction, light: Direction, interp: Interp) -> Option<(Weights, Weights)> {
        match self.resolve(interp) {
            Resolved::Separable { view: iv, light: il } => {
                Some((self.view_hemi.weights(view, iv), self.light_hemi.weights(light, il)))
            }
            Resolved::Joint(_) => None,
        }
    }

    /// The interpolation weights of a (view, light) pair over the sampled pairs p = i · n_view + j (light i, view
    /// j), sorted by p: the products w_l(i) · w_v(j) for a separable interpolant, the joint weights otherwise.
    pub fn pair_weights(&self, view: Direction, light: Direction, interp: Interp) -> Weights {
        let mut s = self.scratch();
        self.pair_weights_into(view, light, self.resolve(interp), &mut s);
        s.pairs.sort_unstable_by_key(|&(p, _)| p);
        Weights(s.pairs)
    }

    /// The weights over sampled pairs into `s.pairs`, each pair once, in no particular order.
    fn pair_weights_into(&self, view: Direction, light: Direction, resolved: Resolved, s: &mut Scratch) {
        s.pairs.clear();
        match resolved {
            Resolved::Separable { view: iv, light: il } => {
                let wv = self.view_hemi.weights_with_hint(view, iv, &mut s.view_hint);
                let wl = self.light_hemi.weights_with_hint(light, il, &mut s.light_hint);
                let nv = self.view_hemi.len();
                for &(i, a) in wl.entries() {
                    for &(j, b) in wv.entries() {
                        s.pairs.push((i * nv + j, a * b));
                    }
                }
            }
            Resolved::Joint(_) => {
                let v = self.view_hemi.clamp_to_hull(view, &mut s.view_hint);
                let l = self.light_hemi.clamp_to_hull(light, &mut s.light_hint);
                let space = &self.choice().space;
                space.weights_unsorted_into(v, l, &mut s.joint, &mut s.pairs);
            }
        }
    }

    /// The representation vectors `(v, l)` of a (view, light) pair (rows of Û_view and Û_illum blended with the
    /// interpolation weights, paper §4). A PCA model, or the joint interpolant, has no separate vectors: it gives
    /// the contraction weights ([`Renderer::contraction_weights`]) and an empty vector.
    pub fn coefficients(&self, view: Direction, light: Direction, interp: Interp) -> (Vec<f32>, Vec<f32>) {
        let resolved = self.resolve(interp);
        match (resolved, &self.layout) {
            (Resolved::Separable { view: iv, light: il }, Layout::Pair { .. }) => {
                let wv = self.view_hemi.weights(view, iv);
                let wl = self.light_hemi.weights(light, il);
                (
                    self.view_hemi.representation(self.view_mode(), &wv),
                    self.light_hemi.representation(self.illum_mode(), &wl),
                )
            }
            _ => {
                let mut s = self.scratch();
                self.weights_into(view, light, interp, &mut s);
                (s.w, Vec::new())
            }
        }
    }

    /// The contraction weights of eq. (8) for a (view, light) pair, in the model's mode order: w = l ⊗ v for a
    /// separable interpolant, W = Σ_ij w_ij Û_illum\[i\] ⊗ Û_view\[j\] for the joint one; for a PCA model the blend
    /// Σ_ij w_ij C[row(i, j)] of its coefficient vectors.
    pub fn contraction_weights(&self, view: Direction, light: Direction, interp: Interp) -> Vec<f32> {
        let mut s = self.scratch();
        self.weights_into(view, light, interp, &mut s);
        s.w
    }

    /// Eq. (8): the planar texture (`width · height · channels` values, the input images' layout) seen from `view`
    /// under `light`, with the renderer's interpolant.
    pub fn render_plane(&self, view: Direction, light: Direction) -> Result<Vec<f32>> {
        let mut out = vec![0.0f32; self.model.basis.texels()];
        self.render_plane_into(view, light, &mut out)?;
        Ok(out)
    }

    /// [`Renderer::render_plane`] into `out`, which must hold exactly `width · height · channels` values.
    pub fn render_plane_into(&self, view: Direction, light: Direction, out: &mut [f32]) -> Result<()> {
        let w = self.contraction_weights(view, light, self.interp);
        let basis = &self.model.basis;
        let Some(release) = &self.release else {
            contract_weights(basis, &w, out)?;
            return Ok(());
        };
        if out.len() != basis.texels() {
            return Err(tt_core::TtError::Shape {
                arg: "out",
                detail: format!("output has {} values for {} texels", out.len(), basis.texels()),
            }
            .into());
        }
        let per = (WINDOW_BYTES / (basis.per_texel() * basis.values().value_bytes()).max(1)).max(1);
        for (k, o) in out.chunks_mut(per).enumerate() {
            let t0 = k * per;
            let t1 = t0 + o.len();
            contract_weights(&window(basis, t0, t1)?, &w, o)?;
            (release.0)(t0, t1);
        }
        Ok(())
    }

    /// For a two-mode model and an interpolant that resolves separable: the basis contracted with the view's
    /// representation vector v once, `P[t] = T[t] ×_view v` (`texels × R_illum` values), and the light interpolant;
    /// `None` otherwise. A query at light l then costs R_illum per texel: `T[t] ×₂ lᵀ ×₃ vᵀ = P[t] · l`.
    pub(crate) fn contract_view(&self, view: Direction, interp: Interp) -> Option<(Vec<f32>, Interp)> {
        let (&Layout::Pair { illum, view: vi }, Resolved::Separable { view: iv, light: il }) =
            (&self.layout, self.resolve(interp))
        else {
            return None;
        };
        let v = self.view_hemi.representation(self.view_mode(), &self.view_hemi.weights(view, iv));
        let (ri, rv) = (self.illum_mode.rank(), self.view_mode.rank());
        let basis = &self.model.basis;
        let per = basis.per_texel();
        let light_first = illum < vi;
        let mut p = vec![0.0f32; basis.texels() * ri];
        const TEXELS: usize = 1024;
        p.par_chunks_mut(TEXELS * ri.max(1)).enumerate().for_each(|(c, out)| {
            let mut row = vec![0.0f32; per];
            for (j, o) in out.chunks_exact_mut(ri.max(1)).enumerate() {
                let t = c * TEXELS + j;
                match basis.values() {
                    BasisValues::F32(s) => row.copy_from_slice(&s.as_ref().as_ref()[t * per..(t + 1) * per]),
                    BasisValues::F16(s) => {
                        for (x, h) in row.iter_mut().zip(&s.as_ref().as_ref()[t * per..(t + 1) * per]) {
                            *x = h.to_f32();
                        }
                    }
                }
                for (a, x) in o.iter_mut().enumerate() {
                    *x = if light_first {
                        tt_core::contract::dot_f32(&row[a * rv..(a + 1) * rv], &v)
                    } else {
                        (0..rv).map(|b| row[b * ri + a] * v[b]).sum()
                    };
                }
            }
        });
        Some((p, il))
    }

    /// The light's representation vector l (the blend of Û_illum's rows) into `s.l`, reusing the light hint.
    pub(crate) fn light_vector_into(&self, light: Direction, interp: Interp, s: &mut Scratch) {
        let wl = self.light_hemi.weights_with_hint(light, interp, &mut s.light_hint);
        representation_into(self.illum_mode(), &wl, &mut s.l);
    }

    /// Per-row scratch state for many lookups in a row (curved surfaces): hints plus representation buffers.
    pub(crate) fn scratch(&self) -> Scratch {
        let (ri, rv) = (self.illum_mode().rank(), self.view_mode().rank());
        let p = match self.layout {
            Layout::Pair { .. } => ri * rv,
            Layout::Joint { rank, .. } => rank,
        };
        Scratch {
            view_hint: Hint::default(),
            light_hint: Hint::default(),
            l: vec![0.0; ri],
            v: vec![0.0; rv],
            w: vec![0.0; p],
            texel: vec![0.0; p],
            acc: vec![0.0; p],
            pairs: Vec::new(),
            pair_sum: PairSumScratch::default(),
            joint: JointScratch::default(),
        }
    }

    /// Fills `s.w` with the eq. (8) weights of a (view, light) pair, reusing the hints of `s`.
    pub(crate) fn weights_into(&self, view: Direction, light: Direction, interp: Interp, s: &mut Scratch) {
        let resolved = self.resolve(interp);
        match (&self.layout, resolved) {
            (&Layout::Pair { illum, view: iv }, Resolved::Separable { view: vi, light: li }) => {
                let wv = self.view_hemi.weights_with_hint(view, vi, &mut s.view_hint);
                let wl = self.light_hemi.weights_with_hint(light, li, &mut s.light_hint);
                representation_into(self.view_mode(), &wv, &mut s.v);
                representation_into(self.illum_mode(), &wl, &mut s.l);
                outer(if illum < iv { (&s.l, &s.v) } else { (&s.v, &s.l) }, &mut s.w);
            }
            (&Layout::Pair { .. }, Resolved::Joint(_)) => {
                self.pair_weights_into(view, light, resolved, s);
                self.pair_rows.contract(&s.pairs, &mut s.pair_sum, &mut s.w);
            }
            (Layout::Joint { light_stride, view_stride, rank, rows }, _) => {
                self.pair_weights_into(view, light, resolved, s);
                let samples = rows.len() / (*rank).max(1);
                s.acc.iter_mut().for_each(|a| *a = 0.0);
                // Σ_ij w_ij C[row(i, j)] in f64, from the first term (a single weight 1 gives the row bit for bit).
                let mut first = true;
                for &(p, w) in &s.pairs {
                    let [i, j] = self.pair_rows.samples(p);
                    let r = i as usize * light_stride + j as usize * view_stride;
                    if w == 0.0 || r >= samples {
                        continue;
                    }
                    for (x, &c) in s.acc.iter_mut().zip(&rows[r * rank..(r + 1) * rank]) {
                        *x = if first { w * c } else { *x + w * c };
                    }
                    first = false;
                }
                for (o, &a) in s.w.iter_mut().zip(&s.acc) {
                    *o = a as f32;
                }
            }
        }
    }
}

/// `out = first ⊗ second` (row-major, the second varying fastest), in f32.
fn outer((first, second): (&Vec<f32>, &Vec<f32>), out: &mut [f32]) {
    let n2 = second.len();
    for (a, &x) in first.iter().enumerate() {
        for (b, &y) in second.iter().enumerate() {
            out[a * n2 + b] = x * y;
        }
    }
}

/// Reusable per-row buffers for curved-surface rendering.
pub(crate) struct Scratch {
    pub(crate) view_hint: Hint,
    pub(crate) light_hint: Hint,
    pub(crate) l: Vec<f32>,
    pub(crate) v: Vec<f32>,
    pub(crate) w: Vec<f32>,
    pub(crate) texel: Vec<f32>,
    /// The f64 accumulator of a joint or PCA blend.
    pub(crate) acc: Vec<f64>,
    /// Weights over sampled pairs.
    pub(crate) pairs: Vec<(usize, f64)>,
    /// The buffers of W's assembly from `pairs`.
    pub(crate) pair_sum: PairSumScratch,
    pub(crate) joint: JointScratch,
}

//! Planar rendering (eq. 8): d = T ×₂ lᵀ ×₃ vᵀ with l, v the interpolated representation vectors of the light and
//! view directions; for a PCA model (one joint `illum*view` mode), d = T c with c the blend of the sampled
//! coefficient vectors by the product of the light and view weights.

use std::borrow::Cow;
use std::sync::Arc;

use nalgebra::DMatrix;
use tt_core::contract::{contract_weights, kron};
use tt_core::mode::{ILLUM, VIEW};

use tt_core::model::Storage;
use tt_core::{Basis, BasisValues, Direction, FactorMode, TensorTexture};

use crate::error::{RenderError, Result};
use crate::hemisphere::{representation_into, Hemisphere, Hint, Interp, Weights};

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
    /// What [`Interp::Auto`] stands for on the light and view modes ([`Hemisphere::choose`]).
    auto_light: Interp,
    auto_view: Interp,
    /// Called after each window of texels is rendered (see [`Renderer::with_window_release`]).
    release: Option<Release>,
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

/// Σ_il Σ_iv w_l(il) · w_v(iv) · C[il·ls + iv·vs, :] accumulated in f64 (a single pair of weights 1 reproduces the
/// row bit for bit), into `out` (the joint mode's rank).
fn blend_joint(layout: &Layout, wv: &Weights, wl: &Weights, acc: &mut [f64], out: &mut [f32]) {
    let Layout::Joint { light_stride, view_stride, rank, rows } = layout else { return };
    let samples = rows.len() / (*rank).max(1);
    acc.iter_mut().for_each(|a| *a = 0.0);
    for &(il, a) in wl.entries() {
        for &(iv, b) in wv.entries() {
            let w = a * b;
            let r = il * light_stride + iv * view_stride;
            if w == 0.0 || r >= samples {
                continue;
            }
            for (x, &c) in acc.iter_mut().zip(&rows[r * rank..(r + 1) * rank]) {
                *x += w * c;
            }
        }
    }
    for (o, &a) in out.iter_mut().zip(acc.iter()) {
        *o = a as f32;
    }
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
        let auto_light = light_hemi.choose(&illum_mode);
        let auto_view = view_hemi.choose(&view_mode);
        Ok(Self {
            model,
            interp,
            layout,
            illum_mode,
            view_mode,
            light_hemi,
            view_hemi,
            auto_light,
            auto_view,
            release: None,
        })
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

    /// The interpolants used on the (view, light) modes for `interp`: [`Interp::Auto`] resolved per mode by
    /// leave-one-out cross-validation, any other interpolant as it is.
    pub fn resolve(&self, interp: Interp) -> (Interp, Interp) {
        match interp {
            Interp::Auto => (self.auto_view, self.auto_light),
            i => (i, i),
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

    /// The interpolation weights of a (view, light) pair: `(view weights, light weights)`.
    pub fn lookup(&self, view: Direction, light: Direction, interp: Interp) -> (Weights, Weights) {
        let (iv, il) = self.resolve(interp);
        (self.view_hemi.weights(view, iv), self.light_hemi.weights(light, il))
    }

    /// The representation vectors `(v, l)` of a (view, light) pair (rows of Û_view and Û_illum blended with the
    /// interpolation weights, paper §4). A PCA model has no separate vectors: it gives its joint coefficient
    /// vector ([`Renderer::contraction_weights`]) and an empty one.
    pub fn coefficients(&self, view: Direction, light: Direction, interp: Interp) -> (Vec<f32>, Vec<f32>) {
        let (wv, wl) = self.lookup(view, light, interp);
        if let Layout::Joint { rank, .. } = self.layout {
            let mut c = vec![0.0f32; rank];
            blend_joint(&self.layout, &wv, &wl, &mut vec![0.0; rank], &mut c);
            return (c, Vec::new());
        }
        (self.view_hemi.representation(self.view_mode(), &wv), self.light_hemi.representation(self.illum_mode(), &wl))
    }

    /// The contraction weights of eq. (8) for a (view, light) pair: w = l ⊗ v in the model's mode order; for a PCA
    /// model the product-weight blend Σ_il Σ_iv w_l(il) · w_v(iv) · C[row(il, iv)] of its coefficient vectors.
    pub fn contraction_weights(&self, view: Direction, light: Direction, interp: Interp) -> Vec<f32> {
        let (v, l) = self.coefficients(view, light, interp);
        match self.layout {
            Layout::Joint { .. } => v,
            Layout::Pair { illum, view } if illum < view => kron(&[&l, &v]),
            Layout::Pair { .. } => kron(&[&v, &l]),
        }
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

    /// Per-row scratch state for many lookups in a row (curved surfaces): hints plus representation buffers.
    pub(crate) fn scratch(&self) -> Scratch {
        let (ri, rv, p) = match self.layout {
            Layout::Pair { .. } => {
                let (ri, rv) = (self.illum_mode().rank(), self.view_mode().rank());
                (ri, rv, ri * rv)
            }
            Layout::Joint { rank, .. } => (0, 0, rank),
        };
        Scratch {
            view_hint: Hint::default(),
            light_hint: Hint::default(),
            l: vec![0.0; ri],
            v: vec![0.0; rv],
            w: vec![0.0; p],
            texel: vec![0.0; p],
            acc: vec![0.0; if ri == 0 { p } else { 0 }],
        }
    }

    /// Fills `s.w` with the eq. (8) weights of a (view, light) pair, reusing the hints of `s`.
    pub(crate) fn weights_into(&self, view: Direction, light: Direction, interp: Interp, s: &mut Scratch) {
        let (iv, il) = self.resolve(interp);
        let wv = self.view_hemi.weights_with_hint(view, iv, &mut s.view_hint);
        let wl = self.light_hemi.weights_with_hint(light, il, &mut s.light_hint);
        if let Layout::Joint { .. } = self.layout {
            blend_joint(&self.layout, &wv, &wl, &mut s.acc, &mut s.w);
            return;
        }
        representation_into(self.view_mode(), &wv, &mut s.v);
        representation_into(self.illum_mode(), &wl, &mut s.l);
        let light_first = matches!(self.layout, Layout::Pair { illum, view } if illum < view);
        let (first, second) = if light_first { (&s.l, &s.v) } else { (&s.v, &s.l) };
        let n2 = second.len();
        for (a, &x) in first.iter().enumerate() {
            for (b, &y) in second.iter().enumerate() {
                s.w[a * n2 + b] = x * y;
            }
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
    /// The f64 accumulator of a PCA model's blend.
    pub(crate) acc: Vec<f64>,
}

//! Planar rendering (eq. 8): d = T ×₂ lᵀ ×₃ vᵀ with l, v the interpolated representation vectors of the light and
//! view directions.

use std::sync::Arc;
use tt_core::contract::{contract_weights, kron};
use tt_core::mode::{ILLUM, VIEW};

use tt_core::model::Storage;
use tt_core::{Basis, BasisValues, Direction, FactorMode, TensorTexture};

use crate::error::{RenderError, Result};
use crate::hemisphere::{representation_into, Hemisphere, Hint, Interp, Weights};

/// A renderer for a two-mode (`illum`, `view`) TensorTexture: both hemispheres are triangulated once.
#[derive(Debug, Clone)]
pub struct Renderer<'a> {
    model: &'a TensorTexture,
    interp: Interp,
    illum: usize,
    view: usize,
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

impl<'a> Renderer<'a> {
    /// Validates the model, finds the modes named `illum` and `view` and triangulates their sampled directions.
    ///
    /// Errors when the model is inconsistent, lacks either mode, has a number of factor modes other than 2 (use
    /// `tt_core::contract::contract` with explicit coefficient vectors for those), or a mode's directions cannot be
    /// triangulated.
    pub fn new(model: &'a TensorTexture, interp: Interp) -> Result<Self> {
        model.validate()?;
        let illum = find_mode(model, ILLUM)?;
        let view = find_mode(model, VIEW)?;
        if model.modes.len() != 2 {
            return Err(RenderError::UnsupportedModes { count: model.modes.len() });
        }
        let light_hemi = hemisphere(&model.modes[illum])?;
        let view_hemi = hemisphere(&model.modes[view])?;
        let auto_light = light_hemi.choose(&model.modes[illum]);
        let auto_view = view_hemi.choose(&model.modes[view]);
        Ok(Self { model, interp, illum, view, light_hemi, view_hemi, auto_light, auto_view, release: None })
    }

    /// Renders planes window by window (about 32 MiB of basis each), calling `release(t0, t1)` after each window of
    /// texels: for a memory-mapped basis larger than the memory budget, the caller drops the window's pages there
    /// (mapped pages count in the process's memory), so rendering never holds the whole basis.
    pub fn with_window_release(mut self, release: Arc<dyn Fn(usize, usize) + Send + Sync>) -> Self {
        self.release = Some(Release(release));
        self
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

    /// The illumination mode.
    pub fn illum_mode(&self) -> &FactorMode {
        &self.model.modes[self.illum]
    }

    /// The view mode.
    pub fn view_mode(&self) -> &FactorMode {
        &self.model.modes[self.view]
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
    /// interpolation weights, paper §4).
    pub fn coefficients(&self, view: Direction, light: Direction, interp: Interp) -> (Vec<f32>, Vec<f32>) {
        let (wv, wl) = self.lookup(view, light, interp);
        (self.view_hemi.representation(self.view_mode(), &wv), self.light_hemi.representation(self.illum_mode(), &wl))
    }

    /// The contraction weights w = l ⊗ v of eq. (8) (in the model's mode order) for a (view, light) pair.
    pub fn contraction_weights(&self, view: Direction, light: Direction, interp: Interp) -> Vec<f32> {
        let (v, l) = self.coefficients(view, light, interp);
        if self.illum < self.view {
            kron(&[&l, &v])
        } else {
            kron(&[&v, &l])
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
        let ri = self.illum_mode().rank();
        let rv = self.view_mode().rank();
        Scratch {
            view_hint: Hint::default(),
            light_hint: Hint::default(),
            l: vec![0.0; ri],
            v: vec![0.0; rv],
            w: vec![0.0; ri * rv],
            texel: vec![0.0; ri * rv],
        }
    }

    /// Fills `s.w` with the eq. (8) weights of a (view, light) pair, reusing the hints of `s`.
    pub(crate) fn weights_into(&self, view: Direction, light: Direction, interp: Interp, s: &mut Scratch) {
        let (iv, il) = self.resolve(interp);
        let wv = self.view_hemi.weights_with_hint(view, iv, &mut s.view_hint);
        let wl = self.light_hemi.weights_with_hint(light, il, &mut s.light_hint);
        representation_into(self.view_mode(), &wv, &mut s.v);
        representation_into(self.illum_mode(), &wl, &mut s.l);
        let (first, second) = if self.illum < self.view { (&s.l, &s.v) } else { (&s.v, &s.l) };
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
}

//! The model laid out for the GPU: the basis as half-float RGBA array-texture layers, a separable interpolant baked
//! onto a hemisphere grid per mode, what the interpolant stands for on the model, and the choice of ranks that fit
//! the browser's limits.
//!
//! # Basis texture
//! The basis T (texel-major, `T[t, r]` with `t = (row·W + col)·C + c` and r the flat index over the model's mode
//! order) becomes a `W × H × L` RGBA16F 2D array texture with `L = C·G` layers, `G = ⌈P/4⌉`, P = ∏ ranks: layer
//! `c·G + g`, texel (col, row) holds `T[(row·W + col)·C + c, 4g .. 4g+4]` (zero past P). Texture row 0 is image
//! row 0 (the top), so the shader samples texture coordinate `(u, −v)` with `REPEAT` wrapping and `LINEAR`
//! filtering: the same 4 wrapped taps and weights as `tt_render::surface::bilinear_taps`. Since eq. (9) is linear
//! in T, filtering T and then contracting equals contracting the 4 texels and then blending them.
//!
//! # Interpolant
//! The page shows the interpolant `tt render` uses for the model file ([`resolve`]: `Interp::Auto` resolved by
//! cross-validation on that model), and a reduced or two-mode model viewed in its place is interpolated as that
//! resolution says ([`Prepared::with_resolved`], `tt_render::Renderer::with_resolved`): its sampled directions are
//! the same, so its pair weights are those of `tt render`, with its own mode matrices. A separable resolution has
//! per-mode representation vectors (the direction grids below, and the plane's per-frame vectors); the joint one
//! has only the contraction weights W of a (view, light) pair ([`Prepared::contraction_weights`]): the plane
//! takes W per frame and curved surfaces a table of it ([`crate::table`]).
//!
//! # Direction grids
//! For a separable interpolant, the per-pixel representation vectors of a curved surface (eq. 9) come from an
//! `N × N` grid over the square [−1, 1]² of the stereographic plane, `(x, y, z) ↦ (x, y)/(1 + z)` (the projection
//! `tt_render::hemisphere` uses), one grid per factor mode: grid texel (i, j) (column i, row j from the bottom)
//! holds the row of Û blended with that mode's interpolant's weights at the direction projecting to the texel
//! centre. Points outside the unit disk project from below the horizon and take the clamped lookup of
//! `tt_render::hemisphere::clamped_unit`, so the grid continues smoothly past the rim. Each mode's grid is `⌈R/4⌉`
//! RGBA16F layers. A joint interpolant has no grids.
//!
//! # PCA models
//! A PCA model (one joint `illum*view` mode of rank K) has no per-mode rows to bake. It is laid out as its exact
//! two-mode form ([`crate::pca`]): mode matrices U_l, U_v (orthonormal bases of its coefficient tensor's light and
//! view unfoldings, ranks r_l × r_v) and basis T' = T ×_k Z with the core Z = C ×₁ U_lᵀ ×₂ U_vᵀ, in the layouts
//! above (`illum` is mode 0, `view` mode 1). The basis texture then holds `C·⌈r_l·r_v/4⌉` layers, the grids of a
//! separable interpolant hold U_lᵀ w_l(d) and U_vᵀ w_v(d) (a joint one's W is `Σ_ij w_ij U_l[i] ⊗ U_v[j]`), and the
//! shader is the TensorTextures one; the interpolant is the one `tt_render::Renderer` resolves on the PCA model
//! itself (on its unfoldings), so the page matches `tt render` of the PCA model. All K components stay in T'; over
//! the browser's limits the ranks r_l × r_v are reduced (HOOI of the σ-weighted coefficient tensor,
//! [`crate::pca::PcaFactors::new`]) instead.

use std::sync::Arc;

use half::f16;
use tt_core::fit::compress;
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Direction, ImageFormat, Ranks, TensorTexture};
use tt_render::hemisphere::inverse_stereographic;
use tt_render::{Hemisphere, Interp, Renderer, Resolved, Surface};

use crate::error::{Result, ViewError};
use crate::pca::PcaFactors;
use crate::table::{table_size, Table};

/// Texels per side of each mode's direction grid.
pub const GRID_SIZE: usize = 128;

/// The browser's limits the basis must fit, as reported by the page (`MAX_ARRAY_TEXTURE_LAYERS`,
/// `MAX_TEXTURE_SIZE`) and the memory cap of [`crate::ViewOptions::max_basis_bytes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// The most layers of one array texture.
    pub max_layers: usize,
    /// The largest texture side.
    pub max_size: usize,
    /// The most bytes of half-float basis.
    pub max_bytes: usize,
}

/// Layers of the basis texture for `channels` channels and `per_texel` = ∏ ranks coefficients.
pub fn basis_layers(channels: usize, per_texel: usize) -> usize {
    channels * per_texel.div_ceil(4)
}

/// Bytes of the half-float basis texture of a `texels_2d`-texel image.
pub fn basis_bytes(texels_2d: usize, channels: usize, per_texel: usize) -> usize {
    texels_2d * basis_layers(channels, per_texel) * 4 * 2
}

/// The ranks the viewer shows `model` at before any reduction: a TensorTextures model's own; for a PCA model the
/// ranks [r_l, r_v] of its coefficients' exact two-mode form ([`crate::pca`]).
pub fn view_ranks(model: &TensorTexture) -> Result<Vec<usize>> {
    if model.is_pca() {
        return Ok(PcaFactors::new(model, None)?.full_ranks.to_vec());
    }
    Ok(model.basis.ranks().to_vec())
}

/// The ranks to view `model` with: [`view_ranks`] when they fit `limits`, else the pair (for the two factor modes)
/// of the largest product ∏ r ≤ those ranks that fits (ties: the more balanced pair). Errors when the image itself
/// exceeds the texture size or no ranks fit.
pub fn fit_ranks(model: &TensorTexture, limits: &Limits) -> Result<Vec<usize>> {
    fit_ranks_from(model.format, &view_ranks(model)?, limits)
}

/// [`fit_ranks`] for an image of format `f` viewed at `ranks` before any reduction.
pub fn fit_ranks_from(f: ImageFormat, ranks: &[usize], limits: &Limits) -> Result<Vec<usize>> {
    if f.width > limits.max_size || f.height > limits.max_size {
        return Err(ViewError::TooLarge {
            detail: format!(
                "the {}×{} texture exceeds this browser's largest texture side {}",
                f.width, f.height, limits.max_size
            ),
        });
    }
    let ranks = ranks.to_vec();
    let fits = |p: usize| {
        basis_layers(f.channels, p) <= limits.max_layers
            && basis_bytes(f.width * f.height, f.channels, p) <= limits.max_bytes
    };
    if fits(ranks.iter().product()) {
        return Ok(ranks);
    }
    if ranks.len() != 2 {
        return Err(ViewError::TooLarge {
            detail: format!("a {}-mode model cannot be reduced for viewing", ranks.len()),
        });
    }
    let mut best: Option<(usize, usize, [usize; 2])> = None;
    for a in 1..=ranks[0] {
        for b in 1..=ranks[1] {
            if !fits(a * b) {
                continue;
            }
            let key = (a * b, a.min(b));
            if !matches!(best, Some((p, m, _)) if key <= (p, m)) {
                best = Some((key.0, key.1, [a, b]));
            }
        }
    }
    best.map(|(_, _, r)| r.to_vec()).ok_or_else(|| ViewError::TooLarge {
        detail: format!("even ranks 1×1 exceed the limits ({} layers, {} bytes)", limits.max_layers, limits.max_bytes),
    })
}

/// What the viewer shows of a PCA model ([`crate::pca`]).
#[derive(Debug, Clone)]
pub struct PcaView {
    /// The factorisation of its coefficients at the viewed ranks.
    pub factors: PcaFactors,
    /// The PCA model's own relative error (of its K components).
    pub rel_error: f64,
}

/// A model ready to serve: its basis and direction grids in the GPU layout, and what its interpolant stands for.
#[derive(Debug)]
pub struct Prepared {
    /// The model viewed: the original, its HOOI reduction, or the two-mode form of a PCA model ([`crate::pca`]).
    pub model: Arc<TensorTexture>,
    /// The ranks the model is viewed at without reduction ([`view_ranks`]), when this one was reduced from them.
    pub reduced_from: Option<Vec<usize>>,
    /// Index of the `illum` mode in the viewed model's mode order.
    pub illum: usize,
    /// Index of the `view` mode.
    pub view: usize,
    /// For a PCA model: its factorisation at the viewed ranks.
    pub pca: Option<PcaView>,
    hemispheres: Vec<Hemisphere>,
    /// What the interpolant stands for, resolved on the model the viewer was started with (as `tt render`
    /// resolves it on that model file) and carried to the viewed model, which has the same sampled directions.
    resolved: Resolved,
    /// Per mode (model order), the interpolant of a separable `resolved`; empty for a joint one.
    interps: Vec<Interp>,
}

/// What `interp` stands for on `model` (`tt_render::Renderer::resolve`: [`Interp::Auto`] cross-validated on the
/// model, for a PCA model on its own unfoldings), exactly as `tt render` resolves it.
pub fn resolve(model: &TensorTexture, interp: Interp) -> Result<Resolved> {
    let r = Renderer::new(model, interp).map_err(|e| ViewError::Model { detail: e.to_string() })?;
    Ok(r.resolve(interp))
}

impl Prepared {
    /// [`Prepared::with_resolved`] with the default interpolant resolved on `model` ([`resolve`]).
    pub fn new(model: Arc<TensorTexture>, ranks: &[usize]) -> Result<Self> {
        let resolved = resolve(&model, Interp::default())?;
        Self::with_resolved(model, ranks, resolved)
    }

    /// Checks the model (two modes named `illum` and `view`, or a PCA model whose joint mode merges them;
    /// triangulable directions) and, when `ranks` differ from [`view_ranks`], reduces it: a TensorTextures model
    /// with `tt_core::fit::compress` (HOOI), a PCA model's coefficients with HOOI ([`PcaFactors::new`]). The viewed
    /// model is interpolated as `resolved` says (what an interpolant stands for on `model`, [`resolve`]).
    pub fn with_resolved(model: Arc<TensorTexture>, ranks: &[usize], resolved: Resolved) -> Result<Self> {
        model.validate()?;
        if model.is_pca() {
            return Self::new_pca(&model, ranks, resolved);
        }
        let find = |name: &'static str| {
            model.mode_index(name).ok_or_else(|| ViewError::Model {
                detail: format!(
                    "no `{name}` mode (modes: {})",
                    model.modes.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            })
        };
        let (illum, view) = (find(ILLUM)?, find(VIEW)?);
        if model.modes.len() != 2 {
            return Err(ViewError::Model {
                detail: format!("{} factor modes (the viewer needs 2)", model.modes.len()),
            });
        }
        let (model, reduced_from) = if ranks == model.basis.ranks() {
            (model, None)
        } else {
            // Ranks by name, in the model's own mode order.
            let named: Ranks = model.modes.iter().zip(ranks).map(|(m, &r)| (m.name.clone(), r)).collect();
            let reduced = compress(&model, &named, &HooiOptions::default(), &|_| {})?;
            (Arc::new(reduced), Some(model.basis.ranks().to_vec()))
        };
        Self::finish(model, reduced_from, [illum, view], None, resolved)
    }

    /// The PCA case of [`Prepared::with_resolved`]: the two-mode form (illum, view) at `ranks`.
    fn new_pca(pca: &TensorTexture, ranks: &[usize], resolved: Resolved) -> Result<Self> {
        let &[rl, rv] = ranks else {
            return Err(ViewError::Model {
                detail: format!("ranks {ranks:?} for a PCA model (it needs 2: illum, view)"),
            });
        };
        let factors = PcaFactors::new(pca, Some([rl, rv]))?;
        let full = factors.full_ranks.to_vec();
        let model = Arc::new(factors.model(pca)?);
        let reduced_from = (model.basis.ranks() != full.as_slice()).then_some(full);
        let view = PcaView { factors, rel_error: pca.stats.rel_error() };
        Self::finish(model, reduced_from, [0, 1], Some(view), resolved)
    }

    /// Both constructors' common end: the hemispheres, the per-mode interpolants, and a check that the viewed model
    /// renders.
    fn finish(
        model: Arc<TensorTexture>,
        reduced_from: Option<Vec<usize>>,
        [illum, view]: [usize; 2],
        pca: Option<PcaView>,
        resolved: Resolved,
    ) -> Result<Self> {
        let hemispheres = model
            .modes
            .iter()
            .map(|m| {
                Hemisphere::new(&m.directions)
                    .map_err(|e| ViewError::Model { detail: format!("mode `{}`: {e}", m.name) })
            })
            .collect::<Result<Vec<_>>>()?;
        let interps = match resolved {
            Resolved::Separable { view: iv, light: il } => {
                (0..model.modes.len()).map(|m| if m == illum { il } else { iv }).collect()
            }
            Resolved::Joint(_) => Vec::new(),
        };
        let p = Self { model, reduced_from, illum, view, pca, hemispheres, resolved, interps };
        // Checks that the viewed model renders (modes, directions) before it is served.
        p.renderer()?;
        Ok(p)
    }

    /// What the interpolant stands for on the viewed model (the same at every viewed ranks of one source model).
    pub fn resolved(&self) -> Resolved {
        self.resolved
    }

    /// True when the interpolant is joint: no per-mode vectors or grids; the plane takes W per frame
    /// ([`Prepared::contraction_weights`]), curved surfaces a table of it ([`Prepared::table`]).
    pub fn is_joint(&self) -> bool {
        matches!(self.resolved, Resolved::Joint(_))
    }

    /// The interpolants used per mode (model order) when they are separable; `None` for a joint interpolant.
    pub fn interps(&self) -> Option<&[Interp]> {
        (!self.is_joint()).then_some(&self.interps[..])
    }

    /// A renderer of the viewed model whose `Interp::Auto` (its interpolant) stands for [`Prepared::resolved`]
    /// (`tt_render::Renderer::with_resolved`: the same pair weights as the source model's, with the viewed model's
    /// own mode matrices). Cheap: the joint interpolant's local fits are made as queries need them.
    pub fn renderer(&self) -> Result<Renderer<'_>> {
        Renderer::with_resolved(&self.model, self.resolved).map_err(|e| ViewError::Model { detail: e.to_string() })
    }

    /// The eq. (8) contraction weights W of a (view, light) pair in the viewed model's mode order: l ⊗ v for a
    /// separable interpolant, `Σ_ij w_ij Û_illum[i] ⊗ Û_view[j]` for the joint one.
    pub fn contraction_weights(&self, view: Direction, light: Direction) -> Result<Vec<f32>> {
        let r = self.renderer()?;
        Ok(r.contraction_weights(view, light, r.interp()))
    }

    /// W of every point of a curved `surface` seen from world `view` under world `light`, tabled at
    /// [`table_size`] ([`crate::table`]); errors for the plane.
    pub fn table(&self, surface: Surface, view: Direction, light: Direction) -> Result<Table> {
        self.table_with(&self.renderer()?, surface, view, light)
    }

    /// [`Prepared::table`] with a renderer of [`Prepared::renderer`] kept across frames (its joint interpolant's
    /// local fits are made once).
    pub fn table_with(&self, r: &Renderer<'_>, surface: Surface, view: Direction, light: Direction) -> Result<Table> {
        let size = table_size(surface, self.model.basis.per_texel())
            .ok_or_else(|| ViewError::Model { detail: format!("no table for the {surface}") })?;
        Table::new(r, surface, view, light, size)
    }

    /// For a PCA model, its joint coefficient vector `c = Σ_ab Z[a, b] W_ab` from contraction weights W of the
    /// viewed model ([`Prepared::contraction_weights`], [`crate::pca`]); `None` for a TensorTextures model.
    pub fn joint_coefficients(&self, weights: &[f32]) -> Option<Vec<f32>> {
        let w: Vec<f64> = weights.iter().map(|&x| f64::from(x)).collect();
        Some(self.pca.as_ref()?.factors.coefficients_from_weights(&w).into_iter().map(|x| x as f32).collect())
    }

    /// The representation vector (blended row of Û, paper §4) of mode `mode` at `d` with a separable interpolant;
    /// `None` for a joint one, which has no per-mode vectors.
    pub fn coefficients(&self, mode: usize, d: Direction) -> Option<Vec<f32>> {
        let (h, &interp) = (&self.hemispheres[mode], self.interps.get(mode)?);
        Some(h.representation(&self.model.modes[mode], &h.weights(d, interp)))
    }

    /// The basis in the layout of the module docs, as little-endian half floats.
    pub fn basis_f16(&self) -> Vec<u8> {
        let f = self.model.format;
        let (w, h, c) = (f.width, f.height, f.channels);
        let p = self.model.basis.per_texel();
        let g = p.div_ceil(4);
        let values = self.model.basis.to_f32_vec();
        let mut out = vec![0u8; basis_bytes(w * h, c, p)];
        let layer_len = w * h * 4;
        for pix in 0..w * h {
            for ch in 0..c {
                let t = pix * c + ch;
                let src = &values[t * p..(t + 1) * p];
                for (k, &x) in src.iter().enumerate() {
                    let layer = ch * g + k / 4;
                    let at = 2 * (layer * layer_len + pix * 4 + k % 4);
                    out[at..at + 2].copy_from_slice(&f16::from_f32(x).to_le_bytes());
                }
            }
        }
        out
    }

    /// The direction grid of each mode (model order), concatenated: `⌈R/4⌉` layers of `N × N` RGBA half floats,
    /// grid row 0 at y = −1 of the stereographic plane; `None` for a joint interpolant (no per-mode vectors).
    pub fn grids_f16(&self) -> Option<Vec<u8>> {
        if self.is_joint() {
            return None;
        }
        let n = GRID_SIZE;
        let mut out = Vec::new();
        for (m, mode) in self.model.modes.iter().enumerate() {
            let r = mode.rank();
            let layers = r.div_ceil(4);
            let mut grid = vec![0u8; layers * n * n * 8];
            for j in 0..n {
                for i in 0..n {
                    let p = [(i as f64 + 0.5) / n as f64 * 2.0 - 1.0, (j as f64 + 0.5) / n as f64 * 2.0 - 1.0];
                    let u = inverse_stereographic(p);
                    // Below the horizon (outside the unit disk) the lookup clamps θ, as for any query.
                    let d = Direction::from_vector(u).unwrap_or_else(|| Direction::new_unchecked(0.0, 0.0));
                    let c = self.coefficients(m, d).unwrap_or_default();
                    for (k, &x) in c.iter().enumerate() {
                        let at = 2 * ((k / 4) * n * n * 4 + (j * n + i) * 4 + k % 4);
                        grid[at..at + 2].copy_from_slice(&f16::from_f32(x).to_le_bytes());
                    }
                }
            }
            out.extend_from_slice(&grid);
        }
        Some(out)
    }
}

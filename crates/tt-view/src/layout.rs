//! The model laid out for the GPU: the basis as half-float RGBA array-texture layers, the default interpolant baked
//! onto a hemisphere grid, and the choice of ranks that fit the browser's limits.
//!
//! # Basis texture
//! The basis T (texel-major, `T[t, r]` with `t = (row·W + col)·C + c` and r the flat index over the model's mode
//! order) becomes a `W × H × L` RGBA16F 2D array texture with `L = C·G` layers, `G = ⌈P/4⌉`, P = ∏ ranks: layer
//! `c·G + g`, texel (col, row) holds `T[(row·W + col)·C + c, 4g .. 4g+4]` (zero past P). Texture row 0 is image
//! row 0 (the top), so the shader samples texture coordinate `(u, −v)` with `REPEAT` wrapping and `LINEAR`
//! filtering: the same 4 wrapped taps and weights as `tt_render::surface::bilinear_taps`. Since eq. (9) is linear
//! in T, filtering T and then contracting equals contracting the 4 texels and then blending them.
//!
//! # Direction grids
//! The per-pixel representation vectors of a curved surface (eq. 9) come from an `N × N` grid over the square
//! [−1, 1]² of the stereographic plane, `(x, y, z) ↦ (x, y)/(1 + z)` (the projection `tt_render::hemisphere` uses),
//! one grid per factor mode: grid texel (i, j) (column i, row j from the bottom) holds the row of Û blended with
//! the default interpolant's weights at the direction projecting to the texel centre. Points outside the unit disk
//! project from below the horizon and take the clamped lookup of `tt_render::hemisphere::clamped_unit`, so the
//! grid continues smoothly past the rim. Each mode's grid is `⌈R/4⌉` RGBA16F layers.
//!
//! # PCA models
//! A PCA model (one joint `illum*view` mode of rank K) has no per-mode rows to bake. It is laid out as its exact
//! two-mode form ([`crate::pca`]): mode matrices U_l, U_v (orthonormal bases of its coefficient tensor's light and
//! view unfoldings, ranks r_l × r_v) and basis T' = T ×_k Z with the core Z = C ×₁ U_lᵀ ×₂ U_vᵀ, in the layouts
//! above (`illum` is mode 0, `view` mode 1). The basis texture then holds `C·⌈r_l·r_v/4⌉` layers, the grids hold
//! U_lᵀ w_l(d) and U_vᵀ w_v(d), and the shader is the TensorTextures one; the interpolants are those
//! `tt_render::Renderer` resolves on the PCA model's own unfoldings, so the page matches `tt render` of the PCA
//! model. All K components stay in T'; over the browser's limits the ranks r_l × r_v are reduced (HOOI of the
//! σ-weighted coefficient tensor, [`crate::pca::PcaFactors::new`]) instead.

use std::sync::Arc;

use half::f16;
use tt_core::fit::compress;
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Direction, ImageFormat, Ranks, TensorTexture};
use tt_render::hemisphere::inverse_stereographic;
use tt_render::{Hemisphere, Interp, Renderer};

use crate::error::{Result, ViewError};
use crate::pca::PcaFactors;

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

/// A model ready to serve: its basis and direction grids in the GPU layout, and the hemispheres for per-frame
/// plane coefficients.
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
    /// Per mode, what `tt render`'s default interpolant stands for ([`Interp::Auto`] is resolved per mode by
    /// [`Hemisphere::choose`], as `tt_render::Renderer` does; for a PCA model, the Renderer's own resolution on
    /// the PCA's unfoldings).
    interps: Vec<Interp>,
}

impl Prepared {
    /// Checks the model (two modes named `illum` and `view`, or a PCA model whose joint mode merges them;
    /// triangulable directions) and, when `ranks` differ from [`view_ranks`], reduces it: a TensorTextures model
    /// with `tt_core::fit::compress` (HOOI), a PCA model's coefficients with HOOI ([`PcaFactors::new`]).
    pub fn new(model: Arc<TensorTexture>, ranks: &[usize]) -> Result<Self> {
        model.validate()?;
        if model.is_pca() {
            return Self::new_pca(&model, ranks);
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
        let hemispheres = Self::hemispheres(&model)?;
        let interps = hemispheres
            .iter()
            .zip(&model.modes)
            .map(|(h, m)| match Interp::default() {
                Interp::Auto => h.choose(m),
                i => i,
            })
            .collect();
        Ok(Self { model, reduced_from, illum, view, pca: None, hemispheres, interps })
    }

    /// The PCA case of [`Prepared::new`]: the two-mode form (illum, view) at `ranks`, with the interpolants
    /// `tt_render::Renderer` resolves for the PCA model.
    fn new_pca(pca: &TensorTexture, ranks: &[usize]) -> Result<Self> {
        let r = Renderer::new(pca, Interp::default()).map_err(|e| ViewError::Model { detail: e.to_string() })?;
        let (view_interp, light_interp) = r.resolve(Interp::default());
        let &[rl, rv] = ranks else {
            return Err(ViewError::Model {
                detail: format!("ranks {ranks:?} for a PCA model (it needs 2: illum, view)"),
            });
        };
        let factors = PcaFactors::new(pca, Some([rl, rv]))?;
        let full = factors.full_ranks.to_vec();
        let model = Arc::new(factors.model(pca)?);
        let reduced_from = (model.basis.ranks() != full.as_slice()).then_some(full);
        let hemispheres = Self::hemispheres(&model)?;
        Ok(Self {
            model,
            reduced_from,
            illum: 0,
            view: 1,
            pca: Some(PcaView { factors, rel_error: pca.stats.rel_error() }),
            hemispheres,
            interps: vec![light_interp, view_interp],
        })
    }

    fn hemispheres(model: &TensorTexture) -> Result<Vec<Hemisphere>> {
        model
            .modes
            .iter()
            .map(|m| {
                Hemisphere::new(&m.directions)
                    .map_err(|e| ViewError::Model { detail: format!("mode `{}`: {e}", m.name) })
            })
            .collect()
    }

    /// The interpolants used per mode (model order), as `tt render` resolves its default.
    pub fn interps(&self) -> &[Interp] {
        &self.interps
    }

    /// For a PCA model, its joint coefficient vector at a (view, light) pair, `c = Z ×₁ l ×₂ v` from the viewed
    /// representation vectors ([`crate::pca`]); `None` for a TensorTextures model.
    pub fn joint_coefficients(&self, view: Direction, light: Direction) -> Option<Vec<f32>> {
        let f = &self.pca.as_ref()?.factors;
        let wide = |v: Vec<f32>| v.into_iter().map(f64::from).collect::<Vec<_>>();
        let l = wide(self.coefficients(self.illum, light));
        let v = wide(self.coefficients(self.view, view));
        Some(f.coefficients(&l, &v).into_iter().map(|x| x as f32).collect())
    }

    /// The representation vector (blended row of Û, paper §4) of mode `mode` at `d` with the default interpolant.
    pub fn coefficients(&self, mode: usize, d: Direction) -> Vec<f32> {
        let h = &self.hemispheres[mode];
        h.representation(&self.model.modes[mode], &h.weights(d, self.interps[mode]))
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
    /// grid row 0 at y = −1 of the stereographic plane.
    pub fn grids_f16(&self) -> Vec<u8> {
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
                    let c = self.coefficients(m, d);
                    for (k, &x) in c.iter().enumerate() {
                        let at = 2 * ((k / 4) * n * n * 4 + (j * n + i) * 4 + k % 4);
                        grid[at..at + 2].copy_from_slice(&f16::from_f32(x).to_le_bytes());
                    }
                }
            }
            out.extend_from_slice(&grid);
        }
        out
    }
}

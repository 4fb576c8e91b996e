//! The joint interpolant's contraction weights tabled over a curved surface: what the page samples on the sphere
//! and the cylinder when the default interpolant is joint ([`tt_render::Resolved::Joint`]).
//!
//! A joint (view, light) interpolant has no per-mode representation vectors: its eq. (9) weights at a pixel are
//! W(v, l) = `Σ_ij w_ij(v, l) Û_illum[i] ⊗ Û_view[j]` (`tt_render::Renderer::contraction_weights`), whose lookup (a
//! k-d tree search and local spline fits over the sampled pairs) cannot run in a fragment shader, and which cannot
//! be baked per mode as the separable grids are ([`crate::layout`]). For one world view and light, though, a
//! pixel's local directions depend only on the frame of its surface point, and that frame is a function of the
//! surface's own parameters: longitude λ and latitude β on the sphere, λ alone on the cylinder. So the server
//! tables W per frame over those parameters (before tiling) and the shader blends the table bilinearly
//! (`LINEAR` filtering):
//!
//! - **sphere**: `N_λ × N_β` entries, entry (i, j) at λ_i = −π + 2π(i + ½)/N_λ and β_j = −π/2 + πj/(N_β − 1) (both
//!   poles are rows, where the frame still turns with λ); a surface point of texture coordinates (u, v) (the UV of
//!   `tt_render::surface`, u = λ/π + ½, v = β/π + ½) samples the table at `(u/2 + ¼, (v(N_β − 1) + ½)/N_β)`,
//!   wrapping (`REPEAT`) in the first coordinate and clamping (`CLAMP_TO_EDGE`) in the second;
//! - **cylinder**: `N_λ × 1` entries at the same λ_i, sampled at `(u/2 + ¼, ½)`.
//!
//! Only the entries within one cell of a point that is both visible and lit are computed: the bilinear taps of a
//! pixel that is drawn reach no other entry (the bound is in [`Table::new`]), so the others may hold anything.
//! On the page the table is a 2D array texture of `⌈P/4⌉` RGBA16F layers of `N_λ × N_β` texels, P = ∏ ranks:
//! texel (i, j) of layer g holds `W[4g .. 4g+4]` (zero past P) of entry (i, j), row j = 0 at β = −π/2 (the bottom
//! of the texture). Each frame sends only the computed entries, as runs along λ ([`Table::spans`]), which the page
//! writes into that texture and leaves the rest as it was ([`Table::to_spans_f16`] has the format). A frame computes
//! and sends only the visible and lit part, plus one cell (docs/interpolation.md has the measured shares).
//!
//! # Resolution and error
//! The sphere's table is [`SPHERE_TABLE`], the cylinder's [`CYLINDER_TABLE`], fewer entries when that would exceed
//! [`TABLE_MAX_BYTES`] of half floats ([`table_size`]). The table is an approximation of the exact per-pixel
//! lookup: W is only C⁰ in the local directions (the joint interpolant's blend of local interpolants has kinks
//! where a sampled pair enters the k nearest), and the half floats round it. [`render_tabled`] renders on the CPU
//! what the page renders from a table, so that its error against `tt_render::Renderer::render_surface` (exact per
//! pixel) can be measured; `tests/table.rs` bounds it and `examples/table_error.rs` prints it for other
//! resolutions.

use std::f64::consts::PI;

use half::f16;
use tt_core::contract::texel_value;
use tt_core::{Direction, TensorTexture};
use tt_render::surface::{bilinear_taps, intersect, pixel_ray};
use tt_render::{RenderImage, Renderer, Surface, SurfaceRender};

use crate::error::{Result, ViewError};

/// Entries of the sphere's table, `[N_λ, N_β]`.
pub const SPHERE_TABLE: [usize; 2] = [128, 64];

/// Entries of the cylinder's table along λ.
pub const CYLINDER_TABLE: usize = 512;

/// The most bytes of half floats one table may take; larger P gets fewer entries ([`table_size`]).
pub const TABLE_MAX_BYTES: usize = 16 << 20;

/// The table size `[N_λ, N_β]` of `surface` for `per_texel` = P weights per entry: [`SPHERE_TABLE`] or
/// [`CYLINDER_TABLE`] × 1, both sides scaled down alike (the sphere's) or N_λ alone (the cylinder's) when the
/// half-float table would exceed [`TABLE_MAX_BYTES`]; at least 8 × 2 (sphere) or 8 × 1. `None` for the plane,
/// which takes its one W per frame.
pub fn table_size(surface: Surface, per_texel: usize) -> Option<[usize; 2]> {
    let per_entry = per_texel.div_ceil(4) * 4 * 2;
    let max_entries = (TABLE_MAX_BYTES / per_entry.max(1)).max(1);
    match surface {
        Surface::Plane => None,
        Surface::Sphere => {
            let [nu, nv] = SPHERE_TABLE;
            let scale = ((max_entries as f64) / (nu * nv) as f64).sqrt().min(1.0);
            let fit = |n: usize, min: usize| ((n as f64 * scale).floor() as usize).max(min);
            Some([fit(nu, 8), fit(nv, 2)])
        }
        Surface::Cylinder => Some([CYLINDER_TABLE.min(max_entries).max(8), 1]),
    }
}

/// The world-space tangent frame (tangent, bitangent, normal) of the surface at longitude λ and latitude β (β is
/// ignored for the cylinder), as `tt_render::surface::intersect` gives it.
fn frame(surface: Surface, lambda: f64, beta: f64) -> [[f64; 3]; 3] {
    let (sl, cl) = lambda.sin_cos();
    match surface {
        Surface::Sphere => {
            let (sb, cb) = beta.sin_cos();
            [[cl, 0.0, -sl], [-sl * sb, cb, -cl * sb], [sl * cb, sb, cl * cb]]
        }
        _ => [[cl, 0.0, -sl], [0.0, 1.0, 0.0], [sl, 0.0, cl]],
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The contraction weights W of one frame tabled over a curved surface (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The surface (sphere or cylinder).
    pub surface: Surface,
    /// Entries along λ.
    pub nu: usize,
    /// Entries along β (1 for the cylinder).
    pub nv: usize,
    /// Weights per entry, P = ∏ ranks of the model.
    pub per: usize,
    /// W of entry (i, j) at `((j · nu + i) · per) ..`, 0 where not computed.
    pub values: Vec<f32>,
    /// Whether entry (i, j) (at `j · nu + i`) was computed.
    pub computed: Vec<bool>,
}

impl Table {
    /// Tables `renderer`'s contraction weights with its own interpolant (`Interp::Auto` of a renderer made with
    /// `Renderer::with_resolved`) for world directions `view`, `light` over `surface` at `size` = `[N_λ, N_β]`
    /// ([`table_size`]). Entry e is computed when n·v > −δ and n·l > −δ at it, δ = Δλ + Δβ (one cell's sides):
    /// every point of the cells around e has a normal within δ of e's, so a pixel that is drawn (n·v > 0, n·l > 0)
    /// has only computed entries among its taps. Entries are computed on every available core.
    pub fn new(
        renderer: &Renderer<'_>,
        surface: Surface,
        view: Direction,
        light: Direction,
        size: [usize; 2],
    ) -> Result<Self> {
        let [nu, nv] = size;
        let sphere = match surface {
            Surface::Sphere if nu >= 1 && nv >= 2 => true,
            Surface::Cylinder if nu >= 1 && nv == 1 => false,
            _ => {
                return Err(ViewError::Model { detail: format!("no {nu} × {nv} table for the {surface}") });
            }
        };
        let per = renderer.model().basis.per_texel();
        let lambda = |i: usize| -PI + 2.0 * PI * (i as f64 + 0.5) / nu as f64;
        let beta = |j: usize| if sphere { -PI / 2.0 + PI * j as f64 / (nv - 1) as f64 } else { 0.0 };
        let dl = 2.0 * PI / nu as f64;
        let db = if sphere { PI / (nv - 1) as f64 } else { 0.0 };
        // Two points of one cell are at most Δλ + Δβ apart on the unit sphere or cylinder (along a parallel, then a
        // meridian); a little more for rounding.
        let delta = 1.001 * (dl + db);
        let (vw, lw) = (view.to_unit(), light.to_unit());
        let entry = |e: usize| -> Option<Vec<f32>> {
            let [t, b, n] = frame(surface, lambda(e % nu), beta(e / nu));
            if !(dot(n, vw) > -delta && dot(n, lw) > -delta) {
                return None;
            }
            let local = |w: [f64; 3]| Direction::from_vector([dot(w, t), dot(w, b), dot(w, n)]);
            let (vd, ld) = (local(vw)?, local(lw)?);
            Some(renderer.contraction_weights(vd, ld, renderer.interp()))
        };
        let entries = nu * nv;
        let mut values = vec![0.0f32; entries * per];
        let mut computed = vec![false; entries];
        // Rows go to the workers one at a time: the computed entries cluster in a few rows.
        let rows = std::sync::Mutex::new(values.chunks_mut(nu * per).zip(computed.chunks_mut(nu)).enumerate());
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, nv);
        std::thread::scope(|scope| {
            for _ in 0..threads {
                // The lock is held for taking a row only (the guard is dropped inside `and_then`).
                let next = || rows.lock().ok().and_then(|mut r| r.next());
                scope.spawn(move || {
                    while let Some((j, (out, done))) = next() {
                        for (i, (o, d)) in out.chunks_exact_mut(per).zip(done.iter_mut()).enumerate() {
                            if let Some(w) = entry(j * nu + i) {
                                o.copy_from_slice(&w);
                                *d = true;
                            }
                        }
                    }
                });
            }
        });
        Ok(Self { surface, nu, nv, per, values, computed })
    }

    /// The table's texture coordinate of a surface point of texture coordinates (u, v) (before tiling), as the
    /// shader computes it (module docs).
    pub fn coord(&self, u: f64, v: f64) -> [f64; 2] {
        [u / 2.0 + 0.25, (v * (self.nv as f64 - 1.0) + 0.5) / self.nv as f64]
    }

    /// The 4 bilinear taps `(entry, weight)` (entry `j · nu + i`) of a surface point of texture coordinates (u, v)
    /// (before tiling), as the GPU's `LINEAR` filter takes them: wrapping along λ, clamping along β. Taps of weight
    /// 0 are kept.
    pub fn taps(&self, u: f64, v: f64) -> [(usize, f64); 4] {
        let [s, t] = self.coord(u, v);
        let (nu, nv) = (self.nu, self.nv);
        let x = s.rem_euclid(1.0) * nu as f64 - 0.5;
        let y = (t * nv as f64 - 0.5).clamp(0.0, (nv - 1) as f64);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let i0 = (x0 as i64).rem_euclid(nu as i64) as usize;
        let i1 = (i0 + 1) % nu;
        let j0 = (y0 as usize).min(nv - 1);
        let j1 = (j0 + 1).min(nv - 1);
        [
            (j0 * nu + i0, (1.0 - fx) * (1.0 - fy)),
            (j0 * nu + i1, fx * (1.0 - fy)),
            (j1 * nu + i0, (1.0 - fx) * fy),
            (j1 * nu + i1, fx * fy),
        ]
    }

    /// W at a surface point of texture coordinates (u, v), blended from the table's [`Table::taps`], in f64.
    pub fn sample_into(&self, u: f64, v: f64, out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (e, w) in self.taps(u, v) {
            if w == 0.0 {
                continue;
            }
            for (o, &x) in out.iter_mut().zip(&self.values[e * self.per..(e + 1) * self.per]) {
                *o += w * f64::from(x);
            }
        }
    }

    /// The table with every value rounded to half precision, as the page receives it.
    pub fn rounded_f16(&self) -> Self {
        let values = self.values.iter().map(|&x| f16::from_f32(x).to_f32()).collect();
        Self { values, ..self.clone() }
    }

    /// The entries computed, as maximal runs along λ within each row: `(j, i0, len)` for entries i0 .. i0 + len of
    /// row j.
    pub fn spans(&self) -> Vec<(usize, usize, usize)> {
        let mut out = Vec::new();
        for (j, row) in self.computed.chunks_exact(self.nu).enumerate() {
            let mut i = 0;
            while i < row.len() {
                if !row[i] {
                    i += 1;
                    continue;
                }
                let i0 = i;
                while i < row.len() && row[i] {
                    i += 1;
                }
                out.push((j, i0, i - i0));
            }
        }
        out
    }

    /// The computed entries as the page takes them, little-endian: the number S of [`Table::spans`] (u32), S
    /// triples `(j, i0, len)` (u32), then per span, layer by layer (`⌈P/4⌉` layers), the `len` RGBA half-float
    /// texels of entries i0 .. i0 + len of row j, so that each span is one `texSubImage3D` of a `len × 1 × ⌈P/4⌉`
    /// box at (i0, j, 0).
    pub fn to_spans_f16(&self) -> Vec<u8> {
        let spans = self.spans();
        let groups = self.per.div_ceil(4);
        let texels: usize = spans.iter().map(|s| s.2).sum();
        let mut out = Vec::with_capacity(4 + 12 * spans.len() + texels * groups * 8);
        let u32le = |x: usize| u32::try_from(x).unwrap_or(u32::MAX).to_le_bytes();
        out.extend_from_slice(&u32le(spans.len()));
        for &(j, i0, len) in &spans {
            for x in [j, i0, len] {
                out.extend_from_slice(&u32le(x));
            }
        }
        let mut quad = [0.0f32; 4];
        for &(j, i0, len) in &spans {
            for g in 0..groups {
                for i in i0..i0 + len {
                    let e = (j * self.nu + i) * self.per;
                    let w = &self.values[e + 4 * g..e + (4 * g + 4).min(self.per)];
                    quad.iter_mut().enumerate().for_each(|(k, q)| *q = w.get(k).copied().unwrap_or(0.0));
                    for q in quad {
                        out.extend_from_slice(&f16::from_f32(q).to_le_bytes());
                    }
                }
            }
        }
        out
    }
}

/// What the page renders on a curved surface from `table` (the frame's view, light and surface in `opts`), on the
/// CPU: `tt_render::Renderer::render_surface`'s scene, bilinear texel filtering and alpha, with each pixel's W
/// blended from the table ([`Table::sample_into`]) instead of looked up. For measuring the table's error.
pub fn render_tabled(model: &TensorTexture, table: &Table, opts: &SurfaceRender) -> Result<RenderImage> {
    if opts.surface != table.surface {
        return Err(ViewError::Model { detail: format!("a {} table for a {} render", table.surface, opts.surface) });
    }
    let f = model.format;
    let (tw, th, tc) = (f.width, f.height, f.channels);
    let oc = tc + 1;
    let per = model.basis.per_texel();
    if per != table.per {
        return Err(ViewError::Model { detail: format!("a table of {} weights for {per} per texel", table.per) });
    }
    let mut data = vec![0.0f32; opts.width * opts.height * oc];
    let (vw, lw) = (opts.view.to_unit(), opts.light.to_unit());
    let (mut wide, mut w, mut scratch) = (vec![0.0f64; per], vec![0.0f32; per], vec![0.0f32; per]);
    for (k, px) in data.chunks_exact_mut(oc).enumerate() {
        let (o, d) = pixel_ray(opts, k % opts.width, k / opts.width);
        let Some(sp) = intersect(opts.surface, o, d) else { continue };
        px[tc] = 1.0;
        let lit = dot(lw, sp.normal);
        if lit.is_nan() || lit <= 0.0 {
            continue;
        }
        let local = |x: [f64; 3]| [dot(x, sp.tangent), dot(x, sp.bitangent), dot(x, sp.normal)];
        if Direction::from_vector(local(vw)).is_none() || Direction::from_vector(local(lw)).is_none() {
            continue;
        }
        table.sample_into(sp.u, sp.v, &mut wide);
        w.iter_mut().zip(&wide).for_each(|(o, &x)| *o = x as f32);
        let taps = bilinear_taps(sp.u * opts.tile, sp.v * opts.tile, tw, th);
        for (ch, value) in px[..tc].iter_mut().enumerate() {
            let mut acc = 0.0f64;
            for &(c, r, bw) in &taps {
                if bw != 0.0 {
                    acc += bw * f64::from(texel_value(&model.basis, (r * tw + c) * tc + ch, &w, &mut scratch));
                }
            }
            *value = acc as f32;
        }
    }
    Ok(RenderImage { width: opts.width, height: opts.height, channels: oc, data })
}

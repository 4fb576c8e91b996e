//! Curved-surface rendering (eq. 9): every pixel looks its own local view and light directions up and contracts
//! the basis at its own texel.
//!
//! # Scene
//! - **World frame**: +z up. For [`Surface::Plane`] the world frame *is* the texture's surface frame, so a plane
//!   render is the planar render of eq. (8) resampled.
//! - **Camera**: orthographic, looking along −`view` (`view` is a direction in world coordinates, θ ∈ [0°, 90°)).
//!   The image's up axis is world +y projected onto the image plane and its right axis is `up × view`: seen from the
//!   top (θ = 0) the image right is world +x and image up is world +y, so the texture appears upright. The
//!   projection of world +y never vanishes for θ < 90°, so orbits are continuous.
//! - **Light**: directional, from world direction `light` (any θ: a sphere can be lit from below).
//! - **Framing**: the image is centred on the origin; the frame's half-size is the largest extent of the object's
//!   bounding box along the image axes, fitted to the shorter image side (pixels are square).
//! - **Objects** (all of size 2, so they fill the frame when seen from the top):
//!   - `Plane`: the square [−1, 1]² in z = 0. UV = `tile · ((x+1)/2, (y+1)/2)`; tangent +x, bitangent +y, normal +z.
//!   - `Sphere`: radius 1 at the origin, poles on the world **y** axis (so the top view shows the equator, with no
//!     pole in the visible interior). Longitude λ = atan2(x, z) ∈ (−π, π], latitude β = asin(y).
//!     UV = `tile · (λ/π + ½, β/π + ½)`: seen from the top the visible hemisphere shows one copy of the texture,
//!     texels are square on the equator, and the seam at λ = ±π wraps for integer `tile`.
//!     Tangent ∂p/∂λ ∝ (cos λ, 0, −sin λ), bitangent ∂p/∂β = (−sin λ sin β, cos β, −cos λ sin β), normal p.
//!   - `Cylinder`: radius 1, axis along world **y**, y ∈ [−1, 1], an open tube whose inside is not drawn (rays that
//!     enter through an open end show background). λ = atan2(x, z); UV = `tile · (λ/π + ½, (y+1)/2)`;
//!     tangent (cos λ, 0, −sin λ), bitangent +y, normal (sin λ, 0, cos λ).
//!
//! UV → texel: texture coordinate `(u, v)` (in repeats of the texture) is the continuous point
//! `(x, y) = (frac(u)·W, frac(v)·H)` with texel (col, row) centred at `(col + ½, H − row − ½)` (texture +y points up
//! the image, row 0 at the top). Texel filtering is bilinear over the 4 nearest texel centres, wrapping at the
//! borders (the texture tiles). Each texel value is eq. (9)'s `T_j ×₂ l_jᵀ ×₃ v_jᵀ` with the pixel's own w.
//!
//! Per pixel: a light below the local horizon (n·l ≤ 0) gives colour 0 (alpha 1). A view direction below the
//! local horizon (only at a silhouette, by rounding) is clamped by the hemisphere lookup. Background pixels have
//! alpha 0 and colour 0.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::str::FromStr;

use rayon::prelude::*;
use tt_core::contract::texel_value;
use tt_core::{Direction, TensorTexture};

use crate::choose::Resolved;
use crate::error::{RenderError, Result};
use crate::hemisphere::Interp;
use crate::render::{Renderer, Scratch};

/// The largest output side accepted, in pixels.
pub const MAX_SIDE: usize = 16384;

/// The shape the texture is mapped onto.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Surface {
    /// The square [−1, 1]² in the z = 0 plane.
    #[default]
    Plane,
    /// The unit sphere, poles on the world y axis.
    Sphere,
    /// The unit-radius open tube along the world y axis, y ∈ [−1, 1].
    Cylinder,
}

impl Surface {
    /// The canonical name (`plane`, `sphere`, `cylinder`).
    pub fn name(self) -> &'static str {
        match self {
            Surface::Plane => "plane",
            Surface::Sphere => "sphere",
            Surface::Cylinder => "cylinder",
        }
    }
}

impl std::fmt::Display for Surface {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Surface {
    type Err = RenderError;

    /// Accepts `plane`, `sphere`, `cylinder`, case-insensitive.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "plane" | "flat" => Ok(Surface::Plane),
            "sphere" => Ok(Surface::Sphere),
            "cylinder" => Ok(Surface::Cylinder),
            _ => Err(RenderError::UnknownName {
                what: "surface",
                value: s.to_string(),
                expected: "plane, sphere, cylinder",
            }),
        }
    }
}

/// What to render onto a curved surface (see the module docs for the scene conventions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceRender {
    /// The object.
    pub surface: Surface,
    /// The camera direction in world coordinates (from the object towards the camera), θ ∈ [0°, 90°).
    pub view: Direction,
    /// The light direction in world coordinates (from the object towards the light); any finite angles.
    pub light: Direction,
    /// Output width in pixels (1..=[`MAX_SIDE`]).
    pub width: usize,
    /// Output height in pixels (1..=[`MAX_SIDE`]).
    pub height: usize,
    /// Texture repeats (see the UV conventions); finite, in (0, 1e6].
    pub tile: f64,
    /// The hemisphere interpolant.
    pub interp: Interp,
}

impl SurfaceRender {
    /// A render with `tile = 1` and the default interpolant.
    pub fn new(surface: Surface, view: Direction, light: Direction, width: usize, height: usize) -> Self {
        Self { surface, view, light, width, height, tile: 1.0, interp: Interp::default() }
    }

    fn validate(&self) -> Result<()> {
        for (arg, n) in [("width", self.width), ("height", self.height)] {
            if n == 0 || n > MAX_SIDE {
                return Err(RenderError::Invalid { arg, detail: format!("{n} pixels (must be 1..={MAX_SIDE})") });
            }
        }
        if !(self.tile.is_finite() && self.tile > 0.0 && self.tile <= 1e6) {
            return Err(RenderError::Invalid { arg: "tile", detail: format!("{} (must be in (0, 1e6])", self.tile) });
        }
        let v = self.view;
        if !v.theta.is_finite() || !v.phi.is_finite() || !(0.0..std::f64::consts::FRAC_PI_2).contains(&v.theta) {
            return Err(RenderError::Invalid {
                arg: "view",
                detail: format!("θ={}°, φ={}° (θ must be in [0°, 90°))", v.theta.to_degrees(), v.phi.to_degrees()),
            });
        }
        if !self.light.theta.is_finite() || !self.light.phi.is_finite() {
            return Err(RenderError::Invalid { arg: "light", detail: "angles must be finite".into() });
        }
        Ok(())
    }
}

/// A rendered image with an alpha channel: `channels` = model channels + 1, row-major, row 0 at the top,
/// interleaved channels with alpha last.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels per pixel, alpha included (last).
    pub channels: usize,
    /// `width · height · channels` values.
    pub data: Vec<f32>,
}

impl RenderImage {
    /// The values of pixel (col, row), alpha last; `None` outside the image.
    pub fn pixel(&self, col: usize, row: usize) -> Option<&[f32]> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let i = (row * self.width + col) * self.channels;
        self.data.get(i..i + self.channels)
    }
}

type V3 = [f64; 3];

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross3(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn add_scaled(a: V3, b: V3, s: f64) -> V3 {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

fn normalize(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        [a[0] / n, a[1] / n, a[2] / n]
    } else {
        a
    }
}

/// The orthographic camera of the module docs: `(right, up, view)`, a right-handed orthonormal frame.
pub fn camera_frame(view: Direction) -> [V3; 3] {
    let v = view.to_unit();
    let y = [0.0, 1.0, 0.0];
    let up = normalize(add_scaled(y, v, -dot(y, v)));
    let right = cross3(up, v);
    [right, up, v]
}

/// A surface point: texture coordinates (in repeats, before tiling) and its tangent frame (tangent, bitangent,
/// normal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// Texture coordinate along the tangent (texture +x), in texture repeats for `tile = 1`.
    pub u: f64,
    /// Texture coordinate along the bitangent (texture +y, up the image).
    pub v: f64,
    /// Unit tangent ∂p/∂u.
    pub tangent: V3,
    /// Unit bitangent ∂p/∂v.
    pub bitangent: V3,
    /// Unit outward normal.
    pub normal: V3,
}

/// The surface point hit by the ray `origin + s·dir` (s > 0, first front-facing hit), per the module docs.
pub fn intersect(surface: Surface, origin: V3, dir: V3) -> Option<SurfacePoint> {
    match surface {
        Surface::Plane => {
            if dir[2].is_nan() || dir[2].abs() <= 1e-12 {
                return None;
            }
            let s = -origin[2] / dir[2];
            let p = add_scaled(origin, dir, s);
            if s <= 0.0 || p[0].abs() > 1.0 || p[1].abs() > 1.0 {
                return None;
            }
            Some(SurfacePoint {
                u: (p[0] + 1.0) / 2.0,
                v: (p[1] + 1.0) / 2.0,
                tangent: [1.0, 0.0, 0.0],
                bitangent: [0.0, 1.0, 0.0],
                normal: [0.0, 0.0, 1.0],
            })
        }
        Surface::Sphere => {
            let a = dot(dir, dir);
            let b = dot(origin, dir);
            let c = dot(origin, origin) - 1.0;
            let disc = b * b - a * c;
            if a.is_nan() || a <= 0.0 || disc.is_nan() || disc < 0.0 {
                return None;
            }
            let s = (-b - disc.sqrt()) / a;
            if s <= 0.0 {
                return None;
            }
            let n = normalize(add_scaled(origin, dir, s));
            let lambda = n[0].atan2(n[2]);
            let beta = n[1].clamp(-1.0, 1.0).asin();
            let (sl, cl) = lambda.sin_cos();
            let (sb, cb) = beta.sin_cos();
            Some(SurfacePoint {
                u: lambda / PI + 0.5,
                v: beta / PI + 0.5,
                tangent: [cl, 0.0, -sl],
                bitangent: [-sl * sb, cb, -cl * sb],
                normal: n,
            })
        }
        Surface::Cylinder => {
            let a = dir[0] * dir[0] + dir[2] * dir[2];
            let b = origin[0] * dir[0] + origin[2] * dir[2];
            let c = origin[0] * origin[0] + origin[2] * origin[2] - 1.0;
            let disc = b * b - a * c;
            if a.is_nan() || a <= 1e-12 || disc.is_nan() || disc < 0.0 {
                return None;
            }
            let s = (-b - disc.sqrt()) / a;
            let p = add_scaled(origin, dir, s);
            if s <= 0.0 || p[1].abs() > 1.0 {
                return None;
            }
            let lambda = p[0].atan2(p[2]);
            let (sl, cl) = lambda.sin_cos();
            Some(SurfacePoint {
                u: lambda / PI + 0.5,
                v: (p[1] + 1.0) / 2.0,
                tangent: [cl, 0.0, -sl],
                bitangent: [0.0, 1.0, 0.0],
                normal: [sl, 0.0, cl],
            })
        }
    }
}

/// The half-size of the square frame that holds the object (see the module docs).
fn frame_half_size(surface: Surface, cam: &[V3; 3]) -> f64 {
    let corners: Vec<V3> = match surface {
        Surface::Sphere => return 1.0,
        Surface::Plane => vec![[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [-1.0, -1.0, 0.0]],
        Surface::Cylinder => {
            let mut c = Vec::new();
            for x in [-1.0, 1.0] {
                for y in [-1.0, 1.0] {
                    for z in [-1.0, 1.0] {
                        c.push([x, y, z]);
                    }
                }
            }
            c
        }
    };
    corners.iter().map(|&c| dot(c, cam[0]).abs().max(dot(c, cam[1]).abs())).fold(0.0, f64::max).max(1e-9)
}

/// The camera ray of pixel (col, row): `(origin, direction)`.
pub fn pixel_ray(opts: &SurfaceRender, col: usize, row: usize) -> (V3, V3) {
    let cam = camera_frame(opts.view);
    let h = frame_half_size(opts.surface, &cam);
    pixel_ray_with(&cam, h, opts.width, opts.height, col, row)
}

fn pixel_ray_with(cam: &[V3; 3], h: f64, width: usize, height: usize, col: usize, row: usize) -> (V3, V3) {
    let px = 2.0 * h / width.min(height) as f64;
    let a = (col as f64 + 0.5 - width as f64 / 2.0) * px;
    let b = (height as f64 / 2.0 - row as f64 - 0.5) * px;
    let o = add_scaled(add_scaled(add_scaled([0.0; 3], cam[0], a), cam[1], b), cam[2], 4.0 + 2.0 * h);
    (o, [-cam[2][0], -cam[2][1], -cam[2][2]])
}

/// The 4 bilinear taps `(col, row, weight)` of texture coordinate `(u, v)` (in repeats) on a `w × h` texture,
/// wrapping at the borders. Taps of weight 0 are kept (callers may skip them).
pub fn bilinear_taps(u: f64, v: f64, w: usize, h: usize) -> [(usize, usize, f64); 4] {
    let x = u.rem_euclid(1.0) * w as f64 - 0.5;
    let y = v.rem_euclid(1.0) * h as f64 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (ax, ay) = (x - x0, y - y0);
    let wi = w as i64;
    let hi = h as i64;
    let col = |k: i64| ((x0 as i64 + k).rem_euclid(wi)) as usize;
    // j counts texel centres up from the bottom; rows count down from the top.
    let row = |k: i64| (h - 1) - ((y0 as i64 + k).rem_euclid(hi)) as usize;
    [
        (col(0), row(0), (1.0 - ax) * (1.0 - ay)),
        (col(1), row(0), ax * (1.0 - ay)),
        (col(0), row(1), (1.0 - ax) * ay),
        (col(1), row(1), ax * ay),
    ]
}

impl Renderer<'_> {
    /// Eq. (9) on a curved surface: see the module docs for the scene, UV and frame conventions. Rows are rendered
    /// in parallel; within a row each lookup starts from the previous pixel's triangle.
    pub fn render_surface(&self, opts: &SurfaceRender) -> Result<RenderImage> {
        opts.validate()?;
        let model = self.model();
        let fmt = model.format;
        let (tw, th, tc) = (fmt.width, fmt.height, fmt.channels);
        let oc = tc + 1;
        let len = opts
            .width
            .checked_mul(opts.height)
            .and_then(|n| n.checked_mul(oc))
            .ok_or_else(|| RenderError::Invalid { arg: "width", detail: "image size overflows".into() })?;
        let mut data = vec![0.0f32; len];
        let cam = camera_frame(opts.view);
        let half = frame_half_size(opts.surface, &cam);
        let view_w = opts.view.to_unit();
        let light_w = opts.light.to_unit();
        let basis = &model.basis;
        // Cross-validate (on first use) before the rows run in parallel.
        self.resolve(opts.interp);
        // Bands of TILE rows in parallel, each walked in TILE × TILE tiles: neighbouring pixels have neighbouring
        // local directions, so a tile reuses the joint interpolant's neighbourhood and local fits (and the basis's
        // texels) while they are in cache. One scratch per rayon job.
        const TILE: usize = 16;
        let row_len = opts.width * oc;
        data.par_chunks_mut(TILE * row_len).enumerate().for_each_init(
            || self.scratch(),
            |s, (band, rows)| {
                // The local directions of the previous lit pixel (those of the weights in `s`): a plane's are the
                // same everywhere, so its weights are looked up once per band.
                let mut last: Option<(V3, V3)> = None;
                for c0 in (0..opts.width).step_by(TILE) {
                    for (r, out_row) in rows.chunks_exact_mut(row_len).enumerate() {
                        let row = band * TILE + r;
                        let cols = c0..(c0 + TILE).min(opts.width);
                        for (col, px) in cols.clone().zip(out_row[cols.start * oc..cols.end * oc].chunks_exact_mut(oc))
                        {
                            let (o, d) = pixel_ray_with(&cam, half, opts.width, opts.height, col, row);
                            let Some(sp) = intersect(opts.surface, o, d) else {
                                continue;
                            };
                            px[tc] = 1.0;
                            let local = |w: V3| [dot(w, sp.tangent), dot(w, sp.bitangent), dot(w, sp.normal)];
                            let l_loc = local(light_w);
                            if l_loc[2].is_nan() || l_loc[2] <= 0.0 {
                                continue;
                            }
                            let v_loc = local(view_w);
                            let (Some(vd), Some(ld)) = (Direction::from_vector(v_loc), Direction::from_vector(l_loc))
                            else {
                                continue;
                            };
                            if last != Some((v_loc, l_loc)) {
                                self.weights_into(vd, ld, opts.interp, s);
                                last = Some((v_loc, l_loc));
                            }
                            let taps = bilinear_taps(sp.u * opts.tile, sp.v * opts.tile, tw, th);
                            blend_taps(basis, &taps, (tw, tc), s, &mut px[..tc]);
                        }
                    }
                }
            },
        );
        Ok(RenderImage { width: opts.width, height: opts.height, channels: oc, data })
    }

    /// The BTF at a batch of surface points: for each k, the model's value (`channels` values into
    /// `out[k · channels..]`) at texture coordinate `uv[k]` (in texture repeats, the [module docs](self)' UV
    /// convention: u along texture +x, v up the image; tiled outside [0, 1)) with local light direction `wi[k]` and
    /// view direction `wo[k]` (vectors in the texture frame: +x along the image columns, +y up the image, +z the
    /// normal; normalised here). Each value is what [`Renderer::render_surface`] computes for a pixel with those
    /// local directions and coordinates: the basis contracted with the pair's weights at the 4 bilinear taps (bit for
    /// bit, except for queries sharing one view among many lights under a separable interpolant, which contract the
    /// view first and agree to float rounding). A direction at or below the horizon (z ≤ 0) gives 0. Runs in
    /// parallel over chunks of the batch; a (light, view) pair or a view shared by many queries (at least texels /
    /// (4 · channels)) is contracted once. Which are is counted exactly when every query above the horizon has the
    /// same pair (or, for views, the same view), and otherwise estimated from every s-th query (s = that minimum / 8):
    /// a contracted pair gives the same values bit for bit either way, so only the views' rounding depends on it.
    ///
    /// Errors when the slices' lengths disagree, or a coordinate or direction is not finite or is the zero vector
    /// (naming the argument and the first bad index).
    pub fn eval_into(
        &self,
        uv: &[[f64; 2]],
        wi: &[[f64; 3]],
        wo: &[[f64; 3]],
        interp: Interp,
        out: &mut [f32],
    ) -> Result<()> {
        let fmt = self.model().format;
        let (tw, th, tc) = (fmt.width, fmt.height, fmt.channels);
        let n = uv.len();
        for (arg, len) in [("wi", wi.len()), ("wo", wo.len())] {
            if len != n {
                return Err(RenderError::Invalid { arg, detail: format!("{len} directions for {n} uv points") });
            }
        }
        if out.len() != n * tc {
            return Err(RenderError::Invalid {
                arg: "out",
                detail: format!("{} values for {n} points × {tc} channels", out.len()),
            });
        }
        if let Some(k) = uv.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(RenderError::Invalid {
                arg: "uv",
                detail: format!("point {k} is {:?} (must be finite)", uv[k]),
            });
        }
        for (arg, dirs) in [("wi", wi), ("wo", wo)] {
            // `Direction::from_vector`'s own test (a finite, non-zero norm), without its trigonometry.
            let bad = |d: &[f64; 3]| {
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                !n.is_finite() || n <= 0.0 || d.iter().any(|x| !x.is_finite())
            };
            if let Some(k) = dirs.iter().position(bad) {
                return Err(RenderError::Invalid {
                    arg,
                    detail: format!("direction {k} is {:?} (must be a finite, non-zero vector)", dirs[k]),
                });
            }
        }
        // Cross-validate (on first use) before the chunks run in parallel.
        self.resolve(interp);
        let basis = &self.model().basis;
        let tc1 = tc.max(1);
        let above = |k: usize| wi[k][2] > 0.0 && wo[k][2] > 0.0;
        // Pairs of directions shared by enough queries (a directional light seen by an orthographic camera on a
        // plane) that contracting every texel once is cheaper than 4 taps per query: the texture of that pair is
        // contracted with the same per-texel dot product, then sampled, so the values are the same bit for bit.
        let key = |k: usize| {
            let b = |x: f64| (x + 0.0).to_bits();
            let (l, v) = (wi[k], wo[k]);
            [b(l[0]), b(l[1]), b(l[2]), b(v[0]), b(v[1]), b(v[2])]
        };
        // A key is worth a contraction when count · 4 taps · channels ≥ texels.
        let min = basis.texels().div_ceil(4 * tc1).max(1);
        let counts = KeyCounts::new((0..n).filter(|&k| above(k)).map(|k| (key(k), k)), min);
        let mut planes = KeyTable::default();
        for (pk, _, first) in counts.entries() {
            let (Some(ld), Some(vd)) = (Direction::from_vector(wi[first]), Direction::from_vector(wo[first])) else {
                continue;
            };
            let mut s = self.scratch();
            self.weights_into(vd, ld, interp, &mut s);
            let mut plane = vec![0.0f32; basis.texels()];
            const TEXELS: usize = 4096;
            plane.par_chunks_mut(TEXELS).enumerate().for_each(|(c, p)| {
                let mut scratch = vec![0.0f32; basis.per_texel()];
                for (j, x) in p.iter_mut().enumerate() {
                    *x = texel_value(basis, c * TEXELS + j, &s.w, &mut scratch);
                }
            });
            planes.insert(pk, plane);
        }
        // Views shared by enough of the other queries (BSDF sampling under a fixed camera: one view, lights
        // everywhere): with a separable interpolant the basis is contracted with the view once, and each query then
        // blends R_illum values per tap (to float rounding the same values: the sums run in another order).
        let vkey = |k: usize| {
            let b = |x: f64| (x + 0.0).to_bits();
            [b(wo[k][0]), b(wo[k][1]), b(wo[k][2])]
        };
        let vcounts =
            KeyCounts::new((0..n).filter(|&k| above(k) && planes.get(&key(k)).is_none()).map(|k| (vkey(k), k)), min);
        let mut views = KeyTable::default();
        for (vk, _, first) in vcounts.entries() {
            let Some(vd) = Direction::from_vector(wo[first]) else {
                continue;
            };
            if let Some(c) = self.contract_view(vd, interp) {
                views.insert(vk, c);
            }
        }
        let ri = self.illum_mode().rank();
        // One query into its pixel `px`, with `last` the pair whose weights `s` holds.
        let eval_one = |k: usize, px: &mut [f32], s: &mut Scratch, last: &mut Option<([f64; 3], [f64; 3])>| {
            let (l, v) = (wi[k], wo[k]);
            px.iter_mut().for_each(|x| *x = 0.0);
            if !above(k) {
                return;
            }
            if let Some(plane) = planes.get(&key(k)) {
                let taps = bilinear_taps(uv[k][0], uv[k][1], tw, th);
                for (ch, value) in px.iter_mut().enumerate() {
                    let mut acc = 0.0f64;
                    for &(c, r, bw) in &taps {
                        if bw != 0.0 {
                            acc += bw * f64::from(plane[(r * tw + c) * tc + ch]);
                        }
                    }
                    *value = acc as f32;
                }
                return;
            }
            let Some(ld) = Direction::from_vector(l) else {
                return;
            };
            if let Some((p, il)) = views.get(&vkey(k)) {
                self.light_vector_into(ld, *il, s);
                let taps = bilinear_taps(uv[k][0], uv[k][1], tw, th);
                for (ch, value) in px.iter_mut().enumerate() {
                    let mut acc = 0.0f64;
                    for &(c, r, bw) in &taps {
                        if bw != 0.0 {
                            let t = (r * tw + c) * tc + ch;
                            acc += bw * f64::from(tt_core::contract::dot_f32(&p[t * ri..(t + 1) * ri], &s.l));
                        }
                    }
                    *value = acc as f32;
                }
                *last = None;
                return;
            }
            let Some(vd) = Direction::from_vector(v) else {
                return;
            };
            if *last != Some((v, l)) {
                self.weights_into(vd, ld, interp, s);
                *last = Some((v, l));
            }
            let taps = bilinear_taps(uv[k][0], uv[k][1], tw, th);
            blend_taps(basis, &taps, (tw, tc), s, px);
        };
        const CHUNK: usize = 256;
        // The joint interpolant is fastest on queries that follow each other closely (its shells and local fits
        // stay in cache): its per-query lookups (a renderer's random rays) are deferred, evaluated in the order of
        // a Morton code of their directions, and scattered back. The values do not depend on the order.
        let sort = matches!(self.resolve(interp), Resolved::Joint(_)) && tc > 0;
        let deferred = |k: usize| sort && above(k) && planes.get(&key(k)).is_none();
        out.par_chunks_mut(CHUNK * tc1).enumerate().for_each(|(c, out_chunk)| {
            let (mut s, mut last) = (self.scratch(), None);
            for (j, px) in out_chunk.chunks_exact_mut(tc1).enumerate() {
                let k = c * CHUNK + j;
                if !deferred(k) {
                    eval_one(k, px, &mut s, &mut last);
                }
            }
        });
        if sort {
            let mut order: Vec<(u32, usize)> =
                (0..n).filter(|&k| deferred(k)).map(|k| (direction_cell(wi[k], wo[k]), k)).collect();
            order.sort_unstable();
            let mut sorted = vec![0.0f32; order.len() * tc1];
            sorted.par_chunks_mut(CHUNK * tc1).zip(order.par_chunks(CHUNK)).for_each(|(chunk, ks)| {
                let (mut s, mut last) = (self.scratch(), None);
                for (px, &(_, k)) in chunk.chunks_exact_mut(tc1).zip(ks) {
                    eval_one(k, px, &mut s, &mut last);
                }
            });
            for (px, &(_, k)) in sorted.chunks_exact(tc1).zip(&order) {
                out[k * tc1..(k + 1) * tc1].copy_from_slice(px);
            }
        }
        Ok(())
    }
}

/// A 20-bit Morton code of a query's light and view (the x and y of each unit vector on a 32 × 32 grid), so that
/// queries sorted by it follow each other closely in (light, view).
fn direction_cell(l: [f64; 3], v: [f64; 3]) -> u32 {
    let cell = |d: [f64; 3], axis: usize| {
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let x = if n > 0.0 { d[axis] / n } else { 0.0 };
        // NaN casts to 0; the queries are checked finite before this.
        (((x + 1.0) * 16.0) as u32).min(31)
    };
    let coords = [cell(l, 0), cell(l, 1), cell(v, 0), cell(v, 1)];
    let mut code = 0u32;
    for bit in 0..5 {
        for (j, &c) in coords.iter().enumerate() {
            code |= ((c >> bit) & 1) << (4 * bit + j);
        }
    }
    code
}

/// The keys shared by at least `min` queries (worth a contraction), each with its count and first query. A batch
/// whose keys are all equal (one light and one view for a whole wavefront) is counted exactly, by comparisons alone;
/// any other batch from a sample of every s-th query (s = max(1, min / 8)), its counts estimated as s × the
/// sample's, so a batch of distinct keys costs n / s hash insertions, not n.
struct KeyCounts<K> {
    entries: Vec<(K, usize, usize)>,
}

impl<K: Copy + Eq + std::hash::Hash> KeyCounts<K> {
    /// Counts `(key, query index)` items.
    fn new(items: impl Iterator<Item = (K, usize)> + Clone, min: usize) -> Self {
        let mut it = items.clone();
        let Some((k0, i0)) = it.next() else {
            return Self { entries: Vec::new() };
        };
        let mut same = 1usize;
        for (k, _) in it {
            if k != k0 {
                same = 0;
                break;
            }
            same += 1;
        }
        if same > 0 {
            let entries = if same >= min { vec![(k0, same, i0)] } else { Vec::new() };
            return Self { entries };
        }
        let stride = (min / 8).max(1);
        let mut index: HashMap<K, usize> = HashMap::new();
        let mut entries: Vec<(K, usize, usize)> = Vec::new();
        for (k, i) in items.step_by(stride) {
            match index.get(&k) {
                Some(&e) => entries[e].1 += stride,
                None => {
                    index.insert(k, entries.len());
                    entries.push((k, stride, i));
                }
            }
        }
        entries.retain(|e| e.1 >= min);
        Self { entries }
    }

    /// `(key, count, first query)` per key shared by at least `min` queries.
    fn entries(&self) -> impl Iterator<Item = (K, usize, usize)> + '_ {
        self.entries.iter().copied()
    }
}

/// Up to this many keys, [`KeyTable`] compares instead of hashing (a wavefront's directions can differ in their
/// last bits from pixel to pixel: two or three versions of one view).
const FEW: usize = 4;

/// A map from keys to contracted tables, looked up per query: no hashing while it holds at most [`FEW`] keys.
enum KeyTable<K, V> {
    Few(Vec<(K, V)>),
    Many(HashMap<K, V>),
}

impl<K, V> Default for KeyTable<K, V> {
    fn default() -> Self {
        KeyTable::Few(Vec::new())
    }
}

impl<K: Eq + std::hash::Hash, V> KeyTable<K, V> {
    fn insert(&mut self, k: K, v: V) {
        match self {
            KeyTable::Few(few) if few.len() < FEW => few.push((k, v)),
            KeyTable::Few(few) => {
                let mut map: HashMap<K, V> = std::mem::take(few).into_iter().collect();
                map.insert(k, v);
                *self = KeyTable::Many(map);
            }
            KeyTable::Many(map) => {
                map.insert(k, v);
            }
        }
    }

    fn get(&self, k: &K) -> Option<&V> {
        match self {
            KeyTable::Few(few) => few.iter().find(|(x, _)| x == k).map(|(_, v)| v),
            KeyTable::Many(map) => map.get(k),
        }
    }
}

/// The bilinear blend of the basis contracted with `s.w` at `taps`, one value per channel into `px`.
fn blend_taps(
    basis: &tt_core::Basis,
    taps: &[(usize, usize, f64); 4],
    (tw, tc): (usize, usize),
    s: &mut Scratch,
    px: &mut [f32],
) {
    for (ch, value) in px.iter_mut().enumerate() {
        let mut acc = 0.0f64;
        for &(c, r, bw) in taps {
            if bw != 0.0 {
                let t = (r * tw + c) * tc + ch;
                acc += bw * f64::from(texel_value(basis, t, &s.w, &mut s.texel));
            }
        }
        *value = acc as f32;
    }
}

/// Builds a [`Renderer`] for `model` and renders one curved-surface image (see [`Renderer::render_surface`]).
pub fn render_surface(model: &TensorTexture, opts: &SurfaceRender) -> Result<RenderImage> {
    Renderer::new(model, opts.interp)?.render_surface(opts)
}

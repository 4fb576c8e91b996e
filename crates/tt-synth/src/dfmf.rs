//! A synthetic material as Bonn's UBO2014 files store one: per colour channel a factorisation
//! `D_c ≈ U_c · SxV_cᵀ` of C components (DFMF, decorrelated full matrix factorisation), computed from the
//! material's own renders at the file's directions, so that its spectra fall as a measured material's do.
//!
//! Rendering every image of a UBO2014 file (22 801 at 400²) would take an hour here, so the factors come from two
//! cheaper samplings of the same renders, each of which sees the whole data:
//!
//! 1. every (light, view) pair rendered on a few texture rows: a P × n sample `Y_c` of D_c's rows, whose leading
//!    left singular vectors (a randomised range finder with one power iteration, Halko, Martinsson & Tropp 2011,
//!    §4.5) give U_c;
//! 2. a few hundred whole images, spread evenly over the pairs: SxV_c by least squares, `X_c ≈ U_c[sub] · SxV_cᵀ`.
//!
//! Colour model 0 stores linear RGB; colour model 11 stores log-luminance and chroma ratios (`undecorrelate.m`:
//! `c₀ = ln(Y + ε)`, `c₁ = U/(Y + ε)`, `c₂ = V/(Y + ε)` with btflib's YUV matrix), which its decoder inverts.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use nalgebra::DMatrix;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use tt_core::Direction;

use crate::{Radiance, Synth, SynthError};

/// ε of colour model 11 (`undecorrelate.m:41`).
const EPS: f64 = 1e-5;

/// btflib's YUV → RGB matrix (`undecorrelate.m:50`), row-major; colour model 11's encoder applies its inverse.
const YUV_TO_RGB: [[f64; 3]; 3] = [[1.0, 0.0, 1.13983], [1.0, -0.39465, -0.5806], [1.0, 2.03211, 0.0]];

/// Oversampling of the range finder beyond the C components.
const OVERSAMPLE: usize = 16;

/// The colour model of a DFMF file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColourModel {
    /// 0: RGB as stored (linear in the factors).
    Rgb,
    /// 11: ln Y, U/Y, V/Y (not linear in the factors).
    LogYuv,
}

impl ColourModel {
    /// The number the file's header stores.
    pub fn code(self) -> i32 {
        match self {
            ColourModel::Rgb => 0,
            ColourModel::LogYuv => 11,
        }
    }
}

/// How to sample and factorise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DfmfOptions {
    /// Components C per channel.
    pub components: usize,
    /// The colour model.
    pub colour_model: ColourModel,
    /// Texture rows rendered under every pair (step 1).
    pub sample_rows: usize,
    /// Whole images rendered (step 2), at least C.
    pub sample_images: usize,
}

impl DfmfOptions {
    /// C components under `colour_model`, with 8 sample rows and 8·C sample images (with fewer, the least-squares
    /// step fits the sampled images' residual rather than the material).
    pub fn new(components: usize, colour_model: ColourModel) -> Self {
        Self { components, colour_model, sample_rows: 8, sample_images: 8 * components }
    }
}

/// One channel's factors, in the data tensor's factor order (row `l·nV + v`) and pixel order (row 0 at the top).
#[derive(Debug, Clone)]
pub struct ChannelFactors {
    /// U_c: `(nL·nV) × C`, row-major, orthonormal columns.
    pub u: Vec<f32>,
    /// SxV_c: `pixels × C`, row-major.
    pub sxv: Vec<f32>,
    /// The singular values of the sample, descending (the file's S vector).
    pub sigma: Vec<f32>,
}

/// Factorises `synth`'s linear radiance at `lights × views` as a DFMF file stores it: one [`ChannelFactors`] per
/// channel. `progress(done, total)` counts rendered rows.
pub fn factorise(
    synth: &Synth,
    views: &[Direction],
    lights: &[Direction],
    opts: &DfmfOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<ChannelFactors>, SynthError> {
    let n = synth.res();
    let pairs = lights.len() * views.len();
    let c = opts.components;
    if pairs == 0 || c == 0 || c > pairs.min(n * n) || opts.sample_rows == 0 || opts.sample_images < c {
        return Err(SynthError::Options {
            arg: "dfmf",
            detail: format!(
                "{c} components of {} lights × {} views at {n}² with {} sample rows and {} sample images",
                lights.len(),
                views.len(),
                opts.sample_rows,
                opts.sample_images
            ),
        });
    }
    let rows: Vec<usize> =
        (0..opts.sample_rows.min(n)).map(|k| (2 * k + 1) * n / (2 * opts.sample_rows.min(n))).collect();
    let images: Vec<usize> =
        (0..opts.sample_images.min(pairs)).map(|k| k * pairs / opts.sample_images.min(pairs)).collect();
    let total = pairs * rows.len() + images.len() * n;
    let done = AtomicUsize::new(0);
    let pair = |f: usize| (views[f % views.len()], lights[f / views.len()]);
    let to_yuv = rgb_to_yuv();
    let encode = |px: &mut [f32]| encode(opts.colour_model, &to_yuv, px);

    // Step 1: every pair on the sample rows, channel-planar: y[f·3m + ch·m + j], m = rows·n pixels.
    let m = rows.len() * n;
    let mut y = vec![0f32; pairs * 3 * m];
    y.par_chunks_mut(3 * m).enumerate().try_for_each_init(
        || vec![0f32; 3 * n],
        |line, (f, out)| -> Result<(), SynthError> {
            let (v, l) = pair(f);
            for (k, &r) in rows.iter().enumerate() {
                synth.render_row_into_as(v, l, Radiance::Linear, r, line)?;
                for (x, px) in line.chunks_exact_mut(3).enumerate() {
                    encode(px);
                    for ch in 0..3 {
                        out[ch * m + k * n + x] = px[ch];
                    }
                }
            }
            progress(done.fetch_add(rows.len(), Ordering::Relaxed) + rows.len(), total);
            Ok(())
        },
    )?;
    let bases: Vec<(Mat<f32>, Vec<f32>)> = (0..3)
        .map(|ch| range_basis(faer::MatRef::from_row_major_slice_with_stride(&y[ch * m..], pairs, m, 3 * m), c))
        .collect();
    drop(y);

    // Step 2: the sample images whole; SxV_c = X_cᵀ U_sub (U_subᵀ U_sub)⁻¹.
    let shots: Vec<Vec<f32>> = images
        .par_iter()
        .map(|&f| {
            let (v, l) = pair(f);
            let mut img = synth.render_as(v, l, Radiance::Linear);
            img.chunks_exact_mut(3).for_each(encode);
            progress(done.fetch_add(n, Ordering::Relaxed) + n, total);
            img
        })
        .collect();
    let pixels = n * n;
    let out = bases
        .into_iter()
        .enumerate()
        .map(|(ch, (u, sigma))| {
            let sub = DMatrix::<f64>::from_fn(images.len(), c, |i, k| f64::from(u[(images[i], k)]));
            let gram = sub.transpose() * &sub;
            let inv = gram.try_inverse().ok_or_else(|| SynthError::Options {
                arg: "dfmf",
                detail: "the sampled images do not determine the pixel factors (singular system)".into(),
            })?;
            // W = U_sub (U_subᵀ U_sub)⁻¹ (images × C); SxV = Xᵀ W.
            let w = &sub * inv;
            let x = Mat::<f32>::from_fn(pixels, images.len(), |p, i| shots[i][p * 3 + ch]);
            let wf = Mat::<f32>::from_fn(images.len(), c, |i, k| w[(i, k)] as f32);
            let mut sxv = Mat::<f32>::zeros(pixels, c);
            matmul(sxv.as_mut(), Accum::Replace, x.as_ref(), wf.as_ref(), 1.0, Par::rayon(0));
            let u = (0..pairs).flat_map(|f| (0..c).map(move |k| (f, k))).map(|(f, k)| u[(f, k)]).collect();
            let sxv = (0..pixels).flat_map(|p| (0..c).map(move |k| (p, k))).map(|(p, k)| sxv[(p, k)]).collect();
            Ok(ChannelFactors { u, sxv, sigma })
        })
        .collect::<Result<Vec<_>, SynthError>>()?;
    Ok(out)
}

/// The C leading left singular vectors of the P × m sample `y` (row-major) and its singular values: a range finder
/// `Q = orth(Y Yᵀ Y Ω)` (Ω a fixed pseudo-random m × (C + [`OVERSAMPLE`]) matrix), then the SVD of `Qᵀ Y` through its
/// small Gram.
fn range_basis(ym: faer::MatRef<'_, f32>, c: usize) -> (Mat<f32>, Vec<f32>) {
    let (pairs, m) = (ym.nrows(), ym.ncols());
    let l = (c + OVERSAMPLE).min(pairs).min(m);
    let mut z = 0x2545_F491_4F6C_DD1Du64;
    let omega = Mat::<f32>::from_fn(m, l, |_, _| {
        z ^= z << 13;
        z ^= z >> 7;
        z ^= z << 17;
        (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    });
    let mul = |a: faer::MatRef<'_, f32>, b: faer::MatRef<'_, f32>| {
        let mut o = Mat::<f32>::zeros(a.nrows(), b.ncols());
        matmul(o.as_mut(), Accum::Replace, a, b, 1.0, Par::rayon(0));
        o
    };
    let orth = |a: &Mat<f32>| -> Mat<f32> {
        let d = DMatrix::<f64>::from_fn(a.nrows(), a.ncols(), |i, j| f64::from(a[(i, j)]));
        let q = d.qr().q();
        Mat::<f32>::from_fn(q.nrows(), q.ncols(), |i, j| q[(i, j)] as f32)
    };
    // One power iteration: Q = orth(Y (Yᵀ orth(Y Ω))).
    let q0 = orth(&mul(ym, omega.as_ref()));
    let q = orth(&mul(ym, mul(ym.transpose(), q0.as_ref()).as_ref()));
    // B = Qᵀ Y (l × m); B Bᵀ = V_B Λ V_Bᵀ; U = Q V_B, σ = √Λ.
    let b = mul(q.transpose(), ym);
    let bbt = mul(b.as_ref(), b.transpose());
    let g = DMatrix::<f64>::from_fn(l, l, |i, j| 0.5 * (f64::from(bbt[(i, j)]) + f64::from(bbt[(j, i)])));
    let e = g.symmetric_eigen();
    let mut order: Vec<usize> = (0..l).collect();
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let vb = Mat::<f32>::from_fn(l, c, |i, k| e.eigenvectors[(i, order[k])] as f32);
    let sigma = order[..c].iter().map(|&k| e.eigenvalues[k].max(0.0).sqrt() as f32).collect();
    (mul(q.as_ref(), vb.as_ref()), sigma)
}

/// The inverse of [`YUV_TO_RGB`], row-major.
fn rgb_to_yuv() -> [[f64; 3]; 3] {
    let m = DMatrix::from_fn(3, 3, |i, j| YUV_TO_RGB[i][j]);
    // Invertible (determinant ≈ −2.3), so the identity fallback is never taken.
    let inv = m.try_inverse().unwrap_or_else(|| DMatrix::identity(3, 3));
    std::array::from_fn(|i| std::array::from_fn(|j| inv[(i, j)]))
}

/// A linear RGB pixel in the colour model's channels.
fn encode(model: ColourModel, to_yuv: &[[f64; 3]; 3], px: &mut [f32]) {
    if model == ColourModel::Rgb {
        return;
    }
    let rgb = [f64::from(px[0]), f64::from(px[1]), f64::from(px[2])];
    let yuv: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| to_yuv[i][j] * rgb[j]).sum());
    let y = yuv[0].max(0.0);
    px[0] = (y + EPS).ln() as f32;
    px[1] = (yuv[1] / (y + EPS)) as f32;
    px[2] = (yuv[2] / (y + EPS)) as f32;
}

//! The measures the reports print: squared error, RMS, PSNR, the perceptual SSIM and ꟻLIP, the paper's compression
//! figure and file sizes. (The re-encoding of linear renders into a model's stored encoding is [`crate::stored`].)
//!
//! SSIM and ꟻLIP compare what a display shows: both images are first turned into 8-bit sRGB RGB ([`Rgb8`]). For
//! display-encoded (8/16-bit) models that is the stored value rounded to 8 bits; float (HDR, linear radiance) models
//! get the display curve of `tt render`'s PNG output at exposure 0 (clamp to [0, 1], then the sRGB curve), and are
//! then compared by LDR-ꟻLIP: the `nv-flip` bindings expose no HDR-ꟻLIP.

use image_compare::Algorithm;
use tt_core::{FactorMode, ImageFormat, TensorTexture, ValueEncoding};
use tt_io::model_file::BasisPrecision;
use tt_io::write::srgb_encode;

/// Σ (x − y)² in f64 over two equally long slices (extra values of the longer one are ignored).
pub fn squared_error(x: &[f32], y: &[f32]) -> f64 {
    x.iter().zip(y).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum()
}

/// Σ x² in f64.
pub fn squared_norm(x: &[f32]) -> f64 {
    x.iter().map(|&a| f64::from(a).powi(2)).sum()
}

/// ‖d − d̂‖ / ‖d‖ from Σ (d − d̂)² and Σ d² (infinite when the reference is all zero): the error relative to the
/// data, whatever its range.
pub fn relative_rms(err_sq: f64, ref_sq: f64) -> f64 {
    if ref_sq > 0.0 {
        (err_sq / ref_sq).sqrt()
    } else {
        f64::INFINITY
    }
}

/// √(Σ e² / n), the root mean square of `n` values whose squared errors sum to `sum_sq` (0 when `n` is 0).
pub fn rms(sum_sq: f64, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        (sum_sq.max(0.0) / n as f64).sqrt()
    }
}

/// PSNR in dB, 20 log₁₀(1 / RMS), for an RMS error in model units (peak 1.0, i.e. 255 on the 8-bit scale);
/// infinite for an exact match.
pub fn psnr(rms_unit: f64) -> f64 {
    if rms_unit > 0.0 {
        20.0 * (1.0 / rms_unit).log10()
    } else {
        f64::INFINITY
    }
}

/// An image as a display shows it, for SSIM and ꟻLIP: 8-bit sRGB-encoded RGB, interleaved, row 0 at the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rgb8 {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height · 3` values.
    pub data: Vec<u8>,
}

impl Rgb8 {
    /// `values` (`format`'s layout, in its stored encoding) as displayed: 8/16-bit values (already display-encoded)
    /// rounded to 8 bits; float values (linear radiance) clamped to [0, 1] and sRGB-encoded, as `tt render` writes
    /// them to PNG at exposure 0. Grey is repeated in R, G and B; alpha (2 or 4 channels) is dropped. Missing
    /// values (a short slice) read as 0.
    pub fn from_stored(values: &[f32], format: &ImageFormat) -> Self {
        let (w, h, c) = (format.width, format.height, format.channels);
        let colour = match c {
            0 => 0,
            1 | 2 => 1,
            _ => 3,
        };
        let linear = format.encoding == ValueEncoding::Float;
        let to_u8 = |v: f32| {
            let v = if linear { srgb_encode(v) } else { v };
            // NaN clamps to 0 through the saturating cast.
            (v.clamp(0.0, 1.0) * 255.0).round() as u8
        };
        let mut data = vec![0u8; w * h * 3];
        if colour > 0 {
            for (p, out) in data.chunks_exact_mut(3).enumerate() {
                for (k, o) in out.iter_mut().enumerate() {
                    let i = p * c + if colour == 1 { 0 } else { k };
                    *o = values.get(i).map_or(0, |&v| to_u8(v));
                }
            }
        }
        Rgb8 { width: w, height: h, data }
    }

    fn image(&self) -> Option<image::RgbImage> {
        image::RgbImage::from_raw(u32::try_from(self.width).ok()?, u32::try_from(self.height).ok()?, self.data.clone())
    }
}

/// SSIM of `test` against `reference` (1 for identical images, lower for less similar ones; NaN when their sizes
/// differ or either is empty): `image-compare`'s MSSIM, the SSIM index of Wang et al. (2004, eq. 13) with
/// K₁ = 0.01, K₂ = 0.03 and L = 255, over non-overlapping 8 × 8 windows (the last row and column of windows
/// truncated), averaged by window area, per channel; the image's SSIM is its least similar channel's. The crate
/// sums, rather than averages, the (co)variances over a window, which equals Wang et al.'s formula with C₂ divided
/// by the window's pixel count (64 for a full window), which changes the index of low-contrast windows.
pub fn ssim(reference: &Rgb8, test: &Rgb8) -> f64 {
    if (reference.width, reference.height) != (test.width, test.height) || reference.data.is_empty() {
        return f64::NAN;
    }
    match (reference.image(), test.image()) {
        (Some(a), Some(b)) => {
            image_compare::rgb_similarity_structure(&Algorithm::MSSIMSimple, &a, &b).map_or(f64::NAN, |s| s.score)
        }
        _ => f64::NAN,
    }
}

/// The ꟻLIP error map of `test` against `reference` (Andersson et al. 2020, LDR-ꟻLIP through NVIDIA's reference
/// code, `nv-flip`): one value in [0, 1] per pixel, row 0 at the top, at ꟻLIP's default 67 pixels per degree
/// (a 0.7 m wide 4K monitor seen from 0.7 m). `None` when the sizes differ or an image is empty.
pub fn flip_map(reference: &Rgb8, test: &Rgb8) -> Option<Vec<f32>> {
    if (reference.width, reference.height) != (test.width, test.height) || reference.data.is_empty() {
        return None;
    }
    let (w, h) = (u32::try_from(reference.width).ok()?, u32::try_from(reference.height).ok()?);
    let r = nv_flip::FlipImageRgb8::with_data(w, h, &reference.data);
    let t = nv_flip::FlipImageRgb8::with_data(w, h, &test.data);
    Some(nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE).to_vec())
}

/// The mean of a ꟻLIP error map: the single figure the ꟻLIP authors recommend (0 for identical images; NaN for an
/// empty map).
pub fn flip_mean(map: &[f32]) -> f64 {
    if map.is_empty() {
        return f64::NAN;
    }
    map.iter().map(|&v| f64::from(v)).sum::<f64>() / map.len() as f64
}

/// The mean ꟻLIP of `test` against `reference` ([`flip_map`], [`flip_mean`]); NaN when the sizes differ.
pub fn flip(reference: &Rgb8, test: &Rgb8) -> f64 {
    flip_map(reference, test).map_or(f64::NAN, |m| flip_mean(&m))
}

/// A ꟻLIP error map in ꟻLIP's magma colour map, as RGB values in [0, 1] (black for no error, light yellow for 1).
pub fn magma(map: &[f32]) -> Vec<f32> {
    let lut = nv_flip::magma_lut().to_vec();
    let mut out = Vec::with_capacity(map.len() * 3);
    for &v in map {
        let i = (v.clamp(0.0, 1.0) * 255.0).round() as usize * 3;
        out.extend(lut[i..i + 3].iter().map(|&c| f32::from(c) / 255.0));
    }
    out
}

/// SSIM and ꟻLIP of one image pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perceptual {
    /// [`ssim`].
    pub ssim: f64,
    /// [`flip`], the mean of the error map.
    pub flip: f64,
}

/// SSIM and mean ꟻLIP of `test` against `reference`, both in `format`'s stored encoding ([`Rgb8::from_stored`]).
pub fn perceptual(reference: &[f32], test: &[f32], format: &ImageFormat) -> Perceptual {
    let (r, t) = (Rgb8::from_stored(reference, format), Rgb8::from_stored(test, format));
    Perceptual { ssim: ssim(&r, &t), flip: flip(&r, &t) }
}

/// The mean of per-image values (NaN for none): how the overall SSIM and ꟻLIP of a set of images are defined.
pub fn mean(values: impl IntoIterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in values {
        s += v;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// A model's size figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compression {
    /// Basis vectors per texel, Π R_n.
    pub basis: usize,
    /// Images the model represents, Π I_n.
    pub images: usize,
    /// The paper's measure, 1 − basis / images.
    pub ratio: f64,
}

/// The paper's compression figures of a model.
pub fn compression(model: &TensorTexture) -> Compression {
    compression_of(&model.modes)
}

/// The paper's compression figures of a model with these factor modes (their ranks are the basis's).
pub fn compression_of(modes: &[FactorMode]) -> Compression {
    let basis = modes.iter().map(|m| m.rank()).product();
    let images = modes.iter().map(|m| m.samples()).product();
    Compression { basis, images, ratio: 1.0 - basis as f64 / images as f64 }
}

/// Images a model represents: the product of its modes' sample counts.
pub fn images(model: &TensorTexture) -> usize {
    model.modes.iter().map(|m| m.samples()).product()
}

/// Bytes of `images` images of `format`, the raw sample values at their stored depth.
pub fn raw_bytes_of(format: &ImageFormat, images: usize) -> u64 {
    let per = match format.encoding {
        ValueEncoding::Unorm8 => 1,
        ValueEncoding::Unorm16 => 2,
        ValueEncoding::Float => 4,
    };
    (format.texels() * images * per) as u64
}

/// The stored basis's precision.
pub fn basis_precision(model: &TensorTexture) -> BasisPrecision {
    if model.basis.values().value_bytes() == 2 {
        BasisPrecision::F16
    } else {
        BasisPrecision::F32
    }
}

/// A basis precision's value type name, `f16` or `f32`.
pub fn dtype_name(precision: BasisPrecision) -> &'static str {
    match precision {
        BasisPrecision::F16 => "f16",
        BasisPrecision::F32 => "f32",
    }
}

/// The stored basis's value type, `f16` or `f32`.
pub fn basis_dtype(model: &TensorTexture) -> &'static str {
    dtype_name(basis_precision(model))
}

/// The model's fit error as RMS in model units (peak 1.0) over all its samples.
pub fn model_rms_unit(model: &TensorTexture) -> f64 {
    model.stats.rms(model.format.texels() * images(model))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_rms_is_the_error_over_the_data_norm() {
        // d = (3, 4), d̂ = (3, 3.5): ‖d − d̂‖ = 0.5, ‖d‖ = 5.
        let (d, e) = ([3.0f32, 4.0], [3.0f32, 3.5]);
        let r = relative_rms(squared_error(&e, &d), squared_norm(&d));
        assert!((r - 0.1).abs() < 1e-12, "{r}");
        assert_eq!(relative_rms(1.0, 0.0), f64::INFINITY);
    }

    /// A grey test image: smooth gradients plus a fixed checker pattern, 8-bit values in [40, 215].
    fn pattern(w: usize, h: usize) -> Vec<u8> {
        (0..w * h)
            .map(|p| {
                let (x, y) = (p % w, p / w);
                let checker = if (x / 3 + y / 2) % 2 == 0 { 40.0 } else { -40.0 };
                (127.0 + 40.0 * (x as f64 * 0.4).sin() * (y as f64 * 0.3).cos() + checker).round() as u8
            })
            .collect()
    }

    /// A 3 × 3 box blur with clamped edges, `passes` times.
    fn blur(g: &[u8], w: usize, h: usize, passes: usize) -> Vec<u8> {
        let mut cur = g.to_vec();
        for _ in 0..passes {
            let mut out = vec![0u8; w * h];
            for y in 0..h {
                for x in 0..w {
                    let mut s = 0u32;
                    for dy in -1i64..=1 {
                        for dx in -1i64..=1 {
                            let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                            let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                            s += u32::from(cur[yy * w + xx]);
                        }
                    }
                    out[y * w + x] = ((f64::from(s) / 9.0).round()) as u8;
                }
            }
            cur = out;
        }
        cur
    }

    fn grey_rgb(g: &[u8], w: usize, h: usize) -> Rgb8 {
        Rgb8 { width: w, height: h, data: g.iter().flat_map(|&v| [v, v, v]).collect() }
    }

    /// Wang et al. (2004) SSIM, eq. (13) with K₁ = 0.01, K₂ = 0.03, L = 255, from a window's population means,
    /// variances and covariance, averaged over `image-compare`'s non-overlapping 8 × 8 windows (edge windows
    /// truncated) by area. `c2_per_pixel` divides C₂ by the window's pixel count, the crate's convention.
    fn ssim_reference(a: &[u8], b: &[u8], w: usize, h: usize, c2_per_pixel: bool) -> f64 {
        let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
        let (mut sum, mut area) = (0.0, 0.0);
        for y0 in (0..h).step_by(8) {
            for x0 in (0..w).step_by(8) {
                let px: Vec<(f64, f64)> = (y0..(y0 + 8).min(h))
                    .flat_map(|y| (x0..(x0 + 8).min(w)).map(move |x| y * w + x))
                    .map(|i| (f64::from(a[i]), f64::from(b[i])))
                    .collect();
                let n = px.len() as f64;
                let (mx, my) = (px.iter().map(|p| p.0).sum::<f64>() / n, px.iter().map(|p| p.1).sum::<f64>() / n);
                let vx = px.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>() / n;
                let vy = px.iter().map(|p| (p.1 - my).powi(2)).sum::<f64>() / n;
                let cxy = px.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / n;
                let c2 = if c2_per_pixel { c2 / n } else { c2 };
                let s = (2.0 * mx * my + c1) * (2.0 * cxy + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2));
                sum += s * n;
                area += n;
            }
        }
        sum / area
    }

    /// LDR-ꟻLIP of two uniform sRGB colours, from the paper's colour pipeline (Andersson et al. 2020, §3): on
    /// uniform images the CSF filters leave the colours as they are and the feature error is 0, so ꟻLIP is the
    /// re-mapped HyAB distance of the Hunt-adjusted CIELab colours. Standard sRGB (D65) matrices and white point.
    fn flip_uniform(a: [u8; 3], b: [u8; 3]) -> f64 {
        let lab = |c: [f64; 3]| {
            let lin = c.map(|v| if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) });
            let m = [
                [0.412_456_4, 0.357_576_1, 0.180_437_5],
                [0.212_672_9, 0.715_152_2, 0.072_175_0],
                [0.019_333_9, 0.119_192_0, 0.950_304_1],
            ];
            let white = [0.950_47, 1.0, 1.088_83];
            let f = |t: f64| {
                let d: f64 = 6.0 / 29.0;
                if t > d.powi(3) {
                    t.cbrt()
                } else {
                    t / (3.0 * d * d) + 4.0 / 29.0
                }
            };
            let xyz: Vec<f64> = (0..3).map(|r| (0..3).map(|k| m[r][k] * lin[k]).sum::<f64>() / white[r]).collect();
            let (fx, fy, fz) = (f(xyz[0]), f(xyz[1]), f(xyz[2]));
            let l = 116.0 * fy - 16.0;
            // The Hunt adjustment scales the chroma by 0.01 L.
            [l, 0.01 * l * 500.0 * (fx - fy), 0.01 * l * 200.0 * (fy - fz)]
        };
        let hyab =
            |p: [f64; 3], q: [f64; 3]| (p[0] - q[0]).abs() + ((p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
        let (qc, pc, pt) = (0.7, 0.4, 0.95);
        let cmax = hyab(lab([0.0, 1.0, 0.0]), lab([0.0, 0.0, 1.0])).powf(qc);
        let e = hyab(lab(a.map(|v| f64::from(v) / 255.0)), lab(b.map(|v| f64::from(v) / 255.0))).powf(qc);
        if e < pc * cmax {
            e * pt / (pc * cmax)
        } else {
            pt + (e - pc * cmax) / (cmax - pc * cmax) * (1.0 - pt)
        }
    }

    #[test]
    fn identical_images_have_ssim_1_and_flip_0() {
        let (w, h) = (37, 29);
        let a = grey_rgb(&pattern(w, h), w, h);
        assert_eq!(ssim(&a, &a), 1.0);
        let map = flip_map(&a, &a).unwrap();
        assert_eq!(map.len(), w * h);
        assert_eq!(flip_mean(&map), 0.0);
        // A size mismatch is NaN, not a panic.
        let b = grey_rgb(&pattern(w, h - 1), w, h - 1);
        assert!(ssim(&a, &b).is_nan() && flip(&a, &b).is_nan());
    }

    #[test]
    fn uniform_offset_matches_the_luminance_term_and_the_flip_colour_pipeline() {
        let (w, h) = (20, 20);
        for (x, y) in [([128u8, 128, 128], [140u8, 128, 110]), ([30, 60, 200], [30, 60, 220]), ([200; 3], [90; 3])] {
            let a = Rgb8 { width: w, height: h, data: x.repeat(w * h) };
            let b = Rgb8 { width: w, height: h, data: y.repeat(w * h) };
            // Flat windows: SSIM is the luminance term (2 μx μy + C1) / (μx² + μy² + C1) of the worst channel.
            let c1 = (0.01f64 * 255.0).powi(2);
            let want = (0..3)
                .map(|c| {
                    let (p, q) = (f64::from(x[c]), f64::from(y[c]));
                    (2.0 * p * q + c1) / (p * p + q * q + c1)
                })
                .fold(1.0, f64::min);
            assert!((ssim(&a, &b) - want).abs() < 1e-12, "{x:?} {y:?}: {} vs {want}", ssim(&a, &b));
            let want = flip_uniform(x, y);
            let got = flip(&a, &b);
            assert!((got - want).abs() < 2e-3, "{x:?} {y:?}: ꟻLIP {got} vs {want}");
            // Every pixel of a uniform pair has the same error.
            let map = flip_map(&a, &b).unwrap();
            assert!(map.iter().all(|&v| (f64::from(v) - want).abs() < 2e-3));
        }
    }

    #[test]
    fn blurred_image_matches_wang_et_al_ssim_and_raises_flip_with_the_blur() {
        let (w, h) = (45, 38);
        let g = pattern(w, h);
        let a = grey_rgb(&g, w, h);
        let (b1, b3) = (blur(&g, w, h, 1), blur(&g, w, h, 3));
        for (b, passes) in [(&b1, 1), (&b3, 3)] {
            let got = ssim(&a, &grey_rgb(b, w, h));
            let want = ssim_reference(&g, b, w, h, true);
            assert!((got - want).abs() < 1e-9, "{passes} blur pass(es): {got} vs {want}");
            // With Wang et al.'s own C2 the index differs a little (the crate's convention weighs low-contrast
            // windows differently): the documented convention, not an error.
            let standard = ssim_reference(&g, b, w, h, false);
            assert!((got - standard).abs() < 0.03, "{got} vs {standard}");
            assert!(got > 0.1 && got < 0.95, "{got}");
        }
        let (f1, f3) = (flip(&a, &grey_rgb(&b1, w, h)), flip(&a, &grey_rgb(&b3, w, h)));
        assert!(f1 > 0.02 && f1 < f3 && f3 < 1.0, "ꟻLIP {f1} (1 pass), {f3} (3 passes)");
        assert!(ssim(&a, &grey_rgb(&b1, w, h)) > ssim(&a, &grey_rgb(&b3, w, h)));
    }

    #[test]
    fn stored_values_are_shown_as_8_bit_srgb() {
        use tt_core::ImageFormat;
        let fmt = |channels, encoding| ImageFormat { width: 2, height: 1, channels, encoding, linearized: false };
        // Grey + alpha: grey repeated, alpha dropped, 8-bit rounding.
        let r = Rgb8::from_stored(&[0.5, 0.1, 1.0, 0.9], &fmt(2, ValueEncoding::Unorm8));
        assert_eq!(r.data, vec![128, 128, 128, 255, 255, 255]);
        // Float (linear) RGBA: clamped, sRGB-encoded (0.5 → 0.7354 → 188), alpha dropped.
        let r = Rgb8::from_stored(&[0.5, 2.0, -1.0, 0.3, 0.0, 0.0, 0.0, 1.0], &fmt(4, ValueEncoding::Float));
        assert_eq!(r.data, vec![188, 255, 0, 0, 0, 0]);
        assert_eq!(mean([1.0, 2.0, 6.0]), 3.0);
        assert!(mean([]).is_nan());
        // The magma map runs from near black to light yellow.
        let m = magma(&[0.0, 1.0]);
        assert!(m[..3].iter().all(|&c| c < 0.05) && m[3] > 0.95 && m[4] > 0.95, "{m:?}");
    }

    #[test]
    fn rms_and_psnr_match_hand_computed_values() {
        // Errors 0.1, −0.2, 0.2, 0: Σe² = 0.09, mean 0.0225, RMS 0.15.
        let x = [0.6f32, 0.3, 0.7, 0.25];
        let y = [0.5f32, 0.5, 0.5, 0.25];
        let se = squared_error(&x, &y);
        assert!((se - 0.09).abs() < 1e-7, "{se}");
        let r = rms(se, 4);
        assert!((r - 0.15).abs() < 1e-7, "{r}");
        // 20 log10(1 / 0.15) = 16.4781748...
        assert!((psnr(r) - 16.478_174_818_886_38).abs() < 1e-5, "{}", psnr(r));
        // One 8-bit level of RMS: 20 log10(255) = 48.1308036...
        assert!((psnr(1.0 / 255.0) - 48.130_803_608_679_1).abs() < 1e-9);
        assert_eq!(psnr(0.01), 40.0);
        assert_eq!(psnr(0.0), f64::INFINITY);
        assert_eq!(rms(1.0, 0), 0.0);
    }
}

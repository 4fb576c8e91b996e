//! Decoding three channels stored as low-rank products, as a DFMF `.btf` file stores a BTF (Bonn's per-channel
//! factorisation): channel c of pixel p under row r is `Σ_k U_c[r, k] · SxV_c[p, k]`, then a colour transform
//! (colour model 11's log-luminance YUV, or none), optionally `exp(x) − ε` per channel (the FMF dynamic range
//! reduction) and a per-row scale (the cosine flag), written as interleaved RGB texel rows.
//!
//! [`decode_rgb`] runs it at an instruction-set level ([`Isa`]): with AVX2 and FMA the products, the transform and
//! the interleave are one pass over L1-resident tiles (see the kernel's docs); [`Isa::Scalar`] is the portable
//! reference. The U rows are packed once per file ([`PackedRows`]).
//!
//! ```
//! use tt_core::dfmf::{decode_rgb, DecodeScratch, PackedRows, RgbBlock, Transform};
//! use tt_core::Isa;
//! // 2 rows, 1 component per channel; 2 pixels (6 texels).
//! let (u0, u1, u2) = ([1.0, 2.0], [0.0, 0.0], [0.0, 0.0]);
//! let rows = PackedRows::new([&u0, &u1, &u2], [1, 1, 1], 2).unwrap();
//! let (s0, s1, s2) = ([0.5, 0.25], [1.0, 1.0], [1.0, 1.0]);
//! let block = RgbBlock {
//!     rows: &rows,
//!     sxv: [&s0, &s1, &s2],
//!     first: 0,
//!     texels: 6,
//!     scale: None,
//!     transform: Transform::Linear,
//!     exp_after: false,
//! };
//! let mut out = vec![0.0; 12];
//! decode_rgb(Isa::active(), &block, &mut out, &mut DecodeScratch::default()).unwrap();
//! assert_eq!(&out[6..], &[1.0, 0.0, 0.0, 0.5, 0.0, 0.0]);
//! ```

use crate::kernels::{self, Isa};
use crate::{Result, TtError};

/// ε of the log colour models and of the dynamic range reduction (Bonn's btflib, `undecorrelate.m:41`,
/// `restore_dynamic_range.m:38`).
pub const LOG_EPS: f32 = 1e-5;

/// The colour transform applied to a pixel's three decoded channels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transform {
    /// The channels are R, G, B as stored.
    Linear,
    /// Colour model 11: (c₀, c₁, c₂) = (ln(Y + ε), U/(Y + ε), V/(Y + ε)), see [`log_yuv_to_rgb`].
    LogYuv,
}

/// Constants of [`exp_fast`], shared with its 8-lane version.
pub(crate) mod exp_consts {
    /// t + MAGIC rounds t to a whole number, held in the low mantissa bits of the sum.
    pub const MAGIC: f32 = 12_582_912.0;
    /// The bits of MAGIC.
    pub const MAGIC_BITS: u32 = 0x4B40_0000;
    /// ln 2 = LN2_HI + LN2_LO, LN2_HI with few enough bits that n·LN2_HI is exact.
    pub const LN2_HI: f32 = 0.693_359_4;
    /// See [`LN2_HI`].
    pub const LN2_LO: f32 = -2.121_944_4e-4;
}

/// eˣ in f32 without a libm call, so that a loop of it vectorises: n = round(x·log₂e) (with the 1.5·2²³ trick),
/// f = x − n·ln 2 in two parts (Cody & Waite, so f keeps its bits for large |x|), e^f ∈ [e^−0.35, e^0.35] by its
/// degree-7 Taylor polynomial (truncation below 1e-8), and 2ⁿ put into the exponent bits: within a few f32
/// roundings of eˣ. x is clamped to [−87, 88], where eˣ is a normal f32; NaN stays NaN.
#[inline(always)]
pub fn exp_fast(x: f32) -> f32 {
    use exp_consts::*;
    let x = x.clamp(-87.0, 88.0);
    let sum = x * std::f32::consts::LOG2_E + MAGIC;
    let n = sum - MAGIC;
    let f = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + f * (1.0
            + f * (0.5
                + f * (1.0 / 6.0 + f * (1.0 / 24.0 + f * (1.0 / 120.0 + f * (1.0 / 720.0 + f * (1.0 / 5040.0)))))));
    p * f32::from_bits(sum.to_bits().wrapping_sub(MAGIC_BITS).wrapping_add(127) << 23)
}

/// Colour model 11 (btflib's `undecorrelate.m:93-97`) of one pixel: Y = exp(c₀) − ε, U = c₁·(Y + ε),
/// V = c₂·(Y + ε), then YUV → RGB with `undecorrelate.m:50`'s matrix, unclamped.
#[inline(always)]
pub fn log_yuv_to_rgb([a, b, c]: [f32; 3]) -> [f32; 3] {
    let e = exp_fast(a);
    let y = e - LOG_EPS;
    let (u, v) = (b * e, c * e);
    [y + 1.13983 * v, y - 0.39465 * u - 0.5806 * v, y + 2.03211 * u]
}

/// The U matrices of three channels (rows × C_c each, row-major), packed for [`decode_rgb`]: in groups of 6 rows,
/// each group holding its rows of channel 0, then 1, then 2, so that a group is one contiguous read (rows past the
/// last repeat it). Held as f16 where every value is one exactly (a file storing half floats), which halves the
/// bytes a block's decode streams from memory; the decoder widens one group at a time.
#[derive(Clone, Debug)]
pub struct PackedRows {
    pub(crate) data: Packed,
    pub(crate) rows: usize,
    pub(crate) k: [usize; 3],
}

/// The values of [`PackedRows`].
#[derive(Clone, Debug)]
pub(crate) enum Packed {
    F32(Vec<f32>),
    F16(Vec<half::f16>),
}

impl PackedRows {
    /// Packs `u[c]` (`rows × k[c]`, row-major); errors when a matrix has another length or a channel no component.
    pub fn new(u: [&[f32]; 3], k: [usize; 3], rows: usize) -> Result<Self> {
        for c in 0..3 {
            if k[c] == 0 || u[c].len() != rows * k[c] {
                return Err(TtError::Shape {
                    arg: "packed rows",
                    detail: format!("channel {c}: {} values for {rows} rows of {} components", u[c].len(), k[c]),
                });
            }
        }
        let mr = kernels::dfmf::MR;
        let kt = k[0] + k[1] + k[2];
        let groups = rows.div_ceil(mr);
        let exact = u.iter().all(|m| m.iter().all(|&x| half::f16::from_f32(x).to_f32().to_bits() == x.to_bits()));
        let too_big = |bytes: usize| TtError::Invalid {
            arg: "packed rows",
            detail: format!("{:.1} MB could not be allocated", (groups * mr * kt * bytes) as f64 / 1e6),
        };
        let rows_of = |g: usize| {
            (0..3).flat_map(move |c| {
                (0..mr).map(move |r| {
                    let row = (g * mr + r).min(rows.saturating_sub(1));
                    &u[c][row * k[c]..(row + 1) * k[c]]
                })
            })
        };
        let data = if exact {
            let mut data = Vec::new();
            data.try_reserve_exact(groups * mr * kt).map_err(|_| too_big(2))?;
            (0..groups).flat_map(rows_of).for_each(|row| data.extend(row.iter().map(|&x| half::f16::from_f32(x))));
            Packed::F16(data)
        } else {
            let mut data = Vec::new();
            data.try_reserve_exact(groups * mr * kt).map_err(|_| too_big(4))?;
            (0..groups).flat_map(rows_of).for_each(|row| data.extend_from_slice(row));
            Packed::F32(data)
        };
        Ok(Self { data, rows, k })
    }

    /// The number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The components of each channel.
    pub fn components(&self) -> [usize; 3] {
        self.k
    }

    /// Whether the values are held as f16.
    pub fn is_half(&self) -> bool {
        matches!(self.data, Packed::F16(_))
    }

    /// Row `r` of channel `c`'s U.
    pub(crate) fn row(&self, c: usize, r: usize) -> Vec<f32> {
        let mr = kernels::dfmf::MR;
        let (k, kt) = (self.k, self.k[0] + self.k[1] + self.k[2]);
        let at = r / mr * mr * kt + mr * k[..c].iter().sum::<usize>() + r % mr * k[c];
        match &self.data {
            Packed::F32(d) => d[at..at + k[c]].to_vec(),
            Packed::F16(d) => d[at..at + k[c]].iter().map(|x| x.to_f32()).collect(),
        }
    }
}

/// One block to decode: the rows of [`PackedRows`] × the pixels of `sxv`, as texel rows.
#[derive(Clone, Copy, Debug)]
pub struct RgbBlock<'a> {
    /// The U rows (every row is decoded).
    pub rows: &'a PackedRows,
    /// Per channel, SxV of the block's pixels: `pixels × C_c`, row-major, the pixels covering texels
    /// `first .. first + texels` (texel `3p + c` is channel c of pixel p).
    pub sxv: [&'a [f32]; 3],
    /// The texel of the first pixel where each output row starts (0, 1 or 2: the block may cut a pixel).
    pub first: usize,
    /// Texels per output row.
    pub texels: usize,
    /// A factor per row applied last (after the transform and `exp_after`), or none.
    pub scale: Option<&'a [f32]>,
    /// The colour transform.
    pub transform: Transform,
    /// Whether each channel becomes `exp(x) − ε` after the transform (the FMF dynamic range reduction).
    pub exp_after: bool,
}

impl RgbBlock<'_> {
    /// The pixels the block covers.
    pub fn pixels(&self) -> usize {
        (self.first + self.texels).div_ceil(3)
    }
}

/// Reusable buffers of [`decode_rgb`] (the block's packed SxV and a row group's staging), a few tens of KiB.
#[derive(Default)]
pub struct DecodeScratch(kernels::dfmf::Buffers);

/// Decodes `block` into `out` (`rows × texels`, row r's texel j at `out[r·texels + j]`) at level `isa`; errors on
/// inconsistent shapes. Results of different levels agree within the f32 sums' rounding carried through eˣ.
///
/// Panics if the CPU lacks `isa` (pass [`Isa::active`]).
pub fn decode_rgb(isa: Isa, block: &RgbBlock<'_>, out: &mut [f32], scratch: &mut DecodeScratch) -> Result<()> {
    let shape = |detail: String| Err(TtError::Shape { arg: "dfmf block", detail });
    let (rows, np) = (block.rows.rows, block.pixels());
    if block.first > 2 || block.texels == 0 {
        return shape(format!("first texel {} of {} (a pixel has 3, a row needs one)", block.first, block.texels));
    }
    for c in 0..3 {
        if block.sxv[c].len() != np * block.rows.k[c] {
            return shape(format!(
                "channel {c}: {} SxV values for {np} pixels of {} components",
                block.sxv[c].len(),
                block.rows.k[c]
            ));
        }
    }
    if block.scale.is_some_and(|s| s.len() != rows) {
        return shape(format!("{} scales for {rows} rows", block.scale.map_or(0, <[f32]>::len)));
    }
    if out.len() != rows * block.texels {
        return shape(format!("{} values for {rows} rows of {} texels", out.len(), block.texels));
    }
    if rows > 0 {
        kernels::dfmf::decode(isa, block, out, &mut scratch.0);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_fast_is_exp_to_f32_rounding() {
        // Over the whole range a log colour model stores (and past its clamps), against the f64 exponential.
        let mut worst = 0f64;
        for i in -193_000..=195_000 {
            let x = i as f32 * 4.5e-4;
            let want = f64::from(x).exp();
            let got = f64::from(exp_fast(x));
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 2e-7, "relative error {worst:e}");
        assert!((f64::from(exp_fast(-100.0)) / (-87f64).exp() - 1.0).abs() < 1e-6);
        assert!(exp_fast(f32::NAN).is_nan());
    }

    #[test]
    fn colour_model_11_inverts_its_encoding() {
        // Y = 0.25, U = 0.05, V = −0.02 encoded as btflib's writer does (c₀ = ln(Y + ε), c₁ = U/(Y + ε), …).
        let (y, u, v) = (0.25f64, 0.05f64, -0.02f64);
        let e = y + f64::from(LOG_EPS);
        let got = log_yuv_to_rgb([e.ln() as f32, (u / e) as f32, (v / e) as f32]);
        let want = [y + 1.13983 * v, y - 0.39465 * u - 0.5806 * v, y + 2.03211 * u];
        for (got, want) in got.into_iter().zip(want) {
            assert!((f64::from(got) - want).abs() < 1e-6, "{got} against {want}");
        }
    }

    #[test]
    fn packed_rows_keep_every_row_and_shapes_are_checked() {
        let u: Vec<Vec<f32>> = (0..3).map(|c| (0..13 * (c + 2)).map(|i| (i * 10 + c) as f32).collect()).collect();
        let p = PackedRows::new([&u[0], &u[1], &u[2]], [2, 3, 4], 13).unwrap();
        let halves: Vec<Vec<f32>> = u.iter().map(|m| m.iter().map(|&x| x + 1.0 / 4096.0).collect()).collect();
        let q = PackedRows::new([&halves[0], &halves[1], &halves[2]], [2, 3, 4], 13).unwrap();
        // Small whole numbers are f16 values; x + 2⁻¹² is not for x ≥ 2.
        assert!(p.is_half() && !q.is_half());
        for c in 0..3 {
            for r in 0..13 {
                assert_eq!(p.row(c, r), &u[c][r * (c + 2)..(r + 1) * (c + 2)]);
                assert_eq!(q.row(c, r), &halves[c][r * (c + 2)..(r + 1) * (c + 2)]);
            }
        }
        assert!(PackedRows::new([&u[0], &u[1], &u[2]], [2, 3, 5], 13).is_err());
        let s = [vec![0.0; 2 * 2], vec![0.0; 2 * 3], vec![0.0; 2 * 4]];
        let mut block = RgbBlock {
            rows: &p,
            sxv: [&s[0], &s[1], &s[2]],
            first: 1,
            texels: 5,
            scale: None,
            transform: Transform::Linear,
            exp_after: false,
        };
        let mut out = vec![0.0; 13 * 5];
        assert!(decode_rgb(Isa::Scalar, &block, &mut out, &mut DecodeScratch::default()).is_ok());
        block.texels = 6; // 3 pixels needed, SxV has 2
        assert!(decode_rgb(Isa::Scalar, &block, &mut vec![0.0; 13 * 6], &mut DecodeScratch::default()).is_err());
    }
}

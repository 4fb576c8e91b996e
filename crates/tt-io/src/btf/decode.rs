//! Decoding a memory-mapped `.btf` file by texel blocks: per channel and block the product U_c · SxV_cᵀ, then the
//! colour model and the cosine flag. U (rows × C per channel) is held as f32 in the data tensor's factor order; SxV
//! is read from the map only for the block's pixels, so the payload is never decoded whole. A three-channel block
//! whose colour transform is nonlinear (colour model 11, the FMF dynamic range reduction) goes through
//! [`tt_core::dfmf`]'s fused kernel where the CPU has AVX2 (products, colour model, scale and RGB interleave in one
//! pass over L1-resident tiles, U packed once per file in row groups, as f16 where the file stores halves);
//! otherwise a faer GEMM per channel and row tile, then the colour model on the tile.
//!
//! Row order: btflib's pixel index is `y·W + x` (`decode_dfmf_texel.m:47`, `sub2ind([w, h], x, y)`) and its images
//! are `img(y, x)` (`decode_dfmf_texture.m:62`), so the file's pixel row 0 is the image's top row, as here; btf.hh
//! flips the rows after loading (`btf.hh:916-937`) because it wants row 0 at the bottom, which confirms it. So a
//! texel is `t = (y·W + x)·channels + c` with no flip.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use memmap2::Mmap;
use tt_core::dfmf::{decode_rgb, exp_fast, log_yuv_to_rgb, PackedRows, RgbBlock, Transform};
use tt_core::source::TexelBlocks;
use tt_core::{DataTensor, Isa, TtError};

use super::error::BtfError;
use super::header::{parse, ChannelLayout};
use super::info::{BtfFormat, BtfInfo};

/// ε of the log colour models and of the dynamic range reduction (`undecorrelate.m:41`,
/// `restore_dynamic_range.m:38`; `btf.hh:220`).
const DRR_EPS: f32 = tt_core::dfmf::LOG_EPS;

/// An opened `.btf` file: its header, the U matrices, and a memory map of the payload.
pub struct BtfFile {
    path: PathBuf,
    info: BtfInfo,
    map: Mmap,
    layout: Vec<ChannelLayout>,
    /// Per channel, U as `(nL·nV) × C` f32, row `l·nV + v` (the data tensor's factor order) holding the file's row
    /// `v·nL + l` (`decode_dfmf_texel.m:48`, `sub2ind([nL, nV], l, v)`; `btf.hh:173`).
    u: Vec<Vec<f32>>,
    /// 1 / cos θ_l per light when the cosine flag is set (btflib divides by L_z, `@btf/btf.m:617-618`), else empty.
    inv_cos: Vec<f32>,
    /// `inv_cos` per row `l·nV + v` (the fused decoder's per-row scale), else empty.
    row_scale: Vec<f32>,
    /// The three channels' U packed for [`decode_rgb`], built on the first block the fused decoder decodes (`None`
    /// where it cannot be allocated: the decoder then runs the GEMM path).
    packed: OnceLock<Option<PackedRows>>,
    dims: [usize; 2],
}

impl std::fmt::Debug for BtfFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BtfFile").field("path", &self.path).field("info", &self.info).finish_non_exhaustive()
    }
}

/// One stored scalar as f32.
fn scalar(b: &[u8], s: usize) -> f32 {
    match s {
        2 => half::f16::from_bits(u16::from_le_bytes([b[0], b[1]])).to_f32(),
        4 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        _ => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32,
    }
}

/// `n` scalars of `s` bytes from `b` into `out`.
fn scalars(b: &[u8], s: usize, out: &mut [f32]) {
    for (o, ch) in out.iter_mut().zip(b.chunks_exact(s)) {
        *o = scalar(ch, s);
    }
}

impl BtfFile {
    /// Opens, maps and validates a `.btf` file, and reads its U matrices.
    pub fn open(path: &Path) -> Result<Self, BtfError> {
        let io = |what: &'static str| move |source| BtfError::Io { path: path.to_path_buf(), what, source };
        let file = File::open(path).map_err(io("open"))?;
        let len = file.metadata().map_err(io("stat"))?.len();
        if len == 0 {
            return Err(BtfError::Signature {
                path: path.to_path_buf(),
                found: String::new(),
                known: super::header::SIGNATURES.join(", "),
            });
        }
        let map = map_file(&file).map_err(io("memory-map"))?;
        let (info, layout) = parse(path, &map)?;
        let (nl, nv) = (info.lights.len(), info.views.len());
        let u = layout
            .iter()
            .map(|ly| {
                let (k, s) = (ly.components, ly.scalar_bytes);
                let mut m = vec![0f32; nl * nv * k];
                for l in 0..nl {
                    for v in 0..nv {
                        let off = ly.u_offset + (v * nl + l) * ly.u_row_bytes;
                        scalars(&map[off..off + k * s], s, &mut m[(l * nv + v) * k..(l * nv + v + 1) * k]);
                    }
                }
                m
            })
            .collect();
        let inv_cos = if info.cosine_flag {
            info.lights.iter().map(|d| (1.0 / d.theta.cos()) as f32).collect()
        } else {
            Vec::new()
        };
        let dims = [nl, nv];
        let row_scale = inv_cos.iter().flat_map(|&s| std::iter::repeat_n(s, nv)).collect();
        let packed = OnceLock::new();
        Ok(Self { path: path.to_path_buf(), info, map, layout, u, inv_cos, row_scale, packed, dims })
    }

    /// The header.
    pub fn info(&self) -> &BtfInfo {
        &self.info
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn core_err(&self, detail: String) -> BtfError {
        BtfError::Core { path: self.path.clone(), source: TtError::Invalid { arg: "block", detail } }
    }

    /// Fills `out` (`nL·nV × (t1 − t0)`, factor-major: `out[(l·nV + v)·(t1 − t0) + t − t0]`) with texels `t0..t1`.
    pub fn decode_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> Result<(), BtfError> {
        self.decode(Isa::active(), None, t0, t1, out)
    }

    /// [`BtfFile::decode_block`] at instruction-set level `isa` (which the CPU must run, see [`Isa::runs`]): with
    /// AVX2 and FMA a three-channel file with a nonlinear colour transform (colour model 11, the FMF dynamic range
    /// reduction) is decoded by the fused kernel of [`tt_core::dfmf`]; otherwise, and at [`Isa::Scalar`], by a
    /// GEMM per channel and the colour model after it. For comparing the two; the results agree within the f32
    /// sums' rounding carried through the colour model.
    pub fn decode_block_at(&self, isa: Isa, t0: usize, t1: usize, out: &mut [f32]) -> Result<(), BtfError> {
        if !isa.runs() {
            return Err(self.core_err(format!("this CPU does not run {isa:?}")));
        }
        self.decode(isa, None, t0, t1, out)
    }

    /// Fills `out` (all texels) with the image under light `l` and view `v` (file order).
    pub fn decode_image(&self, l: usize, v: usize, out: &mut [f32]) -> Result<(), BtfError> {
        let [nl, nv] = self.dims;
        if l >= nl || v >= nv {
            return Err(self.core_err(format!("image (light {l}, view {v}) outside {nl} × {nv}")));
        }
        let t = self.info.texels();
        if out.len() != t {
            return Err(self.core_err(format!("{} values for an image of {t} texels", out.len())));
        }
        // In pieces of whole pixels, so the converted SxV rows stay small.
        let step = 4096 * self.info.channel_names.len();
        for t0 in (0..t).step_by(step) {
            let t1 = (t0 + step).min(t);
            self.decode(Isa::active(), Some(&[l * nv + v]), t0, t1, &mut out[t0..t1])?;
        }
        Ok(())
    }

    /// Decodes the whole file into a data tensor (`[lights, views]`); errors instead of aborting when it does not
    /// fit in memory.
    pub fn to_tensor(&self) -> Result<DataTensor, BtfError> {
        let t = self.info.texels();
        let n = self.dims[0] * self.dims[1];
        let mut data = Vec::new();
        data.try_reserve_exact(n * t).map_err(|_| {
            self.core_err(format!(
                "the decoded data needs {:.2} GB, more than can be allocated",
                (n * t * 4) as f64 / 1e9
            ))
        })?;
        data.resize(n * t, 0.0);
        let block = (1 << 22) / n.max(1) / 16 * 16 + 16;
        let mut buf = vec![0f32; n * block];
        for t0 in (0..t).step_by(block) {
            let t1 = (t0 + block).min(t);
            let c = t1 - t0;
            self.decode(Isa::active(), None, t0, t1, &mut buf[..n * c])?;
            for f in 0..n {
                data[f * t + t0..f * t + t1].copy_from_slice(&buf[f * c..(f + 1) * c]);
            }
        }
        DataTensor::from_vec(data, t, &self.dims).map_err(|source| BtfError::Core { path: self.path.clone(), source })
    }

    /// The packed U of a three-channel file, packed on first use (`None` where that allocation fails).
    fn packed_rows(&self) -> Option<&PackedRows> {
        self.packed
            .get_or_init(|| {
                let k: [usize; 3] = std::array::from_fn(|c| self.layout[c].components);
                PackedRows::new([&self.u[0], &self.u[1], &self.u[2]], k, self.dims[0] * self.dims[1]).ok()
            })
            .as_ref()
    }

    /// Texels `t0..t1` under the flat factor indices `rows` (all, in order, for `None`) into `out`
    /// (`rows × (t1 − t0)`), at level `isa`: every row of a three-channel file with a nonlinear colour transform
    /// (colour model 11, the dynamic range reduction) by the fused kernel where `isa` has AVX2, else a GEMM per
    /// channel and row tile, then the colour model.
    fn decode(&self, isa: Isa, rows: Option<&[usize]>, t0: usize, t1: usize, out: &mut [f32]) -> Result<(), BtfError> {
        let nch = self.info.channel_names.len();
        let texels = self.info.texels();
        let n_all = self.dims[0] * self.dims[1];
        let nrows = rows.map_or(n_all, |r| r.len());
        if t0 >= t1 || t1 > texels {
            return Err(self.core_err(format!("texels {t0}..{t1} outside 0..{texels}")));
        }
        let b = t1 - t0;
        if out.len() != nrows * b {
            return Err(self.core_err(format!("{} values for {nrows} images × {b} texels", out.len())));
        }
        let (p0, p1) = (t0 / nch, (t1 - 1) / nch + 1);
        let np = p1 - p0;
        let nv = self.dims[1];
        let model = if self.info.format == BtfFormat::Dfmf { self.info.colour_model } else { 0 };
        let drr = self.info.format == BtfFormat::Fmf && self.info.dynamic_range_reduction != 0;
        // Pixels p0 + p whose every channel lies in t0..t1 (the block's edges may cut a pixel).
        let inner = (t0.div_ceil(nch) - p0)..((t1 / nch).max(t0.div_ceil(nch)) - p0);
        // The buffers are kept per thread: a pass decodes thousands of blocks.
        let mut bufs = SCRATCH.with(|s| s.take());
        let DecodeScratch { tmp, sxv, gathered, fused } = &mut bufs;
        // Each channel's SxV rows for the block's pixels, converted once: sxv[c·np·C_max + p·C_c + k].
        let kmax = self.layout.iter().map(|ly| ly.components).max().unwrap_or(0);
        sxv.resize(nch * np * kmax, 0.0);
        for (c, ly) in self.layout.iter().enumerate() {
            let (k, s) = (ly.components, ly.scalar_bytes);
            for p in 0..np {
                let off = ly.sxv_offset + (p0 + p) * ly.sxv_row_bytes;
                let at = c * np * kmax + p * k;
                scalars(&self.map[off..off + k * s], s, &mut sxv[at..at + k]);
            }
        }
        // The fused kernel where a nonlinear colour transform follows the products (measured: its products alone are
        // slower than faer's GEMM, its vectorised epilogue faster than the GEMM path's scalar colour model).
        let nonlinear = model == 11 || drr;
        let fused_path = rows.is_none() && nch == 3 && self.layout.len() == 3 && nonlinear && isa >= Isa::Avx2Fma;
        if let Some(packed) = fused_path.then(|| self.packed_rows()).flatten() {
            let slice = |c: usize| &sxv[c * np * kmax..c * np * kmax + np * self.layout[c].components];
            let block = RgbBlock {
                rows: packed,
                sxv: [slice(0), slice(1), slice(2)],
                first: t0 - p0 * nch,
                texels: b,
                scale: (!self.row_scale.is_empty()).then_some(&self.row_scale[..]),
                transform: if model == 11 { Transform::LogYuv } else { Transform::Linear },
                exp_after: drr,
            };
            let done = decode_rgb(isa, &block, out, fused).map_err(|e| self.core_err(e.to_string()));
            SCRATCH.with(|s| s.set(bufs));
            return done;
        }
        // Rows in tiles, so that a tile's products (tmp[c][r·np + p], before the colour model) stay in the cache
        // between the GEMMs that write them and the colour model that reads them.
        let tile = (TILE_FLOATS / (nch * np).max(1)).clamp(1, nrows);
        tmp.resize(nch * tile * np, 0.0);
        for r0 in (0..nrows).step_by(tile) {
            let r1 = (r0 + tile).min(nrows);
            let nr = r1 - r0;
            for (c, (ly, u)) in self.layout.iter().zip(&self.u).enumerate() {
                let k = ly.components;
                let u_rows: &[f32] = match rows {
                    None => &u[r0 * k..r1 * k],
                    Some(r) => {
                        gathered.clear();
                        for &f in &r[r0..r1] {
                            gathered.extend_from_slice(&u[f * k..(f + 1) * k]);
                        }
                        gathered
                    }
                };
                // tmp_c (nr × np) = U_c (nr × C) · SxV_cᵀ (C × np).
                let lhs = MatRef::from_row_major_slice(u_rows, nr, k);
                let rhs = MatRef::from_row_major_slice(&sxv[c * np * kmax..c * np * kmax + np * k], np, k).transpose();
                let dst = MatMut::from_row_major_slice_mut(&mut tmp[c * nr * np..(c + 1) * nr * np], nr, np);
                matmul(dst, Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
            }
            for r in 0..nr {
                let f = rows.map_or(r0 + r, |rs| rs[r0 + r]);
                let scale = if self.inv_cos.is_empty() { 1.0 } else { self.inv_cos[f / nv] };
                let at = |c: usize| (c * nr + r) * np;
                if model == 11 {
                    // In place: (c₀, c₁, c₂) of each pixel become its (R, G, B).
                    let (c0, rest) = tmp[at(0)..].split_at_mut(np);
                    let (c1, rest) = rest[(nr - 1) * np..].split_at_mut(np);
                    let c2 = &mut rest[(nr - 1) * np..(nr - 1) * np + np];
                    undecorrelate_11(c0, c1, c2);
                }
                if drr {
                    // `restore_dynamic_range.m:41`, before the cosine (`@btf/btf.m:610-619`).
                    for c in 0..nch {
                        tmp[at(c)..at(c) + np].iter_mut().for_each(|x| *x = exp_fast(*x) - DRR_EPS);
                    }
                }
                let row = &mut out[(r0 + r) * b..(r0 + r + 1) * b];
                for c in 0..nch {
                    let src = &tmp[at(c)..at(c) + np];
                    // The cut pixels at either edge; the whole ones below.
                    for p in (0..inner.start).chain(inner.end.max(inner.start)..np) {
                        let t = (p0 + p) * nch + c;
                        if (t0..t1).contains(&t) {
                            row[t - t0] = src[p] * scale;
                        }
                    }
                }
                if inner.is_empty() {
                    continue;
                }
                let first = (p0 + inner.start) * nch - t0;
                let whole = &mut row[first..first + inner.len() * nch];
                if nch == 3 {
                    // RGB pixel by pixel: three neighbouring stores rather than three strided passes over the row.
                    let (r_, g_, b_) =
                        (&tmp[at(0)..][inner.clone()], &tmp[at(1)..][inner.clone()], &tmp[at(2)..][inner.clone()]);
                    for (o, ((&x, &y), &z)) in whole.chunks_exact_mut(3).zip(r_.iter().zip(g_).zip(b_)) {
                        o[0] = x * scale;
                        o[1] = y * scale;
                        o[2] = z * scale;
                    }
                } else {
                    for c in 0..nch {
                        let src = &tmp[at(c)..][inner.clone()];
                        for (o, &x) in whole[c..].iter_mut().step_by(nch).zip(src) {
                            *o = x * scale;
                        }
                    }
                }
            }
        }
        SCRATCH.with(|s| s.set(bufs));
        Ok(())
    }
}

/// Floats of a row tile's products (all channels), about 128 KiB: well inside a core's L2.
const TILE_FLOATS: usize = 32 << 10;

/// Why a file's data cannot be fitted from its own factors (see [`BtfFile::factors`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NonLinear {
    /// Colour model 11 (log Y, U/Y, V/Y) is not linear in the factors.
    ColourModel(i32),
    /// The FMF dynamic range reduction (a logarithm) is not linear in the factors.
    DynamicRange,
}

impl std::fmt::Display for NonLinear {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NonLinear::ColourModel(m) => write!(f, "colour model {m} is not linear in the stored factors"),
            NonLinear::DynamicRange => write!(f, "the dynamic range reduction is not linear in the stored factors"),
        }
    }
}

/// A `.btf` file whose decoding is linear in its factors, as [`tt_core::TexelFactors`]: channel c of pixel p
/// under factor index f = l·nV + v is `Σ_k A_c[f, k] · SxV_c[p, k]`, A_c the file's U_c in the data tensor's factor
/// order (divided by cos θ_l when the cosine flag is set), SxV_c read from the map.
pub struct BtfFactors<'a> {
    file: &'a BtfFile,
    /// A_c where the cosine flag scales U's rows; empty when U is used as read.
    scaled: Vec<Vec<f32>>,
}

impl BtfFile {
    /// The file as its own factors, for the factor-space fit ([`tt_core::Source::Factored`]), or why its decoding
    /// is not linear in them (colour model 11, the dynamic range reduction).
    pub fn factors(&self) -> Result<BtfFactors<'_>, NonLinear> {
        match (self.info.format, self.info.colour_model) {
            (BtfFormat::Dfmf, m) if m != 0 => return Err(NonLinear::ColourModel(m)),
            (BtfFormat::Fmf, _) if self.info.dynamic_range_reduction != 0 => return Err(NonLinear::DynamicRange),
            _ => {}
        }
        let nv = self.dims[1];
        let scaled = if self.inv_cos.is_empty() {
            Vec::new()
        } else {
            self.u
                .iter()
                .zip(&self.layout)
                .map(|(u, ly)| {
                    let k = ly.components;
                    u.chunks_exact(k)
                        .enumerate()
                        .flat_map(|(f, row)| row.iter().map(move |&x| x * self.inv_cos[f / nv]))
                        .collect()
                })
                .collect()
        };
        Ok(BtfFactors { file: self, scaled })
    }
}

impl tt_core::TexelFactors for BtfFactors<'_> {
    fn pixels(&self) -> usize {
        self.file.info.width * self.file.info.height
    }

    fn channels(&self) -> usize {
        self.file.info.channel_names.len()
    }

    fn factor_dims(&self) -> &[usize] {
        &self.file.dims
    }

    fn components(&self, c: usize) -> usize {
        self.file.layout[c].components
    }

    fn factor_rows(&self, c: usize) -> &[f32] {
        self.scaled.get(c).unwrap_or(&self.file.u[c])
    }

    fn read_pixel_factors(&self, c: usize, p0: usize, p1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        let ly = &self.file.layout[c];
        let (k, s) = (ly.components, ly.scalar_bytes);
        if p0 > p1 || p1 > self.pixels() || out.len() != (p1 - p0) * k {
            return Err(TtError::Shape {
                arg: "pixel factors",
                detail: format!("pixels {p0}..{p1} of {} into {} values ({k} per pixel)", self.pixels(), out.len()),
            });
        }
        for (p, o) in (p0..p1).zip(out.chunks_exact_mut(k)) {
            let off = ly.sxv_offset + p * ly.sxv_row_bytes;
            scalars(&self.file.map[off..off + k * s], s, o);
        }
        Ok(())
    }
}

/// Per-thread buffers of [`BtfFile::decode`] (taken out while in use, so a re-entrant call gets fresh ones).
#[derive(Default)]
struct DecodeScratch {
    tmp: Vec<f32>,
    sxv: Vec<f32>,
    gathered: Vec<f32>,
    fused: tt_core::dfmf::DecodeScratch,
}

thread_local! {
    static SCRATCH: std::cell::Cell<DecodeScratch> = std::cell::Cell::new(DecodeScratch::default());
}

/// Colour model 11 ([`log_yuv_to_rgb`]: btflib's `undecorrelate.m:93-97`) on a row of pixels, in place. btf.hh:233-237
/// writes `c₁·Y + ε` and clamps to [0, 1]; btflib (the writer's authors) is followed here, unclamped, since BTF
/// values are radiance ratios that may exceed 1.
fn undecorrelate_11(c0: &mut [f32], c1: &mut [f32], c2: &mut [f32]) {
    for ((a, b), c) in c0.iter_mut().zip(c1.iter_mut()).zip(c2.iter_mut()) {
        [*a, *b, *c] = log_yuv_to_rgb([*a, *b, *c]);
    }
}

impl TexelBlocks for BtfFile {
    fn texels(&self) -> usize {
        self.info.texels()
    }

    fn factor_dims(&self) -> &[usize] {
        &self.dims
    }

    fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        self.decode_block(t0, t1, out)
            .map_err(|e| TtError::Read { what: self.path.display().to_string(), detail: e.to_string() })
    }

    /// 16 MiB of scratch per thread: every block's decode reads the file's whole U matrix, so blocks are kept large.
    fn chunk_floats(&self) -> Option<usize> {
        Some(4 << 20)
    }
}

#[allow(unsafe_code)] // memmap2's `Mmap::map` is unsafe: the map is only sound while the file is not modified
fn map_file(file: &File) -> std::io::Result<Mmap> {
    // SAFETY: the map is read-only; a file truncated by another process while mapped would fault, as for any
    // memory-mapped reader (the model files are read the same way). Every access is bounds-checked.
    unsafe { Mmap::map(file) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_model_11_inverts_its_encoding() {
        // Y = 0.25, U = 0.05, V = −0.02 encoded as btflib's writer does (c₀ = ln(Y + ε), c₁ = U/(Y + ε), …).
        let (y, u, v) = (0.25f64, 0.05f64, -0.02f64);
        let e = y + f64::from(DRR_EPS);
        let (mut c0, mut c1, mut c2) = ([e.ln() as f32], [(u / e) as f32], [(v / e) as f32]);
        undecorrelate_11(&mut c0, &mut c1, &mut c2);
        let want = [y + 1.13983 * v, y - 0.39465 * u - 0.5806 * v, y + 2.03211 * u];
        for (got, want) in [c0[0], c1[0], c2[0]].into_iter().zip(want) {
            assert!((f64::from(got) - want).abs() < 1e-6, "{got} against {want}");
        }
    }
}

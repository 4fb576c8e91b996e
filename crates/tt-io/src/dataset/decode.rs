//! Probing (headers only) and decoding of the sample images: PNG and JPEG through `image`, OpenEXR through `exr`.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use image::ImageDecoder;
use rayon::prelude::*;
use tt_core::ValueEncoding;

use super::error::{corrupt, io_err, DatasetError};
use super::types::ImageInfo;
use crate::budget::MemoryBudget;
use crate::srgb;

const EXR_MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];

fn is_exr(path: &Path) -> Result<bool, DatasetError> {
    let mut f = std::fs::File::open(path).map_err(io_err(path))?;
    let mut magic = [0u8; 4];
    let mut got = 0;
    while got < 4 {
        match f.read(magic.get_mut(got..).unwrap_or_default()) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(DatasetError::Io { path: path.to_path_buf(), source: e }),
        }
    }
    Ok(got == 4 && magic == EXR_MAGIC)
}

/// (source channels, kept channels, bytes per sample, encoding) of a decoded colour type.
fn raster_layout(ct: image::ColorType) -> Option<(usize, usize, usize, ValueEncoding)> {
    use image::ColorType as C;
    Some(match ct {
        C::L8 => (1, 1, 1, ValueEncoding::Unorm8),
        C::La8 => (2, 1, 1, ValueEncoding::Unorm8),
        C::Rgb8 => (3, 3, 1, ValueEncoding::Unorm8),
        C::Rgba8 => (4, 3, 1, ValueEncoding::Unorm8),
        C::L16 => (1, 1, 2, ValueEncoding::Unorm16),
        C::La16 => (2, 1, 2, ValueEncoding::Unorm16),
        C::Rgb16 => (3, 3, 2, ValueEncoding::Unorm16),
        C::Rgba16 => (4, 3, 2, ValueEncoding::Unorm16),
        _ => return None,
    })
}

/// Opens a PNG/JPEG decoder (headers read, no pixels).
fn raster_decoder(path: &Path, budget: &MemoryBudget) -> Result<impl ImageDecoder, DatasetError> {
    let mut reader =
        image::ImageReader::open(path).map_err(io_err(path))?.with_guessed_format().map_err(io_err(path))?;
    reader.limits(budget.image_limits());
    let format = reader.format();
    match format {
        Some(image::ImageFormat::Png | image::ImageFormat::Jpeg) => {}
        Some(f) => {
            return Err(DatasetError::Unsupported {
                file: path.to_path_buf(),
                detail: format!("{f:?} files are not supported (PNG, JPEG or OpenEXR only)"),
            })
        }
        None => return Err(corrupt(path)("not a PNG, JPEG or OpenEXR file (unrecognised header)".into())),
    }
    let dec = reader.into_decoder().map_err(|e| corrupt(path)(e.to_string()))?;
    if format == Some(image::ImageFormat::Jpeg) {
        check_jpeg_length(path, dec.dimensions())?;
    }
    Ok(dec)
}

/// Refuses a JPEG too short for its header's size. Every 8 × 8 luma block costs at least one bit (its DC
/// difference's Huffman code, in baseline and progressive scans alike), so a file under `pixels / 512` bytes is
/// truncated; the decoder would fill the missing blocks with grey instead of failing.
fn check_jpeg_length(path: &Path, (w, h): (u32, u32)) -> Result<(), DatasetError> {
    let len = std::fs::metadata(path).map_err(io_err(path))?.len();
    let min = u64::from(w) * u64::from(h) / 512;
    if len < min {
        return Err(corrupt(path)(format!(
            "{len} bytes cannot hold a {w} × {h} JPEG (at least {min}: one bit per 8 × 8 block); the file is truncated"
        )));
    }
    Ok(())
}

fn raster_info(path: &Path, dec: &impl ImageDecoder) -> Result<(ImageInfo, usize, usize), DatasetError> {
    let ct = dec.color_type();
    let (src, kept, bytes, encoding) = raster_layout(ct).ok_or_else(|| DatasetError::Unsupported {
        file: path.to_path_buf(),
        detail: format!("colour type {ct:?} (expected 8/16-bit grey, grey-alpha, RGB or RGBA)"),
    })?;
    let (w, h) = dec.dimensions();
    let info = ImageInfo { width: w as usize, height: h as usize, channels: kept, encoding };
    Ok((info, src, bytes))
}

/// The channels an EXR layer contributes, in output order: `R, G, B` or `Y` (names compared case-insensitively).
fn exr_pick(path: &Path, names: &[String]) -> Result<Vec<usize>, DatasetError> {
    let find = |n: &str| names.iter().position(|x| x.eq_ignore_ascii_case(n));
    if let (Some(r), Some(g), Some(b)) = (find("R"), find("G"), find("B")) {
        return Ok(vec![r, g, b]);
    }
    // CIE XYZ (UTIA): read as three channels, converted to linear sRGB after decoding.
    if let Some(xyz) = crate::colour::xyz_channels(names) {
        return Ok(xyz.to_vec());
    }
    if let Some(y) = find("Y") {
        if find("RY").is_some() || find("BY").is_some() {
            return Err(DatasetError::Unsupported {
                file: path.to_path_buf(),
                detail: "luminance/chroma OpenEXR (Y, RY, BY) is not supported; save it as RGB".into(),
            });
        }
        return Ok(vec![y]);
    }
    Err(DatasetError::Unsupported {
        file: path.to_path_buf(),
        detail: format!("OpenEXR channels [{}]: need R, G, B or Y", names.join(", ")),
    })
}

fn exr_probe(path: &Path) -> Result<ImageInfo, DatasetError> {
    exr_probe_blocks(path).map(|(info, _)| info)
}

/// [`exr_probe`] and the header's largest block in bytes.
fn exr_probe_blocks(path: &Path) -> Result<(ImageInfo, u64), DatasetError> {
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(|e| corrupt(path)(e.to_string()))?;
    let header = meta.headers.first().ok_or_else(|| corrupt(path)("no image layer".into()))?;
    exr_info(path, header)
}

/// The image a header describes (size, kept channels) and its largest block in bytes.
fn exr_info(path: &Path, header: &exr::meta::header::Header) -> Result<(ImageInfo, u64), DatasetError> {
    let block = header.max_block_byte_size() as u64;
    let names: Vec<String> = header.channels.list.iter().map(|c| c.name.to_string()).collect();
    let picked = exr_pick(path, &names)?;
    for &k in &picked {
        if let Some(c) = header.channels.list.get(k) {
            if c.sample_type == exr::meta::attribute::SampleType::U32 {
                return Err(DatasetError::Unsupported {
                    file: path.to_path_buf(),
                    detail: format!("OpenEXR channel {} holds integers (u32), not half/float samples", c.name),
                });
            }
            if c.sampling.x() != 1 || c.sampling.y() != 1 {
                return Err(DatasetError::Unsupported {
                    file: path.to_path_buf(),
                    detail: format!("OpenEXR channel {} is subsampled", c.name),
                });
            }
        }
    }
    let info = ImageInfo {
        width: header.layer_size.width(),
        height: header.layer_size.height(),
        channels: picked.len(),
        encoding: ValueEncoding::Float,
    };
    Ok((info, block))
}

/// Reads the header of one image (PNG, JPEG or OpenEXR; the format is taken from the file's content): its size,
/// the channels kept after dropping alpha, and the sample encoding. No pixels are decoded.
pub fn probe_image(path: &Path, budget: &MemoryBudget) -> Result<ImageInfo, DatasetError> {
    let info = if is_exr(path)? {
        exr_probe(path)?
    } else {
        let dec = raster_decoder(path, budget)?;
        raster_info(path, &dec)?.0
    };
    if info.width == 0 || info.height == 0 {
        return Err(corrupt(path)(format!("image has zero size {}×{}", info.width, info.height)));
    }
    Ok(info)
}

/// The f32 value of each sample code of `bytes` bytes (1: 8-bit, 2: 16-bit): `i / 255` or `i / 65535`,
/// sRGB-decoded when `linear`. The in-memory decode and the on-disk cache ([`super::cache`], which keeps the codes)
/// both convert through these tables, so both give the same values.
pub(crate) fn code_values(bytes: usize, linear: bool) -> &'static [f32] {
    static PLAIN8: OnceLock<[f32; 256]> = OnceLock::new();
    static PLAIN16: OnceLock<Vec<f32>> = OnceLock::new();
    match (bytes, linear) {
        (1, true) => srgb::decode_table_u8(),
        (1, false) => PLAIN8.get_or_init(|| std::array::from_fn(|i| (i as f64 / 255.0) as f32)),
        (_, true) => srgb::decode_table_u16(),
        (_, false) => PLAIN16.get_or_init(|| (0..=u16::MAX).map(|v| f32::from(v) / 65535.0).collect()),
    }
}

enum Out<'a> {
    Slice(&'a mut [f32]),
    Vec(&'a mut Vec<f32>),
}

impl Out<'_> {
    fn get(&mut self, path: &Path, needed: usize) -> Result<&mut [f32], DatasetError> {
        match self {
            Out::Slice(s) => {
                let got = s.len();
                if got == needed {
                    Ok(&mut **s)
                } else {
                    Err(DatasetError::BufferSize { file: path.to_path_buf(), needed, got })
                }
            }
            Out::Vec(v) => {
                v.clear();
                v.resize(needed, 0.0);
                Ok(v.as_mut_slice())
            }
        }
    }
}

fn check_expect(path: &Path, info: &ImageInfo, expect: Option<&ImageInfo>) -> Result<(), DatasetError> {
    match expect {
        Some(e) if e != info => {
            Err(DatasetError::Unexpected { file: path.to_path_buf(), found: info.to_string(), expected: e.to_string() })
        }
        _ => Ok(()),
    }
}

fn decode(
    path: &Path,
    linearize: bool,
    expect: Option<&ImageInfo>,
    budget: &MemoryBudget,
    mut out: Out<'_>,
) -> Result<ImageInfo, DatasetError> {
    if is_exr(path)? {
        if linearize {
            return Err(DatasetError::LinearizeFloat { file: path.to_path_buf() });
        }
        return decode_exr(path, expect, budget, out);
    }
    let (info, src, bytes, buf) = decode_raster(path, expect, budget)?;
    let dst = out.get(path, info.texels())?;
    let (kept, table) = (info.channels, code_values(bytes, linearize));
    if bytes == 1 {
        for (px, o) in buf.chunks_exact(src).zip(dst.chunks_exact_mut(kept)) {
            for (d, &s) in o.iter_mut().zip(px) {
                *d = table[usize::from(s)];
            }
        }
    } else {
        for (px, o) in buf.chunks_exact(src * 2).zip(dst.chunks_exact_mut(kept)) {
            for (d, s) in o.iter_mut().zip(px.chunks_exact(2)) {
                let v = match *s {
                    [a, b] => u16::from_ne_bytes([a, b]),
                    _ => 0,
                };
                *d = table.get(usize::from(v)).copied().unwrap_or(0.0);
            }
        }
    }
    Ok(info)
}

/// Decodes a PNG/JPEG file's samples as stored: (info, source channels, bytes per sample, the samples,
/// native-endian for 16-bit), after the header's size is checked against the budget.
fn decode_raster(
    path: &Path,
    expect: Option<&ImageInfo>,
    budget: &MemoryBudget,
) -> Result<(ImageInfo, usize, usize, Vec<u8>), DatasetError> {
    let dec = raster_decoder(path, budget)?;
    let (info, src, bytes) = raster_info(path, &dec)?;
    check_expect(path, &info, expect)?;
    let pixels = info.width.saturating_mul(info.height);
    let needed = pixels.saturating_mul(src).saturating_mul(bytes);
    if dec.total_bytes() != needed as u64 {
        return Err(corrupt(path)(format!("decoder reports {} bytes, expected {needed}", dec.total_bytes())));
    }
    // The header's size against the budget before the decode buffer is allocated (crate::budget).
    let values = (info.texels() as u64).saturating_mul(4);
    budget.check((needed as u64).saturating_add(values), || format!("decoding {path:?} ({info})"))?;
    let mut buf = vec![0u8; needed];
    dec.read_image(&mut buf).map_err(|e| corrupt(path)(e.to_string()))?;
    Ok((info, src, bytes, buf))
}

/// Decodes an 8/16-bit PNG or JPEG into `out` as its sample codes (alpha dropped; `expect.texels()` codes of
/// [`code_bytes`] bytes each, 16-bit ones native-endian), for [`super::cache`]: [`code_values`] gives their values.
pub(crate) fn read_codes_into(
    path: &Path,
    expect: &ImageInfo,
    budget: &MemoryBudget,
    out: &mut [u8],
) -> Result<(), DatasetError> {
    let bytes = code_bytes(expect.encoding).unwrap_or(4);
    let needed = expect.texels().saturating_mul(bytes);
    if out.len() != needed {
        return Err(DatasetError::BufferSize { file: path.to_path_buf(), needed, got: out.len() });
    }
    let (info, src, _, buf) = decode_raster(path, Some(expect), budget)?;
    let kept = info.channels * bytes;
    for (px, o) in buf.chunks_exact(src * bytes).zip(out.chunks_exact_mut(kept)) {
        o.copy_from_slice(&px[..kept]);
    }
    Ok(())
}

/// Bytes per sample code of an encoding that has codes (8/16-bit); `None` for float samples.
pub(crate) fn code_bytes(encoding: ValueEncoding) -> Option<usize> {
    match encoding {
        ValueEncoding::Unorm8 => Some(1),
        ValueEncoding::Unorm16 => Some(2),
        _ => None,
    }
}

fn decode_exr(
    path: &Path,
    expect: Option<&ImageInfo>,
    budget: &MemoryBudget,
    mut out: Out<'_>,
) -> Result<ImageInfo, DatasetError> {
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let reader = exr::block::read(std::io::BufReader::new(file), false).map_err(|e| corrupt(path)(e.to_string()))?;
    let header = reader.headers().first().ok_or_else(|| corrupt(path)("no image layer".into()))?;
    let (info, block) = exr_info(path, header)?;
    check_expect(path, &info, expect)?;
    // The exr crate holds the decoded channels as f32 while we copy them out (twice the values), and one block
    // compressed and decompressed: a block's size follows the header's width alone (a found input: 1 row,
    // 10 million columns, ZIP blocks of 16 rows). The direct read needs less (the values, the compressed blocks).
    let need = (info.texels() as u64).saturating_mul(8).saturating_add(block.saturating_mul(2));
    budget.check(need, || format!("decoding {path:?} ({info})"))?;
    let names: Vec<String> = header.channels.list.iter().map(|c| c.name.to_string()).collect();
    if !crate::exr_fast::supported(reader.meta_data()) {
        drop(reader);
        return decode_exr_image(path, info, out);
    }
    let picked = exr_pick(path, &names)?;
    let dst = out.get(path, info.texels())?;
    let bad = crate::exr_fast::read_scan_lines(reader, &picked, dst).map_err(corrupt(path))?;
    finish_exr(path, &names, info, bad, dst)
}

/// Non-finite values are an error; XYZ files are converted to linear sRGB.
fn finish_exr(
    path: &Path,
    names: &[String],
    info: ImageInfo,
    bad: usize,
    dst: &mut [f32],
) -> Result<ImageInfo, DatasetError> {
    if bad > 0 {
        return Err(DatasetError::NonFinite { file: path.to_path_buf(), count: bad });
    }
    if find_rgb(names).is_none() && crate::colour::xyz_channels(names).is_some() {
        crate::colour::xyz_to_linear_srgb(dst);
    }
    Ok(info)
}

/// The exr crate's whole-image read, for the files [`crate::exr_fast`] does not take (tiled, deep, multi-part,
/// subsampled channels).
fn decode_exr_image(path: &Path, info: ImageInfo, mut out: Out<'_>) -> Result<ImageInfo, DatasetError> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_file(path)
        .map_err(|e| corrupt(path)(e.to_string()))?;
    let layer = image.layer_data;
    if layer.size.width() != info.width || layer.size.height() != info.height {
        return Err(corrupt(path)("layer size differs from the header".into()));
    }
    let list = &layer.channel_data.list;
    let names: Vec<String> = list.iter().map(|c| c.name.to_string()).collect();
    let picked = exr_pick(path, &names)?;
    let pixels = info.width * info.height;
    let nc = picked.len();
    let dst = out.get(path, info.texels())?;
    let mut bad = 0usize;
    for (k, &ci) in picked.iter().enumerate() {
        let ch = list.get(ci).ok_or_else(|| corrupt(path)("channel list changed".into()))?;
        if ch.sample_data.len() != pixels {
            return Err(corrupt(path)(format!(
                "channel {} has {} samples, expected {pixels}",
                ch.name,
                ch.sample_data.len()
            )));
        }
        let column = dst.iter_mut().skip(k).step_by(nc);
        match &ch.sample_data {
            FlatSamples::F16(v) => {
                for (d, s) in column.zip(v) {
                    *d = s.to_f32();
                    bad += usize::from(!d.is_finite());
                }
            }
            FlatSamples::F32(v) => {
                for (d, &s) in column.zip(v) {
                    *d = s;
                    bad += usize::from(!s.is_finite());
                }
            }
            FlatSamples::U32(_) => {
                return Err(DatasetError::Unsupported {
                    file: path.to_path_buf(),
                    detail: format!("OpenEXR channel {} holds integers (u32)", ch.name),
                })
            }
        }
    }
    finish_exr(path, &names, info, bad, dst)
}

/// The R, G, B channel indices when all three are present (they win over X, Y, Z in [`exr_pick`]).
fn find_rgb(names: &[String]) -> Option<[usize; 3]> {
    let find = |n: &str| names.iter().position(|x| x.eq_ignore_ascii_case(n));
    Some([find("R")?, find("G")?, find("B")?])
}

/// The colour space of a dataset whose first image is `first` (see [`crate::colour::ColourSpace`]).
pub(crate) fn colour_space(first: Option<&PathBuf>, info: &ImageInfo, linearize: bool) -> crate::colour::ColourSpace {
    use crate::colour::ColourSpace;
    if info.encoding != ValueEncoding::Float {
        return if linearize { ColourSpace::LinearSrgb } else { ColourSpace::Srgb };
    }
    let names: Vec<String> = first
        .and_then(|p| exr::meta::MetaData::read_from_file(p, false).ok())
        .and_then(|m| m.headers.first().map(|h| h.channels.list.iter().map(|c| c.name.to_string()).collect()))
        .unwrap_or_default();
    if find_rgb(&names).is_none() && crate::colour::xyz_channels(&names).is_some() {
        ColourSpace::LinearSrgbFromXyz
    } else {
        ColourSpace::LinearSrgb
    }
}

/// Decodes one image: alpha dropped, 8/16-bit samples scaled to `[0, 1]` (sRGB-decoded with `linearize`), EXR
/// values as stored. Values are laid out `(row·width + col)·channels + c`, row 0 at the top. The decoder runs under
/// `budget`'s limits, and the header's size is checked against it before the pixels are allocated.
pub fn read_image(path: &Path, linearize: bool, budget: &MemoryBudget) -> Result<(ImageInfo, Vec<f32>), DatasetError> {
    let mut v = Vec::new();
    let info = decode(path, linearize, None, budget, Out::Vec(&mut v))?;
    Ok((info, v))
}

/// Decodes one image into `out` (length `expect.texels()`), erroring with [`DatasetError::Unexpected`] when the
/// image's size, channels or encoding differ from `expect`. Same conversion as [`read_image`].
pub fn read_image_into(
    path: &Path,
    expect: &ImageInfo,
    linearize: bool,
    budget: &MemoryBudget,
    out: &mut [f32],
) -> Result<(), DatasetError> {
    if out.len() != expect.texels() {
        return Err(DatasetError::BufferSize { file: path.to_path_buf(), needed: expect.texels(), got: out.len() });
    }
    decode(path, linearize, Some(expect), budget, Out::Slice(out)).map(|_| ())
}

/// Reads the headers of all grid images (in parallel) and checks that they agree with the first one.
pub(super) fn probe_all(files: &[PathBuf], budget: &MemoryBudget) -> Result<ImageInfo, DatasetError> {
    let infos: Vec<Result<ImageInfo, DatasetError>> = files.par_iter().map(|p| probe_image(p, budget)).collect();
    let mut first: Option<(ImageInfo, &PathBuf)> = None;
    for (info, file) in infos.into_iter().zip(files) {
        let info = info?;
        let Some((f, fpath)) = first else {
            first = Some((info, file));
            continue;
        };
        let mismatch = |what: &'static str, found: String, expected: String| DatasetError::Mismatch {
            file: file.clone(),
            first: fpath.clone(),
            what,
            found,
            expected,
        };
        if (info.width, info.height) != (f.width, f.height) {
            return Err(mismatch(
                "size",
                format!("{}×{}", info.width, info.height),
                format!("{}×{}", f.width, f.height),
            ));
        }
        if info.channels != f.channels {
            return Err(mismatch("channel count", info.channels.to_string(), f.channels.to_string()));
        }
        if info.encoding != f.encoding {
            return Err(mismatch("encoding", info.encoding.name().into(), f.encoding.name().into()));
        }
    }
    first.map(|(f, _)| f).ok_or_else(|| DatasetError::NoImages { dir: PathBuf::new(), ignored: 0 })
}

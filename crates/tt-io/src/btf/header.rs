//! The header and payload layout of a Bonn `.btf` file: every count is checked against the file's length before
//! anything is allocated, and the payload's matrices are located (not read).

use std::path::{Path, PathBuf};

use tt_core::Direction;

use super::error::BtfError;
use super::info::{BtfFormat, BtfInfo, ChannelInfo};

/// Signatures btflib knows (`ubo_btf_signatures.m:32-38`); the longest matching prefix wins
/// (`identify_signature.m:40-58`).
pub const SIGNATURES: [&str; 7] =
    ["!DFMF08FCR", "!FMF12FCER", "!FMF06FCR", "!FMF06FC", "!PVF06FCR", "!PVF06FC", "!BDIF06R2!"];

/// Where one channel's matrices lie in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelLayout {
    /// Components C used per row.
    pub components: usize,
    /// Bytes per scalar.
    pub scalar_bytes: usize,
    /// Byte offset of this channel's row of U for `lv = 0`.
    pub u_offset: usize,
    /// Bytes between consecutive `lv` rows of this channel's U.
    pub u_row_bytes: usize,
    /// Byte offset of SxV row 0.
    pub sxv_offset: usize,
    /// Bytes between SxV rows.
    pub sxv_row_bytes: usize,
}

/// A bounds-checked little-endian reader over the file's bytes.
struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Cursor<'a> {
    fn short(&self, field: impl Into<String>, n: u64) -> BtfError {
        BtfError::Short {
            path: self.path.to_path_buf(),
            field: field.into(),
            start: self.pos as u64,
            end: self.pos as u64 + n,
            len: self.b.len() as u64,
        }
    }

    /// Errors unless `n` more bytes are in the file (checked before allocating for a count read from it).
    fn need(&self, field: impl Into<String>, n: u64) -> Result<(), BtfError> {
        if (self.b.len() - self.pos) as u64 >= n {
            Ok(())
        } else {
            Err(self.short(field, n))
        }
    }

    fn bytes(&mut self, field: impl Into<String>, n: usize) -> Result<&'a [u8], BtfError> {
        self.need(field, n as u64)?;
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn skip(&mut self, field: impl Into<String>, n: u64) -> Result<(), BtfError> {
        self.need(field, n)?;
        self.pos += n as usize;
        Ok(())
    }

    fn arr<const N: usize>(&mut self, field: impl Into<String>) -> Result<[u8; N], BtfError> {
        let s = self.bytes(field, N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    fn u8(&mut self, field: impl Into<String>) -> Result<u8, BtfError> {
        Ok(self.arr::<1>(field)?[0])
    }

    fn u32(&mut self, field: impl Into<String>) -> Result<u32, BtfError> {
        Ok(u32::from_le_bytes(self.arr(field)?))
    }

    fn i32(&mut self, field: impl Into<String>) -> Result<i32, BtfError> {
        Ok(i32::from_le_bytes(self.arr(field)?))
    }

    fn f32(&mut self, field: impl Into<String>) -> Result<f32, BtfError> {
        Ok(f32::from_le_bytes(self.arr(field)?))
    }

    /// A string of `n` bytes, cut at its first NUL (btflib writes `char[80]` padded with NULs,
    /// `write_meta_data.m:34-39`).
    fn text(&mut self, field: impl Into<String>, n: usize) -> Result<String, BtfError> {
        let s = self.bytes(field, n)?;
        let end = s.iter().position(|&c| c == 0).unwrap_or(s.len());
        Ok(String::from_utf8_lossy(&s[..end]).into_owned())
    }
}

fn invalid(path: &Path, field: impl Into<String>, detail: impl Into<String>) -> BtfError {
    BtfError::Invalid { path: path.to_path_buf(), field: field.into(), detail: detail.into() }
}

fn unsupported(path: &Path, field: impl Into<String>, detail: impl Into<String>) -> BtfError {
    BtfError::Unsupported { path: path.to_path_buf(), field: field.into(), detail: detail.into() }
}

/// A direction stored as f32 radians (θ from +z, φ counter-clockwise from +x), in the project's conventions.
///
/// btflib turns (θ, φ) into `(sinθ cosφ, sinθ sinφ, cosθ)` (`read_bidir_sampling.m:46-47` through
/// `+utils/sph2cart2.m:86-89`; `btf.hh:464-471` the same), which is [`Direction::to_unit`]: x along the image
/// columns, y up the image (the file's pixel row 0 is the top row, see [`super::decode`]). So θ and φ map as they
/// are, with φ folded into [0, 2π).
fn direction(path: &Path, field: String, theta: f32, phi: f32) -> Result<Direction, BtfError> {
    Direction::new(f64::from(theta), f64::from(phi)).map_err(|e| invalid(path, field, e.to_string()))
}

/// Parses the header and locates the payload of the file's bytes `b`.
pub fn parse(path: &Path, b: &[u8]) -> Result<(BtfInfo, Vec<ChannelLayout>), BtfError> {
    let path_buf: PathBuf = path.to_path_buf();
    let signature =
        SIGNATURES.iter().filter(|s| b.starts_with(s.as_bytes())).max_by_key(|s| s.len()).copied().ok_or_else(
            || BtfError::Signature {
                path: path_buf.clone(),
                found: String::from_utf8_lossy(&b[..b.len().min(10)]).into_owned(),
                known: SIGNATURES.join(", "),
            },
        )?;
    let format = match signature {
        "!DFMF08FCR" => BtfFormat::Dfmf,
        "!FMF12FCER" | "!FMF06FCR" | "!FMF06FC" => BtfFormat::Fmf,
        s => {
            return Err(unsupported(
                path,
                "signature",
                format!("{s} is a Bonn BTF format this reader does not decode (it reads DFMF and FMF)"),
            ))
        }
    };
    let mut c = Cursor { b, pos: signature.len(), path };

    // Meta data (`read_meta_data.m:29-91`; `btf.hh:508-553`): the size counts from the size field itself.
    let start = c.pos;
    let header_size = c.u32("header size")? as usize;
    let version = c.u32("header version")?;
    if !(1..=4).contains(&version) {
        return Err(unsupported(path, "header version", format!("{version} (versions 1 to 4 are known)")));
    }
    let measurement_setup = c.text("measurement setup", 80)?;
    let image_sensor = c.text("image sensor", 80)?;
    let light_source = c.text("light source", 80)?;
    let ppmm = c.f32("ppmm")?;
    let rgb_scale = [c.f32("rgb scale")?, c.f32("rgb scale")?, c.f32("rgb scale")?];
    let cosine_flag = if version > 1 { c.u32("cosine flag")? != 0 } else { false };
    let xml = if version > 2 {
        let n = c.u32("xml length")? as usize;
        String::from_utf8_lossy(c.bytes("xml", n)?).into_owned()
    } else {
        String::new()
    };
    let channel_names = if version > 3 {
        let n = c.u32("channel count")? as usize;
        c.need("channel names", n as u64 * 4)?;
        let mut names = Vec::with_capacity(n);
        for k in 0..n {
            let len = c.u32(format!("channel {k} name length"))? as usize;
            names.push(c.text(format!("channel {k} name"), len)?);
        }
        names
    } else {
        vec!["R".into(), "G".into(), "B".into()]
    };
    if channel_names.is_empty() {
        return Err(invalid(path, "channel count", "0 channels"));
    }
    if c.pos - start != header_size {
        return Err(invalid(
            path,
            "header size",
            format!("the field says {header_size} bytes but the header's fields take {}", c.pos - start),
        ));
    }

    // Directions (`read_bidir_sampling.m:29-43`; `btf.hh:555-588`): per view (θ, φ), then the light list, which
    // must be the same for every view.
    let n_views = c.u32("view count")? as usize;
    c.need("view directions", n_views as u64 * 12)?;
    let mut views = Vec::with_capacity(n_views);
    let mut light_bytes: Option<&[u8]> = None;
    for v in 0..n_views {
        let (t, p) = (c.f32(format!("view {v} θ"))?, c.f32(format!("view {v} φ"))?);
        views.push(direction(path, format!("view {v} direction"), t, p)?);
        let nl = c.u32(format!("view {v} light count"))? as usize;
        let lb = c.bytes(format!("view {v} light directions"), nl * 8)?;
        match light_bytes {
            None => light_bytes = Some(lb),
            Some(first) if first == lb => {}
            Some(first) => {
                let detail = if first.len() != lb.len() {
                    format!("{nl} lights, but view 0 has {}", first.len() / 8)
                } else {
                    "the light directions differ from view 0's (only one light list for all views is supported)".into()
                };
                return Err(invalid(path, format!("view {v} light list"), detail));
            }
        }
    }
    if n_views == 0 {
        return Err(invalid(path, "view count", "0 views"));
    }
    let lb = light_bytes.unwrap_or(&[]);
    if lb.is_empty() {
        return Err(invalid(path, "view 0 light count", "0 lights"));
    }
    let mut lights = Vec::with_capacity(lb.len() / 8);
    for (l, ch) in lb.chunks_exact(8).enumerate() {
        let f = |k: usize| f32::from_le_bytes([ch[k], ch[k + 1], ch[k + 2], ch[k + 3]]);
        lights.push(direction(path, format!("light {l} direction"), f(0), f(4))?);
    }
    let width = c.u32("width")? as usize;
    let height = c.u32("height")? as usize;
    if width == 0 || height == 0 {
        return Err(invalid(path, "width/height", format!("{width}×{height} texture")));
    }
    // Rotations when the signature ends in `R` (`read_common_header.m:36-43`; `btf.hh:593-603`).
    let rotations = if signature.ends_with('R') {
        let n = c.u32("rotation count")? as usize;
        c.skip("rotations", n as u64 * 36)?;
        n
    } else {
        0
    };

    let (nl, nv, nch) = (lights.len(), views.len(), channel_names.len());
    let pixels = width as u64 * height as u64;
    let mut info = BtfInfo {
        signature: signature.to_string(),
        format,
        version,
        measurement_setup,
        image_sensor,
        light_source,
        ppmm,
        rgb_scale,
        cosine_flag,
        xml,
        channel_names,
        views,
        lights,
        width,
        height,
        rotations,
        max_components: 0,
        colour_model: 0,
        dynamic_range_reduction: 0,
        channels: Vec::new(),
        file_bytes: b.len() as u64,
    };
    let scalar = |c: &mut Cursor, field: String| -> Result<usize, BtfError> {
        match c.u8(field.clone())? {
            s @ (2 | 4 | 8) => Ok(s as usize),
            s => Err(unsupported(path, field, format!("{s} bytes (2 half, 4 float or 8 double are supported)"))),
        }
    };
    // A matrix of `rows × comps` scalars of `s` bytes at the cursor: its bytes must lie in the file.
    let matrix = |c: &mut Cursor, field: String, rows: u64, comps: u64, s: usize| -> Result<usize, BtfError> {
        let n = rows.checked_mul(comps).and_then(|x| x.checked_mul(s as u64)).unwrap_or(u64::MAX);
        let off = c.pos;
        c.skip(field, n)?;
        Ok(off)
    };
    let mut layout = Vec::new();
    match format {
        BtfFormat::Dfmf => {
            // `read_ubo_dfmf.m:39-42`; `btf.hh:626-632`.
            info.max_components = c.u32("max components")? as usize;
            info.colour_model = c.i32("colour model")?;
            c.skip("colour mean and transform", 12 * 4)?;
            if !matches!(info.colour_model, 0 | 11) {
                return Err(unsupported(
                    path,
                    "colour model",
                    format!("{} (0 RGB and 11 log-Y/U/V are supported)", info.colour_model),
                ));
            }
            if info.colour_model == 11 && nch != 3 {
                return Err(invalid(path, "colour model", format!("11 needs 3 channels, the file has {nch}")));
            }
            // Per channel: scalar size, C, rows, cols, S[C], U[rows × C], SxV[cols × C], row-major
            // (`read_ubo_dfmf.m:48-69`, `+utils/fread_matrix.m:81`; `btf.hh:662-730`).
            for ch in 0..nch {
                let s = scalar(&mut c, format!("channel {ch} scalar size"))?;
                let comps = c.u32(format!("channel {ch} components"))? as usize;
                let rows = c.u32(format!("channel {ch} rows"))? as usize;
                let cols = c.u32(format!("channel {ch} cols"))? as usize;
                if comps == 0 || comps > info.max_components {
                    return Err(invalid(
                        path,
                        format!("channel {ch} components"),
                        format!("{comps}, the header's maximum is {}", info.max_components),
                    ));
                }
                if rows != nl * nv {
                    return Err(invalid(
                        path,
                        format!("channel {ch} rows"),
                        format!("{rows}, but {nl} lights × {nv} views = {}", nl * nv),
                    ));
                }
                if cols as u64 != pixels {
                    return Err(invalid(
                        path,
                        format!("channel {ch} cols"),
                        format!("{cols}, but {width}×{height} = {pixels} pixels"),
                    ));
                }
                matrix(&mut c, format!("channel {ch} S"), 1, comps as u64, s)?;
                let u = matrix(&mut c, format!("channel {ch} U"), rows as u64, comps as u64, s)?;
                let sxv = matrix(&mut c, format!("channel {ch} SxV"), cols as u64, comps as u64, s)?;
                info.channels.push(ChannelInfo { components: comps, rows, cols, scalar_bytes: s });
                layout.push(ChannelLayout {
                    components: comps,
                    scalar_bytes: s,
                    u_offset: u,
                    u_row_bytes: comps * s,
                    sxv_offset: sxv,
                    sxv_row_bytes: comps * s,
                });
            }
        }
        BtfFormat::Fmf => {
            // Extended header of `!FMF12FCER` (`read_ubo_fmf.m:33-51`; `btf.hh:794-818`).
            if signature == "!FMF12FCER" {
                let hv = c.u8("FMF header version")?;
                if hv >= 1 {
                    info.dynamic_range_reduction = c.u32("dynamic range reduction")?;
                }
                if hv >= 2 {
                    let (hw, hh) = (c.u32("height map width")?, c.u32("height map height")?);
                    c.skip("height map", u64::from(hw) * u64::from(hh) * 2)?;
                }
                if hv >= 3 {
                    return Err(unsupported(path, "FMF header version", format!("{hv} (0 to 2 are known)")));
                }
            }
            // `read_ubo_fmf.m:54-78`; `btf.hh:820-878`: rows interleave the channels, `(v·nL + l)·channels + c`
            // (`decode_fmf_texel.m:47-53`), and all channels share SxV.
            info.max_components = c.u32("components")? as usize;
            let s = scalar(&mut c, "scalar size".into())?;
            let comps = c.u32("stored components")? as usize;
            let rows = c.u32("rows")? as usize;
            let cols = c.u32("cols")? as usize;
            if comps == 0 || comps > info.max_components {
                return Err(invalid(
                    path,
                    "stored components",
                    format!("{comps}, the first component count is {}", info.max_components),
                ));
            }
            if rows != nch * nl * nv {
                return Err(invalid(
                    path,
                    "rows",
                    format!("{rows}, but {nch} channels × {nl} lights × {nv} views = {}", nch * nl * nv),
                ));
            }
            if cols as u64 != pixels {
                return Err(invalid(path, "cols", format!("{cols}, but {width}×{height} = {pixels} pixels")));
            }
            matrix(&mut c, "S".into(), 1, comps as u64, s)?;
            let u = matrix(&mut c, "U".into(), rows as u64, comps as u64, s)?;
            let sxv = matrix(&mut c, "SxV".into(), cols as u64, comps as u64, s)?;
            for ch in 0..nch {
                info.channels.push(ChannelInfo { components: comps, rows, cols, scalar_bytes: s });
                layout.push(ChannelLayout {
                    components: comps,
                    scalar_bytes: s,
                    u_offset: u + ch * comps * s,
                    u_row_bytes: nch * comps * s,
                    sxv_offset: sxv,
                    sxv_row_bytes: comps * s,
                });
            }
        }
    }
    // Nothing may follow the payload (`btf.hh:760-766` and `:894-900`).
    if c.pos != b.len() {
        return Err(invalid(
            path,
            "file length",
            format!("{} bytes follow the payload, which ends at byte {}", b.len() - c.pos, c.pos),
        ));
    }
    Ok((info, layout))
}

//! Saving: validation, metadata, checksum, and the safetensors stream written through an atomic rename.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use half::f16;
use rayon::prelude::*;
use safetensors::Dtype;
use tt_core::{BasisValues, FactorMode, FitStats, ImageFormat, TensorTexture, TtError};
use xxhash_rust::xxh64::xxh64;

use super::checksum::{checksum, chunk_hashes, scan_nonfinite, Digest};
use super::error::ModelFileError;
use super::header::{header_json, pad, provisional_header, Entry};
use super::spec::{
    CHUNK, EXTRA_PREFIX, FORMAT_TAG, FORMAT_VERSION, KEY_CHECKSUM, KEY_FORMAT, KEY_MODES, KEY_VERSION, META_ROOM,
};
use super::types::ModelMeta;

pub(super) fn f64_bytes(values: impl Iterator<Item = f64>) -> Vec<u8> {
    values.flat_map(f64::to_le_bytes).collect()
}

/// The basis values as little-endian bytes: borrowed on little-endian targets, converted otherwise.
#[allow(unsafe_code)] // a byte view of the f32 slice, see the SAFETY note
pub(super) fn f32_bytes(v: &[f32]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        // SAFETY: f32 is plain old data with no padding; u8 has alignment 1; the byte slice covers exactly the
        // memory of `v` and lives as long as `v`.
        Cow::Borrowed(unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) })
    } else {
        Cow::Owned(v.iter().flat_map(|x| x.to_le_bytes()).collect())
    }
}

/// See [`f32_bytes`].
#[allow(unsafe_code)] // a byte view of the f16 slice, see the SAFETY note
pub(super) fn f16_bytes(v: &[f16]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        // SAFETY: f16 is `repr(transparent)` over u16 (plain old data, no padding); see `f32_bytes`.
        Cow::Borrowed(unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) })
    } else {
        Cow::Owned(v.iter().flat_map(|x| x.to_bits().to_le_bytes()).collect())
    }
}

/// Radians to degrees such that `deg.to_radians() == rad` whenever some nearby f64 allows it; of those, the one
/// with the shortest decimal form (so 30° stays `30.0` in the file).
fn rad_to_deg_exact(rad: f64) -> f64 {
    let d = rad.to_degrees();
    if !d.is_finite() || d == 0.0 {
        return d;
    }
    let bits = d.to_bits();
    // (decimal length, ulps from `d`, value) of the best exact candidate so far.
    let mut best: Option<(usize, u64, f64)> = None;
    for k in 0..=6u64 {
        for cand_bits in [bits.wrapping_add(k), bits.wrapping_sub(k)] {
            let c = f64::from_bits(cand_bits);
            if c.is_finite() && c.to_radians() == rad {
                let key = (format!("{c:?}").len(), k);
                if best.is_none_or(|b| key < (b.0, b.1)) {
                    best = Some((key.0, key.1, c));
                }
            }
        }
    }
    best.map_or(d, |b| b.2)
}

/// Writes `model` to `path` as a safetensors model file (see the module docs for the layout).
///
/// The file is written through a [`ModelWriter`] (a temporary file in the same folder, synced and renamed over
/// `path`), so a reader never sees a partial file and nothing is left behind on failure, and a model saved here
/// is byte for byte the file a streamed fit writes. The basis is written straight from its storage, without a
/// copy (on little-endian machines). The model is validated first ([`TensorTexture::validate`]), and a basis
/// holding NaN or infinity is refused, as [`load_model`](super::load_model) would refuse the file.
///
/// Errors: [`ModelFileError::Model`] for an inconsistent model, [`ModelFileError::NonFinite`] for a non-finite
/// basis, [`ModelFileError::Invalid`] for what the format cannot hold (empty, duplicate or comma-holding mode
/// names, duplicate extra keys, directions outside θ ∈ [0, π/2), non-finite statistics, more singular values
/// than samples, metadata over [`META_ROOM`] bytes), [`ModelFileError::Write`] when writing fails (for example a
/// missing folder).
pub fn save_model(model: &TensorTexture, path: &Path, extra: &ModelMeta) -> Result<(), ModelFileError> {
    model.validate().map_err(|source| ModelFileError::Model { path: path.to_path_buf(), source })?;
    let precision = match model.basis.values() {
        BasisValues::F32(_) => BasisPrecision::F32,
        BasisValues::F16(_) => BasisPrecision::F16,
    };
    let head = ModelHead { format: model.format, modes: &model.modes, stats: model.stats, precision };
    let mut w = ModelWriter::create(path, &head, extra)?;
    let bytes = match model.basis.values() {
        BasisValues::F32(v) => f32_bytes(v.as_ref().as_ref()),
        BasisValues::F16(v) => f16_bytes(v.as_ref().as_ref()),
    };
    // In pieces, so that each chunk-hash pass stays parallel and a mapped basis is read once.
    for piece in bytes.chunks(PIECE) {
        w.write_bytes(piece)?;
    }
    w.finish(&[])
}

/// Bytes per piece when [`save_model`] feeds a basis held in memory to the writer.
const PIECE: usize = 64 * CHUNK;

/// The precision a [`ModelWriter`] stores the basis in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BasisPrecision {
    /// Single precision (`F32`).
    F32,
    /// Half precision (`F16`), converted from the f32 values written (round to nearest even).
    F16,
}

/// What a model file holds besides its basis and its descriptive metadata: everything a fit knows before the
/// basis (eq. 7) is computed.
#[derive(Debug, Clone, Copy)]
pub struct ModelHead<'a> {
    /// The sample images' geometry and value encoding; `format.texels()` is the basis's texel count.
    pub format: ImageFormat,
    /// The factor modes (mode matrices, singular values, directions); their ranks are the basis's.
    pub modes: &'a [FactorMode],
    /// The fit's statistics.
    pub stats: FitStats,
    /// How the basis is stored.
    pub precision: BasisPrecision,
}

/// A model file written as its basis is computed: the header (reserved), the small F64 tensors, then the basis
/// in texel order through [`ModelWriter::write_f32`] (behind a [`tt_core::BasisSink`]) or [`ModelWriter::write_bytes`],
/// then [`ModelWriter::finish`], which writes the final header in place, syncs, and renames the temporary file
/// over the output.
///
/// The chunk hashes of the checksum (1 MiB chunks of the basis bytes, see [`super::spec`]) and the finiteness
/// scan run on each piece as it is written, carrying a partial chunk to the next piece; so the basis is never
/// held. A helper thread syncs the data written so far every 64 MiB, so the disk writes overlap the computing and
/// writing of the rest and `finish` waits for the last step only. Dropping the writer before `finish` (an error
/// part-way) removes the temporary file: nothing is left at the output or beside it.
pub struct ModelWriter {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
    writeback: Option<crate::write::Writeback>,
    entries: Vec<Entry>,
    digests: Vec<Digest>,
    meta: BTreeMap<String, String>,
    header_len: usize,
    basis_dtype: Dtype,
    basis_bytes: usize,
    written: usize,
    carry: Vec<u8>,
    chunks: Vec<u64>,
    nonfinite: usize,
    first_nonfinite: Option<usize>,
}

impl ModelWriter {
    /// Validates `head` and `meta`, creates the temporary file beside `path`, and writes the reserved header and
    /// the small tensors. Errors as [`save_model`]'s (but for the basis, which comes later).
    pub fn create(path: &Path, head: &ModelHead<'_>, meta: &ModelMeta) -> Result<Self, ModelFileError> {
        let invalid = |detail: String| ModelFileError::Invalid { path: path.to_path_buf(), detail };
        check_head(head).map_err(|source| ModelFileError::Model { path: path.to_path_buf(), source })?;
        let names = check_modes(head).map_err(invalid)?;
        // Metadata (the checksum comes at the end).
        let kv = header_meta(head, meta, &names).map_err(invalid)?;
        let small = small_tensors(head.modes);
        let (basis_dtype, basis_shape, basis_bytes) = basis_layout(head).map_err(invalid)?;
        let mut entries: Vec<Entry> = small
            .iter()
            .map(|(n, sh, b)| Entry { name: n.clone(), dtype: Dtype::F64, shape: sh.clone(), byte_len: b.len() })
            .collect();
        entries.push(Entry { name: "basis".into(), dtype: basis_dtype, shape: basis_shape, byte_len: basis_bytes });
        let digests: Vec<Digest> = small
            .iter()
            .map(|(n, sh, b)| Digest {
                name: n.clone(),
                dtype: Dtype::F64,
                shape: sh.clone(),
                byte_len: b.len(),
                chunks: chunk_hashes(b),
            })
            .collect();
        let (header_len, h) = provisional_header(&entries, &kv).map_err(invalid)?;

        let tmp = crate::write::temporary_path(path)
            .map_err(|source| ModelFileError::Write { path: path.to_path_buf(), source })?;
        let file = File::create(&tmp).map_err(|e| write_err(path, "creating the temporary file", e))?;
        let writeback = crate::write::Writeback::start(&file);
        let mut w = Self {
            path: path.to_path_buf(),
            tmp,
            file: Some(BufWriter::with_capacity(1 << 20, file)),
            writeback,
            entries,
            digests,
            meta: kv,
            header_len,
            basis_dtype,
            basis_bytes,
            written: 0,
            carry: Vec::with_capacity(CHUNK),
            chunks: Vec::with_capacity(basis_bytes.div_ceil(CHUNK)),
            nonfinite: 0,
            first_nonfinite: None,
        };
        w.put(&(header_len as u64).to_le_bytes())?;
        w.put(pad(h, header_len).as_bytes())?;
        for (_, _, b) in &small {
            w.put(b)?;
        }
        Ok(w)
    }

    /// Bytes of basis still to come.
    pub fn remaining(&self) -> usize {
        self.basis_bytes - self.written
    }

    /// Writes the next basis values (texel-major, f32; stored as the head's precision asks).
    pub fn write_f32(&mut self, values: &[f32]) -> Result<(), ModelFileError> {
        match self.basis_dtype {
            Dtype::F16 => {
                let h: Vec<f16> = values.par_iter().map(|&x| f16::from_f32(x)).collect();
                self.write_bytes(&f16_bytes(&h))
            }
            _ => self.write_bytes(&f32_bytes(values)),
        }
    }

    /// Writes the next basis bytes (little-endian values of the head's precision, whole values).
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<(), ModelFileError> {
        let width = if self.basis_dtype == Dtype::F16 { 2 } else { 4 };
        if bytes.len() > self.remaining() || !bytes.len().is_multiple_of(width) {
            return Err(ModelFileError::Invalid {
                path: self.path.clone(),
                detail: format!(
                    "{} basis bytes written after {} of {} (whole {width}-byte values)",
                    bytes.len(),
                    self.written,
                    self.basis_bytes
                ),
            });
        }
        // Finiteness, with the first bad value's flat index.
        let (bad, first) = scan_nonfinite(bytes, self.basis_dtype);
        if bad > 0 {
            self.first_nonfinite = self.first_nonfinite.or(Some(self.written / width + first));
            self.nonfinite += bad;
        }
        // Chunk hashes: complete the carried partial chunk, hash the whole chunks in parallel, carry the rest.
        let mut rest = bytes;
        if !self.carry.is_empty() {
            let take = (CHUNK - self.carry.len()).min(rest.len());
            self.carry.extend_from_slice(&rest[..take]);
            rest = &rest[take..];
            if self.carry.len() == CHUNK {
                self.chunks.push(xxh64(&self.carry, 0));
                self.carry.clear();
            }
        }
        let whole = rest.len() / CHUNK * CHUNK;
        self.chunks.extend(chunk_hashes(&rest[..whole]));
        self.carry.extend_from_slice(&rest[whole..]);
        self.written += bytes.len();
        self.put(bytes)
    }

    /// Completes the file: the last chunk hash, `late` extra metadata (for example the fit time; keys as in
    /// [`ModelMeta::extra`]), the checksum, the header rewritten in place, then sync and rename over the output.
    /// Errors when the basis is incomplete, holds NaN or infinity, or the metadata outgrows the header; the
    /// temporary file is then removed.
    pub fn finish(mut self, late: &[(String, String)]) -> Result<(), ModelFileError> {
        let invalid = |detail: String| ModelFileError::Invalid { path: self.path.clone(), detail };
        if self.written != self.basis_bytes {
            return Err(invalid(format!("the basis has {} of its {} bytes", self.written, self.basis_bytes)));
        }
        if self.nonfinite > 0 {
            return Err(ModelFileError::NonFinite {
                path: self.path.clone(),
                name: "basis".into(),
                count: self.nonfinite,
                first: self.first_nonfinite.unwrap_or(0),
            });
        }
        if !self.carry.is_empty() {
            self.chunks.push(xxh64(&self.carry, 0));
            self.carry.clear();
        }
        let mut meta = std::mem::take(&mut self.meta);
        add_extra(&mut meta, late).map_err(invalid)?;
        let mut digests = std::mem::take(&mut self.digests);
        let basis = &self.entries[self.entries.len() - 1];
        digests.push(Digest {
            name: basis.name.clone(),
            dtype: basis.dtype,
            shape: basis.shape.clone(),
            byte_len: basis.byte_len,
            chunks: std::mem::take(&mut self.chunks),
        });
        let sum = checksum(meta.iter(), &mut digests);
        meta.insert(KEY_CHECKSUM.into(), sum);
        let h = header_json(&self.entries, &meta);
        if h.len() > self.header_len {
            return Err(invalid(format!("the metadata outgrows the {META_ROOM} bytes the header holds")));
        }
        let h = pad(h, self.header_len);
        let path = self.path.clone();
        let mut w = self.file.take().ok_or_else(|| invalid("the writer was already closed".into()))?;
        w.flush().map_err(|e| write_err(&path, "flushing", e))?;
        let mut file = w.into_inner().map_err(|e| write_err(&path, "flushing", e.into_error()))?;
        file.seek(SeekFrom::Start(8)).map_err(|e| write_err(&path, "seeking to the header", e))?;
        file.write_all(h.as_bytes()).map_err(|e| write_err(&path, "writing the header", e))?;
        if let Some(wb) = self.writeback.take() {
            wb.finish().map_err(|e| write_err(&path, "syncing", e))?;
        }
        file.sync_all().map_err(|e| write_err(&path, "syncing", e))?;
        drop(file);
        std::fs::rename(&self.tmp, &path).map_err(|e| write_err(&path, "renaming the temporary file", e))?;
        // Renamed: nothing left to remove on drop.
        self.tmp = PathBuf::new();
        Ok(())
    }

    fn put(&mut self, bytes: &[u8]) -> Result<(), ModelFileError> {
        let path = &self.path;
        match self.file.as_mut() {
            Some(f) => {
                f.write_all(bytes).map_err(|e| write_err(path, "writing", e))?;
                if let Some(wb) = &mut self.writeback {
                    wb.wrote(bytes.len());
                }
                Ok(())
            }
            None => Err(ModelFileError::Invalid { path: path.clone(), detail: "the writer was closed".into() }),
        }
    }
}

impl Drop for ModelWriter {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            drop(self.writeback.take());
            drop(self.file.take());
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

fn write_err(path: &Path, what: &'static str, source: std::io::Error) -> ModelFileError {
    ModelFileError::Write {
        path: path.to_path_buf(),
        source: crate::write::WriteError::Io { path: path.to_path_buf(), what, source },
    }
}

/// `x.KEY` entries for `extra`; a key given twice (or clashing with an earlier one) is an error.
fn add_extra(kv: &mut BTreeMap<String, String>, extra: &[(String, String)]) -> Result<(), String> {
    for (k, v) in extra {
        if kv.insert(format!("{EXTRA_PREFIX}{k}"), v.clone()).is_some() {
            return Err(format!("extra metadata key {k:?} is given twice"));
        }
    }
    Ok(())
}

/// What the format cannot hold in `head` beyond [`check_head`]: empty, duplicate or comma-holding mode names, more
/// singular values than samples, directions outside θ ∈ [0, π/2), non-finite statistics. Returns the mode names.
fn check_modes<'a>(head: &ModelHead<'a>) -> Result<Vec<&'a str>, String> {
    let mut names: Vec<&str> = Vec::with_capacity(head.modes.len());
    for m in head.modes {
        if m.name.is_empty() || m.name.contains(',') {
            return Err(format!("mode name {:?} must be non-empty and hold no comma", m.name));
        }
        if names.contains(&m.name.as_str()) {
            return Err(format!("two modes are named {:?}", m.name));
        }
        names.push(&m.name);
        if m.sigma.len() > m.samples() {
            return Err(format!("mode {} has {} singular values for {} samples", m.name, m.sigma.len(), m.samples()));
        }
        for (list, dirs) in m.direction_lists() {
            for (i, d) in dirs.iter().enumerate() {
                if !(d.theta.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&d.theta) && d.phi.is_finite())
                {
                    return Err(format!(
                        "mode {list} direction {i}: θ={} rad, φ={} rad is not a direction above the surface",
                        d.theta, d.phi
                    ));
                }
            }
        }
    }
    let s = &head.stats;
    for (name, v) in [("data_norm_sq", s.data_norm_sq), ("error_sq", s.error_sq), ("error_bound_sq", s.error_bound_sq)]
    {
        if !v.is_finite() {
            return Err(format!("fit statistic {name} = {v} is not finite"));
        }
    }
    Ok(names)
}

/// The `__metadata__` entries but the checksum: the format tag and version, the mode names, the image format, the
/// fit statistics, the provenance and `meta`'s extras (a sorted map, so the header's bytes follow from its values).
fn header_meta(head: &ModelHead<'_>, meta: &ModelMeta, names: &[&str]) -> Result<BTreeMap<String, String>, String> {
    let (f, s) = (&head.format, &head.stats);
    let mut kv: BTreeMap<String, String> = BTreeMap::new();
    kv.insert(KEY_FORMAT.into(), FORMAT_TAG.into());
    kv.insert(KEY_VERSION.into(), FORMAT_VERSION.to_string());
    kv.insert(KEY_MODES.into(), names.join(","));
    kv.insert("width".into(), f.width.to_string());
    kv.insert("height".into(), f.height.to_string());
    kv.insert("channels".into(), f.channels.to_string());
    kv.insert("encoding".into(), f.encoding.name().into());
    kv.insert("linearized".into(), f.linearized.to_string());
    kv.insert("data_norm_sq".into(), format!("{:?}", s.data_norm_sq));
    kv.insert("error_sq".into(), format!("{:?}", s.error_sq));
    kv.insert("error_bound_sq".into(), format!("{:?}", s.error_bound_sq));
    kv.insert("iterations".into(), s.iterations.to_string());
    kv.insert("tool_version".into(), meta.tool_version.clone());
    if let Some(src) = &meta.source {
        kv.insert("source".into(), src.clone());
    }
    add_extra(&mut kv, &meta.extra)?;
    Ok(kv)
}

/// The small F64 tensors (name, shape, little-endian bytes) in data order, by name: each mode's `u.NAME`,
/// `sigma.NAME` and `directions.LIST` (a plain mode's directions, or each merged mode's for a joint mode).
fn small_tensors(modes: &[FactorMode]) -> Vec<(String, Vec<usize>, Vec<u8>)> {
    let mut small: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::with_capacity(3 * modes.len());
    for m in modes {
        let (rows, cols) = m.u.shape();
        let u = f64_bytes((0..rows).flat_map(|i| (0..cols).map(move |j| (i, j))).map(|ij| m.u[ij]));
        small.push((format!("u.{}", m.name), vec![rows, cols], u));
        small.push((format!("sigma.{}", m.name), vec![m.sigma.len()], f64_bytes(m.sigma.iter().copied())));
        for (list, d) in m.direction_lists() {
            let dirs = f64_bytes(d.iter().flat_map(|d| [rad_to_deg_exact(d.theta), rad_to_deg_exact(d.phi)]));
            small.push((format!("directions.{list}"), vec![d.len(), 2], dirs));
        }
    }
    small.sort_by(|a, b| a.0.cmp(&b.0));
    small
}

/// The basis's dtype, shape `[texels, R_1, …]` and byte length; an error when the length overflows `usize`.
fn basis_layout(head: &ModelHead<'_>) -> Result<(Dtype, Vec<usize>, usize), String> {
    let (dtype, width) = match head.precision {
        BasisPrecision::F32 => (Dtype::F32, 4),
        BasisPrecision::F16 => (Dtype::F16, 2),
    };
    let mut shape = vec![head.format.texels()];
    shape.extend(head.modes.iter().map(|m| m.rank()));
    let bytes = shape
        .iter()
        .try_fold(width, |a: usize, &d| a.checked_mul(d))
        .ok_or_else(|| format!("a basis of shape {shape:?} does not fit in this machine's address space"))?;
    Ok((dtype, shape, bytes))
}

/// [`TensorTexture::validate`] for a model whose basis is yet to come (its shape follows from the head).
fn check_head(head: &ModelHead<'_>) -> tt_core::Result<()> {
    if head.modes.is_empty() || head.format.texels() == 0 {
        return Err(TtError::Shape { arg: "modes", detail: "a model needs texels and factor modes".into() });
    }
    tt_core::model::validate_modes(head.modes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degrees_round_trip_exactly() {
        for deg in [0.0, 7.5, 15.0, 30.0, 45.0, 60.0, 75.0, 89.0, 120.0, 300.0, 359.0] {
            let r = f64::to_radians(deg);
            let back = rad_to_deg_exact(r);
            assert_eq!(back.to_radians().to_bits(), r.to_bits(), "{deg}");
            assert_eq!(back, deg, "the shortest exact degree value is the original");
        }
    }
}

//! Saving: validation, metadata, checksum, and the safetensors stream written through an atomic rename.

use std::borrow::Cow;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use half::f16;
use safetensors::Dtype;
#[cfg(test)]
use safetensors::View;
use tt_core::{BasisValues, TensorTexture};

use super::checksum::{checksum, chunk_hashes, dtype_name, scan_basis, Digest};
use super::spec::{EXTRA_PREFIX, FORMAT_TAG, FORMAT_VERSION, KEY_CHECKSUM, KEY_FORMAT, KEY_MODES, KEY_VERSION};
use super::{ModelFileError, ModelMeta};

/// One tensor to write: its bytes are borrowed (the basis) or owned (the small F64 tensors).
struct TensorBytes<'a> {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Cow<'a, [u8]>,
}

#[cfg(test)]
impl View for TensorBytes<'_> {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(self.bytes.as_ref())
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

fn f64_bytes(values: impl Iterator<Item = f64>) -> Vec<u8> {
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
/// The file is written through [`crate::write::write_atomic`] (a temporary file in the same folder, synced and
/// renamed over `path`), so a reader never sees a partial file and nothing is left behind on failure. The basis is written straight from its storage, without
/// a copy (on little-endian machines). The model is validated first ([`TensorTexture::validate`]), and a basis
/// holding NaN or infinity is refused, as [`load_model`](super::load_model) would refuse the file.
///
/// Errors: [`ModelFileError::Model`] for an inconsistent model, [`ModelFileError::NonFinite`] for a non-finite
/// basis, [`ModelFileError::Invalid`] for what the format cannot hold (empty, duplicate or comma-holding mode
/// names, duplicate extra keys, directions outside θ ∈ [0, π/2), non-finite statistics, more singular values
/// than samples), [`ModelFileError::Write`] when writing fails (for example a missing folder).
pub fn save_model(model: &TensorTexture, path: &Path, extra: &ModelMeta) -> Result<(), ModelFileError> {
    let invalid = |detail: String| ModelFileError::Invalid { path: path.to_path_buf(), detail };
    model.validate().map_err(|source| ModelFileError::Model { path: path.to_path_buf(), source })?;

    let mut names: Vec<&str> = Vec::with_capacity(model.modes.len());
    for m in &model.modes {
        if m.name.is_empty() || m.name.contains(',') {
            return Err(invalid(format!("mode name {:?} must be non-empty and hold no comma", m.name)));
        }
        if names.contains(&m.name.as_str()) {
            return Err(invalid(format!("two modes are named {:?}", m.name)));
        }
        names.push(&m.name);
        if m.sigma.len() > m.samples() {
            return Err(invalid(format!(
                "mode {} has {} singular values for {} samples",
                m.name,
                m.sigma.len(),
                m.samples()
            )));
        }
        for (list, dirs) in m.direction_lists() {
            for (i, d) in dirs.iter().enumerate() {
                if !(d.theta.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&d.theta) && d.phi.is_finite())
                {
                    return Err(invalid(format!(
                        "mode {list} direction {i}: θ={} rad, φ={} rad is not a direction above the surface",
                        d.theta, d.phi
                    )));
                }
            }
        }
    }
    let s = &model.stats;
    for (name, v) in [("data_norm_sq", s.data_norm_sq), ("error_sq", s.error_sq), ("error_bound_sq", s.error_bound_sq)]
    {
        if !v.is_finite() {
            return Err(invalid(format!("fit statistic {name} = {v} is not finite")));
        }
    }

    // Metadata.
    let f = &model.format;
    let mut meta: HashMap<String, String> = HashMap::new();
    meta.insert(KEY_FORMAT.into(), FORMAT_TAG.into());
    meta.insert(KEY_VERSION.into(), FORMAT_VERSION.to_string());
    meta.insert(KEY_MODES.into(), names.join(","));
    meta.insert("width".into(), f.width.to_string());
    meta.insert("height".into(), f.height.to_string());
    meta.insert("channels".into(), f.channels.to_string());
    meta.insert("encoding".into(), f.encoding.name().into());
    meta.insert("linearized".into(), f.linearized.to_string());
    meta.insert("data_norm_sq".into(), format!("{:?}", s.data_norm_sq));
    meta.insert("error_sq".into(), format!("{:?}", s.error_sq));
    meta.insert("error_bound_sq".into(), format!("{:?}", s.error_bound_sq));
    meta.insert("iterations".into(), s.iterations.to_string());
    meta.insert("tool_version".into(), extra.tool_version.clone());
    if let Some(src) = &extra.source {
        meta.insert("source".into(), src.clone());
    }
    for (k, v) in &extra.extra {
        if meta.insert(format!("{EXTRA_PREFIX}{k}"), v.clone()).is_some() {
            return Err(invalid(format!("extra metadata key {k:?} is given twice")));
        }
    }

    // Tensors.
    let mut tensors: Vec<(String, TensorBytes<'_>)> = Vec::with_capacity(3 * model.modes.len() + 1);
    for m in &model.modes {
        let (rows, cols) = m.u.shape();
        let u = f64_bytes((0..rows).flat_map(|i| (0..cols).map(move |j| (i, j))).map(|ij| m.u[ij]));
        tensors.push((
            format!("u.{}", m.name),
            TensorBytes { dtype: Dtype::F64, shape: vec![rows, cols], bytes: u.into() },
        ));
        let sigma = f64_bytes(m.sigma.iter().copied());
        tensors.push((
            format!("sigma.{}", m.name),
            TensorBytes { dtype: Dtype::F64, shape: vec![m.sigma.len()], bytes: sigma.into() },
        ));
        // A plain mode's directions, or each merged mode's for a joint mode (`directions.illum`, `directions.view`).
        for (list, d) in m.direction_lists() {
            let dirs = f64_bytes(d.iter().flat_map(|d| [rad_to_deg_exact(d.theta), rad_to_deg_exact(d.phi)]));
            tensors.push((
                format!("directions.{list}"),
                TensorBytes { dtype: Dtype::F64, shape: vec![d.len(), 2], bytes: dirs.into() },
            ));
        }
    }
    let (basis_dtype, basis_bytes) = match model.basis.values() {
        BasisValues::F32(v) => (Dtype::F32, f32_bytes(v.as_ref().as_ref())),
        BasisValues::F16(v) => (Dtype::F16, f16_bytes(v.as_ref().as_ref())),
    };
    let mut basis_shape = vec![model.basis.texels()];
    basis_shape.extend_from_slice(model.basis.ranks());

    // Checksum (one parallel pass over the basis, which also checks it is finite).
    let (basis_chunks, bad, first) = scan_basis(&basis_bytes, basis_dtype);
    if bad > 0 {
        return Err(ModelFileError::NonFinite { path: path.to_path_buf(), name: "basis".into(), count: bad, first });
    }
    let mut digests: Vec<Digest> = tensors
        .iter()
        .map(|(name, t)| Digest {
            name: name.clone(),
            dtype: t.dtype,
            shape: t.shape.clone(),
            byte_len: t.bytes.len(),
            chunks: chunk_hashes(&t.bytes),
        })
        .collect();
    digests.push(Digest {
        name: "basis".into(),
        dtype: basis_dtype,
        shape: basis_shape.clone(),
        byte_len: basis_bytes.len(),
        chunks: basis_chunks,
    });
    let sum = checksum(&meta, &mut digests);
    meta.insert(KEY_CHECKSUM.into(), sum);
    tensors.push(("basis".into(), TensorBytes { dtype: basis_dtype, shape: basis_shape, bytes: basis_bytes }));

    write_file(tensors, meta, path)
}

/// Appends `s` as a JSON string literal, escaped as serde_json (and so safetensors) escapes it.
fn json_str(out: &mut String, s: &str) {
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\u{08}' => out.push_str("\\b"),
            '\u{0c}' => out.push_str("\\f"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
}

/// The safetensors header for `tensors` (already in data order) and `meta`: the JSON object with
/// `__metadata__` first and the tensors in data order, padded with spaces to a multiple of 8 bytes, exactly as
/// `safetensors::serialize` lays it out (a unit test compares the two byte for byte).
fn header_json(tensors: &[(String, TensorBytes<'_>)], meta: &HashMap<String, String>) -> String {
    let mut h = String::from("{\"__metadata__\":{");
    for (i, (k, v)) in meta.iter().enumerate() {
        if i > 0 {
            h.push(',');
        }
        json_str(&mut h, k);
        h.push(':');
        json_str(&mut h, v);
    }
    h.push('}');
    let mut offset = 0usize;
    for (name, t) in tensors {
        h.push(',');
        json_str(&mut h, name);
        h.push_str(&format!(":{{\"dtype\":\"{}\",\"shape\":[", dtype_name(t.dtype)));
        let dims: Vec<String> = t.shape.iter().map(|d| d.to_string()).collect();
        h.push_str(&dims.join(","));
        let end = offset + t.bytes.len();
        h.push_str(&format!("],\"data_offsets\":[{offset},{end}]}}"));
        offset = end;
    }
    h.push('}');
    while !h.len().is_multiple_of(8) {
        h.push(' ');
    }
    h
}

/// Orders the tensors as safetensors does (descending dtype alignment, then name): the F64 tensors first, the
/// basis last.
fn data_order(tensors: &mut [(String, TensorBytes<'_>)]) {
    tensors.sort_by(|(ln, l), (rn, r)| r.dtype.cmp(&l.dtype).then(ln.cmp(rn)));
}

/// Streams header and tensors to `path` through [`crate::write::write_atomic`] (temporary file in the same
/// folder, synced, renamed over `path`); the basis is written straight from its storage.
fn write_file(
    mut tensors: Vec<(String, TensorBytes<'_>)>,
    meta: HashMap<String, String>,
    path: &Path,
) -> Result<(), ModelFileError> {
    data_order(&mut tensors);
    let header = header_json(&tensors, &meta);
    crate::write::write_atomic(path, |w| {
        let io = |e| crate::write::WriteError::Io { path: path.to_path_buf(), what: "writing", source: e };
        w.write_all(&(header.len() as u64).to_le_bytes()).map_err(io)?;
        w.write_all(header.as_bytes()).map_err(io)?;
        for (_, t) in &tensors {
            w.write_all(&t.bytes).map_err(io)?;
        }
        Ok(())
    })
    .map_err(|source| ModelFileError::Write { path: path.to_path_buf(), source })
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
    #[test]
    fn stream_matches_safetensors_serialize() {
        let basis: Vec<f32> = (0..24).map(|i| i as f32 * 0.5 - 3.0).collect();
        let mut meta = HashMap::new();
        meta.insert("quote\"back\\slash\nnl\u{1}ctl é".to_string(), "tab\there\u{7f}/".to_string());
        meta.insert("k".to_string(), "v".to_string());
        meta.insert("format".to_string(), FORMAT_TAG.to_string());
        let mk = || {
            vec![
                (
                    "u.view".to_string(),
                    TensorBytes {
                        dtype: Dtype::F64,
                        shape: vec![2, 3],
                        bytes: f64_bytes((0..6).map(f64::from)).into(),
                    },
                ),
                (
                    "basis".to_string(),
                    TensorBytes { dtype: Dtype::F32, shape: vec![2, 3, 4], bytes: f32_bytes(&basis) },
                ),
                (
                    "sigma.illum".to_string(),
                    TensorBytes {
                        dtype: Dtype::F64,
                        shape: vec![3],
                        bytes: f64_bytes([3.0, 2.0, 1.0].into_iter()).into(),
                    },
                ),
            ]
        };
        let reference = safetensors::serialize(mk(), Some(meta.clone())).unwrap();
        let mut t = mk();
        data_order(&mut t);
        assert_eq!(t.last().map(|x| x.0.as_str()), Some("basis"));
        let h = header_json(&t, &meta);
        let mut mine = (h.len() as u64).to_le_bytes().to_vec();
        mine.extend_from_slice(h.as_bytes());
        for (_, x) in &t {
            mine.extend_from_slice(&x.bytes);
        }
        assert_eq!(String::from_utf8_lossy(&mine[8..]), String::from_utf8_lossy(&reference[8..]));
        assert_eq!(mine, reference);
    }
}

//! Loading: the memory map, validation of every entry, and the basis borrowed from the map in place.

use crate::budget::MemoryBudget;
use std::collections::HashMap;
use std::fs::File;
use std::marker::PhantomData;
use std::path::Path;
use std::sync::Arc;

use half::f16;
use memmap2::Mmap;
use nalgebra::DMatrix;
use rayon::prelude::*;
use safetensors::tensor::TensorInfo;
use safetensors::{Dtype, SafeTensorError, SafeTensors};
use tt_core::mode::JOINT_SEPARATOR;
use tt_core::{
    Basis, BasisValues, Direction, FactorMode, FitStats, ImageFormat, MergedMode, TensorTexture, TtError, ValueEncoding,
};

use super::checksum::{checksum, chunk_hashes, dtype_name, scan_basis, Digest};
use super::error::ModelFileError;
use super::pages::{drop_pages, BasisPages};
use super::spec::{EXTRA_PREFIX, FORMAT_TAG, FORMAT_VERSION, KEY_CHECKSUM, KEY_FORMAT, KEY_MODES, KEY_VERSION};
use super::types::{LoadedModel, ModelMeta};

/// Values that can be viewed in place in a little-endian memory map.
trait Pod: Copy + Send + Sync + 'static {}
impl Pod for f32 {}
impl Pod for f16 {}

/// Basis values borrowed from the memory map, which it keeps alive.
///
/// Invariant (checked by [`MappedValues::new`]): `offset + len · size_of::<T>() ≤ map.len()`, the address
/// `map.as_ptr() + offset` is aligned for `T`, and the target is little-endian, so the bytes are valid `T`s.
struct MappedValues<T: Pod> {
    map: Arc<Mmap>,
    offset: usize,
    len: usize,
    _t: PhantomData<fn() -> T>,
}

impl<T: Pod> MappedValues<T> {
    fn new(map: &Arc<Mmap>, bytes: &[u8]) -> Option<Self> {
        let base = map.as_ptr() as usize;
        let start = (bytes.as_ptr() as usize).checked_sub(base)?;
        let size = std::mem::size_of::<T>();
        let in_bounds = start.checked_add(bytes.len()).is_some_and(|end| end <= map.len());
        let aligned = (bytes.as_ptr() as usize).is_multiple_of(std::mem::align_of::<T>());
        if cfg!(target_endian = "little") && in_bounds && aligned && bytes.len().is_multiple_of(size) {
            Some(Self { map: Arc::clone(map), offset: start, len: bytes.len() / size, _t: PhantomData })
        } else {
            None
        }
    }

    #[allow(unsafe_code)] // the in-place view of the mapped basis, see the SAFETY note
    fn slice(&self) -> &[T] {
        // SAFETY: see the type's invariant; f32 and f16 accept every bit pattern. The mapping is read-only and
        // lives as long as `self` (the module docs state the assumption that the file is not modified meanwhile).
        unsafe { std::slice::from_raw_parts(self.map.as_ptr().add(self.offset).cast::<T>(), self.len) }
    }
}

impl AsRef<[f32]> for MappedValues<f32> {
    fn as_ref(&self) -> &[f32] {
        self.slice()
    }
}

impl AsRef<[f16]> for MappedValues<f16> {
    fn as_ref(&self) -> &[f16] {
        self.slice()
    }
}

/// The little-endian u64 in the first 8 bytes of `b` (callers pass exact 8-byte chunks).
fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

/// Decodes little-endian F64 bytes.
fn decode_f64(bytes: &[u8]) -> Vec<f64> {
    bytes.chunks_exact(8).map(le_u64).map(f64::from_bits).collect()
}

/// Maps `file` read-only.
#[allow(unsafe_code)] // memmap2's `Mmap::map` is unsafe: the map is only sound while the file is not modified
fn map_file(file: &File) -> std::io::Result<Mmap> {
    // SAFETY: the mapping is read-only; we assume the file is not modified while mapped (module docs). Every
    // access to it is bounds-checked against the mapping's length.
    unsafe { Mmap::map(file) }
}

/// Reads a model file written by [`save_model`](super::save_model), through a memory map, and validates it completely.
///
/// Checks, in order: the safetensors structure (header bounds, offsets covering the file exactly), the `format`
/// tag and [`FORMAT_VERSION`], every metadata entry, every tensor's presence, dtype and shape against the
/// metadata and each other (no unexpected tensors), finite F64 values, directions with θ ∈ [0°, 90°), a finite
/// basis, the checksum, and finally [`TensorTexture::validate`]. The basis is scanned once, in parallel, for the
/// last three. The basis borrows the memory map when its data is aligned (see the module docs for the safety
/// assumption); otherwise it is copied.
///
/// Every failure, including a truncated, empty or garbage file, is a [`ModelFileError`] naming `path`. What loading
/// copies is checked against the machine's available memory ([`load_model_within`] takes a budget).
pub fn load_model(path: &Path) -> Result<LoadedModel, ModelFileError> {
    load_model_within(path, &MemoryBudget::default())
}

/// [`load_model`], what it copies (the factor matrices) checked against `budget`.
pub fn load_model_within(path: &Path, budget: &MemoryBudget) -> Result<LoadedModel, ModelFileError> {
    let p = || path.to_path_buf();
    let io = |op: &'static str| move |source| ModelFileError::Io { path: path.to_path_buf(), op, source };
    let file = File::open(path).map_err(io("open"))?;
    let fmeta = file.metadata().map_err(io("read the metadata of"))?;
    if !fmeta.is_file() {
        return Err(ModelFileError::Io {
            path: p(),
            op: "read",
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a regular file"),
        });
    }
    let file_size = fmeta.len();
    if file_size < 8 {
        return Err(ModelFileError::Malformed { path: p(), source: SafeTensorError::HeaderTooSmall });
    }
    let map = Arc::new(map_file(&file).map_err(io("memory-map"))?);
    let bytes: &[u8] = &map;
    let (header_len, st_meta) =
        SafeTensors::read_metadata(bytes).map_err(|source| ModelFileError::Malformed { path: p(), source })?;
    let data_start = 8 + header_len;
    // The tensors' shapes cannot need more bytes than the file holds (safetensors checks each shape against its
    // offsets, and the offsets against the file). What loading copies, the small tensors decoded to f64 and
    // held as matrices (twice their bytes), is checked against the memory budget before it is decoded.
    let small: u64 = st_meta
        .tensors()
        .iter()
        .filter(|(k, _)| k.as_str() != "basis")
        .map(|(_, t)| (t.data_offsets.1.saturating_sub(t.data_offsets.0)) as u64)
        .sum();
    let over = |source| ModelFileError::Budget { path: path.to_path_buf(), source };
    budget.check(small.saturating_mul(2), || "loading its factor matrices".into()).map_err(over)?;

    let empty = HashMap::new();
    let meta = st_meta.metadata().as_ref().unwrap_or(&empty);
    let lookup = |key: &str| -> Result<&str, ModelFileError> {
        meta.get(key).map(String::as_str).ok_or_else(|| ModelFileError::Metadata {
            path: p(),
            key: key.into(),
            detail: "missing".into(),
        })
    };
    let bad_meta = |key: &str, detail: String| ModelFileError::Metadata { path: p(), key: key.into(), detail };

    match meta.get(KEY_FORMAT) {
        Some(tag) if tag == FORMAT_TAG => {}
        Some(tag) => {
            return Err(ModelFileError::NotAModel { path: p(), detail: format!("format tag is {tag:?}") });
        }
        None => return Err(ModelFileError::NotAModel { path: p(), detail: "no `format` metadata entry".into() }),
    }
    let version_str = lookup(KEY_VERSION)?;
    let format_version = match version_str.parse::<u32>() {
        Ok(v) if v == FORMAT_VERSION => v,
        _ => return Err(ModelFileError::UnsupportedVersion { path: p(), found: version_str.into() }),
    };

    let parse_usize = |key: &str| -> Result<usize, ModelFileError> {
        let v = lookup(key)?;
        v.parse::<usize>().map_err(|_| bad_meta(key, format!("{v:?} is not a non-negative integer")))
    };
    let parse_dim = |key: &str| -> Result<usize, ModelFileError> {
        let v = parse_usize(key)?;
        if v == 0 {
            return Err(bad_meta(key, "must be at least 1".into()));
        }
        Ok(v)
    };
    let parse_f64 = |key: &str| -> Result<f64, ModelFileError> {
        let v = lookup(key)?;
        match v.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(bad_meta(key, format!("{v:?} is not a finite number"))),
        }
    };

    let width = parse_dim("width")?;
    let height = parse_dim("height")?;
    let channels = parse_dim("channels")?;
    let texels = width
        .checked_mul(height)
        .and_then(|x| x.checked_mul(channels))
        .ok_or_else(|| bad_meta("width", format!("{width}×{height}×{channels} texels overflow")))?;
    let enc = lookup("encoding")?;
    let encoding = ValueEncoding::from_name(enc)
        .ok_or_else(|| bad_meta("encoding", format!("{enc:?} is not one of unorm8, unorm16, float")))?;
    let linearized = match lookup("linearized")? {
        "true" => true,
        "false" => false,
        other => return Err(bad_meta("linearized", format!("{other:?} is not true or false"))),
    };
    let stats = FitStats {
        data_norm_sq: parse_f64("data_norm_sq")?,
        error_sq: parse_f64("error_sq")?,
        error_bound_sq: parse_f64("error_bound_sq")?,
        iterations: parse_usize("iterations")?,
    };
    let tool_version = lookup("tool_version")?.to_string();
    let source = meta.get("source").cloned();
    let mut extra: Vec<(String, String)> =
        meta.iter().filter_map(|(k, v)| k.strip_prefix(EXTRA_PREFIX).map(|k| (k.to_string(), v.clone()))).collect();
    extra.sort();

    let modes_str = lookup(KEY_MODES)?;
    let mode_names: Vec<&str> = modes_str.split(',').collect();
    for (i, n) in mode_names.iter().enumerate() {
        if n.is_empty() || mode_names[..i].contains(n) {
            return Err(bad_meta(KEY_MODES, format!("{modes_str:?} must list distinct, non-empty mode names")));
        }
    }

    // Tensors: exactly the expected set.
    // A joint mode `a*b` (PCA) has `u.a*b` and `sigma.a*b`, and the directions of the modes it merges.
    let merged_names = |n: &str| -> Vec<String> { n.split(JOINT_SEPARATOR).map(str::to_string).collect() };
    let mut expected: Vec<String> = vec!["basis".into()];
    for n in &mode_names {
        expected.extend([format!("u.{n}"), format!("sigma.{n}")]);
        for list in merged_names(n) {
            if list.is_empty() || expected.contains(&format!("directions.{list}")) {
                return Err(bad_meta(
                    KEY_MODES,
                    format!("{modes_str:?}: {n:?} names the directions of {list:?} twice or empty"),
                ));
            }
            expected.push(format!("directions.{list}"));
        }
    }
    let infos = st_meta.tensors();
    let mut unexpected: Vec<&String> = infos.keys().filter(|k| !expected.contains(k)).collect();
    unexpected.sort();
    if let Some(name) = unexpected.first() {
        return Err(ModelFileError::Tensor {
            path: p(),
            name: name.to_string(),
            detail: format!("unexpected tensor (modes are {modes_str:?})"),
        });
    }
    let tensor = |name: &str, dtypes: &[Dtype]| -> Result<(&TensorInfo, &[u8]), ModelFileError> {
        let bad = |detail: String| ModelFileError::Tensor { path: p(), name: name.into(), detail };
        let info = st_meta.info(name).ok_or_else(|| bad("missing".into()))?;
        if !dtypes.contains(&info.dtype) {
            return Err(bad(format!("dtype {:?}, expected {}", info.dtype, dtype_list(dtypes))));
        }
        let (s, e) = info.data_offsets;
        let data = data_start
            .checked_add(s)
            .zip(data_start.checked_add(e))
            .and_then(|(s, e)| bytes.get(s..e))
            .ok_or_else(|| bad(format!("data offsets {s}..{e} lie outside the file")))?;
        Ok((info, data))
    };
    let tensor_err = |name: &str, detail: String| ModelFileError::Tensor { path: p(), name: name.into(), detail };
    let finite = |name: &str, v: &[f64]| -> Result<(), ModelFileError> {
        let count = v.iter().filter(|x| !x.is_finite()).count();
        match v.iter().position(|x| !x.is_finite()) {
            Some(first) => Err(ModelFileError::NonFinite { path: p(), name: name.into(), count, first }),
            None => Ok(()),
        }
    };

    let mut digests: Vec<Digest> = Vec::with_capacity(expected.len());
    let mut digest = |name: &str, info: &TensorInfo, data: &[u8], chunks: Option<Vec<u64>>| {
        digests.push(Digest {
            name: name.into(),
            dtype: info.dtype,
            shape: info.shape.clone(),
            byte_len: data.len(),
            chunks: chunks.unwrap_or_else(|| chunk_hashes(data)),
        });
    };

    let mut modes: Vec<FactorMode> = Vec::with_capacity(mode_names.len());
    for n in &mode_names {
        let uname = format!("u.{n}");
        let (info, data) = tensor(&uname, &[Dtype::F64])?;
        let (samples, rank) = match info.shape[..] {
            [s, r] if s > 0 && r > 0 => (s, r),
            _ => return Err(tensor_err(&uname, format!("shape {:?}, expected [samples, rank] ≥ 1", info.shape))),
        };
        let uvals = decode_f64(data);
        finite(&uname, &uvals)?;
        digest(&uname, info, data, None);
        let u = DMatrix::from_fn(samples, rank, |i, j| uvals.get(i * rank + j).copied().unwrap_or(0.0));

        let sname = format!("sigma.{n}");
        let (info, data) = tensor(&sname, &[Dtype::F64])?;
        match info.shape[..] {
            [k] if k <= samples => {}
            _ => {
                return Err(tensor_err(&sname, format!("shape {:?}, expected [k] with k ≤ {samples}", info.shape)));
            }
        }
        let sigma = decode_f64(data);
        finite(&sname, &sigma)?;
        digest(&sname, info, data, None);

        if rank > samples {
            return Err(tensor_err(
                &uname,
                format!("rank {rank} exceeds its {samples} samples (shape {:?})", info.shape),
            ));
        }

        let lists = merged_names(n);
        let joint = lists.len() > 1;
        let mut merges = Vec::with_capacity(lists.len());
        for list in &lists {
            let dname = format!("directions.{list}");
            let (info, data) = tensor(&dname, &[Dtype::F64])?;
            match info.shape[..] {
                [s, 2] if joint && s > 0 => {}
                [s, 2] if s == samples => {}
                _ if joint => {
                    return Err(tensor_err(&dname, format!("shape {:?}, expected [directions, 2]", info.shape)));
                }
                _ => return Err(tensor_err(&dname, format!("shape {:?}, expected [{samples}, 2]", info.shape))),
            }
            let dvals = decode_f64(data);
            finite(&dname, &dvals)?;
            digest(&dname, info, data, None);
            let mut directions = Vec::with_capacity(dvals.len() / 2);
            for (i, pair) in dvals.chunks_exact(2).enumerate() {
                let (theta, phi) = (pair[0], pair[1]);
                if !(0.0..90.0).contains(&theta) {
                    return Err(tensor_err(&dname, format!("row {i}: θ = {theta}° is outside [0°, 90°)")));
                }
                let d = Direction::new(theta.to_radians(), phi.to_radians())
                    .map_err(|e| tensor_err(&dname, format!("row {i}: {e}")))?;
                directions.push(d);
            }
            merges.push(MergedMode { name: list.clone(), directions });
        }
        if !joint {
            let directions = merges.pop().map(|m| m.directions).unwrap_or_default();
            modes.push(FactorMode { name: n.to_string(), directions, u, sigma, merges: Vec::new() });
            continue;
        }
        // The joint mode's rows are every combination of its merged modes' samples.
        let sizes: Vec<usize> = merges.iter().map(|m| m.directions.len()).collect();
        let covered = sizes.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        if covered != Some(samples) {
            let sizes: Vec<String> = sizes.iter().map(|s| s.to_string()).collect();
            return Err(tensor_err(
                &uname,
                format!(
                    "{samples} rows, but the joint mode {n:?} covers {} = {} samples",
                    sizes.join(" × "),
                    covered.map_or("overflow".into(), |c| c.to_string())
                ),
            ));
        }
        modes.push(FactorMode { name: n.to_string(), directions: Vec::new(), u, sigma, merges });
    }

    let (binfo, bdata) = tensor("basis", &[Dtype::F32, Dtype::F16])?;
    let mut want = vec![texels];
    want.extend(modes.iter().map(|m| m.rank()));
    if binfo.shape != want {
        return Err(tensor_err(
            "basis",
            format!(
                "shape {:?}, expected {want:?} ({width}×{height}×{channels} texels, then the ranks of u.*)",
                binfo.shape
            ),
        ));
    }
    // The scan drops each window's pages after it, so that checking a basis larger than the memory budget keeps
    // at most one window resident (mapped pages count in the process's memory).
    let base = bdata.as_ptr() as usize - map.as_ptr() as usize;
    let release = |offset: usize, len: usize| drop_pages(&map, base + offset, len);
    let (bchunks, bad, first) = scan_basis(bdata, binfo.dtype, &release);
    if bad > 0 {
        return Err(ModelFileError::NonFinite { path: p(), name: "basis".into(), count: bad, first });
    }
    let bdtype = binfo.dtype;
    digest("basis", binfo, bdata, Some(bchunks));

    let stored = lookup(KEY_CHECKSUM)?;
    let computed = checksum(meta, &mut digests);
    if stored != computed {
        return Err(ModelFileError::Checksum { path: p(), stored: stored.into(), computed });
    }

    let mut basis_mapped = true;
    let align = if bdtype == Dtype::F16 { 2 } else { 4 };
    if !(bdata.as_ptr() as usize).is_multiple_of(align) {
        budget.check(bdata.len() as u64, || "copying its unaligned basis".into()).map_err(over)?;
    }
    let values = if bdtype == Dtype::F16 {
        match MappedValues::<f16>::new(&map, bdata) {
            Some(m) => BasisValues::F16(Arc::new(m)),
            None => {
                basis_mapped = false;
                BasisValues::F16(Arc::new(
                    bdata
                        .par_chunks_exact(2)
                        .map(|b| f16::from_bits(u16::from_le_bytes([b[0], b[1]])))
                        .collect::<Vec<_>>(),
                ))
            }
        }
    } else {
        match MappedValues::<f32>::new(&map, bdata) {
            Some(m) => BasisValues::F32(Arc::new(m)),
            None => {
                basis_mapped = false;
                BasisValues::F32(Arc::new(
                    bdata.par_chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect::<Vec<_>>(),
                ))
            }
        }
    };
    let model_err = |source: TtError| ModelFileError::Model { path: p(), source };
    let basis = Basis::new(texels, want[1..].to_vec(), values).map_err(model_err)?;
    let pages = basis_mapped.then(|| BasisPages {
        map: Arc::clone(&map),
        offset: base,
        texel_bytes: basis.per_texel() * align,
        texels,
    });
    let model =
        TensorTexture { format: ImageFormat { width, height, channels, encoding, linearized }, modes, basis, stats };
    model.validate().map_err(model_err)?;
    Ok(LoadedModel {
        model,
        meta: ModelMeta { tool_version, source, extra },
        file_size,
        format_version,
        basis_mapped,
        pages,
    })
}

fn dtype_list(d: &[Dtype]) -> String {
    d.iter().map(|x| dtype_name(*x)).collect::<Vec<_>>().join(" or ")
}

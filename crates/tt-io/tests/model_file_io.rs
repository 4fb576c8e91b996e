//! Model file round trips, layout, and rejection of damaged or inconsistent files.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use tt_core::mode as names;
use tt_core::{Basis, BasisValues, Direction, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
use tt_io::model_file::{load_model, save_model, LoadedModel, ModelFileError, ModelMeta, FORMAT_VERSION};

// ------------------------------------------------------------------------------------------------------------------
// Hand-built models
// ------------------------------------------------------------------------------------------------------------------

/// xorshift64*: uniform values in [-1, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// A `rows × cols` matrix with orthonormal columns: Q of the QR decomposition of a random matrix.
fn orthonormal(rows: usize, cols: usize, rng: &mut Rng) -> DMatrix<f64> {
    let a = DMatrix::from_fn(rows, cols, |_, _| rng.next());
    a.qr().q()
}

fn mode(name: &str, dirs_deg: &[(f64, f64)], rank: usize, rng: &mut Rng) -> FactorMode {
    let samples = dirs_deg.len();
    let mut sigma: Vec<f64> = (0..samples).map(|_| rng.next().abs() * 10.0).collect();
    sigma.sort_by(|a, b| b.total_cmp(a));
    FactorMode {
        name: name.into(),
        directions: dirs_deg.iter().map(|&(t, p)| Direction::from_degrees(t, p).unwrap()).collect(),
        u: orthonormal(samples, rank, rng),
        sigma,
        merges: vec![],
    }
}

const ILLUM: [(f64, f64); 6] = [(0.0, 0.0), (30.0, 0.0), (30.0, 120.0), (30.0, 240.0), (60.0, 45.0), (75.0, 315.0)];
const VIEW: [(f64, f64); 5] = [(0.0, 0.0), (15.0, 90.0), (45.0, 180.0), (60.0, 270.0), (82.5, 7.5)];

/// A 5×4 RGB model with ranks 3 (illum) and 4 (view): basis texels × 3 × 4.
fn model(f16_basis: bool, seed: u64) -> TensorTexture {
    model_sized(5, 4, f16_basis, seed)
}

fn model_sized(width: usize, height: usize, f16_basis: bool, seed: u64) -> TensorTexture {
    let mut rng = Rng(seed | 1);
    let format = ImageFormat { width, height, channels: 3, encoding: ValueEncoding::Unorm8, linearized: true };
    let modes = vec![mode(names::ILLUM, &ILLUM, 3, &mut rng), mode(names::VIEW, &VIEW, 4, &mut rng)];
    let texels = format.texels();
    let values: Vec<f32> = (0..texels * 12).map(|_| rng.next() as f32).collect();
    let basis = Basis::from_f32(texels, vec![3, 4], values).unwrap();
    let basis = if f16_basis { basis.to_f16() } else { basis };
    let stats = FitStats { data_norm_sq: 123.456_789, error_sq: 0.1 + 0.2, error_bound_sq: 1e-300, iterations: 7 };
    TensorTexture { format, modes, basis, stats }
}

fn meta() -> ModelMeta {
    ModelMeta {
        tool_version: "tt 0.1.0".into(),
        source: Some("data/wool \"quoted\" \\ é".into()),
        extra: vec![("rms".into(), "0.0123".into()), ("fit_seconds".into(), "1.5".into())],
    }
}

fn saved(dir: &Path, f16_basis: bool) -> (TensorTexture, PathBuf) {
    let m = model(f16_basis, 42);
    let path = dir.join("model.safetensors");
    save_model(&m, &path, &meta()).unwrap();
    (m, path)
}

fn basis_bits(b: &Basis) -> Vec<u32> {
    match b.values() {
        BasisValues::F32(v) => v.as_ref().as_ref().iter().map(|x| x.to_bits()).collect(),
        BasisValues::F16(v) => v.as_ref().as_ref().iter().map(|x| u32::from(x.to_bits())).collect(),
    }
}

fn f64_bits<'a>(v: impl IntoIterator<Item = &'a f64>) -> Vec<u64> {
    v.into_iter().map(|x| x.to_bits()).collect()
}

fn assert_same_model(a: &TensorTexture, b: &TensorTexture) {
    assert_eq!(a.format, b.format);
    assert_eq!(a.stats.data_norm_sq.to_bits(), b.stats.data_norm_sq.to_bits());
    assert_eq!(a.stats.error_sq.to_bits(), b.stats.error_sq.to_bits());
    assert_eq!(a.stats.error_bound_sq.to_bits(), b.stats.error_bound_sq.to_bits());
    assert_eq!(a.stats.iterations, b.stats.iterations);
    assert_eq!(a.modes.len(), b.modes.len());
    for (x, y) in a.modes.iter().zip(&b.modes) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.u.shape(), y.u.shape());
        assert_eq!(f64_bits(x.u.iter()), f64_bits(y.u.iter()), "u.{}", x.name);
        assert_eq!(f64_bits(&x.sigma), f64_bits(&y.sigma), "sigma.{}", x.name);
        let dx: Vec<(u64, u64)> = x.directions.iter().map(|d| (d.theta.to_bits(), d.phi.to_bits())).collect();
        let dy: Vec<(u64, u64)> = y.directions.iter().map(|d| (d.theta.to_bits(), d.phi.to_bits())).collect();
        assert_eq!(dx, dy, "directions.{}", x.name);
    }
    assert_eq!(a.basis.texels(), b.basis.texels());
    assert_eq!(a.basis.ranks(), b.basis.ranks());
    assert_eq!(a.basis.value_bytes_kind(), b.basis.value_bytes_kind());
    assert_eq!(basis_bits(&a.basis), basis_bits(&b.basis));
}

trait Kind {
    fn value_bytes_kind(&self) -> usize;
}

impl Kind for Basis {
    fn value_bytes_kind(&self) -> usize {
        self.values().value_bytes()
    }
}

fn load_ok(path: &Path) -> LoadedModel {
    match load_model(path) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

/// Loads `path`, expecting an error that names it.
fn load_err(path: &Path) -> ModelFileError {
    match load_model(path) {
        Ok(_) => panic!("{} loaded although it should not", path.display()),
        Err(e) => {
            assert_eq!(e.path(), path);
            assert!(e.to_string().contains(&path.display().to_string()), "{e}");
            e
        }
    }
}

// ------------------------------------------------------------------------------------------------------------------
// Round trips and layout
// ------------------------------------------------------------------------------------------------------------------

#[test]
fn round_trip_f32_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let (m, path) = saved(dir.path(), false);
    let loaded = load_ok(&path);
    assert_same_model(&m, &loaded.model);
    assert!(matches!(loaded.model.basis.values(), BasisValues::F32(_)));
    assert_eq!(loaded.format_version, FORMAT_VERSION);
    assert_eq!(loaded.file_size, std::fs::metadata(&path).unwrap().len());
    assert!(loaded.basis_mapped, "an aligned basis is used in place");
    let mut want = meta();
    want.extra.sort();
    assert_eq!(loaded.meta, want);
    // Nothing but the model in the folder (the temporary file was renamed).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn round_trip_f16_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let (m, path) = saved(dir.path(), true);
    let loaded = load_ok(&path);
    assert!(matches!(loaded.model.basis.values(), BasisValues::F16(_)));
    assert_same_model(&m, &loaded.model);
    assert!(loaded.basis_mapped);
    // Half the basis bytes of the f32 file.
    let f32_path = dir.path().join("f32.safetensors");
    save_model(&model(false, 42), &f32_path, &meta()).unwrap();
    let f32_size = std::fs::metadata(&f32_path).unwrap().len();
    assert_eq!(f32_size - loaded.file_size, (loaded.model.basis.texels() * 12 * 2) as u64);
}

#[test]
fn model_without_source_or_extras() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let bare = ModelMeta { tool_version: String::new(), source: None, extra: vec![] };
    save_model(&model(false, 3), &path, &bare).unwrap();
    assert_eq!(load_ok(&path).meta, bare);
}

#[test]
fn directions_in_arbitrary_radians_round_trip_within_an_ulp() {
    let dir = tempfile::tempdir().unwrap();
    let mut m = model(false, 9);
    let mut rng = Rng(77);
    for mode in &mut m.modes {
        for d in &mut mode.directions {
            *d = Direction::new(rng.next().abs() * 1.5, (rng.next() + 1.0) * 3.1).unwrap();
        }
    }
    let path = dir.path().join("m.safetensors");
    save_model(&m, &path, &meta()).unwrap();
    let loaded = load_ok(&path).model;
    for (a, b) in m.modes.iter().zip(&loaded.modes) {
        for (x, y) in a.directions.iter().zip(&b.directions) {
            assert!((x.theta - y.theta).abs() <= 2.0 * f64::EPSILON * x.theta, "{x:?} {y:?}");
            assert!((x.phi - y.phi).abs() <= 2.0 * f64::EPSILON * x.phi, "{x:?} {y:?}");
        }
    }
}

#[test]
fn file_layout_is_plain_safetensors() {
    let dir = tempfile::tempdir().unwrap();
    let (m, path) = saved(dir.path(), false);
    let bytes = std::fs::read(&path).unwrap();
    let (header_len, md) = SafeTensors::read_metadata(&bytes).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let kv = md.metadata().clone().unwrap();
    assert_eq!(kv["format"], "tensortextures");
    assert_eq!(kv["format_version"], "1");
    assert_eq!(kv["modes"], "illum,view");
    assert_eq!((kv["width"].as_str(), kv["height"].as_str(), kv["channels"].as_str()), ("5", "4", "3"));
    assert_eq!(kv["encoding"], "unorm8");
    assert_eq!(kv["linearized"], "true");
    assert_eq!(kv["error_sq"].parse::<f64>().unwrap().to_bits(), (0.1f64 + 0.2).to_bits());
    assert_eq!(kv["iterations"], "7");
    assert_eq!(kv["x.rms"], "0.0123");
    assert_eq!(kv["checksum"].len(), 16);

    // Basis: F32 [texels, 3, 4], texel-major, the same bytes as the model's values; last in the data section.
    let basis = st.tensor("basis").unwrap();
    assert_eq!(basis.dtype(), Dtype::F32);
    assert_eq!(basis.shape(), &[60, 3, 4]);
    let stored: Vec<f32> = basis.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
    assert_eq!(stored, m.basis.to_f32_vec());
    assert_eq!(md.offset_keys().last().map(String::as_str), Some("basis"));
    assert_eq!((8 + header_len) % 8, 0, "the data section is 8-byte aligned");

    // u.NAME is row-major [samples, rank]; directions.NAME holds degrees.
    let u = st.tensor("u.view").unwrap();
    assert_eq!((u.dtype(), u.shape()), (Dtype::F64, &[5usize, 4][..]));
    let uv: Vec<f64> = u.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
    let view = m.mode(names::VIEW).unwrap();
    for i in 0..5 {
        for j in 0..4 {
            assert_eq!(uv[i * 4 + j], view.u[(i, j)]);
        }
    }
    let d = st.tensor("directions.illum").unwrap();
    assert_eq!(d.shape(), &[6, 2]);
    let dv: Vec<f64> = d.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
    let want: Vec<f64> = ILLUM.iter().flat_map(|&(t, p)| [t, p]).collect();
    assert_eq!(dv, want, "degrees, exactly as given");
    assert_eq!(st.tensor("sigma.illum").unwrap().shape(), &[6]);
    assert_eq!(st.len(), 7);

    // Rendering the Python way (d = einsum('tij,i,j->t', basis, u_illum[il], u_view[iv]) over the file's
    // tensors) matches eq. 8 as the core computes it.
    let ui = st.tensor("u.illum").unwrap();
    let ui: Vec<f64> = ui.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
    let (il, iv) = (4, 2);
    let illum = m.mode(names::ILLUM).unwrap();
    let mut core = vec![0f32; 60];
    tt_core::contract::contract(&m.basis, &[&illum.row_f32(il), &view.row_f32(iv)], &mut core).unwrap();
    for (t, chunk) in stored.chunks_exact(12).enumerate() {
        let mut sum = 0.0;
        for i in 0..3 {
            for j in 0..4 {
                sum += chunk[i * 4 + j] as f64 * ui[il * 3 + i] * uv[iv * 4 + j];
            }
        }
        assert!((sum - core[t] as f64).abs() < 1e-5, "texel {t}: {sum} vs {}", core[t]);
    }
}

#[test]
fn unaligned_basis_is_copied() {
    // One extra space after the JSON header (still a valid safetensors file) puts the data at an odd offset.
    for f16_basis in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let (m, path) = saved(dir.path(), f16_basis);
        let bytes = std::fs::read(&path).unwrap();
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let mut out = ((n + 1) as u64).to_le_bytes().to_vec();
        out.extend_from_slice(&bytes[8..8 + n]);
        out.push(b' ');
        out.extend_from_slice(&bytes[8 + n..]);
        std::fs::write(&path, &out).unwrap();
        let loaded = load_ok(&path);
        assert!(!loaded.basis_mapped);
        assert_same_model(&m, &loaded.model);
    }
}

#[test]
fn saving_over_an_existing_model_replaces_it() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = saved(dir.path(), false);
    let old = load_ok(&path); // keeps the old file mapped
    let m2 = model(true, 5);
    save_model(&m2, &path, &meta()).unwrap();
    assert_same_model(&m2, &load_ok(&path).model);
    assert_same_model(&model(false, 42), &old.model);
}

// ------------------------------------------------------------------------------------------------------------------
// Saving errors
// ------------------------------------------------------------------------------------------------------------------

#[test]
fn saving_into_a_missing_folder_fails_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing").join("m.safetensors");
    let err = save_model(&model(false, 1), &path, &meta()).unwrap_err();
    assert!(matches!(err, ModelFileError::Write { .. }), "{err}");
    assert_eq!(err.path(), path);
    assert!(!dir.path().join("missing").exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn saving_refuses_what_the_format_cannot_hold() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let mut m = model(false, 1);
    m.modes[1].name = "view,2".into();
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Invalid { .. })));
    // Two modes of one name: refused by the model's own validation.
    m.modes[1].name = names::ILLUM.into();
    assert!(matches!(
        save_model(&m, &path, &meta()),
        Err(ModelFileError::Invalid { .. } | ModelFileError::Model { .. })
    ));

    let mut dup = meta();
    dup.extra.push(("rms".into(), "2".into()));
    assert!(matches!(save_model(&model(false, 1), &path, &dup), Err(ModelFileError::Invalid { .. })));

    let mut m = model(false, 1);
    m.stats.error_sq = f64::NAN;
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Invalid { .. })));

    let mut m = model(false, 1);
    m.modes[0].sigma.push(0.0);
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Invalid { .. })));

    let mut m = model(false, 1);
    m.modes[0].directions.pop();
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Model { .. })));

    let m = model(false, 1);
    let mut v = m.basis.to_f32_vec();
    v[17] = f32::NAN;
    v[30] = f32::INFINITY;
    let bad = TensorTexture { basis: Basis::from_f32(60, vec![3, 4], v).unwrap(), ..m };
    match save_model(&bad, &path, &meta()) {
        Err(ModelFileError::NonFinite { name, count: 2, first: 17, .. }) => assert_eq!(name, "basis"),
        other => panic!("{other:?}"),
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "no file left behind");
}

// ------------------------------------------------------------------------------------------------------------------
// Damaged files
// ------------------------------------------------------------------------------------------------------------------

fn header_len(bytes: &[u8]) -> usize {
    u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize
}

#[test]
fn truncated_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = saved(dir.path(), false);
    let bytes = std::fs::read(&path).unwrap();
    let n = header_len(&bytes);
    let len = bytes.len();
    let cut_path = dir.path().join("cut.safetensors");
    for cut in [0, 1, 7, 8, 9, 8 + n / 2, 8 + n - 1, 8 + n, 8 + n + 1, 8 + n + 100, len / 2, len - 4, len - 1] {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let e = load_err(&cut_path);
        assert!(matches!(e, ModelFileError::Malformed { .. }), "cut at {cut}: {e}");
    }
    // One byte too many is just as wrong.
    let mut longer = bytes.clone();
    longer.push(0);
    std::fs::write(&cut_path, &longer).unwrap();
    assert!(matches!(load_err(&cut_path), ModelFileError::Malformed { .. }));
}

#[test]
fn every_changed_header_byte_is_detected() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = saved(dir.path(), false);
    let bytes = std::fs::read(&path).unwrap();
    let n = header_len(&bytes);
    let bad = dir.path().join("bad.safetensors");
    for pos in 0..8 + n {
        let mut b = bytes.clone();
        b[pos] ^= 0x01;
        std::fs::write(&bad, &b).unwrap();
        load_err(&bad);
        // A different change of the same byte.
        b[pos] = bytes[pos] ^ 0x20;
        std::fs::write(&bad, &b).unwrap();
        load_err(&bad);
    }
}

#[test]
fn changed_data_bytes_are_detected() {
    for f16_basis in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        let (_, path) = saved(dir.path(), f16_basis);
        let bytes = std::fs::read(&path).unwrap();
        let data_start = 8 + header_len(&bytes);
        let bad = dir.path().join("bad.safetensors");
        for pos in (data_start..bytes.len()).step_by(13).chain([data_start, bytes.len() - 1]) {
            let mut b = bytes.clone();
            b[pos] ^= 0x01; // the lowest bit of a byte: usually still a finite number
            std::fs::write(&bad, &b).unwrap();
            let e = load_err(&bad);
            assert!(
                matches!(
                    e,
                    ModelFileError::Checksum { .. } | ModelFileError::NonFinite { .. } | ModelFileError::Tensor { .. }
                ),
                "byte {pos}: {e}"
            );
        }
        // The basis's first byte is the low byte of a little-endian value: flipping its lowest bit keeps the value
        // finite, so only the checksum sees it.
        let mut b = bytes.clone();
        let first_basis_byte = bytes.len() - 60 * 12 * if f16_basis { 2 } else { 4 };
        b[first_basis_byte] ^= 0x01;
        std::fs::write(&bad, &b).unwrap();
        let e = load_err(&bad);
        assert!(e.to_string().contains("checksum mismatch: file is corrupt or was modified"), "{e}");
    }
}

#[test]
fn multi_chunk_basis_round_trips_and_every_chunk_is_checked() {
    // 128×128×3 texels × 12 f32 = 2.25 MiB: three checksum chunks.
    let dir = tempfile::tempdir().unwrap();
    let m = model_sized(128, 128, false, 11);
    let path = dir.path().join("big.safetensors");
    save_model(&m, &path, &meta()).unwrap();
    let loaded = load_ok(&path);
    assert!(loaded.basis_mapped);
    assert_same_model(&m, &loaded.model);
    let bytes = std::fs::read(&path).unwrap();
    let bad = dir.path().join("bad.safetensors");
    for back in [1 << 20, 4, 1] {
        let mut b = bytes.clone();
        let pos = b.len() - back;
        b[pos] ^= 0x01;
        std::fs::write(&bad, &b).unwrap();
        assert!(matches!(load_err(&bad), ModelFileError::Checksum { .. } | ModelFileError::NonFinite { .. }));
    }
}

#[test]
fn garbage_empty_and_missing_files_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.safetensors");
    std::fs::write(&p, b"").unwrap();
    assert!(matches!(load_err(&p), ModelFileError::Malformed { .. }));
    std::fs::write(&p, [0u8; 8]).unwrap();
    assert!(matches!(load_err(&p), ModelFileError::Malformed { .. }));
    std::fs::write(&p, b"this is not a model file at all, just some text").unwrap();
    assert!(matches!(load_err(&p), ModelFileError::Malformed { .. }));
    let mut rng = Rng(5);
    let noise: Vec<u8> = (0..4096).map(|_| (rng.next() * 127.0) as i8 as u8).collect();
    std::fs::write(&p, &noise).unwrap();
    assert!(matches!(load_err(&p), ModelFileError::Malformed { .. }));
    // A header length pointing far past the end.
    let mut huge = u64::MAX.to_le_bytes().to_vec();
    huge.extend_from_slice(b"{}");
    std::fs::write(&p, &huge).unwrap();
    assert!(matches!(load_err(&p), ModelFileError::Malformed { .. }));

    assert!(matches!(load_err(&dir.path().join("nope.safetensors")), ModelFileError::Io { .. }));
    assert!(matches!(load_err(dir.path()), ModelFileError::Io { .. }));
}

// ------------------------------------------------------------------------------------------------------------------
// Well-formed safetensors files that are not valid models, crafted with the safetensors crate
// ------------------------------------------------------------------------------------------------------------------

/// The tensors and metadata of a saved model, to modify and re-serialize.
struct Parts {
    tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    meta: HashMap<String, String>,
}

impl Parts {
    fn of(path: &Path) -> Self {
        let bytes = std::fs::read(path).unwrap();
        let (_, md) = SafeTensors::read_metadata(&bytes).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let tensors =
            st.iter().map(|(n, t)| (n.to_string(), t.dtype(), t.shape().to_vec(), t.data().to_vec())).collect();
        Self { tensors, meta: md.metadata().clone().unwrap() }
    }

    fn get(&mut self, name: &str) -> &mut (String, Dtype, Vec<usize>, Vec<u8>) {
        self.tensors.iter_mut().find(|t| t.0 == name).unwrap()
    }

    fn write(&self, path: &Path) {
        let views: Vec<(String, TensorView<'_>)> =
            self.tensors.iter().map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap())).collect();
        let bytes = safetensors::serialize(views, Some(self.meta.clone())).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
}

/// Saves a fresh model, applies `change` to its parts, writes them back and returns the load error.
fn crafted(change: impl FnOnce(&mut Parts)) -> ModelFileError {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = saved(dir.path(), false);
    let mut parts = Parts::of(&path);
    change(&mut parts);
    parts.write(&path);
    load_err(&path)
}

fn tensor_err(e: ModelFileError, want: &str) {
    match e {
        ModelFileError::Tensor { ref name, .. } if name == want => {}
        other => panic!("expected a tensor error about {want}, got {other}"),
    }
}

fn set_f64(bytes: &mut [u8], index: usize, v: f64) {
    bytes[index * 8..index * 8 + 8].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn rewriting_an_unchanged_model_with_safetensors_loads() {
    // The crafting machinery itself does not break files.
    let dir = tempfile::tempdir().unwrap();
    let (m, path) = saved(dir.path(), false);
    Parts::of(&path).write(&path);
    assert_same_model(&m, &load_ok(&path).model);
}

#[test]
fn missing_tensors_are_named() {
    for name in ["basis", "u.illum", "sigma.view", "directions.view"] {
        tensor_err(crafted(|p| p.tensors.retain(|t| t.0 != name)), name);
    }
}

#[test]
fn unexpected_tensors_are_rejected() {
    tensor_err(crafted(|p| p.tensors.push(("u.light".into(), Dtype::F64, vec![1], vec![0; 8]))), "u.light");
}

#[test]
fn wrong_dtypes_and_shapes_are_rejected() {
    // Basis as I32, and with its ranks swapped.
    tensor_err(crafted(|p| p.get("basis").1 = Dtype::I32), "basis");
    tensor_err(crafted(|p| p.get("basis").2 = vec![60, 4, 3]), "basis");
    tensor_err(crafted(|p| p.get("basis").2 = vec![60, 12]), "basis");
    // u flattened; u as [4, 5] leaves 5 singular values for 4 samples.
    tensor_err(crafted(|p| p.get("u.view").2 = vec![20]), "u.view");
    tensor_err(crafted(|p| p.get("u.view").2 = vec![4, 5]), "sigma.view");
    // Directions for the wrong number of samples; more singular values than samples.
    tensor_err(crafted(|p| p.get("directions.view").2 = vec![2, 5]), "directions.view");
    tensor_err(
        crafted(|p| {
            let s = p.get("sigma.illum");
            s.2 = vec![7];
            s.3.extend_from_slice(&0f64.to_le_bytes());
        }),
        "sigma.illum",
    );
    // u as F32 (same byte count as a [5, 8] F32 tensor).
    tensor_err(
        crafted(|p| {
            let u = p.get("u.view");
            u.1 = Dtype::F32;
            u.2 = vec![5, 8];
        }),
        "u.view",
    );
    // Image geometry that disagrees with the basis.
    tensor_err(crafted(|p| drop(p.meta.insert("width".into(), "6".into()))), "basis");
}

#[test]
fn format_tag_and_version_are_checked() {
    let e = crafted(|p| drop(p.meta.insert("format_version".into(), "2".into())));
    assert!(matches!(e, ModelFileError::UnsupportedVersion { ref found, .. } if found == "2"), "{e}");
    let e = crafted(|p| drop(p.meta.insert("format_version".into(), "one".into())));
    assert!(matches!(e, ModelFileError::UnsupportedVersion { .. }), "{e}");
    let e = crafted(|p| drop(p.meta.insert("format".into(), "something-else".into())));
    assert!(matches!(e, ModelFileError::NotAModel { .. }), "{e}");
    let e = crafted(|p| drop(p.meta.remove("format")));
    assert!(matches!(e, ModelFileError::NotAModel { .. }), "{e}");
    let e = crafted(|p| p.meta.clear());
    assert!(matches!(e, ModelFileError::NotAModel { .. }), "{e}");
}

#[test]
fn bad_metadata_entries_are_named() {
    let cases: [(&str, Option<&str>); 8] = [
        ("encoding", Some("unorm12")),
        ("linearized", Some("yes")),
        ("channels", Some("0")),
        ("height", Some("-4")),
        ("error_sq", Some("NaN")),
        ("iterations", Some("1.5")),
        ("modes", Some("illum,illum")),
        ("tool_version", None),
    ];
    for (key, value) in cases {
        let e = crafted(|p| match value {
            Some(v) => drop(p.meta.insert(key.into(), v.into())),
            None => drop(p.meta.remove(key)),
        });
        assert!(matches!(e, ModelFileError::Metadata { key: ref k, .. } if k == key), "{key}: {e}");
    }
}

#[test]
fn nan_in_the_basis_is_counted() {
    let e = crafted(|p| {
        let b = &mut p.get("basis").3;
        b[40..44].copy_from_slice(&f32::NAN.to_le_bytes());
        b[400..404].copy_from_slice(&f32::INFINITY.to_le_bytes());
        b[404..408].copy_from_slice(&f32::NEG_INFINITY.to_le_bytes());
    });
    match e {
        ModelFileError::NonFinite { ref name, count: 3, first: 10, .. } if name == "basis" => {
            assert!(e.to_string().contains("3 non-finite"), "{e}")
        }
        other => panic!("{other}"),
    }
}

#[test]
fn non_finite_or_out_of_range_f64_values_are_rejected() {
    let e = crafted(|p| set_f64(&mut p.get("u.illum").3, 4, f64::NAN));
    assert!(matches!(e, ModelFileError::NonFinite { ref name, count: 1, first: 4, .. } if name == "u.illum"), "{e}");
    let e = crafted(|p| set_f64(&mut p.get("sigma.view").3, 0, f64::INFINITY));
    assert!(matches!(e, ModelFileError::NonFinite { ref name, .. } if name == "sigma.view"), "{e}");
    let e = crafted(|p| set_f64(&mut p.get("directions.view").3, 1, f64::NAN));
    assert!(matches!(e, ModelFileError::NonFinite { ref name, .. } if name == "directions.view"), "{e}");
    // θ = 90° (row 2) and θ < 0 are not directions above the surface.
    tensor_err(crafted(|p| set_f64(&mut p.get("directions.illum").3, 4, 90.0)), "directions.illum");
    tensor_err(crafted(|p| set_f64(&mut p.get("directions.illum").3, 0, -1.0)), "directions.illum");
}

#[test]
fn checksum_is_required_and_checked() {
    let e = crafted(|p| drop(p.meta.remove("checksum")));
    assert!(matches!(e, ModelFileError::Metadata { ref key, .. } if key == "checksum"), "{e}");
    // A consistent, finite change the structural checks cannot see.
    let e = crafted(|p| set_f64(&mut p.get("sigma.view").3, 0, 1234.5));
    assert!(matches!(e, ModelFileError::Checksum { .. }), "{e}");
    let e = crafted(|p| drop(p.meta.insert("tool_version".into(), "tt 9.9.9".into())));
    assert!(matches!(e, ModelFileError::Checksum { .. }), "{e}");
    let e = crafted(|p| drop(p.meta.insert("x.new".into(), "1".into())));
    assert!(matches!(e, ModelFileError::Checksum { .. }), "{e}");
    let e = crafted(|p| {
        let c = p.meta["checksum"].to_uppercase();
        p.meta.insert("checksum".into(), c);
    });
    assert!(matches!(e, ModelFileError::Checksum { .. }), "{e}");
}

#[test]
fn mapped_f16_basis_renders_like_the_saved_one() {
    // The loaded (mapped) basis renders exactly like the in-memory one (eq. 8 through the core kernel).
    let dir = tempfile::tempdir().unwrap();
    let (m, path) = saved(dir.path(), true);
    let loaded = load_ok(&path).model;
    let render = |mm: &TensorTexture| {
        let mut out = vec![0f32; 60];
        tt_core::contract::contract(&mm.basis, &[&mm.modes[0].row_f32(5), &mm.modes[1].row_f32(3)], &mut out).unwrap();
        out.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    };
    assert_eq!(render(&m), render(&loaded));
    assert!(render(&m).iter().any(|&b| b != 0));
}

//! PCA models (one joint `illum*view` mode) in the model file: the round trip, the layout an independent reader
//! sees, and the typed errors of damaged joint-mode files (re-serialised by the `safetensors` crate itself).

use std::collections::HashMap;
use std::path::Path;

use nalgebra::DMatrix;
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use tt_core::{Basis, Direction, FactorMode, FitStats, ImageFormat, MergedMode, TensorTexture, ValueEncoding};
use tt_io::model_file::{load_model, save_model, ModelFileError, ModelMeta};

const LIGHTS: [(f64, f64); 2] = [(0.0, 0.0), (40.0, 90.0)];
const VIEWS: [(f64, f64); 3] = [(10.0, 0.0), (30.0, 120.0), (60.0, 240.0)];
const TEXELS: usize = 4 * 3;

fn dirs(d: &[(f64, f64)]) -> Vec<Direction> {
    d.iter().map(|&(t, p)| Direction::from_degrees(t, p).unwrap()).collect()
}

/// A PCA model of 2 × 3 samples with `k` basis images (orthonormal coefficient columns from a QR).
fn pca_model(k: usize) -> TensorTexture {
    let s = LIGHTS.len() * VIEWS.len();
    let a = DMatrix::from_fn(s, s, |i, j| ((i * 7 + j * 3) as f64 * 0.37).sin() + if i == j { 2.0 } else { 0.0 });
    let u = a.qr().q().columns(0, k).into_owned();
    let mode = FactorMode {
        name: "illum*view".into(),
        directions: vec![],
        u,
        sigma: (0..s).map(|i| 6.0 - i as f64).collect(),
        merges: vec![
            MergedMode { name: "illum".into(), directions: dirs(&LIGHTS) },
            MergedMode { name: "view".into(), directions: dirs(&VIEWS) },
        ],
    };
    let values: Vec<f32> = (0..TEXELS * k).map(|i| (i as f32 * 0.61).cos()).collect();
    TensorTexture {
        format: ImageFormat { width: 4, height: 3, channels: 1, encoding: ValueEncoding::Float, linearized: false },
        modes: vec![mode],
        basis: Basis::from_f32(TEXELS, vec![k], values).unwrap(),
        stats: FitStats { data_norm_sq: 10.0, error_sq: 0.5, error_bound_sq: 0.5, iterations: 0 },
    }
}

fn meta() -> ModelMeta {
    ModelMeta { tool_version: "test".into(), source: None, extra: vec![] }
}

#[test]
fn a_pca_model_round_trips_with_both_direction_lists() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pca.safetensors");
    let m = pca_model(4);
    save_model(&m, &path, &meta()).unwrap();
    let back = load_model(&path).unwrap().model;
    assert!(back.is_pca());
    let (a, b) = (&m.modes[0], &back.modes[0]);
    assert_eq!(
        (&a.name, &a.u, &a.sigma, &a.merges, &a.directions),
        (&b.name, &b.u, &b.sigma, &b.merges, &b.directions)
    );
    assert_eq!(m.basis.to_f32_vec(), back.basis.to_f32_vec());
    assert_eq!(back.basis.ranks(), &[4]);

    // What an independent reader sees: modes=illum*view, u.illum*view [6, 4], one directions tensor per merged mode.
    let bytes = std::fs::read(&path).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, md) = SafeTensors::read_metadata(&bytes).unwrap();
    assert_eq!(md.metadata().as_ref().unwrap()["modes"], "illum*view");
    let mut names: Vec<String> = st.names().into_iter().map(str::to_string).collect();
    names.sort();
    assert_eq!(names, ["basis", "directions.illum", "directions.view", "sigma.illum*view", "u.illum*view"]);
    assert_eq!(st.tensor("u.illum*view").unwrap().shape(), &[6, 4]);
    assert_eq!(st.tensor("directions.view").unwrap().shape(), &[3, 2]);
    assert_eq!(st.tensor("basis").unwrap().shape(), &[TEXELS, 4]);
    // Row il · n_view + iv of u, through the basis, is the sample (light il, view iv) (the README's Python).
    let b = back.basis.to_f32_vec();
    let row = b.chunks_exact(4).map(|t| t.iter().zip(a.u.row(4).iter()).map(|(&x, &c)| f64::from(x) * c).sum::<f64>());
    let mut core = vec![0f32; TEXELS];
    let w: Vec<f32> = a.u.row(a.row_of(&[1, 1]).unwrap()).iter().map(|&x| x as f32).collect();
    tt_core::contract::contract_weights(&back.basis, &w, &mut core).unwrap();
    for (x, y) in row.zip(core) {
        assert!((x - f64::from(y)).abs() < 1e-5);
    }
}

/// Re-serialises `path` with `edit` applied to its tensors (name → (dtype, shape, bytes)), keeping the metadata
/// (and so the now stale checksum, which loading checks only after the shapes).
fn rewrite(path: &Path, edit: impl FnOnce(&mut HashMap<String, (Dtype, Vec<usize>, Vec<u8>)>)) {
    let bytes = std::fs::read(path).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, md) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut t: HashMap<String, (Dtype, Vec<usize>, Vec<u8>)> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n.to_string(), (v.dtype(), v.shape().to_vec(), v.data().to_vec())))
        .collect();
    edit(&mut t);
    let views: Vec<(String, TensorView<'_>)> =
        t.iter().map(|(n, (d, s, b))| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap())).collect();
    let out = safetensors::serialize(views, md.metadata().clone()).unwrap();
    std::fs::write(path, out).unwrap();
}

fn f64_bytes(v: impl IntoIterator<Item = f64>) -> Vec<u8> {
    v.into_iter().flat_map(f64::to_le_bytes).collect()
}

fn tensor_error(path: &Path) -> (String, String) {
    match load_model(path) {
        Err(ModelFileError::Tensor { path: p, name, detail }) => {
            assert_eq!(p, path);
            (name, detail)
        }
        Err(e) => panic!("expected a tensor error, got {e}"),
        Ok(_) => panic!("a damaged joint-mode file loaded"),
    }
}

#[test]
fn damaged_joint_mode_files_give_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pca.safetensors");
    let save = || save_model(&pca_model(6), &path, &meta()).unwrap();

    // K > samples: 8 coefficient columns (and basis images) for 6 samples.
    save();
    rewrite(&path, |t| {
        t.insert("u.illum*view".into(), (Dtype::F64, vec![6, 8], f64_bytes((0..48).map(|i| i as f64))));
        t.insert("basis".into(), (Dtype::F32, vec![TEXELS, 8], vec![0u8; TEXELS * 8 * 4]));
    });
    let (name, detail) = tensor_error(&path);
    assert_eq!(name, "u.illum*view");
    assert!(detail.contains("rank 8 exceeds its 6 samples"), "{detail}");

    // Coefficient rows that are not 2 lights × 3 views.
    save();
    rewrite(&path, |t| {
        t.insert("u.illum*view".into(), (Dtype::F64, vec![5, 4], f64_bytes((0..20).map(|i| i as f64))));
        t.insert("sigma.illum*view".into(), (Dtype::F64, vec![5], f64_bytes((0..5).map(|i| 5.0 - i as f64))));
        t.insert("basis".into(), (Dtype::F32, vec![TEXELS, 4], vec![0u8; TEXELS * 4 * 4]));
    });
    let (name, detail) = tensor_error(&path);
    assert_eq!(name, "u.illum*view");
    assert!(detail.contains("5 rows") && detail.contains("2 × 3 = 6"), "{detail}");

    // A merged mode's directions missing.
    save();
    rewrite(&path, |t| {
        t.remove("directions.view");
    });
    let (name, detail) = tensor_error(&path);
    assert_eq!((name.as_str(), detail.as_str()), ("directions.view", "missing"));

    // A joint mode's own direction list is not part of the format.
    save();
    rewrite(&path, |t| {
        t.insert("directions.illum*view".into(), (Dtype::F64, vec![6, 2], f64_bytes((0..12).map(|_| 10.0))));
    });
    let (name, detail) = tensor_error(&path);
    assert_eq!(name, "directions.illum*view");
    assert!(detail.contains("unexpected"), "{detail}");

    // The untouched file loads (the edits above are what fails).
    save();
    rewrite(&path, |_| {});
    assert!(load_model(&path).unwrap().model.is_pca());
}

#[test]
fn inconsistent_joint_modes_are_refused_when_saving() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.safetensors");
    let mut m = pca_model(3);
    m.modes[0].name = "view*illum".into();
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Model { .. })));
    let mut m = pca_model(3);
    m.modes[0].merges[1].directions.pop();
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Model { .. })));
    let mut m = pca_model(3);
    m.modes[0].merges.pop();
    m.modes[0].name = "illum".into();
    assert!(matches!(save_model(&m, &path, &meta()), Err(ModelFileError::Model { .. })));
    assert!(!path.exists());
}

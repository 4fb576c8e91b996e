//! Model files written before the XXH64 and layout code moved (by `save_model` at commit 64e27d8, with its own
//! XXH64) still load and validate, and saving the same model today writes the same file.
//!
//! `tests/data/golden-f32.safetensors` and `golden-f16.safetensors` hold [`fixture`] saved with [`fixture_meta`].
//! The golden files' metadata entries were written in hash-map order and their header padded to 8 bytes only;
//! today's header sorts the entries and is padded with spaces to a room fixed by the tensors (so a streamed fit
//! can rewrite it in place, issue 17). So "the same file" means: the same header as parsed (every metadata entry,
//! the checksum included, and every tensor entry) and the same data bytes, with only the header's padding longer.

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use safetensors::SafeTensors;
use tt_core::{Basis, Direction, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
use tt_io::model_file::{load_model, save_model, ModelMeta};

/// The checksums stored in the golden files (XXH64 over the checksum input of the model file docs).
const CHECKSUM_F32: &str = "1fd02c9d742339ae";
const CHECKSUM_F16: &str = "db3294de1f092c5a";

fn golden(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("data").join(name)
}

/// A 3×2 RGB model, ranks 2 (illum) and 3 (view), every value given by a formula.
fn fixture(f16_basis: bool) -> TensorTexture {
    let mode = |name: &str, dirs: &[(f64, f64)], rank: usize| {
        let samples = dirs.len();
        FactorMode {
            name: name.into(),
            directions: dirs.iter().map(|&(t, p)| Direction::from_degrees(t, p).unwrap()).collect(),
            u: DMatrix::from_fn(samples, rank, |i, j| ((i * 7 + j * 3) as f64 * 0.37).sin()),
            sigma: (0..samples).map(|i| 10.0 / (i + 1) as f64).collect(),
            merges: vec![],
        }
    };
    let format = ImageFormat { width: 3, height: 2, channels: 3, encoding: ValueEncoding::Unorm16, linearized: true };
    let modes = vec![
        mode("illum", &[(0.0, 0.0), (30.0, 0.0), (60.0, 120.0)], 2),
        mode("view", &[(0.0, 0.0), (15.0, 90.0), (45.0, 180.0), (82.5, 7.5)], 3),
    ];
    let texels = format.texels();
    let values: Vec<f32> = (0..texels * 6).map(|k| ((k as f32) * 0.731).cos() * 0.5).collect();
    let basis = Basis::from_f32(texels, vec![2, 3], values).unwrap();
    let basis = if f16_basis { basis.to_f16() } else { basis };
    let stats = FitStats { data_norm_sq: 98.765_432_1, error_sq: 0.1 + 0.2, error_bound_sq: 1e-300, iterations: 4 };
    TensorTexture { format, modes, basis, stats }
}

fn fixture_meta() -> ModelMeta {
    ModelMeta {
        tool_version: "tt 0.1.0".into(),
        source: Some("golden \"fixture\" é".into()),
        extra: vec![("fit_seconds".into(), "1.25".into()), ("rms".into(), "0.001".into())],
    }
}

/// Length, parsed header (metadata and tensor entries) and data bytes of a safetensors file.
#[derive(Debug, PartialEq)]
struct Parts {
    len: usize,
    metadata: Vec<(String, String)>,
    tensors: Vec<String>,
    data: Vec<u8>,
}

fn parts(bytes: &[u8]) -> Parts {
    let (n, meta) = SafeTensors::read_metadata(bytes).unwrap();
    let mut metadata: Vec<(String, String)> = meta.metadata().clone().unwrap_or_default().into_iter().collect();
    metadata.sort();
    let mut tensors: Vec<String> = meta.tensors().iter().map(|(k, v)| format!("{k}: {v:?}")).collect();
    tensors.sort();
    Parts { len: bytes.len(), metadata, tensors, data: bytes[8 + n..].to_vec() }
}

fn check(name: &str, f16_basis: bool, checksum: &str) {
    let path = golden(name);
    let loaded = load_model(&path).unwrap();
    let want = fixture(f16_basis);
    assert_eq!(loaded.model.format, want.format);
    assert_eq!(loaded.model.stats, want.stats);
    assert_eq!(loaded.meta, fixture_meta());
    for (a, b) in loaded.model.modes.iter().zip(&want.modes) {
        assert_eq!((&a.name, &a.u, &a.sigma, &a.directions), (&b.name, &b.u, &b.sigma, &b.directions));
    }

    let old = std::fs::read(&path).unwrap();
    let old_parts = parts(&old);
    let stored = old_parts.metadata.iter().find(|(k, _)| k == "checksum").map(|(_, v)| v.as_str());
    assert_eq!(stored, Some(checksum));

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join(name);
    save_model(&want, &out, &fixture_meta()).unwrap();
    let new = std::fs::read(&out).unwrap();
    let new_parts = parts(&new);
    assert_eq!(Parts { len: old_parts.len, ..new_parts }, old_parts);
    // The header grew by spaces alone.
    let (n_old, n_new) = (old.len() - old_parts.data.len(), new.len() - old_parts.data.len());
    assert!(n_new > n_old);
    assert!(new[8..n_new].ends_with(&vec![b' '; n_new - n_old]), "the header is padded with spaces");
}

#[test]
fn golden_f32_file_loads_and_is_written_again() {
    check("golden-f32.safetensors", false, CHECKSUM_F32);
}

#[test]
fn golden_f16_file_loads_and_is_written_again() {
    check("golden-f16.safetensors", true, CHECKSUM_F16);
}

//! The model file written as its basis is computed ([`ModelWriter`] fed by
//! [`tt_core::basis::tensortextures_basis_into`]): byte for byte what `save_model` writes for the same model, a
//! valid safetensors file that passes the checksum check, and nothing left behind when a read fails part-way.

use std::path::Path;

use nalgebra::DMatrix;
use tt_core::basis::tensortextures_basis_into;
use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::source::{BlockSource, TexelBlocks};
use tt_core::{BasisSink, DataTensor, Direction, ImageFormat, Ranks, Source, TensorTexture, TtError, ValueEncoding};
use tt_io::model_file::{load_model, save_model, BasisPrecision, ModelHead, ModelMeta, ModelWriter};

/// A deterministic pseudo-random value in [-1, 1).
fn rnd(k: usize) -> f32 {
    let x = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

/// 150 × 40 × 3 = 18000 texels under 7 lights × 9 views: at ranks 5 × 6 a 2.16 MB f32 basis (three 1 MiB
/// checksum chunks, the last partial) and a 1.08 MB f16 one (two).
fn data() -> (DataTensor, ImageFormat) {
    let (w, h, c) = (150, 40, 3);
    let t = w * h * c;
    let dims = [7usize, 9];
    // A few separable components plus noise, so the truncation has structure and an error.
    let mut v = vec![0f32; t * 63];
    for f in 0..63 {
        let (l, vw) = (f / 9, f % 9);
        for x in 0..t {
            let s = (0..4)
                .map(|k| rnd(x * 4 + k) * rnd(100_000 + l * 4 + k) * rnd(200_000 + vw * 4 + k) / (k + 1) as f32)
                .sum::<f32>();
            v[f * t + x] = s + 0.01 * rnd(300_000 + f * t + x);
        }
    }
    let d = DataTensor::from_vec(v, t, &dims).unwrap();
    (d, ImageFormat { width: w, height: h, channels: c, encoding: ValueEncoding::Float, linearized: false })
}

fn directions(n: usize, phase: f64) -> Vec<Direction> {
    (0..n).map(|k| Direction::new((5.0 + 8.0 * k as f64).to_radians(), phase + k as f64).unwrap()).collect()
}

/// The in-memory fit of `d` at 5 × 6, as a model.
fn model(d: &DataTensor, format: ImageFormat) -> TensorTexture {
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 5), (VIEW, 6)]), ..Default::default() };
    let f = fit(d, &[ILLUM, VIEW], &opts).unwrap();
    f.into_model(format, vec![(ILLUM.into(), directions(7, 0.1)), (VIEW.into(), directions(9, -2.0))]).unwrap()
}

fn meta() -> ModelMeta {
    ModelMeta {
        tool_version: "test 1".into(),
        source: Some("somewhere/δ".into()),
        extra: vec![("ignored_files".into(), "0".into())],
    }
}

/// The sink of the tests: the writer, and a count of the pieces it took.
struct Sink<'a>(&'a mut ModelWriter, usize);

impl BasisSink for Sink<'_> {
    fn write(&mut self, _t0: usize, values: &[f32]) -> tt_core::Result<()> {
        self.1 += 1;
        self.0.write_f32(values).map_err(|e| TtError::Read { what: "model".into(), detail: e.to_string() })
    }
}

/// Writes `m`'s head, then the basis of `src` under `m`'s mode matrices streamed in pieces of about `piece`
/// bytes; `late` extras at the end. Returns the number of pieces.
fn stream(
    src: Source<'_>,
    m: &TensorTexture,
    precision: BasisPrecision,
    out: &Path,
    meta: &ModelMeta,
    late: &[(String, String)],
    piece: usize,
) -> Result<usize, String> {
    let head = ModelHead { format: m.format, modes: &m.modes, stats: m.stats, precision };
    let mut w = ModelWriter::create(out, &head, meta).map_err(|e| e.to_string())?;
    let u: Vec<DMatrix<f64>> = m.modes.iter().map(|f| f.u.clone()).collect();
    let mut sink = Sink(&mut w, 0);
    tensortextures_basis_into(src, &u, &mut sink, piece).map_err(|e| e.to_string())?;
    let pieces = sink.1;
    w.finish(late).map_err(|e| e.to_string())?;
    Ok(pieces)
}

#[test]
fn streamed_file_equals_save_model_byte_for_byte() {
    let (d, format) = data();
    let m = model(&d, format);
    let dir = tempfile::tempdir().unwrap();
    for (precision, m) in [
        (BasisPrecision::F32, m.clone()),
        (BasisPrecision::F16, {
            let mut h = m.clone();
            h.basis = h.basis.to_f16();
            h
        }),
    ] {
        let a = dir.path().join("saved.safetensors");
        save_model(&m, &a, &meta()).unwrap();
        // The streamed writer learns one extra only at the end (as a fit learns its time); the file is the same.
        let mut early = meta();
        let late = vec![early.extra.pop().unwrap()];
        // Pieces of a few chunks of texels, not aligned with the 1 MiB checksum chunks; the last one partial.
        for piece in [100_000, 1 << 20, 1 << 30] {
            let b = dir.path().join("streamed.safetensors");
            let pieces = stream(Source::Data(&d), &m, precision, &b, &early, &late, piece).unwrap();
            if piece == 100_000 {
                assert!(pieces > 10, "{pieces} pieces");
            }
            let (x, y) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
            assert_eq!(x.len(), y.len(), "{precision:?}, pieces of {piece} bytes: file sizes");
            let first = x.iter().zip(&y).position(|(p, q)| p != q);
            assert_eq!(first, None, "{precision:?}, pieces of {piece} bytes: the files differ from byte {first:?}");
        }
    }
}

#[test]
fn streamed_file_is_safetensors_and_passes_the_checksum() {
    let (d, format) = data();
    let m = model(&d, format);
    let dir = tempfile::tempdir().unwrap();
    let b = dir.path().join("streamed.safetensors");
    stream(Source::Data(&d), &m, BasisPrecision::F32, &b, &meta(), &[("fit_seconds".into(), "1.5".into())], 77_777)
        .unwrap();
    // The independent reader: the header (padded with spaces) parses, and the basis is the in-memory one.
    let bytes = std::fs::read(&b).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let t = st.tensor("basis").unwrap();
    assert_eq!(t.shape(), &[18000, 5, 6]);
    let stored: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    assert_eq!(stored, m.basis.to_f32_vec());
    let (_, md) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    assert_eq!(md.metadata().as_ref().unwrap().get("x.fit_seconds").map(String::as_str), Some("1.5"));
    // The project's reader: every check, the checksum included.
    let lm = load_model(&b).unwrap();
    assert_eq!(lm.model.basis.to_f32_vec(), m.basis.to_f32_vec());
    assert!(lm.meta.extra.contains(&("fit_seconds".into(), "1.5".into())));
    // A flipped bit in the last (partial) checksum chunk is caught.
    let mut bad = bytes.clone();
    let n = bad.len();
    bad[n - 3] ^= 0x10;
    let c = dir.path().join("flipped.safetensors");
    std::fs::write(&c, bad).unwrap();
    let e = load_model(&c).unwrap_err().to_string();
    assert!(e.contains("checksum"), "{e}");
}

/// The data tensor's blocks, failing from texel `fail_at` on.
struct Failing<'a>(&'a DataTensor, usize);

impl TexelBlocks for Failing<'_> {
    fn texels(&self) -> usize {
        self.0.texels()
    }
    fn factor_dims(&self) -> &[usize] {
        self.0.factor_dims()
    }
    fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        if t1 > self.1 {
            return Err(TtError::Read { what: "failing.btf".into(), detail: "disk on fire".into() });
        }
        let (t, c) = (self.0.texels(), t1 - t0);
        for (f, row) in out.chunks_exact_mut(c).enumerate() {
            row.copy_from_slice(&self.0.as_slice()[f * t + t0..f * t + t1]);
        }
        Ok(())
    }
}

#[test]
fn a_read_error_part_way_leaves_no_file() {
    let (d, format) = data();
    let m = model(&d, format);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.safetensors");
    // The same blocks through the block source give the same file (the streamed fit's path) ...
    let ok = Failing(&d, usize::MAX);
    let bs = BlockSource::new(&ok);
    stream(Source::Blocks(&bs), &m, BasisPrecision::F32, &out, &meta(), &[], 100_000).unwrap();
    let a = dir.path().join("saved.safetensors");
    save_model(&m, &a, &meta()).unwrap();
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&a).unwrap(), "block source vs save_model");
    std::fs::remove_file(&out).unwrap();
    std::fs::remove_file(&a).unwrap();
    // ... and a read failing half-way returns its error, with no file at the output and no temporary beside it.
    let bad = Failing(&d, 9000);
    let bs = BlockSource::new(&bad);
    let e = stream(Source::Blocks(&bs), &m, BasisPrecision::F32, &out, &meta(), &[], 100_000).unwrap_err();
    assert!(e.contains("disk on fire"), "{e}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn an_incomplete_or_overfull_basis_is_refused_and_leaves_no_file() {
    let (d, format) = data();
    let m = model(&d, format);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.safetensors");
    let head = ModelHead { format: m.format, modes: &m.modes, stats: m.stats, precision: BasisPrecision::F32 };
    let vals = m.basis.to_f32_vec();
    // One texel short.
    let mut w = ModelWriter::create(&out, &head, &meta()).unwrap();
    w.write_f32(&vals[..vals.len() - 30]).unwrap();
    let e = w.finish(&[]).unwrap_err().to_string();
    assert!(e.contains("bytes"), "{e}");
    // One value too many.
    let mut w = ModelWriter::create(&out, &head, &meta()).unwrap();
    w.write_f32(&vals).unwrap();
    assert!(w.write_f32(&[0.0]).is_err());
    drop(w);
    // A NaN, with its index.
    let mut w = ModelWriter::create(&out, &head, &meta()).unwrap();
    let mut v = vals.clone();
    v[300_001] = f32::NAN;
    w.write_f32(&v[..300_000]).unwrap();
    w.write_f32(&v[300_000..]).unwrap();
    let e = w.finish(&[]).unwrap_err();
    assert!(matches!(e, tt_io::model_file::ModelFileError::NonFinite { count: 1, first: 300_001, .. }), "{e}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

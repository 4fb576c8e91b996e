//! `fit_btf` writes the basis into the model file as it computes it: the saved model equals the in-memory fit of
//! the decoded data (rel. error to 1e-6, mode matrices to 1e-5 up to sign, the basis up to those signs), in f32
//! and f16.

#[path = "../../tt-io/tests/common/btf_writer.rs"]
mod btf_writer;

use btf_writer::random_dfmf;
use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::Ranks;
use tt_io::btf::BtfFile;
use tt_io::model_file::load_model;
use tt_report::btf::fit_btf;
use tt_report::fit::FitJob;
use tt_report::progress::NoProgress;

/// A 5-view × 6-light DFMF file of 80 × 60 RGB texels (14400 texels: several blocks of every pass), half floats.
fn dfmf() -> Vec<u8> {
    random_dfmf([5, 6, 80, 60, 4], 11, 1.0, 0.2)
}

#[test]
fn streamed_btf_fit_equals_the_in_memory_fit() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("mat.btf");
    std::fs::write(&f, dfmf()).unwrap();
    let out = dir.path().join("m.safetensors");
    for f16 in [false, true] {
        let mut job = FitJob::new(&f, &out);
        job.ranks = vec![(ILLUM.into(), 4), (VIEW.into(), 3)];
        job.f16 = f16;
        let s = fit_btf(&job, &NoProgress).unwrap();
        assert!(
            s.data_path.as_deref().unwrap_or("").contains("written to the model file as computed"),
            "{:?}",
            s.data_path
        );
        let got = load_model(&out).unwrap().model;

        let d = BtfFile::open(&f).unwrap().to_tensor().unwrap();
        let opts = FitOptions { ranks: Ranks::from([(ILLUM, 4), (VIEW, 3)]), ..Default::default() };
        let mem = fit(&d, &[ILLUM, VIEW], &opts).unwrap();
        assert!(mem.stats.rel_error() > 1e-3, "the test needs a truncation error");
        assert!((got.stats.rel_error() - mem.stats.rel_error()).abs() < 1e-6);
        let mut signs = Vec::new();
        for (m, b) in got.modes.iter().zip(&mem.u) {
            let a = &m.u;
            let mut s = Vec::new();
            for c in 0..a.ncols() {
                let sign = if a.column(c).dot(&b.column(c)) < 0.0 { -1.0 } else { 1.0 };
                let diff = (a.column(c) * sign - b.column(c)).amax();
                assert!(diff < 1e-5, "{} column {c}: {diff:e}", m.name);
                s.push(sign);
            }
            signs.push(s);
        }
        // The basis, with the columns' signs: T[t, i, v] flips with illum column i and view column v.
        let (x, y) = (got.basis.to_f32_vec(), mem.basis.to_f32_vec());
        let scale = y.iter().fold(0f32, |a, v| a.max(v.abs()));
        let tol = if f16 { 2e-3 } else { 1e-4 } * scale;
        for (k, (p, q)) in x.iter().zip(&y).enumerate() {
            let (i, v) = ((k / 3) % 4, k % 3);
            let s = (signs[0][i] * signs[1][v]) as f32;
            assert!((p * s - q).abs() <= tol, "basis value {k}: {p} against {q}");
        }
    }
}

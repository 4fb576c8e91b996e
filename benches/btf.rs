//! The streamed `.btf` fit against the in-memory fit of the same data decoded, in the same run (issue 17).
//!
//! A 37-view × 21-light DFMF file of 128² RGB texels (C = 16 per channel, half floats), written by the tests'
//! independent writer. `in_memory_decoded`: the file decoded whole into the data tensor (timed), the fit, and
//! `save_model`. `streamed`: the fit reading the file block by block (decoding each block in every pass), the
//! basis written into the model file as it is computed ([`ModelWriter`]). Both fit at 11 × 27 with HOOI fixed to
//! 3 sweeps and write the model file to the same temporary folder. Report the ratio of the medians
//! (`target/criterion/btf_fit/*/new/estimates.json`).

#[path = "../crates/tt-io/tests/common/btf_writer.rs"]
mod btf_writer;
mod support;

use std::path::Path;

use btf_writer::random_dfmf;
use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use nalgebra::DMatrix;
use tt_core::basis::tensortextures_basis_into;
use tt_core::fit::{decompose_source, fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::source::BlockSource;
use tt_core::{Ranks, Source};
use tt_io::btf::BtfFile;
use tt_io::model_file::{save_model, BasisPrecision, ModelHead, ModelWriter};

fn dfmf() -> Vec<u8> {
    random_dfmf([37, 21, 128, 128, 16], 5, 0.1, 1.2 / 37.0)
}

fn in_memory(file: &Path, opts: &FitOptions, out: &Path) {
    let f = BtfFile::open(file).expect("opens");
    let info = f.info().clone();
    let d = f.to_tensor().expect("decodes");
    let fit = fit(&d, &[ILLUM, VIEW], opts).expect("fit");
    let m = fit.into_model(info.image_format(), vec![(ILLUM.into(), info.lights), (VIEW.into(), info.views)]);
    save_model(&m.expect("model"), out, &support::bench_meta()).expect("saved");
}

fn streamed(file: &Path, opts: &FitOptions, out: &Path) {
    let f = BtfFile::open(file).expect("opens");
    let info = f.info().clone();
    let bs = BlockSource::new(&f);
    let src = Source::Blocks(&bs);
    let d = decompose_source(src, &[ILLUM, VIEW], opts, &|_| {}).expect("decomposition");
    let u: Vec<DMatrix<f64>> = d.u.clone();
    let stats = d.stats;
    let modes = d.into_modes(vec![(ILLUM.into(), info.lights.clone()), (VIEW.into(), info.views.clone())]);
    let modes = modes.expect("modes");
    let head = ModelHead { format: info.image_format(), modes: &modes, stats, precision: BasisPrecision::F32 };
    let mut w = ModelWriter::create(out, &head, &support::bench_meta()).expect("writer");
    tensortextures_basis_into(src, &u, &mut support::ModelSink(&mut w), 64 << 20).expect("basis");
    w.finish(&[]).expect("saved");
}

fn benches(c: &mut Criterion) {
    let tmp = tempfile::tempdir().expect("temporary folder");
    let file = tmp.path().join("mat.btf");
    std::fs::write(&file, dfmf()).expect("written");
    let out = tmp.path().join("m.safetensors");
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 11), (VIEW, 27)]), max_iter: 3, tol: 0.0 };
    let mut g = c.benchmark_group("btf_fit");
    g.sampling_mode(SamplingMode::Flat).sample_size(10).measurement_time(std::time::Duration::from_secs(20));
    g.bench_function("in_memory_decoded", |b| b.iter(|| in_memory(&file, &opts, &out)));
    g.bench_function("streamed", |b| b.iter(|| streamed(&file, &opts, &out)));
    g.finish();
}

criterion_group!(btf, benches);
criterion_main!(btf);

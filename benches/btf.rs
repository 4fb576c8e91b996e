//! Fitting a `.btf` file three ways, in the same run: from the file's own factors (`factor_space`, colour model 0:
//! Grams and HOOI on the whitened factors, the basis one GEMM per channel), decoding every block in every pass
//! (`decoded`, the path colour model 11 must take), and decoded whole into memory first (`in_memory_decoded`).
//!
//! The file is a `tt synth` coins material rendered at 37 views × 21 lights, 128² RGB, and factorised per channel
//! at C = 16 as Bonn's encoder does (`benches/support/material.rs`), colour model 0; `decoded_cm11` is the same
//! material stored with colour model 11. Each fits at 11 × 27 with HOOI fixed to 3 sweeps and writes its model file
//! to the same temporary folder. Report the ratios of the medians (`target/criterion/btf_fit/*/new/estimates.json`).

#[path = "../crates/tt-io/tests/common/btf_writer.rs"]
mod btf_writer;
#[path = "support/material.rs"]
mod material;
mod support;

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use nalgebra::DMatrix;
use tt_core::basis::tensortextures_basis_into;
use tt_core::fit::{decompose_source, fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::source::BlockSource;
use tt_core::{FactoredSource, Ranks, Source};
use tt_io::btf::BtfFile;
use tt_io::model_file::{save_model, BasisPrecision, ModelHead, ModelWriter};
use tt_synth::dfmf::ColourModel;
use tt_synth::Preset;

fn in_memory(file: &Path, opts: &FitOptions, out: &Path) {
    let f = BtfFile::open(file).expect("opens");
    let info = f.info().clone();
    let d = f.to_tensor().expect("decodes");
    let fit = fit(&d, &[ILLUM, VIEW], opts).expect("fit");
    let m = fit.into_model(info.image_format(), vec![(ILLUM.into(), info.lights), (VIEW.into(), info.views)]);
    save_model(&m.expect("model"), out, &support::bench_meta()).expect("saved");
}

/// The streamed fit of `src`, its basis written into the model file as it is computed.
fn to_file(src: Source<'_>, f: &BtfFile, opts: &FitOptions, out: &Path) {
    let info = f.info();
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

fn decoded(file: &Path, opts: &FitOptions, out: &Path) {
    let f = BtfFile::open(file).expect("opens");
    let bs = BlockSource::new(&f);
    to_file(Source::Blocks(&bs), &f, opts, out);
}

fn factor_space(file: &Path, opts: &FitOptions, out: &Path) {
    let f = BtfFile::open(file).expect("opens");
    let factors = f.factors().expect("colour model 0");
    let fs = FactoredSource::new(&factors).expect("factors");
    to_file(Source::Factored(&fs), &f, opts, out);
}

fn benches(c: &mut Criterion) {
    let tmp = tempfile::tempdir().expect("temporary folder");
    let (cm0, cm11) = (tmp.path().join("cm0.btf"), tmp.path().join("cm11.btf"));
    for (path, model) in [(&cm0, ColourModel::Rgb), (&cm11, ColourModel::LogYuv)] {
        let bytes = material::material_dfmf(Preset::Coins, model, [37, 21, 128, 16], &|_, _| {});
        std::fs::write(path, bytes).expect("written");
    }
    let out = tmp.path().join("m.safetensors");
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 11), (VIEW, 27)]), max_iter: 3, tol: 0.0 };
    let mut g = c.benchmark_group("btf_fit");
    g.sampling_mode(SamplingMode::Flat).sample_size(10).measurement_time(std::time::Duration::from_secs(20));
    g.bench_function("factor_space", |b| b.iter(|| factor_space(&cm0, &opts, &out)));
    g.bench_function("decoded", |b| b.iter(|| decoded(&cm0, &opts, &out)));
    g.bench_function("decoded_cm11", |b| b.iter(|| decoded(&cm11, &opts, &out)));
    g.bench_function("in_memory_decoded", |b| b.iter(|| in_memory(&cm0, &opts, &out)));
    g.finish();
}

criterion_group!(btf, benches);
criterion_main!(btf);

//! The basis (eq. 7) and the model file, the last stage of `tt fit`: computed whole and then saved (`held`, what
//! the in-memory fit did before 22 Dec) against written piece by piece while the next piece is computed
//! (`streamed`, `tensortextures_basis_into` a `ModelWriter`, what every fit does now), in the same run.
//!
//! The data is the cache bench's: a low-rank + noise tensor of `TT_SAVE_BENCH_TEXELS` texels (default 196608, the
//! Bonn shape: a 5.2 GB tensor, a 1.3 GB basis) under 81 × 81 directions, at ranks 27 × 61. A smaller basis fits
//! in the page cache's dirty pages and never waits for the disk, which is the case this stage is built for. The
//! mode matrices come from one fit before the timed runs. The model goes to `CARGO_TARGET_TMPDIR` (the build's
//! disk) and is synced, as `tt fit` syncs it, so both arms include the disk. `cargo bench --bench save`; take the
//! ratio of the medians in `target/criterion/save/<bench>/new/estimates.json`.
mod support;

use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, SamplingMode};
use nalgebra::DMatrix;
use tt_core::basis::{tensortextures_basis, tensortextures_basis_into};
use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{ImageFormat, Ranks, Source, TensorTexture, ValueEncoding};
use tt_io::model_file::{save_model, BasisPrecision, ModelHead, ModelWriter};

fn streamed(d: &tt_core::DataTensor, m: &TensorTexture, u: &[DMatrix<f64>], out: &Path, piece: usize) {
    let head = ModelHead { format: m.format, modes: &m.modes, stats: m.stats, precision: BasisPrecision::F32 };
    let mut w = ModelWriter::create(out, &head, &support::bench_meta()).expect("model file");
    tensortextures_basis_into(Source::Data(d), u, &mut support::ModelSink(&mut w), piece).expect("basis");
    w.finish(&[]).expect("saved");
}

fn bench_save(c: &mut Criterion) {
    let texels: usize = std::env::var("TT_SAVE_BENCH_TEXELS").ok().and_then(|s| s.parse().ok()).unwrap_or(196_608);
    let d = support::low_rank_tensor(texels, 81, 81);
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 27), (VIEW, 61)]), max_iter: 1, tol: 0.0 };
    let format =
        ImageFormat { width: texels, height: 1, channels: 1, encoding: ValueEncoding::Float, linearized: false };
    let dirs = |n: usize| -> Vec<tt_core::Direction> {
        (0..n)
            .map(|k| tt_core::Direction::new((k as f64 / n as f64).to_radians() * 80.0, 0.1 * k as f64).unwrap())
            .collect()
    };
    let m = fit(&d, &[ILLUM, VIEW], &opts)
        .expect("fit")
        .into_model(format, vec![(ILLUM.into(), dirs(81)), (VIEW.into(), dirs(81))])
        .expect("model");
    let u: Vec<DMatrix<f64>> = m.modes.iter().map(|f| f.u.clone()).collect();
    // The fit's pieces (256 MiB at most) scaled with the texels, so the basis goes in as many pieces as the Bonn
    // fit's (196608 texels) does.
    let piece = ((256usize << 20) as f64 * texels as f64 / 196_608.0) as usize;
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).expect("a folder on the build's disk");
    let out = dir.path().join("m.safetensors");
    let mut g = c.benchmark_group("save");
    g.sampling_mode(SamplingMode::Flat).sample_size(10).warm_up_time(Duration::from_secs(1));
    g.measurement_time(Duration::from_secs(15));
    g.bench_function("held", |b| {
        // The model's clone is made before the timing, and its old basis dropped after it.
        b.iter_batched(
            || m.clone(),
            |mut held| {
                let old =
                    std::mem::replace(&mut held.basis, tensortextures_basis(Source::Data(&d), &u).expect("basis"));
                save_model(&held, &out, &support::bench_meta()).expect("saved");
                (held, old)
            },
            BatchSize::PerIteration,
        )
    });
    g.bench_function("streamed", |b| {
        b.iter_batched(|| (), |()| streamed(&d, &m, &u, &out, piece), BatchSize::PerIteration)
    });
    g.finish();
}

criterion_group!(benches, bench_save);
criterion_main!(benches);

//! The streamed fit from the on-disk texel cache (`tt_io::dataset::cache`) against the in-memory fit of the same
//! data, in the same run (issue 17: target ≤ 1.3×).
//!
//! The data is a low-rank + noise tensor of the Bonn shape's directions (81 × 81) and `TT_CACHE_BENCH_TEXELS`
//! texels (default 24576, an eighth of the Bonn shape's 196608, so that both fits fit this 2-core development
//! machine many times over; 196608 needs a 5.2 GB tensor and 2.1 times that for the in-memory fit). Both fits run at
//! ranks 27 × 61 with exactly 3 HOOI sweeps (`tol` 0), so their work is the same. The cache file is written once,
//! before the timed fits, in `CARGO_TARGET_TMPDIR` (the build's disk); its pages stay in the page cache, so the
//! ratio measures the block reads (pread and the copy into factor-major blocks), not the disk.
//!
//! The tensor is quantized to 8-bit codes, as the images of an 8-bit folder are: the in-memory fit takes their
//! values (`code / 255`), and the cache holds the codes, as `tt fit` writes it for an 8-bit folder
//! (`tt_io::dataset::cache`: one byte per value, converted when a block is read).
//!
//! Groups: `cache/in_memory` (the reference), `cache/streamed_u8` (the cache of 8-bit codes, 16-texel blocks),
//! `cache/streamed_f32` (an f32 cache of the same values, as float (OpenEXR) folders get). `cargo bench --bench
//! cache`; take the ratio of the medians in `target/criterion/cache/<bench>/new/estimates.json`.
mod support;

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, SamplingMode};
use tt_core::fit::{fit, fit_source, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::source::BlockSource;
use tt_core::{Ranks, Source};
use tt_io::dataset::cache::TexelCache;

fn bench_cache(c: &mut Criterion) {
    let texels: usize = std::env::var("TT_CACHE_BENCH_TEXELS").ok().and_then(|s| s.parse().ok()).unwrap_or(24576);
    let d = support::low_rank_tensor(texels, 81, 81);
    let max = d.as_slice().iter().fold(0f32, |m, &x| m.max(x.abs())).max(f32::MIN_POSITIVE);
    let codes: Vec<u8> = d.as_slice().iter().map(|&x| (x.max(0.0) / max * 255.0).round() as u8).collect();
    let values: Vec<f32> = codes.iter().map(|&c| (f64::from(c) / 255.0) as f32).collect();
    let d = tt_core::DataTensor::from_vec(values, texels, &[81, 81]).expect("valid shape");
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 27), (VIEW, 61)]), max_iter: 3, tol: 0.0 };
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let mut g = c.benchmark_group("cache");
    g.sampling_mode(SamplingMode::Flat).sample_size(10).warm_up_time(Duration::from_secs(1));
    g.measurement_time(Duration::from_secs(20));
    g.bench_function("in_memory", |b| {
        b.iter_batched(|| (), |()| fit(&d, &[ILLUM, VIEW], &opts).expect("fit"), BatchSize::PerIteration)
    });
    let u8_cache = TexelCache::from_codes(&dir, &codes, texels, [81, 81], 16, false).expect("cache");
    let f32_cache = TexelCache::from_tensor(&dir, &d, 16).expect("cache");
    for (name, cache) in [("streamed_u8", &u8_cache), ("streamed_f32", &f32_cache)] {
        let src = BlockSource::new(cache);
        g.bench_function(name, |b| {
            b.iter_batched(
                || (),
                |()| fit_source(Source::Blocks(&src), &[ILLUM, VIEW], &opts, &|_| {}).expect("fit"),
                BatchSize::PerIteration,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench_cache);
criterion_main!(benches);

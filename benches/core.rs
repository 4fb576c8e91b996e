//! Criterion benches of the core's GEMM- and bandwidth-bound loops, each group with a reference measured in the
//! same run (compare the rates as ratios: the machine is shared and noisy).
//!
//! Groups, in the order they run:
//!
//! - `fit`: `gram_pass_21x37` (the Grams of the tensor below, measured again next to the fits: the reference of
//!   the fit ratio), then the whole fit of a 196608 × 21 × 37 low-rank + noise tensor at ranks 11×37 (no HOOI: one
//!   mode is truncated) and 16×27 (HOOI, `max_iter` fixed to 3 so the work does not depend on convergence). Each
//!   returned model is dropped outside the timed section.
//! - `gram`: `gemm_square_1t` (faer f32 1024³, `Par::Seq`: the reference), `bonn_81x81` (Grams of a 24576 × 81 ×
//!   81 tensor, i.e. the 81 × 1,990,656 unfoldings), `paper_21x37` (196608 × 21 × 37). Throughput = GEMM flops
//!   (2·T·F·ΣI_n for the Grams), printed as elements/s ≈ FLOP/s.
//! - `contract`: eq. 8 on a 196608 × 27 × 61 basis (1.3 GB f32): `read_sum` (a parallel SIMD sum of the same bytes:
//!   the reference), `f32`, `f16` (throughput in f32-equivalent bytes, so the f16 speed-up is the rate ratio), then
//!   `read_sum_after` (the reference again: compare f32 with the mean of the two reference rates, which cancels a
//!   steady drift of the host's bandwidth across the group).
//! - `gram_scaling`: the Bonn-shape Grams on the global pool (`bonn_81x81_all_threads`) and on a 1-thread rayon
//!   pool (`bonn_81x81_1_thread`, the reference): the same kernel's scaling with threads.
//!
//! - `hooi`: HOOI on data that needs several sweeps (the coins preset of tt-synth at 32² texels under the Bonn
//!   directions, repeated to 24576 texels, 81 × 81 at ranks 27 × 61; the setup checks that the fit needs more than
//!   one sweep): `gram_pass` (the reference), one sweep with the defaults (`sweep`) and each of its passes alone
//!   (`pass_mode0`, the complement step, and `pass_mode1`), one sweep as it ran before (`sweep_before`: the whole
//!   chunk copied, no complement step), then `gram_pass_after` (the reference again). Throughput = each pass's own
//!   GEMM flops (`tt_core::gram::gram_pass_flops`, `projected_gram_flops`, `tt_core::hooi::sweep_flops`), so the
//!   ratio of two rates is read in one run.
//!
//! `fit` runs first because it is the only group whose timed section backs fresh memory (each fit's basis), and on
//! the development VM memory that an earlier group freed is reported back to the host and is slow to back again.
//! After the `gram` group had freed its 1.3 GB of tensors, five of the twenty fit samples of one run were cold
//! (0.35–0.47 s against 0.23–0.30 s); runs with `fit` first, or alone, had at most one sample above 0.3 s.
//! `gram_scaling` runs last, so that its 1-thread pool cannot disturb the others.
//!
//! `cargo bench --bench core` (a few minutes on 2 cores); `examples/perf_probe.rs` prints the ratios directly.
//! Take each ratio from the medians in `target/criterion/<group>/<bench>/new/estimates.json`: criterion prints the
//! mean, or a regression slope, which the host's outliers move.
mod support;

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, SamplingMode, Throughput};
use std::hint::black_box;
use std::time::Duration;
use tt_core::fit::{fit, FitOptions};
use tt_core::gram::grams;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{contract, Ranks, Source, Tuning};

fn gram_flops(t: usize, dims: &[usize]) -> u64 {
    let f: usize = dims.iter().product();
    (2 * t * f * dims.iter().sum::<usize>()) as u64
}

fn bench_gram(c: &mut Criterion) {
    let mut g = c.benchmark_group("gram");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    let m = 1024;
    let a = faer::Mat::<f32>::from_fn(m, m, |i, j| ((i * 7 + j) % 13) as f32);
    let mut out = faer::Mat::<f32>::zeros(m, m);
    g.throughput(Throughput::Elements(2 * (m * m * m) as u64));
    g.bench_function("gemm_square_1t", |b| {
        b.iter(|| {
            faer::linalg::matmul::matmul(
                out.as_mut(),
                faer::Accum::Replace,
                a.as_ref(),
                a.as_ref(),
                1.0,
                faer::Par::Seq,
            )
        })
    });
    for (name, t, dims) in [("bonn_81x81", 24576usize, [81usize, 81]), ("paper_21x37", 196608, [21, 37])] {
        let d = support::random_tensor(t, &dims);
        g.throughput(Throughput::Elements(gram_flops(t, &dims)));
        g.bench_function(name, |b| b.iter(|| black_box(grams(Source::Data(&d)))));
    }
    g.finish();
}

/// The Gram pass's own scaling: the same kernel and tensor on the global pool (2 threads here) and on a 1-thread
/// rayon pool, back to back, so that the ratio needs no other kernel as its reference.
fn bench_gram_scaling(c: &mut Criterion) {
    let mut g = c.benchmark_group("gram_scaling");
    // About 0.2 s (all threads) and 0.4 s (one) per pass: flat sampling keeps each under 10 s.
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(4));
    let (t, dims) = (24576usize, [81usize, 81]);
    let d = support::random_tensor(t, &dims);
    g.throughput(Throughput::Elements(gram_flops(t, &dims)));
    g.bench_function("bonn_81x81_all_threads", |b| b.iter(|| black_box(grams(Source::Data(&d)))));
    // Built after the bench above, so that its idle worker cannot take a core from the global pool's threads.
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a 1-thread rayon pool");
    g.bench_function("bonn_81x81_1_thread", |b| b.iter(|| one.install(|| black_box(grams(Source::Data(&d))))));
    g.finish();
}

fn bench_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    // Criterion's default 3 s warm-up: the first fits of a process back their fresh 320 MB basis from memory the
    // process has not used yet, which took up to 0.4 s more per fit on the development VM (see
    // `crates/tt-core/src/buffer.rs`); a 0.5 s warm-up left them in the measurement.
    // Flat sampling (the same number of fits in every sample) and 20 samples: a fit that finds cold memory can take
    // twice as long as the others, so compare the medians (criterion's `estimates.json`), which such outliers do
    // not move. With linear sampling the printed estimate is a regression slope, which they do.
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(20)
        .warm_up_time(Duration::from_secs(3))
        .measurement_time(Duration::from_secs(15));
    let (t, i, v) = (196608usize, 21usize, 37usize);
    let d = support::low_rank_tensor(t, i, v);
    // The fit ratio's reference, measured in this group just before the fits: the Gram pass of the same tensor, so
    // that a change in the host's speed between the `gram` group and this one does not enter the ratio.
    g.throughput(Throughput::Elements(gram_flops(t, &[i, v])));
    g.bench_function("gram_pass_21x37", |b| b.iter(|| black_box(grams(Source::Data(&d)))));
    for (ri, rv) in [(11usize, 37usize), (16, 27)] {
        let opts = FitOptions { ranks: Ranks::from([(ILLUM, ri), (VIEW, rv)]), max_iter: 3, tol: 0.0 };
        let sweeps = if ri < i && rv < v { 3 } else { 0 };
        g.throughput(Throughput::Elements(support::fit_flops(t, [i, v], [ri, rv], sweeps) as u64));
        // The fit is timed, not the freeing of the model it returns (about 1 ms for the 320 MB basis of huge pages,
        // 0.02 s were it made of 4 KiB pages): `PerIteration` drops each model outside the timed section before the
        // next fit starts (criterion's `iter_with_large_drop` could hold several models at once).
        g.bench_function(BenchmarkId::from_parameter(format!("paper_{ri}x{rv}")), |b| {
            b.iter_batched(|| (), |()| fit(&d, &[ILLUM, VIEW], &opts).expect("fit"), BatchSize::PerIteration)
        });
    }
    g.finish();
}

fn bench_contract(c: &mut Criterion) {
    let mut g = c.benchmark_group("contract");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    let (t, ri, rv) = (196608usize, 27usize, 61usize);
    let b32 = support::random_basis(t, &[ri, rv]);
    let vals = b32.to_f32_vec();
    let b16 = b32.to_f16();
    let l: Vec<f32> = (0..ri).map(|k| 1.0 / (k + 1) as f32).collect();
    let v: Vec<f32> = (0..rv).map(|k| 0.5 - k as f32 / rv as f32).collect();
    let w = contract::kron(&[&l, &v]);
    let mut out = vec![0f32; t];
    g.throughput(Throughput::Bytes((vals.len() * 4) as u64));
    g.bench_function("read_sum", |b| b.iter(|| black_box(support::read_sum(&vals))));
    g.bench_function("f32", |b| b.iter(|| contract::contract_weights(&b32, &w, &mut out).expect("contract")));
    g.bench_function("f16", |b| b.iter(|| contract::contract_weights(&b16, &w, &mut out).expect("contract")));
    // The reference again, so that it brackets the kernels: the host's read bandwidth drifts by more than the
    // kernels differ within the group's 12 s (31–38 GiB/s between runs minutes apart), so take the f32 ratio
    // against the mean of the two reference rates.
    g.bench_function("read_sum_after", |b| b.iter(|| black_box(support::read_sum(&vals))));
    g.finish();
}

/// One HOOI sweep and each of its passes against the Gram pass, on coins data that needs several sweeps.
fn bench_hooi(c: &mut Criterion) {
    let mut g = c.benchmark_group("hooi");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(5));
    let d = support::coins_tiled(32, 24576);
    let (t, dims, ranks) = (d.texels(), d.factor_dims().to_vec(), [27usize, 61]);
    let src = Source::Data(&d);
    let svd = tt_core::hosvd::nmode_svd(src).expect("svd");
    let sweeps = tt_core::hooi::hooi(src, &svd, &ranks, &Default::default()).expect("hooi").iterations;
    assert!(sweeps >= 2, "the bench data converged in {sweeps} sweep; it must need several");
    let one = tt_core::hooi::HooiOptions { max_iter: 1, tol: 0.0 };
    g.throughput(Throughput::Elements(tt_core::gram::gram_pass_flops(t, &dims) as u64));
    g.bench_function("gram_pass", |b| b.iter(|| black_box(grams(src))));
    let tuning = Tuning::default();
    g.throughput(Throughput::Elements(tt_core::hooi::sweep_flops(t, &dims, &ranks) as u64));
    g.bench_function("sweep", |b| {
        b.iter(|| black_box(tt_core::hooi::hooi_tuned(src, &svd, &ranks, &one, &tuning).expect("hooi")))
    });
    for n in 0..dims.len() {
        let (step, complement) = tt_core::hooi::step_ranks(&dims, &ranks, n, true);
        let us: Vec<_> = (0..dims.len())
            .map(|m| svd.u[m].columns(if complement && step[m] < dims[m] { ranks[m] } else { 0 }, step[m]).into_owned())
            .collect();
        let others: Vec<_> = (0..dims.len()).map(|m| (step[m] < dims[m]).then_some(&us[m])).collect();
        g.throughput(Throughput::Elements(tt_core::gram::projected_gram_flops(t, &dims, n, &step) as u64));
        g.bench_function(format!("pass_mode{n}"), |b| {
            b.iter(|| black_box(tt_core::gram::projected_gram(src, n, &others).expect("gram")))
        });
    }
    let before = Tuning { hooi_pack_parts: false, hooi_complement: false, ..Tuning::default() };
    g.throughput(Throughput::Elements(tt_core::hooi::sweep_flops_tuned(t, &dims, &ranks, &before) as u64));
    g.bench_function("sweep_before", |b| {
        b.iter(|| black_box(tt_core::hooi::hooi_tuned(src, &svd, &ranks, &one, &before).expect("hooi")))
    });
    g.throughput(Throughput::Elements(tt_core::gram::gram_pass_flops(t, &dims) as u64));
    g.bench_function("gram_pass_after", |b| b.iter(|| black_box(grams(src))));
    g.finish();
}

criterion_group!(benches, bench_fit, bench_gram, bench_contract, bench_hooi, bench_gram_scaling);
criterion_main!(benches);

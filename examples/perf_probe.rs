//! Throughput probe printing the performance ratios of the core (criterion benches: `cargo bench --bench core`).
//!
//! ```text
//! perf_probe gram T I V        Gram rate (2 threads) / faer 1-thread 1024³ GEMM rate, plus the 1-thread Gram rate
//!                               ($TT_GRAM_PIECE and $TT_GRAM_CHUNK set the Gram pieces and chunks, in texels)
//! perf_probe fit T I V RI RV   fit time / (GEMM flops ÷ in-run Gram rate); peak RSS / data size
//! perf_probe fitratio T I V RI RV  the same ratio from $TT_REPS (default 10) fits interleaved with Gram passes
//! perf_probe fitrep T I V RI RV $TT_REPS (default 6) fits in one process (phase times), then the Gram rate
//! perf_probe basis T I V RI RV  the basis stage alone, $TT_REPS (default 12) runs alternating between the default
//!                               tuning (A) and the comma-separated changes in $TT_AB (B; default `unfused`, the
//!                               transposing path; also `4k` pages and `no-populate`), each after a pause of
//!                               $TT_PAUSE_MS (default 0)
//! perf_probe hooi T I V RI RV  one HOOI sweep (each projected Gram alone) / the Gram pass, rates over each pass's
//!                               own flops, on data needing several sweeps ($TT_DATA: `structured`, the default, or
//!                               `coins`, the tt-synth preset at 32² texels under the Bonn directions, repeated to T texels)
//! perf_probe contract T RI RV  eq. 8 GB/s / parallel read-sum GB/s, f16 speed-up over f32
//! perf_probe decode FILE.btf   one thread decoding a `.btf` file's blocks (the fit's block size) / the 1-thread
//!                               GEMM reference, as GFLOP/s of the decode GEMM ($TT_REPS blocks, default 24), in
//!                               $TT_ROUNDS rounds (default 3) alternating the active level and the scalar one
//! perf_probe kernel            SYRK kernel on cache-resident data (Gram of 81 × 2·2048)
//! perf_probe gemm1t            the faer 1-thread 1024³ GEMM reference alone (GFLOP/s), to bracket a `tt fit` run
//! perf_probe load DIR...       `tt_io::dataset::load` of each folder, $TT_REPS (default 5) rounds alternating
//!                               between them: the median and fastest wall times of each, and their ratios to the
//!                               first folder's
//! perf_probe cacheread T CHUNK  parallel block reads of a T-texel 81 × 81 8-bit code cache in CHUNK-texel blocks
//!                               ($TT_CACHE_DIR), $TT_REPS (default 6) rounds; with $TT_AB = bytes, alternating
//!                               with that many bytes per read run instead of the default
//! perf_probe touch MB PAUSE_MS  backing fresh MB-sized mappings (2 threads): huge or 4 KiB pages, written or
//!                               populated, each after a pause of PAUSE_MS (the basis's fresh-memory cost)
//! ```
//! Every ratio is against a reference measured in the same process; peak RSS is VmHWM, so run one `fit` per
//! process.
#[path = "../benches/support/mod.rs"]
mod support;

use std::time::Instant;
use tt_core::fit::{fit, FitOptions};
use tt_core::gram::{gram, grams, grams_tuned};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{contract, Ranks, Source, Tuning};

fn vm_hwm_bytes() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|k| k.parse::<f64>().ok())
        .map_or(0.0, |k| k * 1024.0)
}

fn best_of(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let st = Instant::now();
        f();
        best = best.min(st.elapsed().as_secs_f64());
    }
    best
}

/// GEMM flops of one Gram pass over every factor mode: 2·T·F·ΣI_n.
fn gram_flops(d: &tt_core::DataTensor) -> f64 {
    let (t, dims) = (d.texels() as f64, d.factor_dims());
    let f: f64 = dims.iter().map(|&x| x as f64).product();
    2.0 * t * f * dims.iter().map(|&x| x as f64).sum::<f64>()
}

fn gram_rate(d: &tt_core::DataTensor, reps: usize) -> f64 {
    gram_flops(d) / best_of(reps, || drop(grams(Source::Data(d)))) / 1e9
}

/// The Gram rate with the probe's own tuning knobs ($TT_GRAM_PIECE, $TT_GRAM_CHUNK; unset: the defaults).
fn gram_rate_tuned(d: &tt_core::DataTensor, reps: usize) -> f64 {
    let var = |name: &str| std::env::var(name).ok().and_then(|s| s.parse::<usize>().ok());
    let mut tuning = Tuning::default();
    tuning.gram_piece = var("TT_GRAM_PIECE");
    tuning.gram_chunk = var("TT_GRAM_CHUNK").or(tuning.gram_chunk);
    gram_flops(d) / best_of(reps, || drop(grams_tuned(Source::Data(d), &tuning))) / 1e9
}

/// The tuning of the B arm of `basis`: the default with each comma-separated change of `spec` applied.
fn tuning_from(spec: &str) -> Tuning {
    let mut t = Tuning::default();
    for change in spec.split(',').map(str::trim).filter(|c| !c.is_empty()) {
        match change {
            "unfused" => t.basis_fused = false,
            "4k" => t.basis_huge_pages = false,
            "no-populate" => t.basis_populate = false,
            other => {
                eprintln!("perf_probe: unknown $TT_AB change {other:?} (expected unfused, 4k or no-populate)");
                std::process::exit(2);
            }
        }
    }
    t
}

/// The median of `v` (the upper one for an even count); `v` must not be empty.
fn median(v: &[f64]) -> f64 {
    let mut w = v.to_vec();
    w.sort_by(f64::total_cmp);
    w[w.len() / 2]
}

/// `$TT_REPS`, or `default` (at least 1).
fn reps(default: usize) -> usize {
    std::env::var("TT_REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(default).max(1)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |k: usize| args.get(k).and_then(|a| a.parse::<usize>().ok());
    let threads = rayon::current_num_threads();
    match args.first().map(String::as_str) {
        Some("gram") => {
            let (t, i, v) = (num(1).unwrap_or(24576), num(2).unwrap_or(81), num(3).unwrap_or(81));
            let d = support::random_tensor(t, &[i, v]);
            let g1 = support::gemm_1t_rate(1024, 5);
            let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
            let r1 = one.install(|| gram_rate_tuned(&d, 3));
            let r = gram_rate_tuned(&d, 5);
            println!(
                "gram {t}x{i}x{v}: {threads} threads {r:.1} GFLOP/s, 1 thread {r1:.1}; faer 1T 1024^3 {g1:.1} \
                 => RATIO gram/gemm1t = {:.2} (1-thread {:.2})",
                r / g1,
                r1 / g1
            );
        }
        Some("load") => {
            let dirs: Vec<String> = std::env::args().skip(2).collect();
            if dirs.is_empty() {
                eprintln!("usage: perf_probe load DIR...");
                std::process::exit(2);
            }
            let mut times = vec![Vec::new(); dirs.len()];
            for _ in 0..reps(5) {
                for (d, t) in dirs.iter().zip(&mut times) {
                    let st = Instant::now();
                    let ds = tt_io::dataset::load(std::path::Path::new(d), &Default::default()).expect("loads");
                    t.push(st.elapsed().as_secs_f64());
                    drop(ds);
                }
            }
            let median = |t: &mut Vec<f64>| {
                t.sort_by(f64::total_cmp);
                t[t.len() / 2]
            };
            let base = median(&mut times[0]);
            let base_min = times[0][0];
            for (d, t) in dirs.iter().zip(&mut times) {
                let m = median(t);
                println!(
                    "load {d}: median {m:.3} s, {:.2}× the first; fastest {:.3} s, {:.2}×",
                    m / base,
                    t[0],
                    t[0] / base_min
                );
            }
        }
        Some("decode") => {
            // One thread decoding a `.btf` file's blocks as a fit's pass cuts them, against the 1-thread GEMM
            // reference measured before and after each arm (ratio of the decode GEMM's flop rate), in $TT_ROUNDS
            // rounds alternating between the active level (the fused AVX2 decoder where the CPU has it) and the
            // scalar level (a faer GEMM per channel, then the colour model).
            let Some(path) = std::env::args().nth(2) else {
                eprintln!("usage: perf_probe decode FILE.btf");
                std::process::exit(2);
            };
            use tt_core::TexelBlocks;
            let f = tt_io::btf::BtfFile::open(std::path::Path::new(&path)).expect("opens");
            let info = f.info().clone();
            let rows = info.lights.len() * info.views.len();
            let block = (f.chunk_floats().unwrap_or(4 << 20) / rows).max(1);
            let comps: usize = info.channels.iter().map(|c| c.components).sum();
            let nch = info.channel_names.len();
            let blocks = reps(24);
            let rounds = std::env::var("TT_ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(3usize).max(1);
            let mut out = vec![0f32; rows * block];
            let levels = [tt_core::Isa::active(), tt_core::Isa::Scalar];
            // One untimed block per level first (the fused path packs the file's U on its first block).
            for &isa in &levels {
                f.decode_block_at(isa, 0, block, &mut out).expect("decodes");
            }
            // Per block: C_c components per channel over the block's pixels, 2 flops per multiply-add.
            let flops = 2.0 * rows as f64 * (block as f64 / nch as f64) * comps as f64 * blocks as f64;
            let mut ratios = vec![Vec::new(); levels.len()];
            let mut line = String::new();
            for _ in 0..rounds {
                for (&isa, r) in levels.iter().zip(&mut ratios) {
                    let g0 = support::gemm_1t_rate(1024, 3);
                    let st = Instant::now();
                    for b in 0..blocks {
                        let t0 = (b * 7919 * block) % (info.texels() - block);
                        f.decode_block_at(isa, t0, t0 + block, &mut out).expect("decodes");
                    }
                    let secs = st.elapsed().as_secs_f64();
                    let g1 = support::gemm_1t_rate(1024, 3);
                    let rate = flops / secs / 1e9;
                    r.push(rate / (0.5 * (g0 + g1)));
                    line += &format!(
                        " {isa:?} {secs:.3}s {rate:.1} GFLOP/s (GEMM {g0:.1}/{g1:.1}) {:.3};",
                        r.last().unwrap()
                    );
                }
            }
            println!(
                "decode {blocks} blocks of {block} texels × {rows} images, {rounds} rounds:{line} => RATIO \
                 decode/gemm1t median {:?} {:.3}, {:?} {:.3}",
                levels[0],
                median(&ratios[0]),
                levels[1],
                median(&ratios[1])
            );
        }
        Some("gemm1t") => println!("faer 1-thread GEMM reference: {:.2} GFLOP/s", support::gemm_1t_rate(1024, 5)),
        Some("kernel") => {
            let d = support::random_tensor(2048, &[81, 2]);
            let flops = 2.0 * 2048.0 * 162.0 * 81.0;
            let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
            let el = one.install(|| {
                best_of(5, || {
                    for _ in 0..50 {
                        drop(gram(Source::Data(&d), 0));
                    }
                })
            }) / 50.0;
            let g1 = support::gemm_1t_rate(1024, 5);
            println!(
                "kernel (L2-resident, 1 thread): {:.1} GFLOP/s; faer 1T {g1:.1} => ratio {:.2}",
                flops / el / 1e9,
                flops / el / 1e9 / g1
            );
        }
        Some("fitrep") => {
            let (t, i, v) = (num(1).unwrap_or(196608), num(2).unwrap_or(21), num(3).unwrap_or(37));
            let (ri, rv) = (num(4).unwrap_or(11), num(5).unwrap_or(37));
            let d = support::low_rank_tensor(t, i, v);
            for _ in 0..reps(6) {
                let st = Instant::now();
                let f = fit(
                    &d,
                    &[ILLUM, VIEW],
                    &FitOptions { ranks: Ranks::from([(ILLUM, ri), (VIEW, rv)]), ..Default::default() },
                )
                .expect("fit");
                let el = st.elapsed().as_secs_f64();
                let (dec, bas) = (f.timings.decompose, f.timings.basis);
                let st = Instant::now();
                drop(f);
                println!("fit {el:.3}s decompose {dec:.3}s basis {bas:.3}s; drop {:.4}s", st.elapsed().as_secs_f64());
            }
            println!("gram rate {:.1}", gram_rate(&d, 3));
        }
        Some("basis") => {
            // The basis stage alone, with the default tuning (A) and the changes in $TT_AB (B).
            let (t, i, v) = (num(1).unwrap_or(196608), num(2).unwrap_or(21), num(3).unwrap_or(37));
            let (ri, rv) = (num(4).unwrap_or(11), num(5).unwrap_or(37));
            let d = support::low_rank_tensor(t, i, v);
            let f = fit(
                &d,
                &[ILLUM, VIEW],
                &FitOptions { ranks: Ranks::from([(ILLUM, ri), (VIEW, rv)]), ..Default::default() },
            )
            .expect("fit");
            let (mut unset, mut set) = (Vec::new(), Vec::new());
            let var = std::env::var("TT_AB").unwrap_or("unfused".into());
            let (tuning_a, tuning_b) = (Tuning::default(), tuning_from(&var));
            // In the order ABBA, so neither arm always runs right after the other's drop.
            let a_arm = |k: usize| matches!(k % 4, 0 | 3);
            // `TT_PAUSE_MS` sleeps before each basis.
            let pause = std::env::var("TT_PAUSE_MS").ok().and_then(|p| p.parse().ok()).unwrap_or(0u64);
            for k in 0..reps(12) {
                let tuning = if a_arm(k) { &tuning_a } else { &tuning_b };
                std::thread::sleep(std::time::Duration::from_millis(pause));
                let st = Instant::now();
                drop(tt_core::basis::tensortextures_basis_tuned(Source::Data(&d), &f.u, tuning).expect("basis"));
                let el = st.elapsed().as_secs_f64();
                if a_arm(k) {
                    unset.push(el)
                } else {
                    set.push(el)
                }
            }
            let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            println!(
                "basis {t}x{i}x{v} ranks {ri}x{rv}: default min {:.3}s median {:.3}s; {var} min {:.3}s median {:.3}s \
                 => RATIO {var}/default (median) = {:.2}",
                min(&unset),
                median(&unset),
                min(&set),
                median(&set),
                median(&set) / median(&unset)
            );
        }
        Some("fitratio") => {
            // Fits and Gram passes of the same tensor, interleaved, so the host's drift affects both alike.
            let (t, i, v) = (num(1).unwrap_or(196608), num(2).unwrap_or(21), num(3).unwrap_or(37));
            let (ri, rv) = (num(4).unwrap_or(11), num(5).unwrap_or(37));
            let d = support::low_rank_tensor(t, i, v);
            let opts = FitOptions { ranks: Ranks::from([(ILLUM, ri), (VIEW, rv)]), ..Default::default() };
            let f = fit(&d, &[ILLUM, VIEW], &opts).expect("fit");
            let flops = support::fit_flops(t, [i, v], [ri, rv], f.stats.iterations);
            drop(f);
            let gflops = gram_flops(&d);
            let (mut fits, mut grams_t, mut drops) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..reps(10) {
                // The fit is timed without freeing its model (as in the criterion bench); the drop is reported.
                let st = Instant::now();
                let f = fit(&d, &[ILLUM, VIEW], &opts).expect("fit");
                fits.push(st.elapsed().as_secs_f64());
                let st = Instant::now();
                drop(f);
                drops.push(st.elapsed().as_secs_f64());
                let st = Instant::now();
                drop(grams(Source::Data(&d)));
                grams_t.push(st.elapsed().as_secs_f64());
            }
            let ratios: Vec<f64> = fits.iter().zip(&grams_t).map(|(f, g)| f / (flops / (gflops / g))).collect();
            println!(
                "fitratio {t}x{i}x{v} ranks {ri}x{rv}: fit median {:.3}s (model drop {:.4}s), Gram pass median {:.3}s \
                 ({:.1} GFLOP/s); per-pair ratios {:?} => RATIO median {:.2}, of medians {:.2}",
                median(&fits),
                median(&drops),
                median(&grams_t),
                gflops / median(&grams_t) / 1e9,
                ratios.iter().map(|r| (r * 100.0).round() / 100.0).collect::<Vec<_>>(),
                median(&ratios),
                median(&fits) / (flops / (gflops / median(&grams_t)))
            );
        }
        Some("fit") => {
            let (t, i, v) = (num(1).unwrap_or(196608), num(2).unwrap_or(21), num(3).unwrap_or(37));
            let (ri, rv) = (num(4).unwrap_or(11), num(5).unwrap_or(37));
            let base = vm_hwm_bytes();
            let d = support::low_rank_tensor(t, i, v);
            let data_bytes = (d.as_slice().len() * 4) as f64;
            let st = Instant::now();
            let f = fit(
                &d,
                &[ILLUM, VIEW],
                &FitOptions { ranks: Ranks::from([(ILLUM, ri), (VIEW, rv)]), ..Default::default() },
            )
            .expect("fit");
            let el = st.elapsed().as_secs_f64();
            let peak = vm_hwm_bytes() - base;
            let flops = support::fit_flops(t, [i, v], [ri, rv], f.stats.iterations);
            let small = t * i * v <= 200_000_000;
            let rate = if small { gram_rate(&d, 3) } else { f64::NAN };
            println!(
                "fit {t}x{i}x{v} ranks {ri}x{rv}: {el:.3}s (decompose {:.3}s, basis {:.3}s), HOOI sweeps {}, rel err {:.3e}; \
                 GEMM flops {:.1} G, in-run Gram rate {rate:.1} GFLOP/s => RATIO fit/(flops/gram rate) = {:.2}; \
                 peak RSS {:.2} GiB over a {:.2} GiB tensor => RATIO {:.2}",
                f.timings.decompose,
                f.timings.basis,
                f.stats.iterations,
                f.stats.rel_error(),
                flops / 1e9,
                el / (flops / (rate * 1e9)),
                peak / 1073741824.0,
                data_bytes / 1073741824.0,
                peak / data_bytes
            );
        }
        Some("hooi") => {
            let (t, i, v) = (num(1).unwrap_or(24576), num(2).unwrap_or(81), num(3).unwrap_or(81));
            let (ri, rv) = (num(4).unwrap_or(27), num(5).unwrap_or(61));
            let kind = std::env::var("TT_DATA").unwrap_or("structured".into());
            let st = Instant::now();
            let d = match kind.as_str() {
                "coins" => support::coins_tiled(32, t),
                _ => support::structured_tensor(t, i, v),
            };
            let (t, dims) = (d.texels(), d.factor_dims().to_vec());
            let ranks = [ri, rv];
            let made = st.elapsed().as_secs_f64();
            let src = Source::Data(&d);
            let svd = tt_core::hosvd::nmode_svd(src).expect("svd");
            let tr = tt_core::hooi::hooi(src, &svd, &ranks, &Default::default()).expect("hooi");
            let reps = reps(3);
            let gf = tt_core::gram::gram_pass_flops(t, &dims);
            let mut tg = best_of(reps, || drop(grams(src)));
            // Before: the whole chunk copied, no complement step; after: the defaults.
            let before = Tuning { hooi_pack_parts: false, hooi_complement: false, ..Tuning::default() };
            let one = tt_core::hooi::HooiOptions { max_iter: 1, tol: 0.0 };
            let mut line = String::new();
            // $TT_HOOI_CHUNK sets the projected Grams' chunk of the after arm, in texels.
            let after = Tuning {
                hooi_chunk: std::env::var("TT_HOOI_CHUNK").ok().and_then(|s| s.parse().ok()),
                ..Tuning::default()
            };
            for (name, tuning) in [("before", before), ("after", after)] {
                let ts = best_of(reps, || drop(tt_core::hooi::hooi_tuned(src, &svd, &ranks, &one, &tuning)));
                let sf = tt_core::hooi::sweep_flops_tuned(t, &dims, &ranks, &tuning);
                line += &format!(" {name}: sweep {ts:.3}s {:.1} GFLOP/s of {:.1} GFLOP", sf / ts / 1e9, sf / 1e9);
                // Each pass alone: the projected Gram of mode n with the projections the sweep applies.
                for n in 0..dims.len() {
                    let (step, complement) = tt_core::hooi::step_ranks(&dims, &ranks, n, tuning.hooi_complement);
                    let us: Vec<_> = (0..dims.len())
                        .map(|m| {
                            let skip = if complement && step[m] < dims[m] { ranks[m] } else { 0 };
                            svd.u[m].columns(skip, step[m]).into_owned()
                        })
                        .collect();
                    let others: Vec<_> = (0..dims.len()).map(|m| (step[m] < dims[m]).then_some(&us[m])).collect();
                    let tn = best_of(reps, || {
                        drop(tt_core::gram::projected_gram_tuned(src, n, &others, &tuning).expect("gram"))
                    });
                    let fl = tt_core::gram::projected_gram_flops(t, &dims, n, &step);
                    line += &format!(
                        ", mode {n}{} {tn:.3}s {:.1} GFLOP/s (RATIO {:.2})",
                        if complement { " (complement)" } else { "" },
                        fl / tn / 1e9,
                        (fl / tn) / (gf / tg)
                    );
                }
                line += &format!(" => RATIO sweep/gram rate = {:.2};", (sf / ts) / (gf / tg));
                tg = tg.min(best_of(reps, || drop(grams(src))));
            }
            println!(
                "hooi {kind} {t}x{i}x{v} ranks {ri}x{rv} (data {made:.1}s): {} sweeps to converge, errors {:?}; \
                 Gram pass {tg:.3}s {:.1} GFLOP/s;{line}",
                tr.iterations,
                tr.errors.iter().map(|e| (e / svd.norm_sq * 1e6).round() / 1e6).collect::<Vec<_>>(),
                gf / tg / 1e9,
            );
        }
        Some("contract") => {
            let (t, ri, rv) = (num(1).unwrap_or(196608), num(2).unwrap_or(27), num(3).unwrap_or(61));
            let b = support::random_basis(t, &[ri, rv]);
            let b16 = b.to_f16();
            let vals = b.to_f32_vec();
            let bytes = (vals.len() * 4) as f64;
            let l: Vec<f32> = (0..ri).map(|k| 1.0 / (k + 1) as f32).collect();
            let v: Vec<f32> = (0..rv).map(|k| 0.5 - k as f32 / rv as f32).collect();
            let w = contract::kron(&[&l, &v]);
            let mut out = vec![0f32; t];
            let mut sink = 0f32;
            let tr = best_of(7, || sink += support::read_sum(&vals));
            let tp = best_of(7, || sink += support::plain_sum(&vals));
            let t32 = best_of(7, || contract::contract_weights(&b, &w, &mut out).expect("contract"));
            let t16 = best_of(7, || contract::contract_weights(&b16, &w, &mut out).expect("contract"));
            println!(
                "contract {t}x{ri}x{rv} ({:.2} GB f32): read-sum {:.1} GB/s (plain sum {:.1}), f32 {:.1} GB/s, f16 {:.1} \
                 GB/s (f32-equivalent texel rate) => RATIO f32/read = {:.2} (/plain {:.2}), f16 speed-up = {:.2} \
                 [{sink:.1}]",
                bytes / 1e9,
                bytes / tr / 1e9,
                bytes / tp / 1e9,
                bytes / t32 / 1e9,
                bytes / t16 / 1e9,
                tr / t32,
                tp / t32,
                t32 / t16
            );
        }
        Some("cacheread") => {
            use rayon::prelude::*;
            use tt_core::source::TexelBlocks;
            let (t, chunk) = (num(1).unwrap_or(24576), num(2).unwrap_or(304));
            let f_n = 81 * 81;
            let codes: Vec<u8> = (0..t * f_n).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
            let dir = std::env::var("TT_CACHE_DIR").unwrap_or(".".into());
            let mut cache = tt_io::dataset::cache::TexelCache::from_codes(
                std::path::Path::new(&dir),
                &codes,
                t,
                [81, 81],
                16,
                false,
            )
            .expect("cache");
            let b_run: Option<usize> = std::env::var("TT_AB").ok().and_then(|s| s.parse().ok());
            let chunks: Vec<(usize, usize)> = (0..t).step_by(chunk).map(|t0| (t0, (t0 + chunk).min(t))).collect();
            let pass = |cache: &tt_io::dataset::cache::TexelCache| {
                let st = Instant::now();
                let s: f64 = chunks
                    .par_iter()
                    .map_init(Vec::new, |out: &mut Vec<f32>, &(t0, t1)| {
                        out.resize(f_n * (t1 - t0), 0.0);
                        cache.read_block(t0, t1, out).expect("read");
                        f64::from(out[out.len() / 2])
                    })
                    .sum();
                std::hint::black_box(s);
                st.elapsed().as_secs_f64()
            };
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for _ in 0..reps(6) {
                cache.set_read_run_bytes(None);
                a.push(pass(&cache));
                if let Some(r) = b_run {
                    cache.set_read_run_bytes(Some(r));
                    b.push(pass(&cache));
                }
            }
            let gb = (t * f_n * 4) as f64 / 1e9;
            let ma = median(&a);
            print!("cache read {t} texels in chunks of {chunk}: default {ma:.3} s ({:.2} GB/s of f32)", gb / ma);
            if !b.is_empty() {
                let mb = median(&b);
                print!(", runs of {} B {mb:.3} s ({:.2} GB/s), {:.2}x", b_run.unwrap_or(0), gb / mb, ma / mb);
            }
            println!();
        }
        Some("touch") => {
            // What a fit's fresh basis costs before any arithmetic: fresh anonymous mappings with huge or 4 KiB pages,
            // backed by both threads either by writing one byte per 4 KiB or by MADV_POPULATE_WRITE (as the basis
            // buffer is), in rotation.
            let (mb, pause) = (num(1).unwrap_or(320), num(2).unwrap_or(0));
            let bytes = mb << 20;
            let names = ["huge pages, written", "4 KiB, written", "huge pages, populated", "4 KiB, populated"];
            let mut times = vec![Vec::new(); names.len()];
            for k in 0..names.len() * reps(6) {
                let v = k % names.len();
                std::thread::sleep(std::time::Duration::from_millis(pause as u64));
                let mut map = memmap2::MmapMut::map_anon(bytes).expect("map");
                // Advised either way, as the basis buffer is (transparent huge pages may be on for every mapping).
                let advice = if v.is_multiple_of(2) { memmap2::Advice::HugePage } else { memmap2::Advice::NoHugePage };
                map.advise(advice).expect("madvise");
                let st = Instant::now();
                let half = bytes.div_ceil(2);
                if v < 2 {
                    rayon::scope(|s| {
                        for part in map.chunks_mut(half) {
                            s.spawn(move |_| part.iter_mut().step_by(4096).for_each(|b| *b = 1));
                        }
                    });
                } else {
                    let m = &map;
                    rayon::scope(|s| {
                        for off in [0, half] {
                            s.spawn(move |_| {
                                m.advise_range(memmap2::Advice::PopulateWrite, off, half.min(bytes - off))
                                    .expect("MADV_POPULATE_WRITE (Linux 5.14+)")
                            });
                        }
                    });
                }
                times[v].push(st.elapsed().as_secs_f64());
            }
            println!("touch {mb} MB after {pause} ms:");
            for (name, t) in names.iter().zip(&times) {
                let raw: Vec<f64> = t.iter().map(|x| (x * 1000.0).round() / 1000.0).collect();
                println!("  {name:22} median {:.3} s {raw:?}", median(t));
            }
        }
        _ => eprintln!(
            "usage: perf_probe gram|fit|fitratio|fitrep|basis|contract|kernel|gemm1t|touch ... (see the source)"
        ),
    }
}

//! Deterministic, fast test data for the benches and the perf probe (shared with `examples/perf_probe.rs`).
#![allow(dead_code)]

use rayon::prelude::*;
use tt_core::{Basis, BasisSink, DataTensor, TtError};
use tt_io::model_file::{ModelMeta, ModelWriter};

/// A [`ModelWriter`] as the sink of `tensortextures_basis_into`, as `tt fit` uses one.
pub struct ModelSink<'a>(pub &'a mut ModelWriter);

impl BasisSink for ModelSink<'_> {
    fn write(&mut self, _t0: usize, values: &[f32]) -> tt_core::Result<()> {
        self.0.write_f32(values).map_err(|e| TtError::Read { what: "model".into(), detail: e.to_string() })
    }
}

/// The metadata of the benches' model files.
pub fn bench_meta() -> ModelMeta {
    ModelMeta { tool_version: "bench".into(), source: None, extra: Vec::new() }
}

/// xorshift32 step.
fn xorshift(s: &mut u32) -> f32 {
    *s ^= *s << 13;
    *s ^= *s >> 17;
    *s ^= *s << 5;
    (*s >> 8) as f32 / 16_777_216.0
}

/// Uniform values in [0, 1), generated in parallel with one xorshift stream per 64 Ki block.
pub fn random_values(n: usize, seed: u32) -> Vec<f32> {
    let mut v = vec![0f32; n];
    v.par_chunks_mut(1 << 16).enumerate().for_each(|(k, c)| {
        let mut s = seed ^ (k as u32).wrapping_mul(0x9E37_79B9) | 1;
        for x in c {
            *x = xorshift(&mut s);
        }
    });
    v
}

/// A random data tensor (throughput only: HOOI sweeps depend on the data, see [`low_rank_tensor`]).
pub fn random_tensor(t: usize, dims: &[usize]) -> DataTensor {
    let n = t * dims.iter().product::<usize>();
    DataTensor::from_vec(random_values(n, 0x1234_5678), t, dims).expect("valid shape")
}

/// A 2-factor-mode tensor of multilinear rank 4 (+ 1% uniform noise): a BTF-like spectrum, so that HOOI converges
/// in a few sweeps and the fit's work does not depend on luck.
pub fn low_rank_tensor(t: usize, i: usize, v: usize) -> DataTensor {
    const R: usize = 4;
    let a = random_values(t * R, 1);
    let b: Vec<f32> = (0..i * R).map(|k| ((k * 37 % 101) as f32 / 101.0) + 0.5).collect();
    let c: Vec<f32> = (0..v * R).map(|k| ((k * 53 % 89) as f32 / 89.0) + 0.5).collect();
    let mut data = vec![0f32; t * i * v];
    data.par_chunks_mut(t).enumerate().for_each(|(f, img)| {
        let (ii, vv) = (f / v, f % v);
        let w: Vec<f32> = (0..R).map(|r| b[ii * R + r] * c[vv * R + r] / (1 + r * r) as f32).collect();
        let mut s = (f as u32).wrapping_mul(0x2545_F491) | 1;
        for (tt, x) in img.iter_mut().enumerate() {
            let at = &a[tt * R..tt * R + R];
            *x = at[0] * w[0] + at[1] * w[1] + at[2] * w[2] + at[3] * w[3] + 0.01 * xorshift(&mut s);
        }
    });
    DataTensor::from_vec(data, t, &[i, v]).expect("valid shape")
}

/// A random f32 basis of `t` texels and the given ranks.
pub fn random_basis(t: usize, ranks: &[usize]) -> Basis {
    let p: usize = ranks.iter().product();
    Basis::from_f32(t, ranks.to_vec(), random_values(t * p, 7)).expect("valid shape")
}

/// GEMM flops of a fit of a 2-mode tensor: Grams (2·T·F·ΣI_n), the basis products (strongest reduction first,
/// as `tt_core::basis` applies them) and the HOOI projected Grams (`sweeps` sweeps, only when both modes are
/// truncated).
pub fn fit_flops(t: usize, dims: [usize; 2], ranks: [usize; 2], sweeps: usize) -> f64 {
    let t = t as f64;
    let [i, v] = dims.map(|x| x as f64);
    let [ri, rv] = ranks.map(|x| x as f64);
    let grams = 2.0 * t * i * v * (i + v);
    // Basis: the mode with the smaller R/I first.
    let basis = if ri / i <= rv / v {
        2.0 * t * ri * i * v + 2.0 * t * ri * rv * v
    } else {
        2.0 * t * rv * v * i + 2.0 * t * ri * i * rv
    };
    let hooi = if ranks[0] < dims[0] && ranks[1] < dims[1] {
        // Mode 0: project mode 1 (v → rv), Gram of i over i·rv rows; mode 1 likewise.
        let m0 = 2.0 * t * rv * v * i + 2.0 * t * i * rv * i;
        let m1 = 2.0 * t * ri * i * v + 2.0 * t * ri * v * v;
        sweeps as f64 * (m0 + m1)
    } else {
        0.0
    };
    grams + basis + hooi
}

/// Single-thread f32 GEMM rate (GFLOP/s) of faer on an `m³` product: the reference every ratio is taken against.
pub fn gemm_1t_rate(m: usize, reps: usize) -> f64 {
    let a = faer::Mat::<f32>::from_fn(m, m, |i, j| ((i * 7 + j) % 13) as f32);
    let mut c = faer::Mat::<f32>::zeros(m, m);
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let st = std::time::Instant::now();
        faer::linalg::matmul::matmul(c.as_mut(), faer::Accum::Replace, a.as_ref(), a.as_ref(), 1.0, faer::Par::Seq);
        best = best.min(st.elapsed().as_secs_f64());
    }
    2.0 * (m * m * m) as f64 / best / 1e9
}

/// The same-bytes reference for the contraction: a parallel sum of `v` in 1 MiB tasks, each 4096-value piece
/// summed with the library's vectorised dot kernel against a vector of ones (AVX-512 / AVX2 where available), so the
/// reference runs at the machine's read bandwidth, not at the speed of baseline-x86-64 code.
pub fn read_sum(v: &[f32]) -> f32 {
    let ones = vec![1f32; 4096];
    v.par_chunks(1 << 18)
        .map(|c| c.chunks(4096).map(|p| tt_core::contract::dot_f32(p, &ones[..p.len()])).sum::<f32>())
        .sum()
}

/// A second same-bytes reference: a plain parallel sum with 32 independent accumulators, in portable code (baseline
/// x86-64 there), which reads at the memory's bandwidth on CPUs where a dot kernel against ones does not.
pub fn plain_sum(v: &[f32]) -> f32 {
    v.par_chunks(1 << 16)
        .map(|c| {
            let mut acc = [0f32; 32];
            for ch in c.chunks_exact(32) {
                for k in 0..32 {
                    acc[k] += ch[k];
                }
            }
            acc.iter().sum::<f32>()
        })
        .sum()
}

/// A 2-factor-mode tensor of coupled spectra: a sum of `K` = 64 separable terms `w_k · a_k(t) · b_k(i) · c_k(v)`
/// with random (non-orthogonal) factors and slowly decaying weights, plus a positive mean term. Fast to build, but
/// at 81 × 81 → 27 × 61 its HOOI converges in 2 sweeps (measured), so the benches use [`coins_tiled`] instead.
pub fn structured_tensor(t: usize, i: usize, v: usize) -> DataTensor {
    const K: usize = 64;
    let a = random_values(K * t, 11);
    let b = random_values(i * K, 12);
    let c = random_values(v * K, 13);
    // The mixing matrix, images × K: row f = (ii, vv) holds w_k b_k(ii) c_k(vv); term 0 is the positive mean.
    let kr = faer::Mat::<f32>::from_fn(i * v, K, |f, k| {
        let (ii, vv) = (f / v, f % v);
        let w = 1.0 / (1.0 + k as f32).powf(0.4);
        if k == 0 {
            2.0 * (0.5 + b[ii * K]) * (0.5 + c[vv * K])
        } else {
            w * (2.0 * b[ii * K + k] - 1.0) * (2.0 * c[vv * K + k] - 1.0)
        }
    });
    let at = faer::MatRef::from_row_major_slice(&a, K, t);
    let mut data = vec![0f32; t * i * v];
    let out = faer::MatMut::from_row_major_slice_mut(&mut data, i * v, t);
    faer::linalg::matmul::matmul(out, faer::Accum::Replace, kr.as_ref(), at, 1.0, faer::Par::rayon(0));
    DataTensor::from_vec(data, t, &[i, v]).expect("valid shape")
}

/// The coins preset of `tt_synth` at `res`² RGB texels under the Bonn directions (81 × 81): real BTF-like data.
pub fn coins_tensor(res: usize) -> DataTensor {
    let synth = tt_synth::Synth::new(tt_synth::SynthOptions { preset: tt_synth::Preset::Coins, res, seed: 1 })
        .expect("valid synth options");
    let dirs = tt_synth::bonn_directions();
    synth.tensor(&dirs, &dirs).expect("a Bonn-shape tensor")
}

/// [`coins_tensor`] at `res`, its texels repeated to fill `t` texels: the same Grams up to a factor (so the same HOOI
/// sweeps), at a size whose passes time like a large tensor's, without ray-casting every texel of 6561 images.
pub fn coins_tiled(res: usize, t: usize) -> DataTensor {
    let d = coins_tensor(res);
    let t0 = d.texels();
    let mut data = vec![0f32; t * d.images()];
    data.par_chunks_mut(t).enumerate().for_each(|(f, img)| {
        for (k, x) in img.iter_mut().enumerate() {
            *x = d.image(f)[k % t0];
        }
    });
    DataTensor::from_vec(data, t, d.factor_dims()).expect("valid shape")
}

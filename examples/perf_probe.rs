//! Quick throughput probe (not a benchmark; `cargo bench` holds the criterion benches).
use std::time::Instant;
use tt_core::{gram::grams, DataTensor, Source};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (t, i, v) = (args[0], args[1], args[2]);
    let n = t * i * v;
    let mut s = 0x12345u32;
    let data: Vec<f32> = (0..n).map(|_| { s ^= s << 13; s ^= s >> 17; s ^= s << 5; (s >> 8) as f32 / 16777216.0 }).collect();
    let d = DataTensor::from_vec(data, t, &[i, v]).unwrap();
    let m = 1024;
    let a = faer::Mat::<f32>::from_fn(m, m, |i, j| ((i * 7 + j) % 13) as f32);
    let mut c = faer::Mat::<f32>::zeros(m, m);
    let st = Instant::now();
    for _ in 0..5 { faer::linalg::matmul::matmul(c.as_mut(), faer::Accum::Replace, a.as_ref(), a.as_ref(), 1.0, faer::Par::Seq); }
    let gemm1 = 5.0 * 2.0 * (m * m * m) as f64 / st.elapsed().as_secs_f64() / 1e9;
    for _ in 0..3 {
        let st = Instant::now();
        let g = grams(Source::Data(&d));
        let el = st.elapsed().as_secs_f64();
        let flops = 2.0 * t as f64 * (i * v) as f64 * (i + v) as f64;
        println!("gemm1 {gemm1:.1} grams: {:.3}s {:.1} GFLOP/s (ratio {:.2}) {}", el, flops / el / 1e9, flops / el / 1e9 / gemm1, g.len());
    }
}

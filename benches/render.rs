//! Rendering throughput: the planar render (eq. 8) in GB/s of basis read next to a plain parallel read of the same
//! bytes, and the curved-surface render (eq. 9) in pixels per second, for a 256² RGB model at ranks 27 × 61 (the
//! paper's Bonn ranks; 1.3 GB of f32 basis), in f32 and f16.

mod support;

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::DMatrix;
use rayon::prelude::*;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Basis, BasisValues, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
use tt_render::{Renderer, Surface, SurfaceRender};

const RES: usize = 256;
const RI: usize = 27;
const RV: usize = 61;

fn values(n: usize) -> Vec<f32> {
    let mut v = vec![0f32; n];
    v.par_chunks_mut(1 << 16).enumerate().for_each(|(k, c)| {
        let mut s = (k as u32).wrapping_mul(0x9E37_79B9) | 1;
        for x in c {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            *x = (s >> 8) as f32 / 16_777_216.0 - 0.5;
        }
    });
    v
}

fn mode(name: &str, rank: usize) -> FactorMode {
    let dirs = tt_synth::bonn_directions();
    let n = dirs.len();
    let q = DMatrix::<f64>::from_fn(n, rank, |i, j| ((i * 7 + j * 13) % 17) as f64 - 8.0).qr().q();
    FactorMode {
        name: name.into(),
        directions: dirs,
        u: q.columns(0, rank).into_owned(),
        sigma: vec![1.0; n],
        merges: vec![],
    }
}

fn model() -> TensorTexture {
    let texels = RES * RES * 3;
    let basis = Basis::from_f32(texels, vec![RI, RV], values(texels * RI * RV)).expect("valid basis");
    let format =
        ImageFormat { width: RES, height: RES, channels: 3, encoding: ValueEncoding::Unorm8, linearized: false };
    TensorTexture { format, modes: vec![mode(ILLUM, RI), mode(VIEW, RV)], basis, stats: FitStats::default() }
}

fn benches(c: &mut Criterion) {
    let m = model();
    let bytes = m.basis.size_bytes() as u64;
    let vals = match m.basis.values() {
        BasisValues::F32(s) => Arc::clone(s),
        BasisValues::F16(_) => unreachable!("built as f32"),
    };
    let mut g = c.benchmark_group("render");
    g.sample_size(10).measurement_time(std::time::Duration::from_secs(4));
    g.throughput(Throughput::Bytes(bytes));
    g.bench_function("read_sum_reference_f32", |b| b.iter(|| support::plain_sum(vals.as_ref().as_ref())));
    let view = tt_core::Direction::from_degrees(37.0, 23.0).expect("valid");
    let light = tt_core::Direction::from_degrees(52.0, 211.0).expect("valid");
    let mut out = vec![0f32; m.basis.texels()];
    let r = Renderer::new(&m, tt_render::Interp::default()).expect("valid model");
    g.bench_function("plane_f32", |b| b.iter(|| r.render_plane_into(view, light, &mut out).expect("render")));
    let m16 = TensorTexture { basis: m.basis.to_f16(), ..m.clone() };
    let r16 = Renderer::new(&m16, tt_render::Interp::default()).expect("valid model");
    g.bench_function("plane_f16", |b| b.iter(|| r16.render_plane_into(view, light, &mut out).expect("render")));
    g.finish();
    let mut g = c.benchmark_group("render_surface");
    g.sample_size(10).measurement_time(std::time::Duration::from_secs(4));
    let side = 256;
    g.throughput(Throughput::Elements((side * side) as u64));
    for (name, rr) in [("f32", &r), ("f16", &r16)] {
        let opts = SurfaceRender::new(Surface::Sphere, view, light, side, side);
        g.bench_with_input(BenchmarkId::new("sphere_256", name), &opts, |b, o| {
            b.iter(|| rr.render_surface(o).expect("render"))
        });
    }
    g.finish();
}

criterion_group!(render_benches, benches);
criterion_main!(render_benches);

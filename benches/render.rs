//! Rendering throughput: the planar render (eq. 8) in GB/s of basis read next to a plain parallel read of the same
//! bytes, and the curved-surface render (eq. 9) in pixels per second, for a 256² RGB model at ranks 27 × 61 (the
//! paper's Bonn ranks; 1.3 GB of f32 basis), in f32 and f16. Then the interpolants at novel directions: 512² plane
//! and sphere renders with a separable blend (barycentric, thin plate) against the joint `halfvector` one, and the
//! interpolant set-up (`Renderer::new` with `auto`, cross-validation included) for 81 × 81 and 151 × 151 models.

mod support;

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::DMatrix;
use rayon::prelude::*;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::Direction;
use tt_core::{Basis, BasisValues, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
use tt_render::choose::JOINT_CANDIDATES;
use tt_render::{Interp, Renderer, Resolved, Surface, SurfaceRender};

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
    mode_on(name, rank, tt_synth::bonn_directions())
}

/// A mode of `rank` orthonormal columns over `dirs`, with falling singular values (as fitted modes have).
fn mode_on(name: &str, rank: usize, dirs: Vec<Direction>) -> FactorMode {
    let n = dirs.len();
    let q = DMatrix::<f64>::from_fn(n, rank, |i, j| ((i * 7 + j * 13) % 17) as f64 - 8.0).qr().q();
    FactorMode {
        name: name.into(),
        directions: dirs,
        u: q.columns(0, rank).into_owned(),
        sigma: (0..rank).map(|r| 1.0 / (1.0 + r as f64)).collect(),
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

/// 151 directions on θ rings of 12° (UBO2014's count), each ring rotated so that no azimuth repeats.
fn ubo2014_directions() -> Vec<Direction> {
    let mut out = Vec::new();
    for (t, count) in [(0u32, 1u32), (12, 8), (24, 16), (36, 22), (48, 28), (60, 34), (72, 42)] {
        for k in 0..count {
            let phi = f64::from(k) * 360.0 / f64::from(count) + f64::from(t) / 4.0;
            out.push(Direction::new_unchecked(f64::from(t).to_radians(), phi.to_radians()));
        }
    }
    out
}

fn interpolants(c: &mut Criterion) {
    let m = model();
    let view = Direction::from_degrees(37.0, 23.0).expect("valid");
    let light = Direction::from_degrees(52.0, 211.0).expect("valid");
    let joint = Resolved::Joint(JOINT_CANDIDATES[1]);
    let mut g = c.benchmark_group("interp");
    g.sample_size(10).measurement_time(std::time::Duration::from_secs(6));
    for surface in [Surface::Plane, Surface::Sphere] {
        let mut opts = SurfaceRender::new(surface, view, light, 512, 512);
        opts.interp = Interp::Auto;
        for (name, resolved) in [
            ("barycentric", Resolved::Separable { view: Interp::Barycentric, light: Interp::Barycentric }),
            ("tps", Resolved::Separable { view: Interp::ThinPlate, light: Interp::ThinPlate }),
            ("halfvector", joint),
        ] {
            let r = Renderer::with_resolved(&m, resolved).expect("valid model");
            g.bench_with_input(BenchmarkId::new(format!("{surface}_512"), name), &opts, |b, o| {
                b.iter(|| r.render_surface(o).expect("render"))
            });
        }
    }
    // The set-up: triangulations, leave-one-out and cross-validation, and the chosen pair space.
    let small = |dirs: Vec<Direction>, ri: usize, rv: usize| {
        let texels = 64 * 64 * 3;
        let basis = Basis::from_f32(texels, vec![ri, rv], values(texels * ri * rv)).expect("valid basis");
        let format =
            ImageFormat { width: 64, height: 64, channels: 3, encoding: ValueEncoding::Unorm8, linearized: false };
        let modes = vec![mode_on(ILLUM, ri, dirs.clone()), mode_on(VIEW, rv, dirs)];
        TensorTexture { format, modes, basis, stats: FitStats::default() }
    };
    for (name, model) in [
        ("auto_81x81", small(tt_synth::bonn_directions(), 27, 61)),
        ("auto_151x151", small(ubo2014_directions(), 32, 64)),
    ] {
        g.bench_function(BenchmarkId::new("setup", name), |b| {
            b.iter(|| {
                let r = Renderer::new(&model, Interp::Auto).expect("valid model");
                r.resolve(Interp::Auto)
            })
        });
    }
    g.finish();
}

criterion_group!(render_benches, benches, interpolants);
criterion_main!(render_benches);

//! Scratch probe: interpolant set-up time on Bonn-size (81 × 81) and UBO2014-size (151 × 151) models.
use std::time::Instant;

use nalgebra::DMatrix;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Basis, Direction, FactorMode, FitStats, ImageFormat, TensorTexture, ValueEncoding};
use tt_render::{Interp, Renderer, Resolved};

fn rings(r: &[(u32, u32)]) -> Vec<Direction> {
    let mut out = Vec::new();
    for &(t, c) in r {
        for k in 0..c {
            out.push(Direction::new_unchecked(
                f64::from(t).to_radians(),
                (f64::from(k) * 360.0 / f64::from(c) + 3.0 * f64::from(t)).to_radians(),
            ));
        }
    }
    out
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(81);
    let (ri, rv) = (27usize, 61usize);
    let dirs = if n == 151 {
        rings(&[(0, 1), (12, 8), (24, 16), (36, 22), (48, 28), (60, 34), (72, 42)])
    } else {
        tt_synth::bonn_directions()
    };
    let mode = |name: &str, rank: usize| {
        let q = DMatrix::<f64>::from_fn(dirs.len(), rank, |i, j| {
            ((i * 7 + j * 13) % 17) as f64 - 8.0 + (i as f64 * 0.1).sin()
        })
        .qr()
        .q();
        FactorMode {
            name: name.into(),
            directions: dirs.clone(),
            u: q.columns(0, rank).into_owned(),
            sigma: (0..rank).map(|r| 1.0 / (1.0 + r as f64)).collect(),
            merges: vec![],
        }
    };
    let res = 64;
    let texels = res * res * 3;
    let vals: Vec<f32> = (0..texels * ri * rv).map(|k| ((k * 2654435761) % 1000) as f32 / 1000.0 - 0.5).collect();
    let m = TensorTexture {
        format: ImageFormat { width: res, height: res, channels: 3, encoding: ValueEncoding::Float, linearized: false },
        modes: vec![mode(ILLUM, ri), mode(VIEW, rv)],
        basis: Basis::from_f32(texels, vec![ri, rv], vals).unwrap(),
        stats: FitStats::default(),
    };
    let t = Instant::now();
    let r = Renderer::new(&m, Interp::Barycentric).unwrap();
    println!("new(barycentric): {:.3} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let sep = (r.view_hemisphere().choose(r.view_mode()), r.light_hemisphere().choose(r.illum_mode()));
    println!("per-mode choose: {:.3} s -> {:?}", t.elapsed().as_secs_f64(), sep);
    for c in [
        Resolved::Separable { view: sep.0, light: sep.1 },
        Resolved::Separable { view: Interp::Barycentric, light: Interp::Barycentric },
    ]
    .into_iter()
    .chain(tt_render::choose::JOINT_CANDIDATES.iter().map(|&p| Resolved::Joint(p)))
    {
        let t = Instant::now();
        let e = r.cross_validate(&[c]);
        println!("cv {c}: {:.3} s ({:.3e})", t.elapsed().as_secs_f64(), e[0].1);
    }
    let t = Instant::now();
    let r = Renderer::new(&m, Interp::Auto).unwrap();
    println!("new(auto): {:.3} s -> {}", t.elapsed().as_secs_f64(), r.resolve(Interp::Auto));
    let view = Direction::from_degrees(37.0, 23.0).unwrap();
    {
        let rr = Renderer::with_resolved(&m, Resolved::Joint(tt_render::choose::JOINT_CANDIDATES[1])).unwrap();
        for k in 0..5 {
            let v = Direction::from_degrees(10.0 + 9.0 * k as f64, 31.0 * k as f64).unwrap();
            let l = Direction::from_degrees(50.0 - 7.0 * k as f64, 200.0 + 17.0 * k as f64).unwrap();
            let w = rr.pair_weights(v, l, Interp::Auto);
            let nv = dirs.len();
            let mut li: Vec<usize> = w.entries().iter().map(|&(p, _)| p / nv).collect();
            li.sort();
            li.dedup();
            let mut vi: Vec<usize> = w.entries().iter().map(|&(p, _)| p % nv).collect();
            vi.sort();
            vi.dedup();
            let big = |t: f64| w.entries().iter().filter(|&&(_, x)| x.abs() > t).count();
            let mass = |t: f64| w.entries().iter().filter(|&&(_, x)| x.abs() <= t).map(|&(_, x)| x.abs()).sum::<f64>();
            println!(
                "entries {} lights {} views {} |w|>1e-3: {} >1e-2: {} mass<=1e-2: {:.4}",
                w.entries().len(),
                li.len(),
                vi.len(),
                big(1e-3),
                big(1e-2),
                mass(1e-2)
            );
        }
    }
    let light = Direction::from_degrees(52.0, 211.0).unwrap();
    for surface in [tt_render::Surface::Plane, tt_render::Surface::Sphere] {
        for c in [
            Resolved::Separable { view: sep.0, light: sep.1 },
            Resolved::Separable { view: Interp::ThinPlate, light: Interp::ThinPlate },
            Resolved::Joint(tt_render::choose::JOINT_CANDIDATES[1]),
        ] {
            let rr = Renderer::with_resolved(&m, c).unwrap();
            let mut opts = tt_render::SurfaceRender::new(surface, view, light, 512, 512);
            opts.interp = Interp::Auto;
            let _ = rr.render_surface(&opts).unwrap();
            let t = Instant::now();
            for _ in 0..3 {
                let _ = rr.render_surface(&opts).unwrap();
            }
            println!("{surface} 512² {c}: {:.3} s", t.elapsed().as_secs_f64() / 3.0);
        }
    }
}

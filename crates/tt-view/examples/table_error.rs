//! The error of the curved surfaces' table of joint weights ([`tt_view::table`]) against the exact per-pixel
//! lookup: `cargo run --release -p tt-view --example table_error -- [RES] [pca]`.
//!
//! Fits the synthetic coins at RES² (default 32) over the paper's 21 lights × 37 views (`pca`: the PCA with 40
//! components, viewed in its two-mode form), and for the browser test's frames and a few more renders the sphere
//! and the cylinder at 256² twice on the CPU: `tt_render::Renderer::render_surface` (exact per pixel) and
//! [`tt_view::table::render_tabled`] (each pixel's W blended bilinearly from the table, f32 and half-float
//! tables), at several table sizes. Prints PSNR (peak 1) and the largest absolute error over the image's values,
//! the time to make one table (with a warm renderer) and the bytes one frame sends ([`Table::to_spans_f16`]).

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::Instant;

use tt_core::Direction;
use tt_render::{Interp, Renderer, Surface, SurfaceRender};
use tt_view::layout::Prepared;
use tt_view::table::{render_tabled, Table};

const SIZE: usize = 256;

/// (surface, view θ,φ, light θ,φ, tile)
const FRAMES: [(Surface, [f64; 2], [f64; 2], f64); 6] = [
    (Surface::Sphere, [20.0, 100.0], [45.0, 30.0], 1.0),
    (Surface::Sphere, [60.0, 300.0], [70.0, 160.0], 2.0),
    (Surface::Sphere, [0.0, 0.0], [30.0, 250.0], 1.0),
    (Surface::Cylinder, [35.0, 250.0], [72.0, 313.0], 2.0),
    (Surface::Cylinder, [70.0, 10.0], [40.0, 120.0], 1.0),
    (Surface::Cylinder, [0.0, 0.0], [60.0, 90.0], 1.0),
];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let res = args.iter().find_map(|a| a.parse().ok()).unwrap_or(32);
    let pca = args.iter().any(|a| a == "pca");
    let model = if pca { common::synth_pca(res, 40) } else { common::synth_model(res) };
    let source = Arc::new(model);
    let r = Renderer::new(&source, Interp::default()).unwrap();
    println!("model {res}² {}, interpolant {}", if pca { "PCA 40" } else { "TensorTextures" }, r.resolve(Interp::Auto));
    let p = Prepared::new(Arc::clone(&source), &tt_view::layout::view_ranks(&source).unwrap()).unwrap();
    let viewed = p.renderer().unwrap();
    println!(
        "| surface | view | light | tile | table | entries computed | ms | MB sent | PSNR f32 | max err f32 | \
         PSNR f16 | max err f16 |"
    );
    println!("|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|");
    for (surface, v, l, tile) in FRAMES {
        let opts = SurfaceRender {
            surface,
            view: Direction::from_degrees(v[0], v[1]).unwrap(),
            light: Direction::from_degrees(l[0], l[1]).unwrap(),
            width: SIZE,
            height: SIZE,
            tile,
            interp: Interp::default(),
        };
        let exact = r.render_surface(&opts).unwrap();
        let sizes: Vec<[usize; 2]> = match surface {
            Surface::Sphere => vec![[32, 16], [64, 32], [96, 48], [128, 64], [256, 128]],
            _ => vec![[64, 1], [128, 1], [256, 1], [512, 1], [1024, 1]],
        };
        for size in sizes {
            let t = Instant::now();
            let table = Table::new(&viewed, surface, opts.view, opts.light, size).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let mut line = format!(
                "| {surface} | {v:?} | {l:?} | {tile} | {}×{} | {} of {} | {ms:.0} | {:.2} |",
                size[0],
                size[1],
                table.computed.iter().filter(|&&c| c).count(),
                size[0] * size[1],
                table.to_spans_f16().len() as f64 / 1e6
            );
            for t in [table.clone(), table.rounded_f16()] {
                let img = render_tabled(&p.model, &t, &opts).unwrap();
                let (db, max) = common::float_error(&img.data, &exact.data, img.channels);
                line += &format!(" {db:.1} | {max:.4} |");
            }
            println!("{line}");
        }
    }
}

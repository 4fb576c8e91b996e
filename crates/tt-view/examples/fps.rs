//! Frames per second of the viewer in headless Chromium (software WebGL) against `tt render` of the same frame on
//! the CPU, measured in the same run.
//!
//! `cargo run --release -p tt-view --example fps -- RES [ILLUM_RANK VIEW_RANK] [CAP_MIB]`: fits the synthetic
//! coins at RES² over the paper's 21 lights × 37 views, compresses to the given ranks (HOOI), serves it with a
//! basis cap of CAP_MIB (default 512; smaller caps force the viewer's reduction) and renders 512² frames of the
//! plane and the sphere. `… -- RES pca K [CAP_MIB]` does the same for the PCA of the images with K components. The page's own timer (`#bench`) runs under Chromium's virtual time, so each browser figure is the
//! wall-clock difference of two page loads that draw N₁ and N₂ frames, divided by N₂ − N₁.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use tt_core::fit::compress;
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Direction, Ranks};
use tt_render::{Interp, Renderer, Surface, SurfaceRender};
use tt_view::{serve, ViewOptions};

const SIZE: usize = 512;
const N1: usize = 1;
const N2: usize = 4;

fn main() {
    let pca = std::env::args().any(|a| a == "pca");
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let res = args.first().copied().unwrap_or(128);
    let Some(bin) = common::chromium() else {
        eprintln!("SKIPPED: chromium not found");
        return;
    };
    let t = Instant::now();
    let (model, cap) = if pca {
        (common::synth_pca(res, args.get(1).copied().unwrap_or(111)), args.get(2).copied().unwrap_or(512))
    } else {
        let mut model = common::synth_model(res);
        if let (Some(&a), Some(&b)) = (args.get(1), args.get(2)) {
            model = compress(&model, &Ranks::from([(ILLUM, a), (VIEW, b)]), &HooiOptions::default(), &|_| {}).unwrap();
        }
        (model, args.get(3).copied().unwrap_or(512))
    };
    eprintln!("model {res}² ranks {:?} built in {:.1} s", model.basis.ranks(), t.elapsed().as_secs_f64());
    let server = serve(model.clone(), &ViewOptions { max_basis_bytes: cap << 20, ..Default::default() }).unwrap();
    let r = Renderer::new(&model, Interp::default()).unwrap();
    let (view, light) = ([30.0, 45.0], [60.0, 200.0]);
    println!("| model | viewed ranks | surface | browser ms/frame | browser fps | CPU `tt render` ms | ratio |");
    println!("|---|---|---|---:|---:|---:|---:|");
    for surface in [Surface::Plane, Surface::Sphere] {
        let url = |n: usize| {
            format!(
                "{}?view={},{}&light={},{}&surface={}&size={SIZE}&bench={n}",
                server.url(),
                view[0],
                view[1],
                light[0],
                light[1],
                surface.name()
            )
        };
        let load = |n: usize| {
            let t = Instant::now();
            let dom = common::dump_dom(&bin, &url(n), SIZE + 340, SIZE);
            let secs = t.elapsed().as_secs_f64();
            let line = dom.lines().find(|l| l.contains("bench frames=")).unwrap_or("").trim().to_string();
            let ranks =
                dom.split("ranks ").nth(1).map(|s| s.split(" ·").next().unwrap_or("").to_string()).unwrap_or_default();
            (secs, line, ranks)
        };
        let (a, _, _) = load(N1);
        let (b, line, ranks) = load(N2);
        let ms = (b - a) / (N2 - N1) as f64 * 1e3;
        assert!(!line.is_empty(), "{surface}: the page did not finish its {N2} frames");
        let opts = SurfaceRender {
            surface,
            view: Direction::from_degrees(view[0], view[1]).unwrap(),
            light: Direction::from_degrees(light[0], light[1]).unwrap(),
            width: SIZE,
            height: SIZE,
            tile: 1.0,
            interp: Interp::default(),
        };
        let _ = r.render_surface(&opts).unwrap();
        let mut cpu = Vec::new();
        for _ in 0..3 {
            let t = Instant::now();
            let _ = r.render_surface(&opts).unwrap();
            cpu.push(t.elapsed().as_secs_f64() * 1e3);
        }
        cpu.sort_by(f64::total_cmp);
        let cpu_ms = cpu[1];
        println!(
            "| {res}² {:?} | {ranks} | {surface} | {ms:.0} | {:.2} | {cpu_ms:.0} | {:.2} |",
            model.basis.ranks(),
            1e3 / ms,
            cpu_ms / ms
        );
    }
    server.stop();
}

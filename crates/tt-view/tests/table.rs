//! The curved surfaces' table of joint weights ([`tt_view::table`]) against the exact per-pixel lookup: the page's
//! render, emulated on the CPU with each pixel's W blended bilinearly from the half-float table, matches
//! `tt_render::Renderer::render_surface` (W looked up per pixel) of the model file on the sphere and the cylinder,
//! within the table's measured error; every tap a drawn pixel takes is a computed entry; the spans sent hold
//! exactly the computed entries.

mod common;

use std::sync::Arc;

use common::{float_error, synth_model, synth_pca};
use tt_core::{Direction, TensorTexture};
use tt_render::surface::{intersect, pixel_ray};
use tt_render::{Interp, Renderer, Resolved, Surface, SurfaceRender};
use tt_view::layout::{view_ranks, Prepared};
use tt_view::table::{render_tabled, table_size, Table};

const SIZE: usize = 128;

/// (surface, view θ,φ, light θ,φ, tile): the browser test's curved frames, a top view, a grazing view.
const FRAMES: [(Surface, [f64; 2], [f64; 2], f64); 6] = [
    (Surface::Sphere, [20.0, 100.0], [45.0, 30.0], 1.0),
    (Surface::Sphere, [0.0, 0.0], [30.0, 250.0], 1.0),
    (Surface::Sphere, [60.0, 300.0], [70.0, 160.0], 2.0),
    (Surface::Cylinder, [35.0, 250.0], [72.0, 313.0], 2.0),
    (Surface::Cylinder, [0.0, 0.0], [60.0, 90.0], 1.0),
    (Surface::Cylinder, [70.0, 10.0], [40.0, 120.0], 1.0),
];

fn opts(surface: Surface, v: [f64; 2], l: [f64; 2], tile: f64) -> SurfaceRender {
    SurfaceRender {
        surface,
        view: Direction::from_degrees(v[0], v[1]).unwrap(),
        light: Direction::from_degrees(l[0], l[1]).unwrap(),
        width: SIZE,
        height: SIZE,
        tile,
        interp: Interp::default(),
    }
}

/// The tabled render of every frame against `tt render`'s exact one, at the page's table sizes and precision:
/// asserts PSNR (peak 1) ≥ `min_db` and max |error| ≤ `max_err` per surface, `[sphere, cylinder]`.
fn check(model: TensorTexture, min_db: [f64; 2], max_err: [f64; 2]) {
    let source = Arc::new(model);
    let exact = Renderer::new(&source, Interp::default()).unwrap();
    assert!(matches!(exact.resolve(Interp::default()), Resolved::Joint(_)), "the default should resolve joint here");
    let p = Prepared::new(Arc::clone(&source), &view_ranks(&source).unwrap()).unwrap();
    assert!(p.is_joint());
    for (surface, v, l, tile) in FRAMES {
        let o = opts(surface, v, l, tile);
        let table = p.table(surface, o.view, o.light).unwrap();
        let size = table_size(surface, p.model.basis.per_texel()).unwrap();
        assert_eq!([table.nu, table.nv], size);
        let want = exact.render_surface(&o).unwrap();
        let got = render_tabled(&p.model, &table.rounded_f16(), &o).unwrap();
        let (db, max) = float_error(&got.data, &want.data, got.channels);
        let computed = table.computed.iter().filter(|&&c| c).count();
        let bytes = table.to_spans_f16().len();
        eprintln!(
            "{surface} view {v:?} light {l:?} tile {tile}: {}×{} table ({computed} entries computed, {:.2} MB sent): \
             {db:.1} dB, max |error| {max:.4}",
            table.nu,
            table.nv,
            bytes as f64 / 1e6
        );
        let k = usize::from(surface == Surface::Cylinder);
        assert!(db >= min_db[k], "{surface} view {v:?} light {l:?}: {db:.1} dB < {} dB", min_db[k]);
        assert!(max <= max_err[k], "{surface} view {v:?} light {l:?}: max |error| {max} > {}", max_err[k]);
        // Alpha (the silhouette) is the scene's, not the table's.
        let alpha =
            |img: &tt_render::RenderImage| img.data.chunks_exact(img.channels).map(|p| p[3]).collect::<Vec<_>>();
        assert_eq!(alpha(&got), alpha(&want));
    }
}

/// On the fitted synthetic coins (32², full rank 21 × 37): the sphere's 128 × 64 table is within 60 dB and 0.015 of
/// the exact lookup, the cylinder's 512 entries within 76 dB and 0.001 (values on [0, 1]; the measured figures are
/// printed, docs in `tt_view::table`).
#[test]
fn the_table_is_close_to_the_exact_lookup() {
    check(synth_model(32), [60.0, 76.0], [0.015, 0.001]);
}

/// The same for a PCA model (40 components), whose table is of its exact two-mode form's W, against `tt render`
/// of the PCA model itself.
#[test]
fn the_table_of_a_pca_model_is_close_to_the_exact_lookup() {
    check(synth_pca(32, 40), [60.0, 76.0], [0.015, 0.001]);
}

#[test]
fn drawn_pixels_tap_only_computed_entries_and_spans_hold_them() {
    let source = Arc::new(synth_model(8));
    let p = Prepared::new(Arc::clone(&source), &[21, 37]).unwrap();
    for (surface, v, l, tile) in FRAMES {
        let o = opts(surface, v, l, tile);
        // Coarse tables, where one cell spans the most.
        for size in [[16, 8], [8, 2], [8, 1]].into_iter().filter(|s| (s[1] == 1) == (surface == Surface::Cylinder)) {
            let table = Table::new(&p.renderer().unwrap(), surface, o.view, o.light, size).unwrap();
            let (vw, lw) = (o.view.to_unit(), o.light.to_unit());
            let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            // A finer sweep of the image than the renders.
            let fine = SurfaceRender { width: 4 * SIZE, height: 4 * SIZE, ..o };
            for k in 0..fine.width * fine.height {
                let (ro, rd) = pixel_ray(&fine, k % fine.width, k / fine.width);
                let Some(sp) = intersect(surface, ro, rd) else { continue };
                if !(dot(lw, sp.normal) > 0.0 && dot(vw, sp.normal) > 0.0) {
                    continue;
                }
                for (e, w) in table.taps(sp.u, sp.v) {
                    assert!(w == 0.0 || table.computed[e], "{surface} {size:?}: pixel {k} taps entry {e}");
                }
            }
            // The spans are the computed entries, once each.
            let mut seen = vec![false; table.computed.len()];
            for (j, i0, len) in table.spans() {
                for i in i0..i0 + len {
                    assert!(!seen[j * table.nu + i]);
                    seen[j * table.nu + i] = true;
                }
            }
            assert_eq!(seen, table.computed, "{surface} {size:?}");
            let bytes = table.to_spans_f16();
            let texels: usize = table.spans().iter().map(|s| s.2).sum();
            assert_eq!(bytes.len(), 4 + 12 * table.spans().len() + texels * (21 * 37usize).div_ceil(4) * 8);
        }
    }
    // Entries are the exact lookup at their own surface point: at the centre of entry (i, j) the table gives it.
    let r = p.renderer().unwrap();
    let o = opts(Surface::Sphere, [20.0, 100.0], [45.0, 30.0], 1.0);
    let table = Table::new(&r, Surface::Sphere, o.view, o.light, [16, 8]).unwrap();
    let (i, j) = (5, 4);
    let (lambda, beta) = (
        -std::f64::consts::PI + 2.0 * std::f64::consts::PI * 5.5 / 16.0,
        -90f64.to_radians() + 4.0 * 180f64.to_radians() / 7.0,
    );
    assert!(table.computed[j * 16 + i]);
    let mut w = vec![0.0; table.per];
    table.sample_into(lambda / std::f64::consts::PI + 0.5, beta / std::f64::consts::PI + 0.5, &mut w);
    let e = &table.values[(j * 16 + i) * table.per..(j * 16 + i + 1) * table.per];
    for (a, &b) in w.iter().zip(e) {
        assert!((a - f64::from(b)).abs() <= 1e-9 * (1.0 + a.abs()), "{a} vs {b}");
    }
}

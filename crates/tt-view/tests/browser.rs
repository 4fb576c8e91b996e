//! The viewer in a real browser: headless Chromium (software WebGL) loads the page for a fitted synthetic model,
//! and the screenshot's canvas matches `tt_render`'s CPU render of the same scene (eq. 8 on the plane, eq. 9 on
//! curved surfaces) with the same interpolant at ≥ 35 dB PSNR, for a TensorTextures model and for a PCA model:
//! with the default interpolant, which resolves joint on these models (W per frame on the plane, a table of W on
//! curved surfaces), and with a separable one (per-mode vectors and grids).

mod common;

use common::{chromium, psnr, screenshot, synth_model, synth_pca};
use tt_core::Direction;
use tt_core::TensorTexture;
use tt_render::{Interp, Renderer, Resolved, Surface, SurfaceRender};
use tt_view::{serve, ViewOptions};

const SIZE: usize = 128;

/// (surface, view θ,φ, light θ,φ, tile)
const CASES: [(Surface, [f64; 2], [f64; 2], f64); 4] = [
    (Surface::Plane, [30.0, 45.0], [60.0, 200.0], 1.0),
    (Surface::Sphere, [20.0, 100.0], [45.0, 30.0], 1.0),
    // An off-axis light, low and between the sampled rings, on a tiled cylinder.
    (Surface::Cylinder, [35.0, 250.0], [72.0, 313.0], 2.0),
    (Surface::Plane, [0.0, 0.0], [80.0, 123.0], 1.0),
];

#[test]
fn screenshots_match_the_cpu_render() {
    let Some(bin) = chromium() else {
        eprintln!("SKIPPED: chromium not found (install Debian's `chromium`, or set TT_CHROMIUM)");
        return;
    };
    check_screenshots(&bin, &synth_model(32), Interp::default(), &CASES);
}

/// A PCA model (40 components, one joint `illum*view` mode), viewed in its two-mode form, against `tt render` of
/// the PCA model itself on the plane, the sphere and the cylinder.
#[test]
fn pca_screenshots_match_the_cpu_render() {
    let Some(bin) = chromium() else {
        eprintln!("SKIPPED: chromium not found (install Debian's `chromium`, or set TT_CHROMIUM)");
        return;
    };
    check_screenshots(&bin, &synth_pca(32, 40), Interp::default(), &CASES[..3]);
}

/// A separable interpolant (natural neighbours on both modes): the per-mode vectors on the plane and the direction
/// grids on curved surfaces, for both kinds of model.
#[test]
fn separable_screenshots_match_the_cpu_render() {
    let Some(bin) = chromium() else {
        eprintln!("SKIPPED: chromium not found (install Debian's `chromium`, or set TT_CHROMIUM)");
        return;
    };
    check_screenshots(&bin, &synth_model(32), Interp::NaturalNeighbor, &CASES[..3]);
    check_screenshots(&bin, &synth_pca(32, 40), Interp::NaturalNeighbor, &CASES[..3]);
}

fn check_screenshots(
    bin: &std::path::Path,
    model: &TensorTexture,
    interp: Interp,
    cases: &[(Surface, [f64; 2], [f64; 2], f64)],
) {
    let server = serve(model.clone(), &ViewOptions { interp, ..ViewOptions::default() }).unwrap();
    let r = Renderer::new(model, interp).unwrap();
    let resolved = r.resolve(interp);
    // The default is the joint interpolant on these models; the test of a separable one says so.
    assert_eq!(matches!(resolved, Resolved::Joint(_)), interp == Interp::default(), "{resolved}");
    let kind = if model.is_pca() { "PCA" } else { "TensorTextures" };
    for &(surface, v, l, tile) in cases {
        let url = format!(
            "{}?view={},{}&light={},{}&surface={}&size={SIZE}&tile={tile}",
            server.url(),
            v[0],
            v[1],
            l[0],
            l[1],
            surface.name()
        );
        let shot = screenshot(bin, &url, SIZE + 340, SIZE + 200);
        let opts = SurfaceRender {
            surface,
            view: Direction::from_degrees(v[0], v[1]).unwrap(),
            light: Direction::new_unchecked(l[0].to_radians(), l[1].to_radians()),
            width: SIZE,
            height: SIZE,
            tile,
            interp,
        };
        let img = r.render_surface(&opts).unwrap();
        // Over the page's black background, with the canvas's 8-bit rounding.
        let reference: Vec<f64> = img
            .data
            .chunks_exact(4)
            .flat_map(|p| p[..3].iter().map(|&x| (f64::from(x).clamp(0.0, 1.0) * 255.0).round()).collect::<Vec<_>>())
            .collect();
        let lit = reference.iter().filter(|&&x| x > 8.0).count();
        assert!(lit > SIZE * SIZE / 4, "{surface}: the reference is mostly dark ({lit} lit values)");
        let db = psnr(&shot, SIZE, SIZE, &reference);
        eprintln!("{kind}, {resolved}: {surface} view {v:?} light {l:?} tile {tile}: {db:.2} dB");
        assert!(db >= 35.0, "{surface} view {v:?} light {l:?}: {db:.1} dB < 35 dB ({url})");
    }
    server.stop();
}

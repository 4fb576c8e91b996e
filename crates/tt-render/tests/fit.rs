//! The same properties with a real full-rank fit (tt_core::fit) instead of the identity-basis model: the mode
//! matrices are then dense orthogonal matrices, so exactness at samples and the image blend test the whole chain.

mod common;

use common::{data, deg, lights, rel_diff, views};
use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{ImageFormat, ValueEncoding};
use tt_render::{Interp, Renderer};

#[test]
fn full_rank_fit_reproduces_samples_and_blends_images() {
    let (w, h, c) = (4, 3, 2);
    let (ls, vs) = (lights(), views());
    let d = data(w * h * c, ls.len(), vs.len());
    let f = fit(&d, &[ILLUM, VIEW], &FitOptions::default()).unwrap();
    let format = ImageFormat { width: w, height: h, channels: c, encoding: ValueEncoding::Float, linearized: false };
    let m = f.into_model(format, vec![(ILLUM.into(), ls.clone()), (VIEW.into(), vs.clone())]).unwrap();
    assert!(m.modes[0].u.iter().filter(|x| x.abs() > 1e-3).count() > ls.len(), "U is not dense");
    for interp in [Interp::Barycentric, Interp::ThinPlate] {
        let r = Renderer::new(&m, interp).unwrap();
        for (i, &l) in ls.iter().enumerate().step_by(3) {
            for (v, &vd) in vs.iter().enumerate().step_by(2) {
                let img = r.render_plane(vd, l).unwrap();
                assert!(rel_diff(&img, d.image(i * vs.len() + v)) <= 1e-5, "{interp}: light {i} view {v}");
            }
        }
    }
    // Barycentric at a novel pair: the blend of the neighbouring images with the lookup's own weights.
    let r = Renderer::new(&m, Interp::Barycentric).unwrap();
    let (view, light) = (deg(40.0, 200.0), deg(45.0, 300.0));
    let (wv, wl) = r.lookup(view, light, Interp::Barycentric).unwrap();
    let mut blend = vec![0f64; d.texels()];
    for &(a, ba) in wl.entries() {
        for &(v, bb) in wv.entries() {
            for (o, &x) in blend.iter_mut().zip(d.image(a * vs.len() + v)) {
                *o += ba * bb * f64::from(x);
            }
        }
    }
    let blend: Vec<f32> = blend.into_iter().map(|x| x as f32).collect();
    assert!(rel_diff(&r.render_plane(view, light).unwrap(), &blend) <= 1e-5);
}

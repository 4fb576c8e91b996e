//! PCA as a renderable model (one joint `illum*view` mode): exact at the samples with a full basis, the
//! novel-direction render equal to the product-weight blend of the sampled images projected on the K
//! eigentextures (an independent dense SVD), curved surfaces equal to the full-rank TensorTextures render, and
//! `Interp::Auto`'s leave-one-out errors equal to those of the full-rank TensorTextures model of the same data.

mod common;

use common::{deg, lights, rel_diff, views};
use nalgebra::DMatrix;
use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::pca::fit_pca;
use tt_core::{DataTensor, Direction, ImageFormat, MergedMode, TensorTexture, ValueEncoding};
use tt_render::{Interp, Renderer, Surface, SurfaceRender};

const W: usize = 8;
const H: usize = 6;
const C: usize = 3;

/// A value for every (texel, light, view) with no low-rank structure (a hash), plus a smooth part.
fn value(t: usize, i: usize, v: usize) -> f32 {
    let x = ((t as f64) * 12.9898 + (i as f64) * 78.233 + (v as f64) * 37.719).sin() * 43758.5453;
    (0.5 + 0.3 * (x - x.floor()) + 0.2 * ((t as f64) * 0.3 + (i as f64) * 0.2).cos()) as f32
}

fn format() -> ImageFormat {
    ImageFormat { width: W, height: H, channels: C, encoding: ValueEncoding::Float, linearized: false }
}

/// The data tensor D (texels × illum × view) and its directions.
fn data() -> (DataTensor, Vec<Direction>, Vec<Direction>) {
    let (ls, vs) = (lights(), views());
    let d = DataTensor::from_fn(W * H * C, &[ls.len(), vs.len()], |t, idx| value(t, idx[0], idx[1])).unwrap();
    (d, ls, vs)
}

fn pca(k: usize) -> (TensorTexture, DataTensor, Vec<Direction>, Vec<Direction>) {
    let (d, ls, vs) = data();
    let merges = vec![
        MergedMode { name: ILLUM.into(), directions: ls.clone() },
        MergedMode { name: VIEW.into(), directions: vs.clone() },
    ];
    let (m, _) = fit_pca(d.clone(), merges, format(), k, &|_| {}).unwrap();
    (m, d, ls, vs)
}

/// The top-k left singular vectors of D_(texel) (`texels × k`), from nalgebra's dense SVD of the images, sorted
/// by singular value.
fn eigentextures(d: &DataTensor, k: usize) -> DMatrix<f64> {
    let (t, s) = (d.texels(), d.images());
    let m = DMatrix::from_fn(t, s, |i, j| f64::from(d.image(j)[i]));
    let svd = m.svd(true, false);
    let u = svd.u.unwrap();
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    DMatrix::from_fn(t, k, |i, c| u[(i, order[c])])
}

#[test]
fn full_basis_reproduces_every_sample() {
    let (_, d, _, _) = pca(1);
    let rank = d.texels().min(d.images());
    // K = all samples (the null space included), and K = the rank of the data (texels < samples here).
    for k in [d.images(), rank] {
        let (m, d, ls, vs) = pca(k);
        assert!(m.is_pca() && m.modes[0].name == "illum*view" && m.basis.ranks() == [k]);
        for interp in [Interp::Barycentric, Interp::ThinPlate, Interp::Auto] {
            let r = Renderer::new(&m, interp).unwrap();
            for (i, &l) in ls.iter().enumerate() {
                for (v, &vd) in vs.iter().enumerate() {
                    let img = r.render_plane(vd, l).unwrap();
                    // The data tensor's flat order: light il, view iv is image il · n_view + iv.
                    let want = d.image(i * vs.len() + v);
                    let e = rel_diff(&img, want);
                    // f32 contractions of up to 144 terms: 2.3e-5 with the scalar kernels.
                    assert!(e <= 5e-5, "K = {k}, {interp}: light {i} view {v}: relative difference {e:e}");
                }
            }
        }
    }
}

#[test]
fn novel_direction_is_the_projected_blend() {
    let k = 40;
    let (m, d, _, vs) = pca(k);
    let uk = eigentextures(&d, k);
    let pairs =
        [(deg(40.0, 200.0), deg(45.0, 300.0)), (deg(12.0, 33.0), deg(70.0, 95.0)), (deg(50.0, 10.0), deg(5.0, 250.0))];
    for interp in [Interp::Barycentric, Interp::ThinPlate] {
        let r = Renderer::new(&m, interp).unwrap();
        for &(view, light) in &pairs {
            let (wv, wl) = r.lookup(view, light, interp).unwrap();
            // The blend of the sampled images with the product weights…
            let mut blend = nalgebra::DVector::zeros(d.texels());
            for &(a, ba) in wl.entries() {
                for &(v, bb) in wv.entries() {
                    for (o, &x) in blend.iter_mut().zip(d.image(a * vs.len() + v)) {
                        *o += ba * bb * f64::from(x);
                    }
                }
            }
            // …projected on the K eigentextures.
            let want: Vec<f32> = (&uk * (uk.transpose() * &blend)).iter().map(|&x| x as f32).collect();
            let got = r.render_plane(view, light).unwrap();
            assert!(rel_diff(&got, &want) <= 1e-4, "{interp} at {view:?}, {light:?}: {}", rel_diff(&got, &want));
            // Not the unprojected blend: the truncation to K matters at this K.
            let raw: Vec<f32> = blend.iter().map(|&x| x as f32).collect();
            assert!(rel_diff(&got, &raw) > 1e-3);
        }
    }
}

/// The full-rank TensorTextures model of the same data.
fn tensortextures(d: &DataTensor, ls: &[Direction], vs: &[Direction]) -> TensorTexture {
    let f = fit(d, &[ILLUM, VIEW], &FitOptions::default()).unwrap();
    f.into_model(format(), vec![(ILLUM.into(), ls.to_vec()), (VIEW.into(), vs.to_vec())]).unwrap()
}

#[test]
fn curved_surfaces_match_the_full_rank_tensortexture() {
    let (m, d, ls, vs) = pca(d_images());
    let tt = tensortextures(&d, &ls, &vs);
    for surface in [Surface::Sphere, Surface::Cylinder] {
        let mut opts = SurfaceRender::new(surface, deg(35.0, 20.0), deg(50.0, 140.0), 24, 20);
        opts.interp = Interp::Barycentric;
        let a = Renderer::new(&m, opts.interp).unwrap().render_surface(&opts).unwrap();
        let b = Renderer::new(&tt, opts.interp).unwrap().render_surface(&opts).unwrap();
        assert_eq!((a.width, a.height, a.channels), (b.width, b.height, b.channels));
        assert!(b.data.iter().filter(|&&x| x > 0.0).count() > 100, "{surface}: the surface covers few pixels");
        assert!(rel_diff(&a.data, &b.data) <= 1e-4, "{surface}: {}", rel_diff(&a.data, &b.data));
    }
}

fn d_images() -> usize {
    lights().len() * views().len()
}

#[test]
fn auto_minimises_the_same_leave_one_out_error_as_tensortextures() {
    let (m, d, ls, vs) = pca(d_images());
    let tt = tensortextures(&d, &ls, &vs);
    let (rp, rt) = (Renderer::new(&m, Interp::Auto).unwrap(), Renderer::new(&tt, Interp::Auto).unwrap());
    // Both are Σ over held-out samples of the squared image error of predicting them from the others.
    for &interp in Interp::AUTO_CANDIDATES {
        for (p, t) in [
            (
                rp.light_hemisphere().loo_error(rp.illum_mode(), interp),
                rt.light_hemisphere().loo_error(rt.illum_mode(), interp),
            ),
            (
                rp.view_hemisphere().loo_error(rp.view_mode(), interp),
                rt.view_hemisphere().loo_error(rt.view_mode(), interp),
            ),
        ] {
            assert!(t > 0.0 && (p - t).abs() <= 1e-5 * t, "{interp}: PCA {p} vs TensorTextures {t}");
        }
    }
    assert_eq!(rp.resolve(Interp::Auto), rt.resolve(Interp::Auto));
}

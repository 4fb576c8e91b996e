//! Planar rendering (eq. 8) with a full-rank model: samples are reproduced, novel directions are the barycentric
//! blend of the neighbouring sample images, smooth interpolants are continuous.

mod common;

use common::{cramer, deg, model, proj, rel_diff};
use tt_core::mode::VIEW;
use tt_core::{DataTensor, Direction};
use tt_render::{Interp, RenderError, Renderer, Weights};

const ALL: [Interp; 3] = [Interp::Barycentric, Interp::NaturalNeighbor, Interp::ThinPlate];

fn image(d: &DataTensor, i: usize, v: usize) -> Vec<f32> {
    d.image(i * d.factor_dims()[1] + v).to_vec()
}

#[test]
fn full_rank_render_at_samples_reproduces_the_input_images() {
    let (m, d) = model(3, 2, 3);
    for interp in ALL {
        let r = Renderer::new(&m, interp).unwrap();
        let (ls, vs) = (r.illum_mode().directions.clone(), r.view_mode().directions.clone());
        for (i, &l) in ls.iter().enumerate() {
            for (v, &vd) in vs.iter().enumerate() {
                let img = r.render_plane(vd, l).unwrap();
                assert!(rel_diff(&img, &image(&d, i, v)) <= 1e-5, "{interp}: light {i} view {v}");
            }
        }
    }
}

/// Weights recomputed independently (Cramer's rule in the stereographic plane) for the triangle the renderer used.
fn independent_weights(w: &Weights, dirs: &[Direction], q: Direction) -> Vec<(usize, f64)> {
    let idx = w.indices();
    assert_eq!(idx.len(), 3, "query {q:?} should fall inside a triangle");
    let p: Vec<[f64; 2]> = idx.iter().map(|&i| proj(dirs[i])).collect();
    let b = cramer(p[0], p[1], p[2], proj(q));
    idx.into_iter().zip(b).collect()
}

#[test]
fn novel_direction_is_the_barycentric_blend_of_neighbouring_images() {
    let (m, d) = model(4, 3, 3);
    let r = Renderer::new(&m, Interp::Barycentric).unwrap();
    let (ls, vs) = (r.illum_mode().directions.clone(), r.view_mode().directions.clone());
    let cases =
        [(deg(12.0, 40.0), deg(20.0, 100.0)), (deg(40.0, 200.0), deg(45.0, 300.0)), (deg(50.0, 17.0), deg(8.0, 250.0))];
    for (view, light) in cases {
        let (wv, wl) = r.lookup(view, light, Interp::Barycentric).unwrap();
        let bv = independent_weights(&wv, &vs, view);
        let bl = independent_weights(&wl, &ls, light);
        for (w, b) in [(&wv, &bv), (&wl, &bl)] {
            for (&(i, x), &(j, y)) in w.entries().iter().zip(b.iter()) {
                assert_eq!(i, j);
                assert!((x - y).abs() < 1e-12 && y > 0.0, "{x} vs {y}");
            }
        }
        let mut blend = vec![0f64; d.texels()];
        for &(a, ba) in &bl {
            for &(v, bb) in &bv {
                for (o, &x) in blend.iter_mut().zip(d.image(a * vs.len() + v)) {
                    *o += ba * bb * f64::from(x);
                }
            }
        }
        let blend: Vec<f32> = blend.into_iter().map(|x| x as f32).collect();
        let img = r.render_plane(view, light).unwrap();
        assert!(rel_diff(&img, &blend) <= 1e-5, "view {view:?} light {light:?}");
        // The blend is not one of the samples: the test exercises real interpolation.
        assert!(rel_diff(&img, &image(&d, bl[0].0, bv[0].0)) > 1e-3);
    }
}

#[test]
fn renders_are_continuous_across_triangle_edges() {
    let (m, _) = model(4, 3, 2);
    let step = 1e-7;
    // Light: across the Delaunay edge zenith – (30°, 0°). View: across zenith – (25°, 5°).
    let light_pair = (
        Direction::new_unchecked(15f64.to_radians(), -step / 2.0),
        Direction::new_unchecked(15f64.to_radians(), step / 2.0),
    );
    let p5 = 5f64.to_radians();
    let view_pair = (
        Direction::new_unchecked(12f64.to_radians(), p5 - step / 2.0),
        Direction::new_unchecked(12f64.to_radians(), p5 + step / 2.0),
    );
    let r0 = Renderer::new(&m, Interp::Barycentric).unwrap();
    // The two sides of each pair lie in different triangles.
    let tri = |w: Weights| {
        let mut i = w.indices();
        i.sort();
        i
    };
    assert_ne!(
        tri(r0.light_hemisphere().barycentric(light_pair.0)),
        tri(r0.light_hemisphere().barycentric(light_pair.1))
    );
    assert_ne!(tri(r0.view_hemisphere().barycentric(view_pair.0)), tri(r0.view_hemisphere().barycentric(view_pair.1)));
    let fixed_view = deg(40.0, 33.0);
    let fixed_light = deg(35.0, 150.0);
    for interp in ALL {
        let r = Renderer::new(&m, interp).unwrap();
        let a = r.render_plane(fixed_view, light_pair.0).unwrap();
        let b = r.render_plane(fixed_view, light_pair.1).unwrap();
        assert!(rel_diff(&a, &b) <= 1e-3, "{interp}: light across an edge");
        let a = r.render_plane(view_pair.0, fixed_light).unwrap();
        let b = r.render_plane(view_pair.1, fixed_light).unwrap();
        assert!(rel_diff(&a, &b) <= 1e-3, "{interp}: view across an edge");
    }
}

#[test]
fn smooth_interpolants_differ_from_barycentric_off_samples() {
    // Guards the continuity test against an interpolant that silently fell back to barycentric.
    let (m, _) = model(4, 3, 1);
    let (v, l) = (deg(40.0, 33.0), deg(35.0, 150.0));
    let b = Renderer::new(&m, Interp::Barycentric).unwrap().render_plane(v, l).unwrap();
    for interp in [Interp::NaturalNeighbor, Interp::ThinPlate] {
        let s = Renderer::new(&m, interp).unwrap().render_plane(v, l).unwrap();
        assert!(rel_diff(&s, &b) > 1e-4, "{interp}");
    }
}

#[test]
fn f16_basis_renders_close_to_f32() {
    let (mut m, d) = model(4, 3, 3);
    m.basis = m.basis.to_f16();
    let r = Renderer::new(&m, Interp::ThinPlate).unwrap();
    let l = r.illum_mode().directions[4];
    let v = r.view_mode().directions[7];
    assert!(rel_diff(&r.render_plane(v, l).unwrap(), &image(&d, 4, 7)) < 2e-3);
}

#[test]
fn bad_models_and_buffers_are_errors() {
    let (m, _) = model(2, 2, 1);
    let r = Renderer::new(&m, Interp::default()).unwrap();
    let mut small = vec![0f32; 3];
    assert!(matches!(r.render_plane_into(deg(0.0, 0.0), deg(0.0, 0.0), &mut small), Err(RenderError::Core(_))));

    let mut no_view = m.clone();
    no_view.modes[1].name = "time".into();
    assert!(matches!(Renderer::new(&no_view, Interp::default()), Err(RenderError::MissingMode { name: VIEW, .. })));

    let mut bad_dirs = m.clone();
    let n = bad_dirs.modes[0].directions.len();
    bad_dirs.modes[0].directions = vec![deg(30.0, 0.0); n];
    assert!(matches!(Renderer::new(&bad_dirs, Interp::default()), Err(RenderError::Hemisphere { .. })));

    let mut inconsistent = m.clone();
    inconsistent.modes[0].directions.pop();
    assert!(matches!(Renderer::new(&inconsistent, Interp::default()), Err(RenderError::Core(_))));
}

#[test]
fn models_with_other_than_two_modes_are_refused() {
    use nalgebra::DMatrix;
    use tt_core::{Basis, FactorMode};
    let (m, _) = model(2, 2, 1);
    let mut m3 = m.clone();
    let time = FactorMode {
        name: "time".into(),
        directions: vec![deg(0.0, 0.0), deg(10.0, 0.0)],
        u: DMatrix::identity(2, 2),
        sigma: vec![1.0; 2],
        merges: vec![],
    };
    m3.modes.push(time);
    let ranks = vec![m.modes[0].rank(), m.modes[1].rank(), 2];
    let per: usize = ranks.iter().product();
    m3.basis = Basis::from_f32(4, ranks, vec![0.5; 4 * per]).unwrap();
    assert!(matches!(Renderer::new(&m3, Interp::default()), Err(RenderError::UnsupportedModes { count: 3 })));
}

#[test]
fn windowed_render_equals_the_whole_render_and_releases_every_texel_once() {
    // 250 × 100 RGB texels at full rank 15 × 13 (780 bytes each, 58 MB): two 32 MiB windows, the last partial.
    let (m, _) = model(250, 100, 3);
    let whole = Renderer::new(&m, Interp::Barycentric).unwrap();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let s2 = std::sync::Arc::clone(&seen);
    let windowed = Renderer::new(&m, Interp::Barycentric)
        .unwrap()
        .with_window_release(std::sync::Arc::new(move |a, b| s2.lock().unwrap().push((a, b))));
    let (v, l) = (deg(20.0, 40.0), deg(35.0, -70.0));
    let (a, b) = (whole.render_plane(v, l).unwrap(), windowed.render_plane(v, l).unwrap());
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "windowed render differs");
    let w = seen.lock().unwrap().clone();
    assert!(w.len() > 1, "{} windows", w.len());
    assert_eq!(w.first().map(|x| x.0), Some(0));
    assert_eq!(w.last().map(|x| x.1), Some(m.basis.texels()));
    assert!(w.windows(2).all(|p| p[0].1 == p[1].0), "windows are contiguous: {w:?}");
}

//! Curved surfaces (eq. 9): every pixel's local frame is recomputed analytically here and compared against the
//! planar renderer at that pixel's local directions, bilinearly sampled.

mod common;

use std::f64::consts::PI;

use common::{deg, model};
use tt_core::Direction;
use tt_render::choose::JOINT_CANDIDATES;
use tt_render::surface::pixel_ray;
use tt_render::{Interp, RenderError, RenderImage, Renderer, Resolved, Surface, SurfaceRender};

/// Bilinear sample of a planar render (w × h × c, row 0 on top) at texture coordinate (u, v), wrapping; texel
/// (col, row) is centred at (col + 0.5, h - row - 0.5).
fn bilinear(img: &[f32], w: usize, h: usize, c: usize, u: f64, v: f64, ch: usize) -> f64 {
    let x = (u - u.floor()) * w as f64 - 0.5;
    let y = (v - v.floor()) * h as f64 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let at = |i: f64, j: f64| {
        let col = (i as i64).rem_euclid(w as i64) as usize;
        let row = h - 1 - (j as i64).rem_euclid(h as i64) as usize;
        f64::from(img[(row * w + col) * c + ch])
    };
    (1.0 - fx) * (1.0 - fy) * at(x0, y0)
        + fx * (1.0 - fy) * at(x0 + 1.0, y0)
        + (1.0 - fx) * fy * at(x0, y0 + 1.0)
        + fx * fy * at(x0 + 1.0, y0 + 1.0)
}

/// What a pixel should show: texture coordinates, local view and local light.
type Expected = Option<(f64, f64, [f64; 3], [f64; 3])>;

fn dir_of(v: [f64; 3]) -> Direction {
    Direction::from_vector(v).unwrap()
}

/// Checks every pixel against `expect(origin) -> None (background) | Some((u, v, local view, local light))`.
fn check(r: &Renderer, opts: &SurfaceRender, img: &RenderImage, expect: impl Fn([f64; 3]) -> Expected) -> usize {
    let f = r.model().format;
    let c = f.channels;
    assert_eq!(img.channels, c + 1);
    let mut hits = 0;
    for row in 0..opts.height {
        for col in 0..opts.width {
            let (o, _) = pixel_ray(opts, col, row);
            let px = img.pixel(col, row).unwrap();
            match expect(o) {
                None => assert!(px.iter().all(|&x| x == 0.0), "background at ({col}, {row}): {px:?}"),
                Some((u, v, lv, ll)) => {
                    hits += 1;
                    assert_eq!(px[c], 1.0);
                    if ll[2] <= 0.0 {
                        assert!(px[..c].iter().all(|&x| x == 0.0));
                        continue;
                    }
                    let planar = r.render_plane(dir_of(lv), dir_of(ll)).unwrap();
                    let max = planar.iter().fold(0f64, |m, &x| m.max(f64::from(x).abs()));
                    for (ch, &got) in px[..c].iter().enumerate() {
                        let want = bilinear(&planar, f.width, f.height, c, u * opts.tile, v * opts.tile, ch);
                        assert!((f64::from(got) - want).abs() <= 1e-4 * max, "({col}, {row}) ch {ch}: {got} vs {want}");
                    }
                }
            }
        }
    }
    hits
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[test]
fn plane_seen_from_the_top_is_the_planar_render() {
    let (m, _) = model(4, 4, 2);
    let r = Renderer::new(&m, Interp::ThinPlate).unwrap();
    let (view, light) = (deg(0.0, 0.0), deg(30.0, 40.0));
    let mut opts = SurfaceRender::new(Surface::Plane, view, light, 4, 4);
    opts.interp = Interp::ThinPlate;
    let img = r.render_surface(&opts).unwrap();
    let planar = r.render_plane(view, light).unwrap();
    for p in 0..16 {
        assert_eq!(img.data[p * 3 + 2], 1.0);
        for ch in 0..2 {
            assert!((img.data[p * 3 + ch] - planar[p * 2 + ch]).abs() < 1e-5);
        }
    }
}

#[test]
fn tilted_plane_is_the_planar_render_resampled() {
    let (m, _) = model(4, 3, 2);
    let r = Renderer::new(&m, Interp::Barycentric).unwrap();
    let (view, light) = (deg(50.0, 120.0), deg(30.0, 40.0));
    let mut opts = SurfaceRender::new(Surface::Plane, view, light, 17, 13);
    opts.interp = Interp::Barycentric;
    opts.tile = 1.5;
    let img = r.render_surface(&opts).unwrap();
    let v = view.to_unit();
    let hits = check(&r, &opts, &img, |o| {
        let s = o[2] / v[2];
        let p = [o[0] - s * v[0], o[1] - s * v[1]];
        (p[0].abs() <= 1.0 && p[1].abs() <= 1.0).then(|| ((p[0] + 1.0) / 2.0, (p[1] + 1.0) / 2.0, v, light.to_unit()))
    });
    assert!(hits > 50 && hits < 17 * 13, "{hits}");
}

fn sphere_expect(view: [f64; 3], light: [f64; 3]) -> impl Fn([f64; 3]) -> Expected {
    // The camera looks straight down (-z): the hit is above the origin's (x, y).
    move |o: [f64; 3]| {
        let r2 = o[0] * o[0] + o[1] * o[1];
        if r2 > 1.0 {
            return None;
        }
        let p = [o[0], o[1], (1.0 - r2).sqrt()];
        let (lam, beta) = (p[0].atan2(p[2]), p[1].asin());
        let t = [lam.cos(), 0.0, -lam.sin()];
        let b = [-lam.sin() * beta.sin(), beta.cos(), -lam.cos() * beta.sin()];
        let local = |w: [f64; 3]| [dot(w, t), dot(w, b), dot(w, p)];
        Some((lam / PI + 0.5, beta / PI + 0.5, local(view), local(light)))
    }
}

#[test]
fn sphere_from_the_top_matches_analytic_local_frames() {
    let (m, _) = model(4, 4, 1);
    for interp in [Interp::Barycentric, Interp::ThinPlate] {
        let r = Renderer::new(&m, interp).unwrap();
        let (view, light) = (deg(0.0, 0.0), deg(0.0, 0.0));
        let mut opts = SurfaceRender::new(Surface::Sphere, view, light, 14, 14);
        opts.interp = interp;
        let img = r.render_surface(&opts).unwrap();
        let hits = check(&r, &opts, &img, sphere_expect(view.to_unit(), light.to_unit()));
        assert!(hits > 100 && hits < 196, "{hits}");
    }
}

#[test]
fn light_below_the_local_horizon_is_black() {
    let (m, _) = model(4, 4, 1);
    let r = Renderer::new(&m, Interp::ThinPlate).unwrap();
    let light = Direction::new_unchecked(120f64.to_radians(), 0.0);
    let mut opts = SurfaceRender::new(Surface::Sphere, deg(0.0, 0.0), light, 16, 16);
    // The same interpolant as the renderer's planar reference (the default, auto, may choose another per mode).
    opts.interp = Interp::ThinPlate;
    let img = r.render_surface(&opts).unwrap();
    let lit = img.data.chunks(2).filter(|p| p[1] == 1.0 && p[0] != 0.0).count();
    let dark = img.data.chunks(2).filter(|p| p[1] == 1.0 && p[0] == 0.0).count();
    assert!(lit > 20 && dark > 20, "lit {lit}, dark {dark}");
    check(&r, &opts, &img, sphere_expect([0.0, 0.0, 1.0], light.to_unit()));
}

#[test]
fn cylinder_from_the_top_matches_analytic_local_frames() {
    let (m, _) = model(5, 3, 2);
    let r = Renderer::new(&m, Interp::NaturalNeighbor).unwrap();
    let (view, light) = (deg(0.0, 0.0), deg(40.0, 200.0));
    let mut opts = SurfaceRender::new(Surface::Cylinder, view, light, 13, 11);
    opts.interp = Interp::NaturalNeighbor;
    opts.tile = 2.0;
    let img = r.render_surface(&opts).unwrap();
    let (vw, lw) = (view.to_unit(), light.to_unit());
    let hits = check(&r, &opts, &img, |o| {
        if o[0].abs() > 1.0 || o[1].abs() > 1.0 {
            return None;
        }
        let lam = o[0].atan2((1.0 - o[0] * o[0]).sqrt());
        let t = [lam.cos(), 0.0, -lam.sin()];
        let n = [lam.sin(), 0.0, lam.cos()];
        let local = |w: [f64; 3]| [dot(w, t), w[1], dot(w, n)];
        Some((lam / PI + 0.5, (o[1] + 1.0) / 2.0, local(vw), local(lw)))
    });
    assert!(hits > 50, "{hits}");
}

#[test]
fn oblique_views_render_every_surface() {
    let (m, _) = model(4, 4, 1);
    let r = Renderer::new(&m, Interp::ThinPlate).unwrap();
    for s in [Surface::Plane, Surface::Sphere, Surface::Cylinder] {
        let opts = SurfaceRender::new(s, deg(60.0, 250.0), deg(30.0, 0.0), 24, 20);
        let img = r.render_surface(&opts).unwrap();
        let covered = img.data.chunks(2).filter(|p| p[1] == 1.0).count();
        assert!(covered > 40 && img.data.iter().all(|x| x.is_finite()), "{s}: {covered}");
    }
}

#[test]
fn bad_surface_options_are_errors() {
    let (m, _) = model(2, 2, 1);
    let r = Renderer::new(&m, Interp::ThinPlate).unwrap();
    let ok = SurfaceRender::new(Surface::Sphere, deg(0.0, 0.0), deg(0.0, 0.0), 4, 4);
    assert!(r.render_surface(&ok).is_ok());
    for bad in [
        SurfaceRender { width: 0, ..ok },
        SurfaceRender { tile: f64::NAN, ..ok },
        SurfaceRender { tile: 0.0, ..ok },
        SurfaceRender { view: Direction::new_unchecked(2.0, 0.0), ..ok },
        SurfaceRender { light: Direction { theta: f64::INFINITY, phi: 0.0 }, ..ok },
    ] {
        assert!(matches!(r.render_surface(&bad), Err(RenderError::Invalid { .. })), "{bad:?}");
    }
    assert_eq!("Sphere".parse::<Surface>().unwrap(), Surface::Sphere);
    assert!("torus".parse::<Surface>().is_err());
}

/// `Renderer::eval_into` against the planar render bilinearly sampled (the same reference as the surfaces above),
/// for queries with their own directions (the per-query path) and for many queries sharing one pair (the path that
/// contracts the pair's texture once), which must agree bit for bit; below the horizon it is 0, bad input an error.
#[test]
fn eval_into_is_the_planar_render_bilinearly_sampled() {
    let (m, _) = model(7, 5, 2);
    let r = Renderer::new(&m, Interp::Barycentric).unwrap();
    let f = m.format;
    let (l, v) = (deg(35.0, 80.0), deg(20.0, 250.0));
    let plane = r.render_plane(v, l).unwrap();
    let n = 400;
    let uv: Vec<[f64; 2]> =
        (0..n).map(|k| [(k as f64 * 0.137).sin() * 3.0, (k as f64 * 0.071).cos() * 2.0 + 0.3]).collect();
    let wi = vec![l.to_unit(); n];
    let wo = vec![v.to_unit(); n];
    let mut shared = vec![0.0f32; n * f.channels];
    r.eval_into(&uv, &wi, &wo, Interp::Barycentric, &mut shared).unwrap();
    for (k, p) in uv.iter().enumerate() {
        for ch in 0..f.channels {
            let want = bilinear(&plane, f.width, f.height, f.channels, p[0], p[1], ch);
            let got = f64::from(shared[k * f.channels + ch]);
            assert!((got - want).abs() <= 1e-4 * want.abs().max(1.0), "query {k} ch {ch}: {got} vs {want}");
        }
    }
    // One query at a time takes the per-query path: the same values.
    for k in [0, 17, 399] {
        let mut one = vec![0.0f32; f.channels];
        r.eval_into(&uv[k..k + 1], &wi[k..k + 1], &wo[k..k + 1], Interp::Barycentric, &mut one).unwrap();
        assert_eq!(one[..], shared[k * f.channels..(k + 1) * f.channels]);
    }
    // One view, a light per query (BSDF sampling under a fixed camera): the view-contracted path, against the
    // per-query path to float rounding.
    let lights: Vec<[f64; 3]> = (0..n).map(|k| deg(5.0 + (k % 70) as f64, 7.3 * k as f64).to_unit()).collect();
    let mut batch = vec![0.0f32; n * f.channels];
    r.eval_into(&uv, &lights, &wo, Interp::Barycentric, &mut batch).unwrap();
    for k in (0..n).step_by(13) {
        let mut one = vec![0.0f32; f.channels];
        r.eval_into(&uv[k..k + 1], &lights[k..k + 1], &wo[k..k + 1], Interp::Barycentric, &mut one).unwrap();
        for (a, b) in one.iter().zip(&batch[k * f.channels..]) {
            assert!((a - b).abs() <= 1e-5 * a.abs().max(1.0), "query {k}: {a} vs {b}");
        }
    }
    // Scaled directions are normalised; a light or view below the horizon gives 0.
    let mut two = vec![1.0f32; 2 * f.channels];
    let below = [l.to_unit()[0], l.to_unit()[1], -0.1];
    r.eval_into(&uv[..2], &[below, l.to_unit()], &[v.to_unit(), [0.3, 0.0, 0.0]], Interp::Barycentric, &mut two)
        .unwrap();
    assert!(two.iter().all(|&x| x == 0.0), "{two:?}");
    let bad = |uv: &[[f64; 2]], wi: &[[f64; 3]], arg: &str| {
        let mut out = vec![0.0f32; uv.len() * f.channels];
        match r.eval_into(uv, wi, &wo[..uv.len()], Interp::Barycentric, &mut out) {
            Err(RenderError::Invalid { arg: a, .. }) => assert_eq!(a, arg),
            other => panic!("{arg}: {other:?}"),
        }
    };
    bad(&uv[..2], &wi[..1], "wi");
    bad(&[[f64::NAN, 0.0]], &wi[..1], "uv");
    bad(&uv[..1], &[[f64::NAN, 0.0, 1.0]], "wi");
    bad(&uv[..1], &[[0.0; 3]], "wi");
}

/// Batches mixing several shared pairs (fewer and more than the few keys compared without hashing, interleaved with
/// queries of their own pair) and two shared views: each query's value is its value evaluated alone, bit for bit
/// for the pairs (a contracted pair's texture gives the per-query values exactly) and to float rounding for the
/// view-contracted queries.
#[test]
fn eval_into_mixed_batches_match_single_queries() {
    let (m, _) = model(7, 5, 2);
    let r = Renderer::new(&m, Interp::Barycentric).unwrap();
    let c = m.format.channels;
    let one = |uv: [f64; 2], l: [f64; 3], v: [f64; 3]| {
        let mut out = vec![0.0f32; c];
        r.eval_into(&[uv], &[l], &[v], Interp::Barycentric, &mut out).unwrap();
        out
    };
    for pairs in [2usize, 3, 9] {
        let n = 1200;
        let pair = |k: usize| {
            let p = k % (pairs + 1);
            if p == pairs {
                // A query of its own.
                (
                    deg(3.0 + (k % 80) as f64, 11.7 * k as f64).to_unit(),
                    deg(1.0 + (k % 60) as f64, 5.1 * k as f64).to_unit(),
                )
            } else {
                (deg(10.0 + 7.0 * p as f64, 40.0 * p as f64).to_unit(), deg(25.0, 100.0 + 13.0 * p as f64).to_unit())
            }
        };
        let uv: Vec<[f64; 2]> = (0..n).map(|k| [(k as f64 * 0.37).sin() * 2.0, (k as f64 * 0.113).cos()]).collect();
        let (wi, wo): (Vec<[f64; 3]>, Vec<[f64; 3]>) = (0..n).map(pair).unzip();
        let mut out = vec![0.0f32; n * c];
        r.eval_into(&uv, &wi, &wo, Interp::Barycentric, &mut out).unwrap();
        for k in (0..n).step_by(7) {
            assert_eq!(one(uv[k], wi[k], wo[k])[..], out[k * c..(k + 1) * c], "{pairs} pairs, query {k}");
        }
    }
    // Two views, each with a light per query.
    let n = 800;
    let views = [deg(20.0, 250.0).to_unit(), deg(40.0, 30.0).to_unit()];
    let uv: Vec<[f64; 2]> = (0..n).map(|k| [(k as f64 * 0.21).cos(), (k as f64 * 0.05).sin() * 3.0]).collect();
    let wi: Vec<[f64; 3]> = (0..n).map(|k| deg(5.0 + (k % 70) as f64, 9.1 * k as f64).to_unit()).collect();
    let wo: Vec<[f64; 3]> = (0..n).map(|k| views[k % 2]).collect();
    let mut out = vec![0.0f32; n * c];
    r.eval_into(&uv, &wi, &wo, Interp::Barycentric, &mut out).unwrap();
    for k in (0..n).step_by(11) {
        for (a, b) in one(uv[k], wi[k], wo[k]).iter().zip(&out[k * c..]) {
            assert!((a - b).abs() <= 1e-5 * a.abs().max(1.0), "query {k}: {a} vs {b}");
        }
    }
}

/// With the joint interpolant a batch of scattered pairs is evaluated in another order (sorted by its directions)
/// and scattered back, beside a shared pair's queries (contracted once, in place): each query's value is its value
/// evaluated alone, bit for bit, and queries below the horizon stay 0 wherever they sit in the batch.
#[test]
fn eval_into_joint_batches_match_single_queries() {
    let (m, _) = model(7, 5, 2);
    let r = Renderer::with_resolved(&m, Resolved::Joint(JOINT_CANDIDATES[1])).unwrap();
    let c = m.format.channels;
    let n = 1500;
    let uv: Vec<[f64; 2]> = (0..n).map(|k| [(k as f64 * 0.37).sin() * 2.0, (k as f64 * 0.113).cos()]).collect();
    let shared = (deg(35.0, 80.0).to_unit(), deg(20.0, 250.0).to_unit());
    let wi: Vec<[f64; 3]> = (0..n)
        .map(|k| match k {
            _ if k % 97 == 5 => [0.2, 0.1, -0.3],
            _ if k % 3 == 0 => shared.0,
            _ => deg(3.0 + (k % 80) as f64, 11.7 * k as f64).to_unit(),
        })
        .collect();
    let wo: Vec<[f64; 3]> = (0..n)
        .map(|k| if k % 3 == 0 { shared.1 } else { deg(1.0 + (k * 7 % 60) as f64, 5.1 * k as f64).to_unit() })
        .collect();
    let mut out = vec![-1.0f32; n * c];
    r.eval_into(&uv, &wi, &wo, Interp::Auto, &mut out).unwrap();
    for k in 0..n {
        let mut one = vec![0.0f32; c];
        r.eval_into(&uv[k..k + 1], &wi[k..k + 1], &wo[k..k + 1], Interp::Auto, &mut one).unwrap();
        assert_eq!(one[..], out[k * c..(k + 1) * c], "query {k}");
        if k % 97 == 5 {
            assert!(one.iter().all(|&x| x == 0.0), "query {k} is below the horizon: {one:?}");
        }
    }
}

//! The joint (view, light) interpolant ([`Interp::HalfVector`]) and the cross-validated default: exact at every
//! sampled pair, weights summing to one, continuous along a fine orbit, equal to an independent dense evaluation of
//! its formula, better than the separable blend on an analytic Blinn–Phong BTF whose answer is known, and the
//! `auto` choice the argmin of its scores.

mod common;

use common::{deg, identity_model};
use nalgebra::{DMatrix, DVector};
use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{DataTensor, Direction, ImageFormat, TensorTexture, ValueEncoding};
use tt_render::joint::{embed, JointParams, JointScratch, Kernel, PairSpace, DIM};
use tt_render::{Interp, Renderer, Resolved};

/// Blinn–Phong radiance (cosine included) of a texel with normal tilt (a, b): a specular lobe of exponent `e`
/// around the half vector plus a little diffuse.
fn blinn_phong(v: [f64; 3], l: [f64; 3], tilt: (f64, f64), e: f64) -> f32 {
    let n = {
        let n = [tilt.0, tilt.1, 1.0];
        let s = (n[0] * n[0] + n[1] * n[1] + 1.0).sqrt();
        [n[0] / s, n[1] / s, n[2] / s]
    };
    let h = {
        let s = [v[0] + l[0], v[1] + l[1], v[2] + l[2]];
        let m = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        [s[0] / m, s[1] / m, s[2] / m]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let nl = dot(n, l).max(0.0);
    (nl * (0.1 + dot(n, h).max(0.0).powf(e))) as f32
}

const TILTS: [(f64, f64); 4] = [(0.0, 0.0), (0.15, -0.05), (-0.1, 0.2), (0.05, 0.1)];

/// The paper's 37 views × 21 lights.
fn paper() -> (Vec<Direction>, Vec<Direction>) {
    let rings = |r: &[(f64, usize)]| {
        let mut out = Vec::new();
        for &(t, c) in r {
            for k in 0..c {
                out.push(deg(t, 360.0 * k as f64 / c as f64));
            }
        }
        out
    };
    (rings(&[(0.0, 1), (15.0, 6), (30.0, 12), (50.0, 18)]), rings(&[(0.0, 1), (30.0, 8), (60.0, 12)]))
}

/// A full-rank model of the analytic BTF on 2 × 2 texels (one per tilt) over the paper's grid.
fn blinn_phong_model(e: f64) -> (TensorTexture, Vec<Direction>, Vec<Direction>) {
    let (views, lights) = paper();
    let d = DataTensor::from_fn(TILTS.len(), &[lights.len(), views.len()], |t, idx| {
        blinn_phong(views[idx[1]].to_unit(), lights[idx[0]].to_unit(), TILTS[t], e)
    })
    .unwrap();
    let format = ImageFormat { width: 2, height: 2, channels: 1, encoding: ValueEncoding::Float, linearized: false };
    let model = fit(&d, &[ILLUM, VIEW], &FitOptions::default())
        .unwrap()
        .into_model(format, vec![(ILLUM.into(), lights.clone()), (VIEW.into(), views.clone())])
        .unwrap();
    (model, views, lights)
}

fn small_model() -> TensorTexture {
    let (l, v) = (common::lights(), common::views());
    let d = common::data(2 * 2 * 3, l.len(), v.len());
    identity_model(&d, 2, 2, 3, &l, &v)
}

const PARAMS: JointParams =
    JointParams { view_weight: 0.75, light_weight: 0.5, local: 12, blend: 4, kernel: Kernel::Linear, linear: false };

#[test]
fn every_sampled_pair_is_reproduced_exactly() {
    let m = small_model();
    let joint = Renderer::with_resolved(&m, Resolved::Joint(PARAMS)).unwrap();
    let bary = Renderer::new(&m, Interp::Barycentric).unwrap();
    let (lights, views) = (common::lights(), common::views());
    for (i, &l) in lights.iter().enumerate() {
        for (j, &v) in views.iter().enumerate() {
            let w = joint.pair_weights(v, l, Interp::Auto);
            assert_eq!(w.entries(), &[(i * views.len() + j, 1.0)], "pair ({i}, {j})");
            // The render is the sample image, bit for bit as with the separable blends.
            assert_eq!(joint.render_plane(v, l).unwrap(), bary.render_plane(v, l).unwrap(), "pair ({i}, {j})");
        }
    }
}

#[test]
fn weights_sum_to_one_everywhere_including_beyond_the_hull() {
    let m = small_model();
    let r = Renderer::with_resolved(&m, Resolved::Joint(PARAMS)).unwrap();
    for k in 0..200 {
        let v = deg((k * 7 % 89) as f64, (k * 37 % 360) as f64);
        let l = deg((k * 11 % 89) as f64, (k * 53 % 360) as f64);
        let w = r.pair_weights(v, l, Interp::Auto);
        assert!((w.sum() - 1.0).abs() < 1e-10, "{v:?} {l:?}: Σw = {}", w.sum());
        assert!(w.entries().iter().all(|&(_, x)| x.is_finite()));
    }
}

/// The largest change of W between consecutive frames of an orbit of `n` frames (the view circling at 40°, the
/// light at 35° opposite, with a wobble in θ so that every mode's neighbourhoods change).
fn largest_step(r: &Renderer<'_>, n: usize) -> f64 {
    let at = |k: usize| {
        let t = k as f64 / n as f64 * 360.0;
        let v = deg(40.0 + 8.0 * (3.0 * t.to_radians()).sin(), t);
        let l = deg(35.0, 180.0 + 0.5 * t);
        r.contraction_weights(v, l, Interp::Auto)
    };
    let mut prev = at(0);
    let mut worst = 0f64;
    for k in 1..=n {
        let w = at(k);
        let d = w.iter().zip(&prev).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>().sqrt();
        worst = worst.max(d);
        prev = w;
    }
    worst
}

#[test]
fn weights_are_continuous_along_a_fine_orbit() {
    let m = small_model();
    let r = Renderer::with_resolved(&m, Resolved::Joint(PARAMS)).unwrap();
    // A jump keeps the largest step constant as the step shrinks; a continuous W halves it with the step.
    let steps: Vec<f64> = [1000, 4000, 16000].iter().map(|&n| largest_step(&r, n)).collect();
    eprintln!("largest frame-to-frame change of W at 1000, 4000, 16000 frames: {steps:?}");
    assert!(steps[1] < 0.5 * steps[0] && steps[2] < 0.5 * steps[1], "largest frame-to-frame change of W: {steps:?}");
    assert!(steps[2] < 5e-3, "{steps:?}");
}

/// The interpolant's formula evaluated densely from scratch: brute-force nearest pairs, each local spline solved
/// with a dense LU, Franke–Nielson's blend with the shares tapered.
fn dense_reference(p: &JointParams, lights: &[[f64; 3]], views: &[[f64; 3]], v: [f64; 3], l: [f64; 3]) -> Vec<f64> {
    let pts: Vec<[f64; DIM]> = lights.iter().flat_map(|&li| views.iter().map(move |&vj| embed(p, vj, li))).collect();
    let dist = |a: &[f64; DIM], b: &[f64; DIM]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let nearest = |x: &[f64; DIM], k: usize| {
        let mut d: Vec<(f64, usize)> = pts.iter().enumerate().map(|(i, q)| (dist(x, q), i)).collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        d.truncate(k);
        d
    };
    let x = embed(p, v, l);
    let near = nearest(&x, p.blend + 1);
    let r = near[p.blend].0;
    let mut w = vec![0f64; pts.len()];
    let psi: Vec<f64> = near[..p.blend].iter().map(|&(d, _)| ((r - d).max(0.0) / (r * d)).powi(2)).collect();
    let total: f64 = psi.iter().sum();
    // The taper: shares less τ = 1 %, cut at 0, renormalised.
    let tapered: Vec<f64> = psi.iter().map(|&ps| (ps / total - 0.01).max(0.0)).collect();
    let kept: f64 = tapered.iter().sum();
    for (&(_, s), &share) in near[..p.blend].iter().zip(&tapered) {
        let idx: Vec<usize> = nearest(&pts[s], p.local).iter().map(|&(_, j)| j).collect();
        let m = idx.len();
        let a = DMatrix::from_fn(m + 1, m + 1, |r, c| match (r < m, c < m) {
            (true, true) => dist(&pts[idx[r]], &pts[idx[c]]),
            (true, false) | (false, true) => 1.0,
            (false, false) => 0.0,
        });
        let b = DVector::from_fn(m + 1, |r, _| if r < m { dist(&x, &pts[idx[r]]) } else { 1.0 });
        let y = a.lu().solve(&b).unwrap();
        for (k, &j) in idx.iter().enumerate() {
            w[j] += share / kept * y[k];
        }
    }
    w
}

#[test]
fn weights_equal_a_dense_evaluation_of_the_formula() {
    let (lights, views) = (common::lights(), common::views());
    let lu: Vec<[f64; 3]> = lights.iter().map(|d| d.to_unit()).collect();
    let vu: Vec<[f64; 3]> = views.iter().map(|d| d.to_unit()).collect();
    let space = PairSpace::new(PARAMS, &lu, &vu);
    for k in 0..40 {
        let v = deg(5.0 + (k * 13 % 50) as f64, (k * 41 % 360) as f64).to_unit();
        let l = deg(3.0 + (k * 17 % 55) as f64, (k * 67 % 360) as f64).to_unit();
        let want = dense_reference(&PARAMS, &lu, &vu, v, l);
        let got = space.weights(v, l);
        let mut dense = vec![0f64; want.len()];
        for &(p, x) in got.entries() {
            dense[p] += x;
        }
        // The local interpolants' coefficients are stored in f32 (summed in f64): a weight moves by up to ~2e-7.
        for (p, (a, b)) in dense.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 3e-7, "query {k}, pair {p}: {a} vs {b}");
        }
    }
}

/// RMS error against the analytic BTF at novel pairs between the samples.
fn analytic_rms(r: &Renderer<'_>, e: f64) -> f64 {
    let (mut se, mut n) = (0f64, 0usize);
    for k in 0..60 {
        let v = deg(8.0 + (k * 7 % 40) as f64, (k * 47 % 360) as f64 + 0.5);
        let l = deg(10.0 + (k * 11 % 48) as f64, (k * 71 % 360) as f64 + 0.5);
        let img = r.render_plane(v, l).unwrap();
        for (t, &x) in img.iter().enumerate() {
            let want = blinn_phong(v.to_unit(), l.to_unit(), TILTS[t], e);
            se += f64::from(x - want).powi(2);
            n += 1;
        }
    }
    (se / n as f64).sqrt()
}

#[test]
fn the_joint_blend_follows_a_blinn_phong_highlight_the_product_blend_smears() {
    let e = 40.0;
    let (m, _, _) = blinn_phong_model(e);
    let bary = analytic_rms(&Renderer::new(&m, Interp::Barycentric).unwrap(), e);
    let tps = analytic_rms(&Renderer::new(&m, Interp::ThinPlate).unwrap(), e);
    let joint_r = Renderer::new(&m, Interp::HalfVector).unwrap();
    let joint = analytic_rms(&joint_r, e);
    eprintln!("analytic Blinn–Phong (e = {e}) RMS: joint {joint:.5}, barycentric {bary:.5}, tps {tps:.5}");
    assert!(joint < 0.8 * bary && joint < 0.8 * tps, "RMS: joint {joint}, barycentric {bary}, tps {tps}");
    // The rule sees it too: the default on this model is the joint interpolant.
    assert!(matches!(joint_r.resolve(Interp::Auto), Resolved::Joint(_)), "{}", joint_r.resolve(Interp::Auto));
}

#[test]
fn auto_is_the_least_cross_validation_error_and_separable_wins_on_separable_data() {
    // A product of smooth functions of the light and of the view: the separable thin plate reproduces linear
    // factors exactly, so the rule must prefer a separable candidate.
    let (views, lights) = paper();
    let d = DataTensor::from_fn(3, &[lights.len(), views.len()], |t, idx| {
        let (l, v) = (lights[idx[0]].to_unit(), views[idx[1]].to_unit());
        ((1.0 + t as f64 + l[0] + 0.5 * l[2]) * (2.0 + v[1] - 0.3 * v[0])) as f32
    })
    .unwrap();
    let format = ImageFormat { width: 3, height: 1, channels: 1, encoding: ValueEncoding::Float, linearized: false };
    let m = fit(&d, &[ILLUM, VIEW], &FitOptions::default())
        .unwrap()
        .into_model(format, vec![(ILLUM.into(), lights), (VIEW.into(), views)])
        .unwrap();
    let r = Renderer::new(&m, Interp::Auto).unwrap();
    let chosen = r.resolve(Interp::Auto);
    assert!(matches!(chosen, Resolved::Separable { .. }), "{chosen}");
    let best = r.scores().iter().map(|&(_, e)| e).fold(f64::INFINITY, f64::min);
    let (_, e) = r.scores().iter().find(|(c, _)| *c == chosen).copied().unwrap();
    assert_eq!(e, best);
    assert!(r.scores().iter().any(|(c, _)| matches!(c, Resolved::Joint(_))));
}

/// The analytic model fitted with its modes in either order (view first when `view_first`).
fn blinn_phong_model_in_order(view_first: bool) -> TensorTexture {
    let (views, lights) = paper();
    let (dims, names) = if view_first {
        ([views.len(), lights.len()], [VIEW, ILLUM])
    } else {
        ([lights.len(), views.len()], [ILLUM, VIEW])
    };
    let d = DataTensor::from_fn(TILTS.len(), &dims, |t, idx| {
        let (l, v) = if view_first { (idx[1], idx[0]) } else { (idx[0], idx[1]) };
        blinn_phong(views[v].to_unit(), lights[l].to_unit(), TILTS[t], 40.0)
    })
    .unwrap();
    let format = ImageFormat { width: 2, height: 2, channels: 1, encoding: ValueEncoding::Float, linearized: false };
    let dirs = |name: &str| if name == VIEW { views.clone() } else { lights.clone() };
    fit(&d, &names, &FitOptions::default())
        .unwrap()
        .into_model(format, names.iter().map(|&n| (n.into(), dirs(n))).collect())
        .unwrap()
}

#[test]
fn w_is_the_pair_weights_sum_of_mode_row_products_in_either_mode_order() {
    for view_first in [false, true] {
        let model = blinn_phong_model_in_order(view_first);
        let r = Renderer::with_resolved(&model, Resolved::Joint(PARAMS)).unwrap();
        let (ul, uv) = (&model.mode(ILLUM).unwrap().u, &model.mode(VIEW).unwrap().u);
        let nv = model.mode(VIEW).unwrap().directions.len();
        for k in 0..30 {
            let v = deg(4.0 + (k * 13 % 60) as f64, (k * 41 % 360) as f64);
            let l = deg(2.0 + (k * 17 % 65) as f64, (k * 67 % 360) as f64);
            let got = r.contraction_weights(v, l, Interp::Auto);
            // W = Σ_ij w_ij Û_illum[i] ⊗ Û_view[j] in f64, laid out in the model's mode order.
            let (ri, rv) = (ul.ncols(), uv.ncols());
            let mut want = vec![0f64; ri * rv];
            for &(p, w) in r.pair_weights(v, l, Interp::Auto).entries() {
                let (i, j) = (p / nv, p % nv);
                for a in 0..ri {
                    for b in 0..rv {
                        let at = if view_first { b * ri + a } else { a * rv + b };
                        want[at] += w * ul[(i, a)] * uv[(j, b)];
                    }
                }
            }
            let scale = want.iter().fold(0f64, |m, x| m.max(x.abs()));
            for (t, (&g, &w)) in got.iter().zip(&want).enumerate() {
                // f32 sums of about a hundred terms.
                assert!(
                    (f64::from(g) - w).abs() <= 2e-6 * scale,
                    "view first {view_first}, query {k}, W[{t}]: {g} vs {w}"
                );
            }
        }
    }
}

#[test]
fn a_reused_scratch_gives_the_weights_of_a_fresh_one() {
    // Consecutive queries reuse the previous one's neighbourhood (the k-d tree seed and the shell of nearby pairs):
    // along a fine path, across jumps, and between two spaces, every result must be the fresh one, bit for bit.
    let (lights, views) = (common::lights(), common::views());
    let lu: Vec<[f64; 3]> = lights.iter().map(|d| d.to_unit()).collect();
    let vu: Vec<[f64; 3]> = views.iter().map(|d| d.to_unit()).collect();
    let spaces =
        [PairSpace::new(PARAMS, &lu, &vu), PairSpace::new(JointParams { view_weight: 1.0, ..PARAMS }, &lu, &vu)];
    let mut scratch = JointScratch::default();
    let mut out = Vec::new();
    for k in 0..2000 {
        // A slow orbit, with a jump every 97 steps, the other space every 250, and a stretch of random queries
        // (shells that answer nothing, then queries that search the tree only).
        let jump = if (1500..1600).contains(&k) { (k * 7919 % 1000) as f64 * 0.037 } else { 0.0 };
        let t = k as f64 * 0.002 + if k % 97 == 0 { 1.3 } else { 0.0 } + jump;
        let v = deg(20.0 + 15.0 * t.sin(), (t * 90.0) % 360.0).to_unit();
        let l = deg(35.0 + 20.0 * (1.7 * t).cos(), (200.0 + t * 140.0) % 360.0).to_unit();
        let space = &spaces[(k / 250) % 2];
        space.weights_into(v, l, &mut scratch, &mut out);
        assert_eq!(out, space.weights(v, l).entries(), "step {k}");
    }
}

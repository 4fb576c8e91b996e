//! A PCA model's two-mode form ([`tt_view::pca`]): Z ×₁ (U_lᵀw_l) ×₂ (U_vᵀw_v) equals the direct product-weight
//! blend Σ w_l(il) w_v(iv) C[il·n_v + iv] of the joint mode matrix for random weights; the viewer's weights W at
//! novel directions (the joint interpolant's, and a separable pair's l ⊗ v) give `tt_render::Renderer`'s joint
//! coefficients; the basis T' = T ×_k Z renders what the PCA model renders; and a reduction reports the error it
//! makes.

mod common;

use std::sync::Arc;

use common::synth_pca;
use tt_core::contract::{contract_weights, kron};
use tt_core::{Direction, TensorTexture};
use tt_render::{Interp, Renderer, Resolved};
use tt_view::layout::Prepared;
use tt_view::pca::PcaFactors;

/// A deterministic pseudo-random value in [−1, 1).
fn rand(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// Σ_il Σ_iv w_l(il) w_v(iv) C[il·n_v + iv, :], straight from the PCA's joint mode matrix (merges: illum, view).
fn direct_blend(pca: &TensorTexture, wl: &[f64], wv: &[f64]) -> Vec<f64> {
    let joint = &pca.modes[0];
    assert_eq!(joint.merges[0].name, "illum");
    let nv = joint.merges[1].directions.len();
    let mut c = vec![0.0; joint.rank()];
    for (il, &a) in wl.iter().enumerate() {
        for (iv, &b) in wv.iter().enumerate() {
            for (k, x) in c.iter_mut().enumerate() {
                *x += a * b * joint.u[(il * nv + iv, k)];
            }
        }
    }
    c
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn the_factorisation_reproduces_the_joint_blend() {
    // 21 lights and 37 views: with 40 components both unfoldings have full row rank; with one, the view
    // unfolding (37 × 21) has rank 21.
    for (k, ranks) in [(40, [21, 37]), (1, [21, 21])] {
        let pca = synth_pca(8, k);
        let f = PcaFactors::new(&pca, None).unwrap();
        assert_eq!(f.full_ranks, ranks);
        assert_eq!(f.ranks(), ranks);
        assert!(f.rel_error() < 1e-6, "{}", f.rel_error());
        let [rl, rv] = ranks;
        let mut seed = 7;
        for _ in 0..5 {
            let wl: Vec<f64> = (0..21).map(|_| rand(&mut seed)).collect();
            let wv: Vec<f64> = (0..37).map(|_| rand(&mut seed)).collect();
            let a: Vec<f64> = (0..rl).map(|r| (0..21).map(|i| wl[i] * f.u_light[(i, r)]).sum()).collect();
            let b: Vec<f64> = (0..rv).map(|r| (0..37).map(|i| wv[i] * f.u_view[(i, r)]).sum()).collect();
            let c = f.coefficients(&a, &b);
            let direct = direct_blend(&pca, &wl, &wv);
            let (d, m) = (max_abs_diff(&c, &direct), max_abs(&direct));
            eprintln!("K = {k}, random weights: max |Δc| = {d:.2e} of max |c| = {m:.3}");
            assert!(d <= 1e-6 * m, "K = {k}: {d} vs {m}");
        }
    }
}

#[test]
fn the_two_mode_form_gives_the_renderers_joint_coefficients() {
    let pca = Arc::new(synth_pca(8, 40));
    let r = Renderer::new(&pca, Interp::default()).unwrap();
    // The default resolves joint on this PCA (as `tt render` resolves it); a separable pair is carried over too.
    let auto = r.resolve(Interp::default());
    assert!(matches!(auto, Resolved::Joint(_)), "{auto}");
    let separable = Resolved::Separable { view: Interp::NaturalNeighbor, light: Interp::ThinPlate };
    for resolved in [auto, separable] {
        let r = Renderer::with_resolved(&pca, resolved).unwrap();
        let p = Prepared::with_resolved(Arc::clone(&pca), &[21, 37], resolved).unwrap();
        assert!(p.reduced_from.is_none());
        assert_eq!(p.resolved(), resolved);
        assert_eq!(p.is_joint(), matches!(resolved, Resolved::Joint(_)));
        let tt = Arc::clone(&p.model);
        let mut out_tt = vec![0.0f32; tt.basis.texels()];
        // Novel pairs between and off the sampled rings, one sampled pair, and a light near the horizon.
        for (v, l) in [
            ((20.0, 100.0), (45.0, 30.0)),
            ((35.0, 250.0), (72.0, 313.0)),
            ((30.0, 0.0), (60.0, 30.0)),
            ((0.0, 0.0), (88.0, 123.0)),
        ] {
            let view = Direction::from_degrees(v.0, v.1).unwrap();
            let light = Direction::from_degrees(l.0, l.1).unwrap();
            let (c_ref, _) = r.coefficients(view, light, Interp::Auto);
            let w = p.contraction_weights(view, light).unwrap();
            let c = p.joint_coefficients(&w).unwrap();
            let wide = |x: &[f32]| x.iter().map(|&y| f64::from(y)).collect::<Vec<_>>();
            let (d, m) = (max_abs_diff(&wide(&c), &wide(&c_ref)), max_abs(&wide(&c_ref)));
            eprintln!("{resolved}: view {v:?} light {l:?}: max |Δc| = {d:.2e} of max |c| = {m:.3}");
            assert!(d <= 1e-5 * m, "view {v:?} light {l:?}: {d} vs {m}");
            // The two-mode form's plane (eq. 8 with its W) is the PCA's render T c.
            if let (Some(a), Some(b)) = (p.coefficients(p.illum, light), p.coefficients(p.view, view)) {
                // Separable: W = l ⊗ v of the per-mode vectors.
                let k = kron(&[&a, &b]);
                assert!(max_abs_diff(&wide(&k), &wide(&w)) <= 1e-6 * max_abs(&wide(&w)));
            }
            contract_weights(&tt.basis, &w, &mut out_tt).unwrap();
            let want = r.render_plane(view, light).unwrap();
            let (d, m) = (max_abs_diff(&wide(&out_tt), &wide(&want)), max_abs(&wide(&want)));
            eprintln!("  plane: max |Δd| = {d:.2e} of max |d| = {m:.3}");
            assert!(d <= 1e-5 * m, "view {v:?} light {l:?}: plane {d} vs {m}");
        }
    }
}

#[test]
fn a_reduction_reports_the_error_it_makes() {
    let pca = synth_pca(8, 40);
    let full = PcaFactors::new(&pca, None).unwrap();
    let f = PcaFactors::new(&pca, Some([6, 9])).unwrap();
    assert_eq!(f.ranks(), [6, 9]);
    // The reported error is the σ-weighted coefficient error over every sample: measure it at each sample
    // (indicator weights) against the joint mode matrix.
    let joint = &pca.modes[0];
    let mut err = 0.0;
    for il in 0..21 {
        for iv in 0..37 {
            let a: Vec<f64> = (0..6).map(|r| f.u_light[(il, r)]).collect();
            let b: Vec<f64> = (0..9).map(|r| f.u_view[(iv, r)]).collect();
            let c = f.coefficients(&a, &b);
            for (k, x) in c.iter().enumerate() {
                err += (joint.sigma[k] * (x - joint.u[(il * 37 + iv, k)])).powi(2);
            }
        }
    }
    eprintln!("reduced to 6 × 9: reported {:.4e}, measured {err:.4e} (energy {:.4e})", f.error_sq, full.norm_sq);
    assert!(f.rel_error() > 1e-3, "a 6 × 9 reduction of 21 × 37 should lose something");
    assert!((f.error_sq - err).abs() <= 1e-3 * err, "{} vs {err}", f.error_sq);
    // And the viewer's model of it says so.
    let p = Prepared::new(Arc::new(pca.clone()), &[6, 9]).unwrap();
    assert_eq!(p.reduced_from, Some(vec![21, 37]));
    assert!(p.model.stats.error_sq >= pca.stats.error_sq + 0.999 * err);
}

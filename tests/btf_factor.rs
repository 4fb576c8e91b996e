//! The factor-space fit of a `.btf` file (`Source::Factored`) against the fit of the same file decoded block by
//! block (`Source::Blocks`), on a `tt synth` material factorised as Bonn's encoder does; and that material against
//! its own renders.

#[path = "../crates/tt-io/tests/common/btf_writer.rs"]
mod btf_writer;
#[path = "../benches/support/material.rs"]
mod material;

use nalgebra::DMatrix;
use tt_core::basis::reconstruct;
use tt_core::fit::{fit_source, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{BlockSource, Direction, FactoredSource, Ranks, Source};
use tt_io::btf::{BtfFile, NonLinear};
use tt_synth::dfmf::ColourModel;
use tt_synth::{Preset, Radiance, Synth, SynthOptions};

fn write(bytes: &[u8]) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.btf");
    std::fs::write(&p, bytes).unwrap();
    (dir, p)
}

fn rel(a: &[f32], b: &[f32]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
    let den: f64 = b.iter().map(|&y| f64::from(y).powi(2)).sum();
    (num / den).sqrt()
}

#[test]
fn factor_space_fit_equals_decoded_fit() {
    // coins at 25 views × 17 lights on the dome, 32², C = 12, colour model 0.
    let (_d, p) = write(&material::material_dfmf(Preset::Coins, ColourModel::Rgb, [25, 17, 32, 12], &|_, _| {}));
    let file = BtfFile::open(&p).unwrap();
    let factors = file.factors().unwrap();
    let fs = FactoredSource::new(&factors).unwrap();
    let blocks = BlockSource::new(&file);
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 6), (VIEW, 8)]), max_iter: 3, tol: 0.0 };
    let a = fit_source(Source::Factored(&fs), &[ILLUM, VIEW], &opts, &|_| {}).unwrap();
    let b = fit_source(Source::Blocks(&blocks), &[ILLUM, VIEW], &opts, &|_| {}).unwrap();
    assert_eq!((a.stats.iterations, b.stats.iterations), (3, 3));
    let n = b.stats.data_norm_sq;
    assert!((a.stats.data_norm_sq - n).abs() <= 1e-6 * n, "‖D‖² {} against {n}", a.stats.data_norm_sq);
    assert!((a.stats.error_sq - b.stats.error_sq).abs() <= 1e-6 * n);
    // Eigenvector j of a Gram moves by about ‖ΔG‖ / gap_j under a perturbation ΔG. The decoded path's f32 Gram
    // sums are within about 2e-8 ‖G‖ of exact with the SIMD kernels and 2e-7 ‖G‖ with the scalar ones (CI's
    // force-scalar pass), and a material's leading eigenvalue dominates (gaps of 3e-3 λ₀ here), so each column is
    // held to that bound, and to 1e-6 where its gap allows.
    for (n, (ua, ub)) in a.u.iter().zip(&b.u).enumerate() {
        let ev = &b.svd.eigenvalues[n];
        for j in 0..ua.ncols() {
            let gap = (ev[j] - ev[j + 1]).min(if j > 0 { ev[j - 1] - ev[j] } else { f64::INFINITY });
            let tol = 1e-6f64.max(2e-7 * ev[0] / gap);
            let e = (ua.column(j) - ub.column(j)).norm();
            eprintln!("mode {n} column {j}: {e:.2e} apart (bound {tol:.2e})");
            assert!(e <= tol, "mode {n} column {j}: {e:.2e} apart, bound {tol:.2e}");
        }
    }
    // The model's images D̂ = T ×₂ Û_illum ×₃ Û_view at every sampled pair depend on the mode matrices only
    // through their projectors, so they agree whatever the rotations within near-equal eigenvalues (the bound
    // allows for the scalar kernels, whose f32 Gram sums err more); the bases carry those rotations.
    let (nl, nv) = (17, 25);
    let (mut num, mut den) = (0.0, 0.0);
    for l in 0..nl {
        for v in 0..nv {
            let x = reconstruct(&a.basis, &a.u, &[l, v]).unwrap();
            let y = reconstruct(&b.basis, &b.u, &[l, v]).unwrap();
            num += x.iter().zip(&y).map(|(&p, &q)| (f64::from(p) - f64::from(q)).powi(2)).sum::<f64>();
            den += y.iter().map(|&q| f64::from(q).powi(2)).sum::<f64>();
        }
    }
    let e = (num / den).sqrt();
    eprintln!("reconstructions {e:.2e} apart");
    assert!(e <= 3e-6, "reconstructions {e:.2e} apart");
    let e = rel(&a.basis.to_f32_vec(), &b.basis.to_f32_vec());
    eprintln!("bases {e:.2e} apart");
    assert!(e <= 2e-5, "bases {e:.2e} apart");
}

#[test]
fn the_generated_material_is_its_renders() {
    // Every image of the file against the material's render, beside the best any rank-C factorisation of the
    // renders can do (the discarded eigenvalues of each channel's pair Gram, Eckart–Young).
    let (nv, nl, res, c) = (25, 17, 32, 24);
    let synth = Synth::new(SynthOptions { preset: Preset::Coins, res, seed: 1 }).unwrap();
    let dome = |n| material::dome(n).iter().map(|&(t, p)| Direction::new_unchecked(t.into(), p.into())).collect();
    let (views, lights): (Vec<Direction>, Vec<Direction>) = (dome(nv), dome(nl));
    let renders: Vec<Vec<f32>> =
        (0..nl * nv).map(|f| synth.render_as(views[f % nv], lights[f / nv], Radiance::Linear)).collect();
    let (mut discarded, mut total) = (0.0, 0.0);
    for ch in 0..3 {
        let x = DMatrix::<f64>::from_fn(nl * nv, res * res, |f, p| f64::from(renders[f][p * 3 + ch]));
        let mut ev: Vec<f64> = (&x * x.transpose()).symmetric_eigen().eigenvalues.iter().copied().collect();
        ev.sort_by(|a, b| b.total_cmp(a));
        discarded += ev[c..].iter().sum::<f64>();
        total += ev.iter().sum::<f64>();
    }
    let best = (discarded / total).sqrt();
    for model in [ColourModel::Rgb, ColourModel::LogYuv] {
        let (_d, p) = write(&material::material_dfmf(Preset::Coins, model, [nv, nl, res, c], &|_, _| {}));
        let file = BtfFile::open(&p).unwrap();
        assert_eq!(file.info().colour_model, model.code());
        if model == ColourModel::LogYuv {
            assert!(matches!(file.factors(), Err(NonLinear::ColourModel(11))));
        }
        let mut img = vec![0f32; res * res * 3];
        let (mut num, mut den) = (0.0, 0.0);
        for (f, want) in renders.iter().enumerate() {
            file.decode_image(f / nv, f % nv, &mut img).unwrap();
            num += img.iter().zip(want).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum::<f64>();
            den += want.iter().map(|&b| f64::from(b).powi(2)).sum::<f64>();
        }
        let e = (num / den).sqrt();
        eprintln!("colour model {}: relative RMS {e:.4} (best rank-{c} {best:.4})", model.code());
        assert!(
            e <= if model == ColourModel::Rgb { 1.3 } else { 1.45 } * best,
            "colour model {}: relative RMS {e:.4}, best rank-{c} {best:.4}",
            model.code()
        );
    }
}

//! The experiment behind the table: every rank pair's TensorTexture (HOOI on the input's basis) and PCA with as many
//! eigentextures, scored on a training subset and at held-out directions.

use nalgebra::DMatrix;
use tt_core::contract::{contract_weights, kron};
use tt_core::hooi::{hooi, HooiOptions};
use tt_core::hosvd::nmode_svd;
use tt_core::pca::Pca;
use tt_core::{Source, TensorTexture};
use tt_render::hemisphere::Weights;
use tt_render::Renderer;

use super::design::{mode_indices, pca_bytes, rank_pairs, training_subset, tt_bytes};
#[allow(unused_imports)]
use super::design::{HELDOUT_INTERP, TRAINING_SUBSET};
use super::heldout::{read_heldout, Heldout, Reference};
use super::types::{Fig8Row, HeldOut, Method};
use crate::error::Result;
use crate::metrics::{images, mean, perceptual, psnr, rms, squared_error};
use crate::progress::Progress;
use crate::stored::to_stored;

/// PCA's coefficient vector at a novel (view, light) pair: the sampled coefficient vectors blended with the
/// interpolation weights over the sampled pairs,
///
/// c(ω_v, ω_l) = Σ_ij w_ij · C\[s(i, j), :\],
///
/// the joint-mode counterpart of the paper's §4 blend of mode rows (w_ij = w_l(i) · w_v(j) for a separable
/// interpolant). `coefficients` is C, row-major `[samples, k]`; `sample(i, j)` is the row of light sample `i` seen
/// from view sample `j`; `pairs` are the weights over pairs p = i · n_view + j
/// (`tt_render::Renderer::pair_weights`, the same interpolant as the TensorTexture's). Rows out of range are
/// skipped.
pub fn pca_coefficients(
    coefficients: &[f32],
    k: usize,
    sample: impl Fn(usize, usize) -> usize,
    n_view: usize,
    pairs: &Weights,
) -> Vec<f32> {
    let mut acc = vec![0f64; k];
    for &(p, w) in pairs.entries() {
        let s = sample(p / n_view.max(1), p % n_view.max(1));
        if let Some(row) = coefficients.get(s * k..(s + 1) * k) {
            for (a, &c) in acc.iter_mut().zip(row) {
                *a += w * f64::from(c);
            }
        }
    }
    acc.into_iter().map(|a| a as f32).collect()
}

/// The projector Û Ûᵀ of a mode's truncation.
fn projector(u: &DMatrix<f64>) -> DMatrix<f64> {
    u * u.transpose()
}

/// `P₀ W P₁` for contraction weights W (`p0.nrows() × p1.nrows()`, row-major: the model's mode order) and the
/// symmetric projectors of the two modes: the weights of the rank-truncated model (HOOI factors are orthonormal, so
/// the truncated model renders Σ_ij w_ij (P₀ u_i) ⊗ (P₁ u_j) = P₀ W P₁).
fn project_weights(w: &[f32], p0: &DMatrix<f64>, p1: &DMatrix<f64>) -> Vec<f32> {
    let (r0, r1) = (p0.nrows(), p1.nrows());
    let w = DMatrix::from_fn(r0, r1, |a, b| f64::from(w[a * r1 + b]));
    let out = p0 * w * p1;
    (0..r0).flat_map(|a| (0..r1).map(move |b| (a, b))).map(|ab| out[ab] as f32).collect()
}

/// `row · P` for a representation row and a symmetric projector.
fn project(row: &[f32], p: &DMatrix<f64>) -> Vec<f32> {
    (0..p.ncols()).map(|c| row.iter().enumerate().map(|(r, &x)| f64::from(x) * p[(r, c)]).sum::<f64>() as f32).collect()
}

/// Running sums of one method's figures over a set of images; the perceptual metrics are computed by
/// [`Scores::score`], in parallel over the images (ꟻLIP and SSIM run on one thread each).
#[derive(Default)]
struct Scores<'a> {
    sum_sq: f64,
    count: usize,
    pairs: Vec<(&'a [f32], Vec<f32>)>,
    ssim: Vec<f64>,
    flip: Vec<f64>,
}

impl<'a> Scores<'a> {
    fn add(&mut self, reference: &'a [f32], test: Vec<f32>) {
        self.sum_sq += squared_error(&test, reference);
        self.count += test.len();
        self.pairs.push((reference, test));
    }

    /// SSIM and ꟻLIP of every image added, in the order added.
    fn score(&mut self, input: &TensorTexture) {
        use rayon::prelude::*;
        let p: Vec<_> = self.pairs.par_iter().map(|(r, t)| perceptual(r, t, &input.format)).collect();
        self.ssim = p.iter().map(|p| p.ssim).collect();
        self.flip = p.iter().map(|p| p.flip).collect();
        self.pairs.clear();
    }

    fn heldout(&self, scale: f64) -> HeldOut {
        let r = rms(self.sum_sq, self.count);
        HeldOut {
            rms: r * scale,
            psnr: psnr(r),
            ssim: mean(self.ssim.iter().copied()),
            flip: mean(self.flip.iter().copied()),
        }
    }
}

/// The input's images and coefficients, shared by every row of the table.
struct Inputs<'a> {
    input: &'a TensorTexture,
    /// Per mode (model order), the rows u_i of the mode matrices as f32.
    rows: Vec<Vec<Vec<f32>>>,
    /// The training subset: flat sample index and the input's image there (stored encoding).
    training: Vec<(usize, Vec<f32>)>,
    /// Held-out references with their interpolation weights over sampled pairs (p = light · n_view + view) and
    /// the full-rank TensorTextures contraction weights W (model order).
    heldout: Vec<(Reference, Weights, Vec<f32>)>,
}

impl Inputs<'_> {
    /// The flat sample index of (light i, view j), Kronecker order of the model's modes.
    fn sample(&self, i: usize, j: usize) -> usize {
        let (il, vw) = mode_indices(self.input);
        let idx = if il < vw { [i, j] } else { [j, i] };
        idx[0] * self.input.modes[1].samples() + idx[1]
    }

    /// The mode indices of flat sample `s`.
    fn indices(&self, s: usize) -> [usize; 2] {
        let n1 = self.input.modes[1].samples();
        [s / n1, s % n1]
    }

    /// x_s = u_a ⊗ u_b, sample `s`'s weights on the input basis.
    fn x(&self, s: usize) -> Vec<f32> {
        let [a, b] = self.indices(s);
        kron(&[&self.rows[0][a], &self.rows[1][b]])
    }

    /// The input basis contracted with `w`, in the stored encoding.
    fn render(&self, w: &[f32]) -> Result<Vec<f32>> {
        let mut out = vec![0f32; self.input.basis.texels()];
        contract_weights(&self.input.basis, w, &mut out)?;
        to_stored(self.input, &mut out);
        Ok(out)
    }
}

/// The comparison table: for each pair of [`rank_pairs`], the TensorTexture's figures (HOOI on the input's basis,
/// eq. 3, plus the input's own error) and PCA's with as many eigentextures. The requested pair's RMS is
/// `compressed`'s own. `pca` is the PCA of `input`'s images ([`pca_of_basis`]); `heldout`, an optional folder of
/// images at novel directions (in the input's encoding and geometry), adds the held-out figures, both methods
/// blending with the hemisphere weights of its `interp` ([`HELDOUT_INTERP`] unless the user chose), its images
/// decoded under its budget.
///
/// [`pca_of_basis`]: tt_core::pca::pca_of_basis
pub fn fig8_table(
    input: &TensorTexture,
    compressed: &TensorTexture,
    pca: &Pca,
    hooi_opts: &HooiOptions,
    heldout: Option<Heldout<'_>>,
    progress: &dyn Progress,
) -> Result<Vec<Fig8Row>> {
    let (il, vw) = mode_indices(input);
    let (ni, nv) = (input.modes[il].rank(), input.modes[vw].rank());
    let images = images(input);
    let texels = input.format.texels();
    let values = texels * images;
    let sc = input.format.encoding.scale();
    let rms_of = |err_sq: f64| rms(err_sq, values) * sc;
    let req = (compressed.modes[il].rank(), compressed.modes[vw].rank());
    let value_bytes = compressed.basis.values().value_bytes();
    let samples: Vec<usize> = input.modes.iter().map(|m| m.samples()).collect();
    let nv_samples = input.modes[vw].samples();
    let src = Source::Basis(&input.basis);
    let svd = nmode_svd(src)?;
    let rows: Vec<Vec<Vec<f32>>> =
        input.modes.iter().map(|m| (0..m.samples()).map(|i| m.row_f32(i)).collect()).collect();
    let mut inputs = Inputs { input, rows, training: Vec::new(), heldout: Vec::new() };
    for s in training_subset(images) {
        let img = inputs.render(&inputs.x(s))?;
        inputs.training.push((s, img));
    }
    if let Some(Heldout { dir, interp, budget }) = heldout {
        let r = Renderer::new(input, interp)?;
        for h in read_heldout(dir, input, budget)? {
            let pairs = r.pair_weights(h.view, h.light, interp);
            let w = r.contraction_weights(h.view, h.light, interp);
            inputs.heldout.push((h, pairs, w));
        }
    }
    let mut out = Vec::new();
    for (ri, rv) in rank_pairs(ni, nv, req) {
        progress.message(&format!("TensorTextures at {ri}×{rv}"));
        let mut ranks = vec![0; 2];
        ranks[il] = ri;
        ranks[vw] = rv;
        let tr = hooi(src, &svd, &ranks, hooi_opts)?;
        let err = if (ri, rv) == req { compressed.stats.error_sq } else { input.stats.error_sq + tr.error_sq };
        let proj: Vec<DMatrix<f64>> = tr.u.iter().map(projector).collect();
        let k = ri * rv;
        let compression = 1.0 - k as f64 / images as f64;
        let kp = k.min(pca.eigenvalues.len());
        // TensorTextures and PCA on the training subset.
        let (mut tt_train, mut pca_train) = (Scores::default(), Scores::default());
        for (s, reference) in &inputs.training {
            let [a, b] = inputs.indices(*s);
            let w = kron(&[&project(&inputs.rows[0][a], &proj[0]), &project(&inputs.rows[1][b], &proj[1])]);
            tt_train.add(reference, inputs.render(&w)?);
            pca_train.add(reference, inputs.render(&pca.weights(&inputs.x(*s), kp)?)?);
        }
        tt_train.score(input);
        pca_train.score(input);
        // At the held-out directions.
        let (mut tt_held, mut pca_held) = (Scores::default(), Scores::default());
        if !inputs.heldout.is_empty() {
            progress.message(&format!("held-out images at {k} basis vectors"));
            let coefficients = pca_sample_coefficients(&inputs, pca, kp);
            let vk = pca.vectors.columns(0, kp);
            for (h, pairs, w_full) in &inputs.heldout {
                let w = project_weights(w_full, &proj[0], &proj[1]);
                tt_held.add(&h.values, inputs.render(&w)?);
                let c = pca_coefficients(&coefficients, kp, |i, j| inputs.sample(i, j), nv_samples, pairs);
                let c = nalgebra::DVector::from_iterator(kp, c.iter().map(|&x| f64::from(x)));
                let w: Vec<f32> = (vk * c).iter().map(|&x| x as f32).collect();
                pca_held.add(&h.values, inputs.render(&w)?);
            }
            tt_held.score(input);
            pca_held.score(input);
        }
        let held = |s: &Scores| (!inputs.heldout.is_empty()).then(|| s.heldout(sc));
        out.push(Fig8Row {
            method: Method::TensorTextures,
            ranks: Some((ri, rv)),
            basis: k,
            compression,
            bytes: tt_bytes(texels, &samples, &ranks, value_bytes),
            rms: rms_of(err),
            ssim: mean(tt_train.ssim.iter().copied()),
            flip: mean(tt_train.flip.iter().copied()),
            heldout: held(&tt_held),
        });
        let pca_err = input.stats.error_sq + pca.error_sq(kp);
        out.push(Fig8Row {
            method: Method::Pca,
            ranks: None,
            basis: k,
            compression,
            bytes: pca_bytes(texels, images, k, value_bytes),
            rms: rms_of(pca_err),
            ssim: mean(pca_train.ssim.iter().copied()),
            flip: mean(pca_train.flip.iter().copied()),
            heldout: held(&pca_held),
        });
    }
    Ok(out)
}

/// PCA's sampled coefficient vectors C = [samples, k], row s = V_kᵀ x_s; only the rows the held-out weights reach
/// are filled (the rest stay 0 and are never read).
fn pca_sample_coefficients(inputs: &Inputs<'_>, pca: &Pca, k: usize) -> Vec<f32> {
    let n = images(inputs.input);
    let mut c = vec![0f32; n * k];
    let vk = pca.vectors.columns(0, k);
    let mut done = vec![false; n];
    let nv = inputs.input.modes[mode_indices(inputs.input).1].samples().max(1);
    for (_, pairs, _) in &inputs.heldout {
        for &(p, _) in pairs.entries() {
            {
                let s = inputs.sample(p / nv, p % nv);
                if s >= n || done[s] {
                    continue;
                }
                done[s] = true;
                let x = inputs.x(s);
                let xv = nalgebra::DVector::from_iterator(x.len(), x.iter().map(|&a| f64::from(a)));
                let row = vk.transpose() * xv;
                for (o, &r) in c[s * k..(s + 1) * k].iter_mut().zip(row.iter()) {
                    *o = r as f32;
                }
            }
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use tt_core::pca::pca_of_basis;
    use tt_core::Direction;

    #[test]
    fn pca_coefficients_blend_the_sampled_rows_and_equal_the_projected_blend() {
        // A tiny synthetic set fitted at full rank: the model's basis is the data in its mode coordinates.
        let dir = tempfile::tempdir().unwrap();
        let mut job = crate::synth::SynthJob::new(tt_synth::Preset::Coins, dir.path().join("set"));
        job.res = 4;
        crate::synth::synth_set(&job, &crate::NoProgress).unwrap();
        let fit = crate::fit::FitJob::new(dir.path().join("set"), dir.path().join("m.safetensors"));
        crate::fit::fit_folder(&fit, &crate::NoProgress).unwrap();
        let m = tt_io::model_file::load_model(&dir.path().join("m.safetensors")).unwrap().model;
        let pca = pca_of_basis(&m.basis).unwrap();
        let (il, vw) = mode_indices(&m);
        let (nl, nv) = (m.modes[il].samples(), m.modes[vw].samples());
        let sample = |i: usize, j: usize| if il < vw { i * nv + j } else { j * nl + i };
        let x_of = |i: usize, j: usize| {
            let (l, v) = (m.modes[il].row_f32(i), m.modes[vw].row_f32(j));
            if il < vw {
                kron(&[&l, &v])
            } else {
                kron(&[&v, &l])
            }
        };
        let k = 40;
        let vk = pca.vectors.columns(0, k);
        let mut c = vec![0f32; nl * nv * k];
        for i in 0..nl {
            for j in 0..nv {
                let x = x_of(i, j);
                let row = vk.transpose() * nalgebra::DVector::from_iterator(x.len(), x.iter().map(|&a| f64::from(a)));
                for (o, &r) in c[sample(i, j) * k..][..k].iter_mut().zip(row.iter()) {
                    *o = r as f32;
                }
            }
        }
        // At a sampled pair (one weight of 1 in each mode) the blend is that sample's row.
        let one = Weights(vec![(5 * nv + 7, 1.0)]);
        assert_eq!(pca_coefficients(&c, k, sample, nv, &one), c[sample(5, 7) * k..][..k].to_vec());
        // At a novel pair: by linearity the blend of the rows V_kᵀ x_s with w_l(i) w_v(j) is V_kᵀ (l ⊗ v), the
        // coefficients of the blended TensorTextures representation: an independent route through Pca::weights.
        let r = Renderer::new(&m, tt_render::Interp::Barycentric).unwrap();
        let (view, light) =
            (Direction::from_degrees(23.0, 41.0).unwrap(), Direction::from_degrees(52.0, 200.0).unwrap());
        let pairs = r.pair_weights(view, light, tt_render::Interp::Barycentric);
        assert_eq!(pairs.entries().len(), 9);
        let got = pca_coefficients(&c, k, sample, nv, &pairs);
        let w = r.contraction_weights(view, light, tt_render::Interp::Barycentric);
        let want = pca.weights(&w, k).unwrap(); // V_k V_kᵀ (l ⊗ v)
        let got_w: Vec<f64> = (0..w.len()).map(|p| (0..k).map(|q| vk[(p, q)] * f64::from(got[q])).sum()).collect();
        for (a, b) in got_w.iter().zip(&want) {
            assert!((a - f64::from(*b)).abs() < 1e-5, "{a} vs {b}");
        }
    }
}

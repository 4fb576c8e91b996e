//! The Fig. 8 comparison: TensorTextures at several rank pairs against PCA with the same number of basis images,
//! computed from a stored model alone (the model's basis stands in for the data it represents), and written as a
//! report folder (`report.md`, `table.md`, `table.json`, `sheet.png`, `spectra.png`).
//!
//! Every image of the comparison is a contraction of the input model's basis T (`texels × R_illum·R_view`):
//! - the input's sample (l, v) uses w = u_l ⊗ u_v, the rows of its mode matrices;
//! - TensorTextures at ranks (r_i, r_v) uses w = (u_l Û_i Û_iᵀ) ⊗ (u_v Û_v Û_vᵀ), with Û_n the HOOI factors of T
//!   (eq. 3), which is what the compressed model `U_n Û_n`, `T ×_n Û_nᵀ` renders;
//! - PCA with k eigentextures uses w = V_k c, with c = V_kᵀ x the image's coefficients in the image Gram's
//!   eigenvectors V ([`Pca::weights`]).
//!
//! At a novel direction, TensorTextures blends the mode rows (paper §4) and PCA blends the sampled coefficient
//! vectors ([`pca_coefficients`]) with the same interpolation weights over the sampled pairs.

use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use tt_core::contract::{contract_weights, kron};
use tt_core::hooi::{hooi, HooiOptions};
use tt_core::hosvd::nmode_svd;
use tt_core::pca::{pca_of_basis, Pca};
use tt_core::{Direction, Source, TensorTexture};
use tt_io::dataset;
use tt_io::write::{write_atomic_bytes, write_image, ImageFileFormat};
use tt_render::hemisphere::Weights;
use tt_render::{Interp, Renderer};

use crate::error::{ReportError, Result};
use crate::json::Json;
use crate::metrics::{
    flip_map, flip_mean, images, magma, mean, perceptual, psnr, rms, squared_error, ssim, to_stored, Rgb8,
};
use crate::plot::{side_by_side, spectra_plot};
use crate::progress::Progress;
use crate::{ILLUM, VIEW};

/// How many training samples the SSIM and ꟻLIP columns are measured on (evenly spaced over the flat sample index;
/// all of them when there are fewer): the RMS column is exact over every sample, from the spectra.
pub const TRAINING_SUBSET: usize = 64;

/// The default interpolation of both methods at held-out directions: `tt render`'s default ([`Interp::Auto`],
/// cross-validated on the input model), so that the TensorTextures figures are those of `tt render` on the input
/// model truncated to each rank pair, and PCA's coefficients get the same weights over the sampled pairs.
pub const HELDOUT_INTERP: Interp = Interp::Auto;

/// The compared methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The multilinear model at an (illumination, view) rank pair.
    TensorTextures,
    /// PCA of the images with as many eigentextures as the TensorTexture has basis vectors.
    Pca,
}

impl Method {
    /// The name in the table.
    pub fn name(self) -> &'static str {
        match self {
            Method::TensorTextures => "TensorTextures",
            Method::Pca => "PCA",
        }
    }
}

/// Figures against held-out images at novel directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOut {
    /// RMS error on the images' scale, over all held-out values.
    pub rms: f64,
    /// The PSNR of that RMS in dB.
    pub psnr: f64,
    /// The mean SSIM over the held-out images.
    pub ssim: f64,
    /// The mean ꟻLIP over the held-out images.
    pub flip: f64,
}

/// One row of the comparison.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fig8Row {
    /// The method.
    pub method: Method,
    /// (illumination, view) ranks; `None` for PCA.
    pub ranks: Option<(usize, usize)>,
    /// Basis vectors.
    pub basis: usize,
    /// The paper's compression, 1 − basis / images.
    pub compression: f64,
    /// Bytes of the model's tensors ([`tt_bytes`], [`pca_bytes`]).
    pub bytes: u64,
    /// RMS error on the images' scale, over all samples.
    pub rms: f64,
    /// The mean SSIM over the [`TRAINING_SUBSET`] samples, against the input model's images.
    pub ssim: f64,
    /// The mean ꟻLIP over the same samples.
    pub flip: f64,
    /// The figures at the held-out directions, when a held-out folder was given.
    pub heldout: Option<HeldOut>,
}

/// A written report.
#[derive(Debug, Clone)]
pub struct Fig8Report {
    /// The report folder.
    pub dir: PathBuf,
    /// The table, TensorTextures and PCA alternating by basis size.
    pub rows: Vec<Fig8Row>,
}

/// The rank pairs of the table: the paper's Fig. 8 pattern (1 × all, all × 2, 3 × all, 4 × 84% of the views)
/// scaled to a model with `ni` illumination and `nv` view ranks, plus the `requested` pair; sorted, without repeats.
pub fn rank_pairs(ni: usize, nv: usize, requested: (usize, usize)) -> Vec<(usize, usize)> {
    let mut v = vec![
        (1, nv),
        (ni, 2.min(nv)),
        (3.min(ni), nv),
        (4.min(ni), ((nv as f64) * 0.84).round().max(1.0) as usize),
        requested,
    ];
    v.sort_unstable();
    v.dedup();
    v
}

/// The (illumination, view) mode indices of a view × light model.
fn mode_indices(model: &TensorTexture) -> (usize, usize) {
    (model.mode_index(ILLUM).unwrap_or(0), model.mode_index(VIEW).unwrap_or(1))
}

/// Bytes of a TensorTextures model's tensors at `ranks` (one per mode, matching `samples`): the basis
/// (`texels · Π R_n` values of `value_bytes` each) and the f64 mode matrices (`Σ I_n · R_n`), without the file's
/// header and its small σ and direction tensors.
pub fn tt_bytes(texels: usize, samples: &[usize], ranks: &[usize], value_bytes: usize) -> u64 {
    let basis: usize = ranks.iter().product();
    let modes: usize = samples.iter().zip(ranks).map(|(i, r)| i * r).sum();
    (texels * basis * value_bytes + modes * 8) as u64
}

/// Bytes of a PCA model's tensors with `k` eigentextures: the basis `[texels, k]` of `value_bytes` values and the
/// f64 coefficients `[samples, k]`, as a one-mode (joint view × light) model stores them.
pub fn pca_bytes(texels: usize, samples: usize, k: usize, value_bytes: usize) -> u64 {
    (texels * k * value_bytes + samples * k * 8) as u64
}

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

/// The held-out references: each image with its directions, in the input's stored encoding.
struct Reference {
    view: Direction,
    light: Direction,
    values: Vec<f32>,
}

/// Reads a held-out folder, checking each image against the model's geometry.
fn read_heldout(dir: &Path, input: &TensorTexture) -> Result<Vec<Reference>> {
    let scan = dataset::scan(dir)?;
    if scan.samples.is_empty() {
        return Err(ReportError::NoReferences { dir: dir.to_path_buf() });
    }
    let f = input.format;
    let mut refs = Vec::with_capacity(scan.samples.len());
    for s in &scan.samples {
        let (info, values) = dataset::read_image(&s.path, false)?;
        if (info.width, info.height, info.channels) != (f.width, f.height, f.channels) {
            return Err(ReportError::ReferenceSize {
                file: s.path.clone(),
                got: (info.width, info.height, info.channels),
                model: (f.width, f.height, f.channels),
            });
        }
        refs.push(Reference { view: s.view, light: s.light, values });
    }
    Ok(refs)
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

/// The training samples the perceptual columns use: [`TRAINING_SUBSET`] flat indices evenly spaced over `n`.
pub fn training_subset(n: usize) -> Vec<usize> {
    let m = TRAINING_SUBSET.min(n);
    (0..m).map(|j| j * n / m).collect()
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
/// blending with the hemisphere weights of `interp` ([`HELDOUT_INTERP`] unless the user chose).
pub fn fig8_table(
    input: &TensorTexture,
    compressed: &TensorTexture,
    pca: &Pca,
    hooi_opts: &HooiOptions,
    heldout: Option<&Path>,
    interp: Interp,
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
    if let Some(dir) = heldout {
        let r = Renderer::new(input, interp)?;
        for h in read_heldout(dir, input)? {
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

/// The sample of the sheet: three renderings of one image and the ꟻLIP maps of the two methods.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The input model's image, PCA's, and the compressed model's, in the input's stored encoding.
    pub images: [Vec<f32>; 3],
    /// ꟻLIP error maps (one value per pixel) of PCA's image and the compressed model's against the input's.
    pub flip_maps: [Vec<f32>; 2],
    /// PCA's eigentextures: as many as the compressed model's basis vectors (at most the image count).
    pub eigentextures: usize,
    /// The sample's row in the illumination mode (the middle light).
    pub light: usize,
    /// Its row in the view mode (the first view).
    pub view: usize,
}

/// The sheet's sample (middle light, first view): the input model's image, PCA's with as many eigentextures as
/// `compressed` has basis vectors, and `compressed`'s, with the ꟻLIP maps of the last two against the first.
/// `pca` is the PCA of `input`'s images.
pub fn sample_images(input: &TensorTexture, compressed: &TensorTexture, pca: &Pca) -> Result<Sample> {
    let (il, _) = mode_indices(input);
    let li = input.modes[il].samples() / 2;
    let idx = if il == 0 { [li, 0] } else { [0, li] };
    let u_in: Vec<_> = input.modes.iter().map(|m| m.u.clone()).collect();
    let u_c: Vec<_> = compressed.modes.iter().map(|m| m.u.clone()).collect();
    let orig = tt_core::basis::reconstruct(&input.basis, &u_in, &idx)?;
    let tt = tt_core::basis::reconstruct(&compressed.basis, &u_c, &idx)?;
    // PCA's coefficients of the sample: its row of the Kronecker product of the mode matrices.
    let rows_f32: Vec<Vec<f32>> = input.modes.iter().zip(idx).map(|(m, i)| m.row_f32(i)).collect();
    let x = kron(&rows_f32.iter().map(|r| r.as_slice()).collect::<Vec<_>>());
    let k = compressed.basis.per_texel().min(pca.eigenvalues.len());
    let w = pca.weights(&x, k)?;
    let mut pca_img = vec![0f32; input.basis.texels()];
    contract_weights(&input.basis, &w, &mut pca_img)?;
    let mut imgs = [orig, pca_img, tt];
    for im in imgs.iter_mut() {
        to_stored(input, im);
    }
    let shown: Vec<Rgb8> = imgs.iter().map(|im| Rgb8::from_stored(im, &input.format)).collect();
    let map = |t: &Rgb8| flip_map(&shown[0], t).unwrap_or_default();
    let flip_maps = [map(&shown[1]), map(&shown[2])];
    Ok(Sample { images: imgs, flip_maps, eigentextures: k, light: li, view: 0 })
}

/// `x` with `decimals` decimals, or `–` when not finite.
fn num(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        "–".to_string()
    }
}

/// The table as Markdown: the held-out columns only when some row has them.
pub fn table_markdown(rows: &[Fig8Row]) -> String {
    let held = rows.iter().any(|r| r.heldout.is_some());
    let mut md =
        String::from("| method | views × illums | basis vectors | compression | model bytes | RMS | SSIM | ꟻLIP |");
    let mut rule = String::from("|---|---|---|---|---|---|---|---|");
    if held {
        md.push_str(" held-out RMS | held-out PSNR | held-out SSIM | held-out ꟻLIP |");
        rule.push_str("---|---|---|---|");
    }
    md.push('\n');
    md.push_str(&rule);
    md.push('\n');
    for r in rows {
        let ranks = match r.ranks {
            None => "—".to_string(),
            Some((illum, view)) => format!("{view} × {illum}"),
        };
        md.push_str(&format!(
            "| {} | {} | {} | {:.1}% | {} | {:.3} | {} | {} |",
            r.method.name(),
            ranks,
            r.basis,
            100.0 * r.compression,
            r.bytes,
            r.rms,
            num(r.ssim, 4),
            num(r.flip, 4)
        ));
        if held {
            match r.heldout {
                Some(h) => md.push_str(&format!(
                    " {:.3} | {} dB | {} | {} |",
                    h.rms,
                    num(h.psnr, 2),
                    num(h.ssim, 4),
                    num(h.flip, 4)
                )),
                None => md.push_str(" – | – | – | – |"),
            }
        }
        md.push('\n');
    }
    md
}

/// The table as JSON (`illum_rank` / `view_rank` null for PCA; `heldout` null without a held-out folder).
pub fn table_json(rows: &[Fig8Row]) -> Json {
    Json::Arr(
        rows.iter()
            .map(|r| {
                let (i, v) = match r.ranks {
                    Some((i, v)) => (Json::from(i), Json::from(v)),
                    None => (Json::Null, Json::Null),
                };
                let heldout = r.heldout.map_or(Json::Null, |h| {
                    Json::obj([
                        ("rms", Json::from(h.rms)),
                        ("psnr", Json::from(h.psnr)),
                        ("ssim", Json::from(h.ssim)),
                        ("flip", Json::from(h.flip)),
                    ])
                });
                Json::obj([
                    ("method", Json::from(r.method.name())),
                    ("illum_rank", i),
                    ("view_rank", v),
                    ("basis", Json::from(r.basis)),
                    ("compression", Json::from(r.compression)),
                    ("model_bytes", Json::from(r.bytes as f64)),
                    ("rms", Json::from(r.rms)),
                    ("ssim", Json::from(r.ssim)),
                    ("flip", Json::from(r.flip)),
                    ("heldout", heldout),
                ])
            })
            .collect(),
    )
}

/// Writes the report folder for `input` compressed to `compressed`; `heldout` adds the held-out columns, blended
/// with `interp` (see [`fig8_table`]).
pub fn write_report(
    input: &TensorTexture,
    compressed: &TensorTexture,
    dir: &Path,
    hooi_opts: &HooiOptions,
    heldout: Option<&Path>,
    interp: Interp,
    progress: &dyn Progress,
) -> Result<Fig8Report> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::CreateDir {
        what: "report",
        path: dir.into(),
        source,
    })?;
    progress.begin("PCA of the image Gram", None);
    let table = pca_of_basis(&input.basis)
        .map_err(ReportError::from)
        .and_then(|pca| Ok((fig8_table(input, compressed, &pca, hooi_opts, heldout, interp, progress)?, pca)));
    progress.end();
    let (rows, pca) = table?;
    let md = table_markdown(&rows);
    write_atomic_bytes(&dir.join("table.md"), md.as_bytes())?;
    write_atomic_bytes(&dir.join("table.json"), format!("{}\n", table_json(&rows)).as_bytes())?;
    let (il, vw) = mode_indices(input);
    let f = input.format;
    let sample = sample_images(input, compressed, &pca)?;
    let (k, li, vi) = (sample.eigentextures, sample.light, sample.view);
    let rgb = |im: &[f32]| Rgb8::from_stored(im, &f).data.iter().map(|&v| f32::from(v) / 255.0).collect::<Vec<_>>();
    let panels = [
        rgb(&sample.images[0]),
        rgb(&sample.images[1]),
        rgb(&sample.images[2]),
        magma(&sample.flip_maps[0]),
        magma(&sample.flip_maps[1]),
    ];
    let (sheet, sw, sh) = side_by_side(&panels, f.width, f.height, 3, 8);
    write_image(&dir.join("sheet.png"), sw, sh, 3, &sheet, ImageFileFormat::Png8)?;
    let plot = spectra_plot(&input.modes[vw].sigma, &input.modes[il].sigma, 480, 320);
    write_image(&dir.join("spectra.png"), 480, 320, 3, &plot, ImageFileFormat::Png8)?;
    let light = input.modes[il].directions[li];
    let view = input.modes[vw].directions[vi];
    let req = (compressed.modes[il].rank(), compressed.modes[vw].rank());
    let shown = |i: usize| Rgb8::from_stored(&sample.images[i], &f);
    let (s0, s1, s2) = (shown(0), shown(1), shown(2));
    let held_text = match heldout {
        Some(h) => format!(
            " The held-out columns compare renders at the novel directions of {} with its images: TensorTextures \
             blends the rows of its mode matrices, PCA its sampled coefficient vectors, both with the same {} \
             weights of the view and light hemispheres (w_l · w_v for PCA).",
            h.display(),
            interp.name()
        ),
        None => String::new(),
    };
    let report = format!(
        "# TensorTextures vs PCA (Fig. 8)\n\n\
         Compression is the paper's measure, 1 − basis vectors / images ({} images); model bytes are the basis \
         ({} values) plus the f64 mode matrices (PCA: the coefficients [samples, k]). RMS is on the images' \
         0–{} scale, over all samples, relative to the data the input model represents (exact for a full-rank \
         input). SSIM and ꟻLIP (LDR-ꟻLIP at 67 pixels per degree) compare the 8-bit sRGB images as displayed{}, \
         as means over {} training samples evenly spaced over the sample index.{held_text}\n\n{md}\n\
         ![sheet](sheet.png)\n\n\
         `sheet.png`: the sample at view (θ {:.0}°, φ {:.0}°) and light (θ {:.0}°, φ {:.0}°): input model | PCA with \
         {k} eigentextures | TensorTextures {} views × {} illums | ꟻLIP of PCA | ꟻLIP of TensorTextures (magma: \
         black 0, yellow 1). Here PCA has SSIM {:.4} and ꟻLIP {:.4}, TensorTextures SSIM {:.4} and ꟻLIP {:.4}.\n\n\
         ![spectra](spectra.png)\n\n\
         `spectra.png`: σ of the view mode (blue) and the illumination mode (orange), log scale, normalised to the \
         largest.\n",
        images(input),
        crate::metrics::basis_dtype(compressed),
        f.encoding.scale(),
        if f.encoding == tt_core::ValueEncoding::Float {
            " (float values clamped to [0, 1] and sRGB-encoded, as `tt render` writes PNG)"
        } else {
            ""
        },
        TRAINING_SUBSET.min(images(input)),
        view.theta_deg(),
        view.phi_deg(),
        light.theta_deg(),
        light.phi_deg(),
        req.1,
        req.0,
        ssim(&s0, &s1),
        flip_mean(&sample.flip_maps[0]),
        ssim(&s0, &s2),
        flip_mean(&sample.flip_maps[1]),
    );
    write_atomic_bytes(&dir.join("report.md"), report.as_bytes())?;
    Ok(Fig8Report { dir: dir.to_path_buf(), rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_pairs_follow_the_papers_pattern() {
        // The paper's 21 illuminations × 37 views, compressed to 11 × 37: Fig. 8's pairs.
        assert_eq!(rank_pairs(21, 37, (11, 37)), vec![(1, 37), (3, 37), (4, 31), (11, 37), (21, 2)]);
        // A small model: pairs clamp to its ranks and repeats go.
        assert_eq!(rank_pairs(2, 2, (2, 2)), vec![(1, 2), (2, 2)]);
    }

    #[test]
    fn table_rows_print_views_by_illums() {
        let held = HeldOut { rms: 3.0, psnr: 38.5, ssim: 0.9, flip: 0.05 };
        let rows = [
            Fig8Row {
                method: Method::TensorTextures,
                ranks: Some((11, 37)),
                basis: 407,
                compression: 0.476,
                bytes: 1000,
                rms: 1.5,
                ssim: 0.95,
                flip: 0.0625,
                heldout: Some(held),
            },
            Fig8Row {
                method: Method::Pca,
                ranks: None,
                basis: 407,
                compression: 0.476,
                bytes: 2000,
                rms: 2.25,
                ssim: 0.5,
                flip: 0.125,
                heldout: None,
            },
        ];
        let md = table_markdown(&rows);
        assert!(md.contains("| TensorTextures | 37 × 11 | 407 | 47.6% | 1000 | 1.500 | 0.9500 | 0.0625 | 3.000 | 38.50 dB | 0.9000 | 0.0500 |"), "{md}");
        assert!(md.contains("| PCA | — | 407 | 47.6% | 2000 | 2.250 | 0.5000 | 0.1250 | – | – | – | – |"), "{md}");
        let j = table_json(&rows).to_string();
        assert!(j.starts_with(r#"[{"method":"TensorTextures","illum_rank":11,"view_rank":37,"basis":407"#), "{j}");
        assert!(j.contains(r#""model_bytes":1000,"rms":1.5,"ssim":0.95,"flip":0.0625,"heldout":{"rms":3,"psnr":38.5,"ssim":0.9,"flip":0.05}"#), "{j}");
        assert!(j.contains(r#"{"method":"PCA","illum_rank":null,"view_rank":null"#), "{j}");
        assert!(j.contains(r#""heldout":null"#), "{j}");
        // Without held-out figures the columns go.
        let md = table_markdown(&rows[1..]);
        assert!(!md.contains("held-out") && md.contains("| 2.250 | 0.5000 | 0.1250 |\n"), "{md}");
    }

    #[test]
    fn model_bytes_count_the_basis_and_the_mode_matrices() {
        // 10 texels, 21 × 37 samples at ranks 3 × 5, f32: 10·15·4 + (21·3 + 37·5)·8.
        assert_eq!(tt_bytes(10, &[21, 37], &[3, 5], 4), 600 + 248 * 8);
        // PCA with 15 eigentextures of 777 samples, f16: 10·15·2 + 777·15·8.
        assert_eq!(pca_bytes(10, 777, 15, 2), 300 + 777 * 15 * 8);
    }

    #[test]
    fn training_subset_spans_the_samples() {
        assert_eq!(training_subset(3), vec![0, 1, 2]);
        let s = training_subset(777);
        assert_eq!(s.len(), TRAINING_SUBSET);
        assert_eq!(s[0], 0);
        assert!(*s.last().unwrap() >= 777 - 777 / TRAINING_SUBSET - 1);
        assert!(s.windows(2).all(|w| w[0] < w[1]));
    }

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
        let r = Renderer::new(&m, Interp::Barycentric).unwrap();
        let (view, light) =
            (Direction::from_degrees(23.0, 41.0).unwrap(), Direction::from_degrees(52.0, 200.0).unwrap());
        let pairs = r.pair_weights(view, light, Interp::Barycentric);
        assert_eq!(pairs.entries().len(), 9);
        let got = pca_coefficients(&c, k, sample, nv, &pairs);
        let w = r.contraction_weights(view, light, Interp::Barycentric);
        let want = pca.weights(&w, k).unwrap(); // V_k V_kᵀ (l ⊗ v)
        let got_w: Vec<f64> = (0..w.len()).map(|p| (0..k).map(|q| vk[(p, q)] * f64::from(got[q])).sum()).collect();
        for (a, b) in got_w.iter().zip(&want) {
            assert!((a - f64::from(*b)).abs() < 1e-5, "{a} vs {b}");
        }
    }
}

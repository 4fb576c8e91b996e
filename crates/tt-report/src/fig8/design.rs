//! The comparison's design: its rank pairs, the training samples of the perceptual columns, the interpolation at
//! held-out directions, the model sizes it reports, and the modes it reads.

use tt_core::TensorTexture;
use tt_render::Interp;

use crate::{ILLUM, VIEW};

/// How many training samples the SSIM and ꟻLIP columns are measured on (evenly spaced over the flat sample index;
/// all of them when there are fewer): the RMS column is exact over every sample, from the spectra.
pub const TRAINING_SUBSET: usize = 64;

/// The default interpolation of both methods at held-out directions: `tt render`'s default ([`Interp::Auto`],
/// cross-validated on the input model), so that the TensorTextures figures are those of `tt render` on the input
/// model truncated to each rank pair, and PCA's coefficients get the same weights over the sampled pairs.
pub const HELDOUT_INTERP: Interp = Interp::Auto;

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
pub(crate) fn mode_indices(model: &TensorTexture) -> (usize, usize) {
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

/// The training samples the perceptual columns use: [`TRAINING_SUBSET`] flat indices evenly spaced over `n`.
pub fn training_subset(n: usize) -> Vec<usize> {
    let m = TRAINING_SUBSET.min(n);
    (0..m).map(|j| j * n / m).collect()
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
}

//! Interpolation weights over the sampled directions, and the representation vector they blend.

use tt_core::FactorMode;

/// Interpolation weights over the sampled directions: `(sample index, weight)` pairs.
///
/// For [`Interp::Barycentric`](super::Interp::Barycentric) there are at most 3 entries, all ≥ 0, summing to 1;
/// natural-neighbour weights are also ≥ 0 and sum to 1 but may have more entries; thin-plate weights cover every
/// sample, sum to 1 and may be negative.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Weights(pub Vec<(usize, f64)>);

impl Weights {
    /// The `(index, weight)` pairs.
    pub fn entries(&self) -> &[(usize, f64)] {
        &self.0
    }

    /// The sample indices with a weight.
    pub fn indices(&self) -> Vec<usize> {
        self.0.iter().map(|&(i, _)| i).collect()
    }

    /// Σ weights.
    pub fn sum(&self) -> f64 {
        self.0.iter().map(|&(_, w)| w).sum()
    }

    /// The weight of sample `index` (0 when absent).
    pub fn weight_of(&self, index: usize) -> f64 {
        self.0.iter().filter(|&&(i, _)| i == index).map(|&(_, w)| w).sum()
    }
}

/// Σ w_i Û[i, :] accumulated in f64, starting from the first term (so a single weight of 1 reproduces the row bit
/// for bit, signed zeros included).
pub(crate) fn representation_into(mode: &FactorMode, w: &Weights, out: &mut [f32]) {
    let rows = mode.u.nrows();
    for (r, o) in out.iter_mut().enumerate().take(mode.u.ncols()) {
        let mut acc: Option<f64> = None;
        for &(i, wi) in w.entries().iter().filter(|&&(i, _)| i < rows) {
            let term = wi * mode.u[(i, r)];
            acc = Some(match acc {
                Some(a) => a + term,
                None => term,
            });
        }
        *o = acc.unwrap_or(0.0) as f32;
    }
}

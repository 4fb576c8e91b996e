//! W of a blend over sampled pairs: W = Σ_ij w_ij Û_illum[i] ⊗ Û_view[j] (the weights of eq. 8 for the joint
//! interpolant, an R_illum × R_view matrix in the model's mode order).
//!
//! The pairs are grouped by whichever mode has fewer distinct samples among them (G groups), so that
//! W = Σ_g x_g ⊗ y_g is one (R₁ × G) · (G × R₂) product in the register tiles of
//! [`tt_core::contract::outer_sum_f32`]: grouped by the first mode, x_f is its row Û₁[f] and y_f = Σ_g w_fg Û₂[g];
//! grouped by the second, x_g = Σ_f w_fg Û₁[f] and y_g is Û₂[g]. The group sums are a product of the same kind.

/// The mode matrices of a two-mode model row-major in the model's mode order, in f32, and each sampled pair's
/// samples.
#[derive(Debug, Clone)]
pub(crate) struct PairRows {
    /// Û₁ and Û₂ (model order), row-major; empty for a PCA model.
    rows: [Vec<f32>; 2],
    /// Their ranks.
    ranks: [usize; 2],
    /// Per sampled pair p = i · n_view + j, its (light i, view j): the per-pixel blends look them up instead of
    /// dividing.
    samples: Vec<[u32; 2]>,
    /// Whether the light mode comes first in the model.
    light_first: bool,
}

/// Reusable buffers of [`PairRows::contract`].
#[derive(Debug, Default)]
pub(crate) struct PairSumScratch {
    /// Per mode, per sample its number among the distinct ones (`u32::MAX` between pixels).
    slot: [Vec<u32>; 2],
    /// Per pair, its samples in the model's mode order.
    split: Vec<[u32; 2]>,
    /// Per mode, the distinct samples among the pairs, in order of appearance.
    distinct: [Vec<usize>; 2],
    /// The grouping mode's rows, one per group.
    own: Vec<f32>,
    /// The other mode's rows, one per distinct sample.
    other_rows: Vec<f32>,
    /// The pairs' weights, (other mode's sample × group).
    omega: Vec<f32>,
    /// Per group, the other mode's rows summed with the pairs' weights.
    summed: Vec<f32>,
}

impl PairRows {
    /// For the two modes of a TensorTexture (`Some((modes, light_first))`, in model order) or a PCA model (`None`,
    /// the pair samples only), with `n_light × n_view` sampled pairs.
    pub(crate) fn new(modes: Option<(&[tt_core::FactorMode], bool)>, n_light: usize, n_view: usize) -> Self {
        let row_major = |u: &nalgebra::DMatrix<f64>| -> Vec<f32> {
            (0..u.nrows()).flat_map(|i| (0..u.ncols()).map(move |a| u[(i, a)] as f32)).collect()
        };
        let (rows, ranks, light_first) = match modes {
            Some((m, light_first)) => {
                ([row_major(&m[0].u), row_major(&m[1].u)], [m[0].rank(), m[1].rank()], light_first)
            }
            None => ([Vec::new(), Vec::new()], [0, 0], true),
        };
        let samples = (0..n_light * n_view).map(|p| [(p / n_view) as u32, (p % n_view) as u32]).collect();
        Self { rows, ranks, samples, light_first }
    }

    /// Pair p's (light, view) samples.
    #[inline]
    pub(crate) fn samples(&self, p: usize) -> [u32; 2] {
        self.samples[p]
    }

    /// Pair p's samples in the model's mode order.
    #[inline]
    fn split(&self, p: usize) -> (usize, usize) {
        let [i, j] = self.samples[p];
        if self.light_first {
            (i as usize, j as usize)
        } else {
            (j as usize, i as usize)
        }
    }

    /// W of `pairs` (each pair once) into `w` (R₁ · R₂ values). A single pair of weight 1 is its rows' outer
    /// product, so a sampled pair renders bit for bit as with any other interpolant.
    pub(crate) fn contract(&self, pairs: &[(usize, f64)], s: &mut PairSumScratch, w: &mut [f32]) {
        let (rows, r1, r2) = (&self.rows, self.ranks[0], self.ranks[1]);
        if let [(p, weight)] = pairs[..] {
            if weight == 1.0 {
                let (f, g) = self.split(p);
                let (first, second) = (&rows[0][f * r1..(f + 1) * r1], &rows[1][g * r2..(g + 1) * r2]);
                for (row, &x) in w.chunks_exact_mut(r2).zip(first) {
                    for (o, &y) in row.iter_mut().zip(second) {
                        *o = x * y;
                    }
                }
                return;
            }
        }
        // Each mode's distinct samples among the pairs, numbered in order of appearance.
        let PairSumScratch { slot, split, distinct, own, other_rows, omega, summed } = s;
        for k in 0..2 {
            slot[k].resize(rows[k].len() / self.ranks[k].max(1), u32::MAX);
            distinct[k].clear();
        }
        split.clear();
        split.extend(pairs.iter().map(|&(p, _)| {
            let (f, g) = self.split(p);
            [f as u32, g as u32]
        }));
        for fg in split.iter() {
            for k in 0..2 {
                let x = fg[k] as usize;
                if slot[k][x] == u32::MAX {
                    slot[k][x] = distinct[k].len() as u32;
                    distinct[k].push(x);
                }
            }
        }
        // Group by mode `by` (0: first); the other mode's rows are summed per group.
        let by = usize::from(distinct[1].len() < distinct[0].len());
        let g = distinct[by].len();
        let (rb, ro) = if by == 0 { (r1, r2) } else { (r2, r1) };
        own.clear();
        for &x in &distinct[by] {
            own.extend_from_slice(&rows[by][x * rb..(x + 1) * rb]);
        }
        // Σ_o Ω[o, g] · Û_other[o] over the other mode's n_o samples, with Ω (n_o × G) holding the pairs' weights.
        let n_o = distinct[1 - by].len();
        other_rows.clear();
        for &x in &distinct[1 - by] {
            other_rows.extend_from_slice(&rows[1 - by][x * ro..(x + 1) * ro]);
        }
        omega.clear();
        omega.resize(n_o * g, 0.0);
        for (fg, &(_, weight)) in split.iter().zip(pairs) {
            let (key, other) = (fg[by] as usize, fg[1 - by] as usize);
            omega[slot[1 - by][other] as usize * g + slot[by][key] as usize] += weight as f32;
        }
        summed.clear();
        summed.resize(g * ro, 0.0);
        let sum = tt_core::contract::outer_sum_f32(omega, other_rows, (g, n_o, ro), summed);
        debug_assert!(sum.is_ok(), "the groups' shapes follow the scratch's: {sum:?}");
        for k in 0..2 {
            for &x in &distinct[k] {
                slot[k][x] = u32::MAX;
            }
        }
        // `own` and `summed` hold G rows each, of the grouping mode's rank and of the other's: the x_g (R₁ long)
        // and y_g (R₂ long) of W = Σ_g x_g ⊗ y_g.
        let (x_rows, y_rows) = if by == 0 { (&*own, &*summed) } else { (&*summed, &*own) };
        let product = tt_core::contract::outer_sum_f32(x_rows, y_rows, (r1, g, r2), w);
        debug_assert!(product.is_ok(), "W's shapes follow the scratch's: {product:?}");
    }
}

//! The N-mode SVD (§2, eq. 1) through the Gram matrices (footnote 3).

use nalgebra::DMatrix;

use crate::eig::sym_eig;
use crate::error::Result;
use crate::gram::grams;
use crate::source::Source;

/// The factor-mode matrices U_n of the N-mode SVD D = Z ×₁ U_texel ×₂ U_2 … ×_N U_N (eq. 1). The texel mode
/// matrix is never formed: the TensorTextures basis (eq. 7) needs only the factor modes.
#[derive(Debug, Clone)]
pub struct NModeSvd {
    /// U_n for each factor mode: orthonormal, `I_n × I_n`, columns sorted by descending σ, with the sign
    /// convention of [`crate::eig::sym_eig`].
    pub u: Vec<DMatrix<f64>>,
    /// σ_n,k = sqrt(λ_k(G_n)), descending; σ_n,k equals ‖Z_{i_n=k}‖ (the norm of a core-tensor slice, Fig. 3).
    pub sigma: Vec<Vec<f64>>,
    /// The eigenvalues λ_k of G_n (= σ²), descending, unclamped.
    pub eigenvalues: Vec<Vec<f64>>,
    /// ‖D‖² (the trace of any G_n; here of G_1, accumulated in f64).
    pub norm_sq: f64,
}

impl NModeSvd {
    /// The eq. (4) bound on ‖D − D̂‖²: the sum, over modes, of the squared singular values that `ranks` discards.
    pub fn error_bound_sq(&self, ranks: &[usize]) -> f64 {
        self.eigenvalues.iter().zip(ranks).map(|(ev, &r)| ev.iter().skip(r).map(|&x| x.max(0.0)).sum::<f64>()).sum()
    }

    /// The factor modes' sizes.
    pub fn dims(&self) -> Vec<usize> {
        self.u.iter().map(|u| u.nrows()).collect()
    }
}

/// Computes the N-mode SVD of the factor modes of `src`: one streaming pass for all Gram matrices, then one small
/// symmetric eigenproblem per mode.
pub fn nmode_svd(src: Source<'_>) -> Result<NModeSvd> {
    let g = grams(src);
    nmode_svd_from_grams(&g)
}

/// The N-mode SVD from already computed Gram matrices G_n.
pub fn nmode_svd_from_grams(g: &[DMatrix<f64>]) -> Result<NModeSvd> {
    let mut u = Vec::with_capacity(g.len());
    let mut sigma = Vec::with_capacity(g.len());
    let mut eigenvalues = Vec::with_capacity(g.len());
    for gn in g {
        let e = sym_eig(gn)?;
        sigma.push(e.values.iter().map(|&l| l.max(0.0).sqrt()).collect());
        eigenvalues.push(e.values);
        u.push(e.vectors);
    }
    let norm_sq = g.first().map_or(0.0, |g0| g0.trace());
    Ok(NModeSvd { u, sigma, eigenvalues, norm_sq })
}

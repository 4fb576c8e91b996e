//! A PCA model (one joint `illum*view` mode, [`tt_core::TensorTexture::is_pca`]) in the viewer's two-mode form.
//!
//! A novel (view, light) pair blends the PCA's sampled coefficient vectors with the product of the hemisphere
//! weights, `c_k = Σ_il Σ_iv w_l(il) w_v(iv) C[il, iv, k]` (`tt_render::Renderer`), and renders `d = T c`. With
//! the coefficient tensor C `[n_l, n_v, K]`, orthonormal bases U_l `[n_l, r_l]`, U_v `[n_v, r_v]` of the column
//! spaces of its light and view unfoldings, and the core Z = C ×₁ U_lᵀ ×₂ U_vᵀ `[r_l, r_v, K]`,
//!
//! `c = Z ×₁ (U_lᵀ w_l) ×₂ (U_vᵀ w_v)`, so `d = T c = T' ×₂ (U_lᵀ w_l) ×₃ (U_vᵀ w_v)` with `T' = T ×_k Z`
//! `[texels, r_l, r_v]`,
//!
//! exactly when r_l, r_v are the unfoldings' ranks (C = Z ×₁ U_l ×₂ U_v). This is eq. (8) of a two-mode model
//! with mode matrices U_l, U_v: the PCA model is viewed as that model ([`PcaFactors::model`]), whose per-mode
//! representation vectors U_lᵀ w_l, U_vᵀ w_v fill the usual direction grids. A joint interpolant's weights w_ij
//! over the sampled pairs are no product, but the same holds with W = `Σ_ij w_ij U_l[i] ⊗ U_v[j]` (the eq. 8 weights
//! of the two-mode form) in place of (U_lᵀ w_l) ⊗ (U_vᵀ w_v): `T' W = T Σ_ij w_ij C[il·n_v + iv] = T c`
//! ([`PcaFactors::coefficients_from_weights`]). Per pixel the shader then does
//! r_l·r_v multiply-adds per channel, as for a TensorTextures model of those ranks, instead of r_l·r_v·K for
//! the coefficients plus K·C for a K-layer basis.
//!
//! When T' does not fit the browser, the ranks are reduced: HOOI (tt-core) of C weighted by the PCA's singular
//! values, `C ×_k diag(σ)`. The PCA basis has orthogonal columns of norm σ_k, so the weighted error is the error
//! of the rendered images, the quantity a reduction should keep small.

use nalgebra::DMatrix;
use tt_core::hooi::{hooi, HooiOptions};
use tt_core::hosvd::nmode_svd_from_grams;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Basis, BasisValues, DataTensor, FactorMode, FitStats, Source, TensorTexture};

use crate::error::{Result, ViewError};

/// Singular values below this fraction of the largest are rounding noise (of f64 Gram matrices): the unfolding's
/// rank stops there.
const RANK_TOL: f64 = 1e-6;

/// Texels per block of the T' = T ×_k Z product.
const CHUNK: usize = 4096;

/// The factorisation of a PCA model's coefficient tensor (module docs).
#[derive(Debug, Clone)]
pub struct PcaFactors {
    /// U_l, `n_l × r_l`, orthonormal columns (light samples in the merged mode's order).
    pub u_light: DMatrix<f64>,
    /// U_v, `n_v × r_v`, orthonormal columns.
    pub u_view: DMatrix<f64>,
    /// The σ-weighted N-mode singular values of the light and view unfoldings (all of them, descending).
    pub sigma: [Vec<f64>; 2],
    /// The core Z, `Z[a, b, k]` at `(a·r_v + b)·K + k`.
    pub core: Vec<f64>,
    /// The PCA's rank K.
    pub rank: usize,
    /// The unfoldings' ranks [r_l, r_v]: the ranks of the exact factorisation.
    pub full_ranks: [usize; 2],
    /// ‖(C − Z ×₁ U_l ×₂ U_v) ×_k diag(σ)‖²: the squared error the factorisation adds to the rendered images
    /// (0 up to rounding at the full ranks).
    pub error_sq: f64,
    /// ‖C ×_k diag(σ)‖², the PCA model's rendered energy over its samples.
    pub norm_sq: f64,
}

/// The joint mode of a PCA model, with the positions of `illum` and `view` among its merged modes.
fn joint_of(model: &TensorTexture) -> Result<(&FactorMode, usize, usize)> {
    let bad = |detail: String| ViewError::Model { detail };
    let [joint] = &model.modes[..] else {
        return Err(bad(format!("{} factor modes; a PCA model has one joint mode", model.modes.len())));
    };
    let names: Vec<&str> = joint.merges.iter().map(|m| m.name.as_str()).collect();
    let find = |name: &str| {
        names.iter().position(|&n| n == name).ok_or_else(|| {
            bad(format!(
                "the joint mode `{}` merges {} (the viewer needs `{ILLUM}` and `{VIEW}`)",
                joint.name,
                names.join(", ")
            ))
        })
    };
    let (il, iv) = (find(ILLUM)?, find(VIEW)?);
    if names.len() != 2 {
        return Err(bad(format!("the joint mode `{}` merges {} modes (the viewer needs 2)", joint.name, names.len())));
    }
    Ok((joint, il, iv))
}

/// C ×_k diag(σ) as a data tensor with K "texels" and factor modes (illum, view): entry (k, [il, iv]) is
/// σ_k C[row(il, iv), k], row = flat index over the joint mode's merged modes (the last fastest).
fn weighted(joint: &FactorMode, il: usize, iv: usize) -> Result<DataTensor> {
    let dims = [joint.merges[il].directions.len(), joint.merges[iv].directions.len()];
    let k = joint.rank();
    let d = DataTensor::from_fn(k, &dims, |t, idx| {
        let mut pos = [0usize; 2];
        pos[il] = idx[0];
        pos[iv] = idx[1];
        let row = pos[0] * joint.merges[1].directions.len() + pos[1];
        let s = joint.sigma.get(t).copied().unwrap_or(1.0);
        (s * joint.u[(row, t)]) as f32
    })?;
    Ok(d)
}

/// The Gram matrices of the light and view unfoldings of C ×_k diag(σ), in f64 from the joint mode matrix (so that
/// the unfoldings' ranks are found to f64 precision, not that of an f32 copy).
fn weighted_grams(joint: &FactorMode, il: usize, iv: usize) -> [DMatrix<f64>; 2] {
    let dims = [joint.merges[il].directions.len(), joint.merges[iv].directions.len()];
    let (k, inner) = (joint.rank(), joint.merges[1].directions.len());
    let w = DMatrix::from_fn(joint.samples(), k, |r, c| joint.sigma.get(c).copied().unwrap_or(1.0) * joint.u[(r, c)]);
    let row = |l: usize, v: usize| {
        let mut pos = [0usize; 2];
        pos[il] = l;
        pos[iv] = v;
        pos[0] * inner + pos[1]
    };
    // G_m = Σ over the other mode's samples j of B_j B_jᵀ, B_j the rows of W for that j.
    [0, 1].map(|m| {
        let mut g = DMatrix::<f64>::zeros(dims[m], dims[m]);
        for j in 0..dims[1 - m] {
            let rows: Vec<usize> = (0..dims[m]).map(|i| if m == 0 { row(i, j) } else { row(j, i) }).collect();
            let b = w.select_rows(rows.iter());
            g += &b * b.transpose();
        }
        g
    })
}

impl PcaFactors {
    /// Factorises the coefficients of the PCA model `model` at `ranks` = [r_l, r_v] (`None`: the unfoldings' own
    /// ranks, the exact factorisation). Ranks above those are lowered to them.
    pub fn new(model: &TensorTexture, ranks: Option<[usize; 2]>) -> Result<Self> {
        let (joint, il, iv) = joint_of(model)?;
        let svd = nmode_svd_from_grams(&weighted_grams(joint, il, iv))?;
        let full = [0, 1].map(|m| {
            let s = &svd.sigma[m];
            let top = s.first().copied().unwrap_or(0.0);
            s.iter().filter(|&&x| x > RANK_TOL * top).count().max(1)
        });
        let ranks = ranks.map_or(full, |r| [r[0].clamp(1, full[0]), r[1].clamp(1, full[1])]);
        let (u, error_sq) = if ranks == full {
            let u: Vec<DMatrix<f64>> = (0..2).map(|m| svd.u[m].columns(0, ranks[m]).into_owned()).collect();
            (u, svd.error_bound_sq(&ranks))
        } else {
            let w = weighted(joint, il, iv)?;
            let tr = hooi(Source::Data(&w), &svd, &ranks, &HooiOptions::default())?;
            (tr.u, tr.error_sq)
        };
        let [u_light, u_view]: [DMatrix<f64>; 2] =
            u.try_into().map_err(|_| ViewError::Model { detail: "HOOI returned no mode matrices".into() })?;
        // Z = C ×₁ U_lᵀ ×₂ U_vᵀ in f64 from the joint mode matrix itself (unweighted).
        let (nl, nv, k) = (u_light.nrows(), u_view.nrows(), joint.rank());
        let (rl, rv) = (ranks[0], ranks[1]);
        let row = |a: usize, b: usize| {
            let mut pos = [0usize; 2];
            pos[il] = a;
            pos[iv] = b;
            pos[0] * joint.merges[1].directions.len() + pos[1]
        };
        // Y[il, b, k] = Σ_iv U_v[iv, b] C[row(il, iv), k]
        let mut y = vec![0.0f64; nl * rv * k];
        for l in 0..nl {
            for v in 0..nv {
                let r = row(l, v);
                for b in 0..rv {
                    let uvb = u_view[(v, b)];
                    let out = &mut y[(l * rv + b) * k..(l * rv + b + 1) * k];
                    for (o, kk) in out.iter_mut().zip(0..k) {
                        *o += uvb * joint.u[(r, kk)];
                    }
                }
            }
        }
        let mut core = vec![0.0f64; rl * rv * k];
        for a in 0..rl {
            for l in 0..nl {
                let ula = u_light[(l, a)];
                for b in 0..rv {
                    let src = &y[(l * rv + b) * k..(l * rv + b + 1) * k];
                    let out = &mut core[(a * rv + b) * k..(a * rv + b + 1) * k];
                    for (o, &x) in out.iter_mut().zip(src) {
                        *o += ula * x;
                    }
                }
            }
        }
        Ok(Self {
            u_light,
            u_view,
            sigma: [svd.sigma[0].clone(), svd.sigma[1].clone()],
            core,
            rank: k,
            full_ranks: full,
            error_sq: error_sq.max(0.0),
            norm_sq: svd.norm_sq,
        })
    }

    /// The ranks [r_l, r_v] of this factorisation.
    pub fn ranks(&self) -> [usize; 2] {
        [self.u_light.ncols(), self.u_view.ncols()]
    }

    /// The relative error the factorisation adds to the rendered images, sqrt(error / energy) (module docs).
    pub fn rel_error(&self) -> f64 {
        if self.norm_sq > 0.0 {
            (self.error_sq / self.norm_sq).sqrt()
        } else {
            0.0
        }
    }

    /// The joint coefficient vector `c = Z ×₁ a ×₂ b` (K values) for a = U_lᵀ w_l (r_l values) and
    /// b = U_vᵀ w_v (r_v values).
    pub fn coefficients(&self, a: &[f64], b: &[f64]) -> Vec<f64> {
        let [rl, rv] = self.ranks();
        let k = self.rank;
        let mut c = vec![0.0f64; k];
        for (i, &x) in a.iter().enumerate().take(rl) {
            for (j, &y) in b.iter().enumerate().take(rv) {
                let w = x * y;
                for (o, &z) in c.iter_mut().zip(&self.core[(i * rv + j) * k..(i * rv + j + 1) * k]) {
                    *o += w * z;
                }
            }
        }
        c
    }

    /// The joint coefficient vector `c = Σ_ab Z[a, b] W_ab` (K values) for contraction weights W of the two-mode
    /// form (`r_l·r_v` values, illum first): [`PcaFactors::coefficients`] for W = a ⊗ b, and for a joint
    /// interpolant's W = `Σ_ij w_ij U_l[i] ⊗ U_v[j]` the blend Σ_ij w_ij C[il·n_v + iv] of the PCA's sampled vectors
    /// (exactly, at the full ranks).
    pub fn coefficients_from_weights(&self, w: &[f64]) -> Vec<f64> {
        let k = self.rank;
        let mut c = vec![0.0f64; k];
        for (ab, &x) in w.iter().enumerate().take(self.core.len() / k.max(1)) {
            for (o, &z) in c.iter_mut().zip(&self.core[ab * k..(ab + 1) * k]) {
                *o += x * z;
            }
        }
        c
    }

    /// The two-mode model `(illum: U_l, view: U_v)` with basis T' = T ×_k Z (`texels × r_l·r_v`, illum first) that
    /// renders what the PCA model `pca` renders (module docs). Its statistics are the PCA's plus the error of the
    /// factorisation.
    pub fn model(&self, pca: &TensorTexture) -> Result<TensorTexture> {
        let (joint, il, iv) = joint_of(pca)?;
        let [rl, rv] = self.ranks();
        let (k, p) = (self.rank, rl * rv);
        // Zᵀ as a `p × K` matrix: T'[t] (p values) = Zᵀ T[t] (K values).
        let zt = DMatrix::<f32>::from_fn(p, k, |r, kk| self.core[r * k + kk] as f32);
        let texels = pca.basis.texels();
        let mut out = vec![0.0f32; texels * p];
        let mut buf = Vec::new();
        for (n, o) in out.chunks_mut(CHUNK * p).enumerate() {
            let (t0, nt) = (n * CHUNK, o.len() / p);
            buf.clear();
            match pca.basis.values() {
                BasisValues::F32(s) => buf.extend_from_slice(&s.as_ref().as_ref()[t0 * k..(t0 + nt) * k]),
                BasisValues::F16(s) => {
                    buf.extend(s.as_ref().as_ref()[t0 * k..(t0 + nt) * k].iter().map(|h| h.to_f32()))
                }
            }
            // Texel-major T rows are the columns of a column-major `K × nt` matrix; the product's columns are T'.
            let t = nalgebra::DMatrixView::<f32>::from_slice(&buf, k, nt);
            let prod = &zt * t;
            o.copy_from_slice(prod.as_slice());
        }
        let mode = |name: &str, f: usize, u: &DMatrix<f64>, sigma: &[f64]| FactorMode {
            name: name.into(),
            directions: joint.merges[f].directions.clone(),
            u: u.clone(),
            sigma: sigma.to_vec(),
            merges: Vec::new(),
        };
        let s = pca.stats;
        let model = TensorTexture {
            format: pca.format,
            modes: vec![mode(ILLUM, il, &self.u_light, &self.sigma[0]), mode(VIEW, iv, &self.u_view, &self.sigma[1])],
            basis: Basis::from_f32(texels, vec![rl, rv], out)?,
            stats: FitStats {
                data_norm_sq: s.data_norm_sq,
                error_sq: s.error_sq + self.error_sq,
                error_bound_sq: s.error_bound_sq + self.error_sq,
                iterations: s.iterations,
            },
        };
        model.validate()?;
        Ok(model)
    }
}

//! The whole offline stage (§3): Gram matrices, N-mode SVD, truncation with HOOI, and the basis (eq. 7).

use std::time::Instant;

use nalgebra::DMatrix;

use crate::basis::tensortextures_basis;
use crate::direction::Direction;
use crate::error::{Result, TtError};
use crate::gram::grams;
use crate::hooi::{hooi, HooiOptions};
use crate::hosvd::{nmode_svd, nmode_svd_from_grams, NModeSvd};
use crate::mode::Ranks;
use crate::model::{FactorMode, FitStats, ImageFormat, TensorTexture};
use crate::source::Source;
use crate::tensor::DataTensor;

/// What to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Ranks R_n by mode name; a mode not named keeps its full rank (the default, [`Ranks::new`], truncates nothing
    /// and has no error).
    pub ranks: Ranks,
    /// At most this many HOOI sweeps.
    pub max_iter: usize,
    /// HOOI stops when the error is within this fraction of its converged value ([`crate::hooi::converged`]).
    pub tol: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        let h = HooiOptions::default();
        Self { ranks: Ranks::new(), max_iter: h.max_iter, tol: h.tol }
    }
}

/// Progress events of a fit, for progress bars.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitStage {
    /// The Gram matrices and the N-mode SVD are done.
    NModeSvd,
    /// The truncation (and HOOI, if it ran) is done: iterations and final ‖D − D̂‖².
    Truncated {
        /// HOOI sweeps run.
        iterations: usize,
        /// Final squared error (eq. 3).
        error_sq: f64,
    },
    /// The basis (eq. 7) is done.
    Basis,
}

/// Wall-clock seconds of the stages of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Grams, N-mode SVD and HOOI.
    pub decompose: f64,
    /// The basis product (eq. 7).
    pub basis: f64,
}

/// The result of a fit: the truncated mode matrices, the basis, and the error figures.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The names of the factor modes, in data-tensor order.
    pub modes: Vec<String>,
    /// The full N-mode SVD (before truncation).
    pub svd: NModeSvd,
    /// The (truncated, HOOI-refined) mode matrices Û_n.
    pub u: Vec<DMatrix<f64>>,
    /// The basis T (eq. 7).
    pub basis: crate::model::Basis,
    /// ‖D‖², eq. (3) error and eq. (4) bound, HOOI iterations.
    pub stats: FitStats,
    /// ‖D − D̂‖² of the truncated N-mode SVD and after each HOOI sweep.
    pub errors: Vec<f64>,
    /// Stage timings.
    pub timings: Timings,
}

impl Fit {
    /// Packages the fit as a [`TensorTexture`], given the sampled directions of each factor mode by name (in any
    /// order); the model keeps the fit's mode order. Errors with [`TtError::UnknownMode`] or
    /// [`TtError::DuplicateMode`] when the names are not exactly the fit's.
    pub fn into_model(self, format: ImageFormat, directions: Vec<(String, Vec<Direction>)>) -> Result<TensorTexture> {
        let modes = factor_modes(self.modes, self.u, self.svd.sigma, directions)?;
        let model = TensorTexture { format, modes, basis: self.basis, stats: self.stats };
        model.validate()?;
        Ok(model)
    }
}

impl Decomposition {
    /// The factor modes of the model, given the sampled directions of each mode by name (as
    /// [`Fit::into_model`]).
    pub fn into_modes(self, directions: Vec<(String, Vec<Direction>)>) -> Result<Vec<FactorMode>> {
        factor_modes(self.modes, self.u, self.svd.sigma, directions)
    }
}

/// The factor modes named `names` with their mode matrices and singular values, and `directions` matched by name
/// (in any order). Errors with [`TtError::UnknownMode`] or [`TtError::DuplicateMode`] when the names are not
/// exactly `names`.
fn factor_modes(
    names: Vec<String>,
    u: Vec<DMatrix<f64>>,
    sigma: Vec<Vec<f64>>,
    directions: Vec<(String, Vec<Direction>)>,
) -> Result<Vec<FactorMode>> {
    if directions.len() != names.len() {
        return Err(TtError::Shape {
            arg: "modes",
            detail: format!("directions of {} modes for a fit with {} factor modes", directions.len(), names.len()),
        });
    }
    // Each name must be one of the fit's, and only once; with as many names as modes, every mode gets its own.
    let mut by_mode: Vec<Option<Vec<Direction>>> = vec![None; names.len()];
    for (name, dirs) in directions {
        let k = names
            .iter()
            .position(|m| *m == name)
            .ok_or_else(|| TtError::UnknownMode { name: name.clone(), known: names.clone() })?;
        if by_mode[k].replace(dirs).is_some() {
            return Err(TtError::DuplicateMode { name });
        }
    }
    Ok(names
        .into_iter()
        .zip(by_mode)
        .zip(u)
        .zip(sigma)
        .map(|(((name, directions), u), sigma)| FactorMode {
            name,
            directions: directions.unwrap_or_default(),
            u,
            sigma,
            merges: Vec::new(),
        })
        .collect())
}

/// Fits a TensorTexture to the data tensor D, whose factor modes are named `modes` (in data-tensor order, for a
/// BTF `[ILLUM, VIEW]` of [`crate::mode`]): N-mode SVD through the Grams (footnote 3), truncation to `opts.ranks`
/// (resolved by name) refined by HOOI, and the basis T (eq. 7).
pub fn fit(d: &DataTensor, modes: &[&str], opts: &FitOptions) -> Result<Fit> {
    fit_source(Source::Data(d), modes, opts, &|_| {})
}

/// [`fit`] on any [`Source`], reporting progress.
///
/// Non-finite data is an error ([`TtError::NonFinite`] with the count and first index): NaN and ±Inf propagate into
/// the Gram matrices, so the data is scanned for them only when a Gram is not finite, not in an extra pass.
pub fn fit_source(
    src: Source<'_>,
    modes: &[&str],
    opts: &FitOptions,
    progress: &(dyn Fn(FitStage) + Sync),
) -> Result<Fit> {
    let d = decompose_source(src, modes, opts, progress)?;
    let start = Instant::now();
    let basis = tensortextures_basis(src, &d.u)?;
    src.check()?;
    progress(FitStage::Basis);
    Ok(Fit {
        modes: d.modes,
        u: d.u,
        basis,
        stats: d.stats,
        errors: d.errors,
        svd: d.svd,
        timings: Timings { decompose: d.decompose_seconds, basis: start.elapsed().as_secs_f64() },
    })
}

/// A fit up to its basis: what [`decompose_source`] returns, for callers that stream the basis (eq. 7) somewhere
/// with [`crate::basis::tensortextures_basis_into`] rather than hold it.
#[derive(Debug, Clone)]
pub struct Decomposition {
    /// The names of the factor modes, in data-tensor order.
    pub modes: Vec<String>,
    /// The full N-mode SVD (before truncation).
    pub svd: NModeSvd,
    /// The (truncated, HOOI-refined) mode matrices Û_n.
    pub u: Vec<DMatrix<f64>>,
    /// ‖D‖², eq. (3) error and eq. (4) bound, HOOI iterations.
    pub stats: FitStats,
    /// ‖D − D̂‖² of the truncated N-mode SVD and after each HOOI sweep.
    pub errors: Vec<f64>,
    /// Seconds for the Grams, N-mode SVD and HOOI.
    pub decompose_seconds: f64,
}

/// [`fit_source`] without the basis: Grams, N-mode SVD, truncation and HOOI.
pub fn decompose_source(
    src: Source<'_>,
    modes: &[&str],
    opts: &FitOptions,
    progress: &(dyn Fn(FitStage) + Sync),
) -> Result<Decomposition> {
    let dims = src.factor_dims().to_vec();
    let ranks = opts.ranks.resolve(modes, &dims)?;
    let start = Instant::now();
    let g = grams(src);
    src.check()?;
    if g.iter().any(|m| m.iter().any(|x| !x.is_finite())) {
        match src {
            Source::Data(d) => d.check_finite()?,
            Source::Blocks(_) | Source::Factored(_) => {
                return Err(TtError::Invalid { arg: "source", detail: "the data holds NaN or Inf values".into() })
            }
            Source::Basis(_) => {}
        }
    }
    let svd = nmode_svd_from_grams(&g)?;
    progress(FitStage::NModeSvd);
    let tr = hooi(src, &svd, &ranks, &HooiOptions { max_iter: opts.max_iter, tol: opts.tol })?;
    src.check()?;
    progress(FitStage::Truncated { iterations: tr.iterations, error_sq: tr.error_sq });
    let stats = FitStats {
        data_norm_sq: svd.norm_sq,
        error_sq: tr.error_sq,
        error_bound_sq: svd.error_bound_sq(&ranks),
        iterations: tr.iterations,
    };
    Ok(Decomposition {
        modes: modes.iter().map(|m| m.to_string()).collect(),
        u: tr.u,
        stats,
        errors: tr.errors,
        svd,
        decompose_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Reduces the ranks of a stored model without the original images (`tt compress`). `ranks` are resolved against
/// the model's mode names; a mode not named keeps its current rank, and no rank may exceed the current one.
///
/// HOOI runs on the model's basis T, which is D in the coordinates of the model's orthonormal mode matrices. For a
/// full-rank model this is exactly a fit of D at the new ranks; in general the new model is U_old·Û' with basis
/// T ×_n Û'ᵀ, and by orthogonality its error is the old error plus the error of truncating T (eq. 3 on T).
pub fn compress(
    model: &TensorTexture,
    ranks: &Ranks,
    hooi_opts: &HooiOptions,
    progress: &(dyn Fn(FitStage) + Sync),
) -> Result<TensorTexture> {
    model.validate()?;
    let names: Vec<&str> = model.modes.iter().map(|m| m.name.as_str()).collect();
    let current: Vec<usize> = model.modes.iter().map(|m| m.rank()).collect();
    let ranks = &ranks.resolve(&names, &current)?[..];
    let src = Source::Basis(&model.basis);
    let svd = nmode_svd(src)?;
    progress(FitStage::NModeSvd);
    let tr = hooi(src, &svd, ranks, hooi_opts)?;
    progress(FitStage::Truncated { iterations: tr.iterations, error_sq: tr.error_sq });
    // New mode matrices U_old·Û' with the canonical signs; the same column flips applied to Û' keep the basis
    // consistent with them.
    let mut rot = tr.u;
    let modes = model
        .modes
        .iter()
        .zip(rot.iter_mut())
        .map(|(m, up)| {
            let mut u = &m.u * &*up;
            for (c, flipped) in crate::eig::canonical_signs(&mut u).into_iter().enumerate() {
                if flipped {
                    up.column_mut(c).neg_mut();
                }
            }
            FactorMode {
                name: m.name.clone(),
                directions: m.directions.clone(),
                u,
                sigma: m.sigma.clone(),
                merges: m.merges.clone(),
            }
        })
        .collect::<Vec<_>>();
    let basis = tensortextures_basis(src, &rot)?;
    progress(FitStage::Basis);
    let full_rank = model.modes.iter().all(|m| m.rank() == m.samples());
    let error_bound_sq = if full_rank {
        model.modes.iter().zip(ranks).map(|(m, &r)| m.sigma.iter().skip(r).map(|s| s * s).sum::<f64>()).sum()
    } else {
        model.stats.error_sq + svd.error_bound_sq(ranks)
    };
    let stats = FitStats {
        data_norm_sq: model.stats.data_norm_sq,
        error_sq: model.stats.error_sq + tr.error_sq,
        error_bound_sq,
        iterations: tr.iterations,
    };
    let out = TensorTexture { format: model.format, modes, basis, stats };
    out.validate()?;
    Ok(out)
}

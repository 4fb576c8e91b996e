//! The clap options several commands share: the model options of `tt fit` and `tt compress`, and `--interp`.

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use tt_core::hooi::HooiOptions;
use tt_render::Interp;
use tt_report::{ILLUM, VIEW};

/// The options `tt fit` and `tt compress` share.
#[derive(Debug, Args)]
pub struct ModelOptions {
    /// Output model file (safetensors).
    #[arg(short, long)]
    pub output: std::path::PathBuf,
    /// Rank of the illumination mode (default: full for `fit`, the model's for `compress`).
    #[arg(long)]
    pub illum_rank: Option<usize>,
    /// Rank of the view mode (default: full for `fit`, the model's for `compress`).
    #[arg(long)]
    pub view_rank: Option<usize>,
    /// At most this many HOOI (ALS) sweeps.
    #[arg(long, default_value_t = 25)]
    pub max_iter: usize,
    /// HOOI stops when the error is within this fraction of its converged value: the last sweep changed it by
    /// less, or the sweeps' decreases shrink fast enough that the rest is less (or below the f32 rounding floor of
    /// the Gram matrices); 0 runs exactly --max-iter sweeps.
    #[arg(long, default_value_t = 1e-6)]
    pub tol: f64,
    /// Store the basis in half precision (half the size, faster renders).
    #[arg(long)]
    pub f16: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// The representation: TensorTextures (the default), or PCA of the images (eigentextures, one joint
    /// `illum*view` mode, rendered by blending the sampled coefficient vectors with the product of the view and
    /// light weights).
    #[arg(long, value_enum, default_value_t = MethodArg::Tensortextures)]
    pub method: MethodArg,
    /// With `--method pca`: the number K of basis images (default: all of them).
    #[arg(long)]
    pub basis: Option<usize>,
}

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// TensorTextures (the N-mode SVD, ranks by --illum-rank and --view-rank).
    #[value(alias = "tt")]
    Tensortextures,
    /// PCA of the images (eigentextures), K basis images by --basis.
    #[value(alias = "eigentextures")]
    Pca,
}

/// The representation `--method` and `--basis` ask for, checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// TensorTextures at the ranks of `--illum-rank` and `--view-rank`.
    TensorTextures,
    /// PCA with this many basis images (all when `None`).
    Pca(Option<usize>),
}

impl ModelOptions {
    /// The ranks given, by mode name.
    pub fn ranks(&self) -> Vec<(String, usize)> {
        let named = [(ILLUM, self.illum_rank), (VIEW, self.view_rank)];
        named.into_iter().filter_map(|(m, r)| r.map(|r| (m.to_string(), r))).collect()
    }

    /// The representation, after checking that `--basis` goes with `--method pca` and the rank flags without it.
    pub fn method(&self) -> Result<Method> {
        match self.method {
            MethodArg::Pca => {
                if let Some((flag, r)) = [("--illum-rank", self.illum_rank), ("--view-rank", self.view_rank)]
                    .into_iter()
                    .find_map(|(f, r)| r.map(|r| (f, r)))
                {
                    bail!(
                        "--method pca has one basis count, --basis K; {flag} {r} sets a TensorTextures rank (drop it, \
                         or drop --method pca)"
                    );
                }
                if self.basis == Some(0) {
                    bail!("the basis count must be at least 1 (--basis 0)");
                }
                Ok(Method::Pca(self.basis))
            }
            MethodArg::Tensortextures => match self.basis {
                Some(k) => bail!(
                    "--basis sets the number of PCA basis images and needs --method pca (--basis {k}); \
                     TensorTextures takes --illum-rank and --view-rank"
                ),
                None => Ok(Method::TensorTextures),
            },
        }
    }

    /// HOOI's stopping rule, after checking `--tol`.
    pub fn hooi(&self) -> Result<HooiOptions> {
        if self.tol.is_nan() || self.tol < 0.0 {
            bail!("must be a non-negative number (--tol {})", self.tol);
        }
        Ok(HooiOptions { max_iter: self.max_iter, tol: self.tol })
    }
}

/// `--interp`: the hemisphere interpolation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InterpArg {
    /// The default: among the separable blends and the joint `halfvector` one, the one with the least
    /// cross-validation error on the model's own reconstructions at held-out (light, view) pairs.
    Auto,
    /// The joint (view, light) interpolant over the sampled pairs in half-vector space (highlights move with h).
    #[value(alias = "half-vector", alias = "joint")]
    Halfvector,
    /// Thin-plate-spline RBF (`rbf`, the earlier name, is accepted too).
    #[value(alias = "rbf", alias = "thinplate", alias = "thin-plate")]
    Tps,
    /// The thin plate with its negative lobes cut off and renormalised: a convex blend, exact at the samples.
    #[value(name = "tps-positive", alias = "positive-tps", alias = "tps+")]
    TpsPositive,
    /// Sibson natural neighbours.
    #[value(alias = "nn", alias = "sibson", alias = "natural-neighbor", alias = "natural-neighbour")]
    Natural,
    /// The paper's blend of the three vertices of the Delaunay triangle.
    #[value(alias = "bary")]
    Barycentric,
}

/// The interpolation `--interp` names (default: `auto`, [`Interp::default`]).
pub fn interp(arg: Option<InterpArg>) -> Interp {
    match arg {
        None => Interp::default(),
        Some(InterpArg::Auto) => Interp::Auto,
        Some(InterpArg::Halfvector) => Interp::HalfVector,
        Some(InterpArg::Tps) => Interp::ThinPlate,
        Some(InterpArg::TpsPositive) => Interp::PositiveThinPlate,
        Some(InterpArg::Natural) => Interp::NaturalNeighbor,
        Some(InterpArg::Barycentric) => Interp::Barycentric,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interp_flag_values_are_the_interpolants_names() {
        // The flag's value for each interpolant is its `Interp::name()` (what summaries print), and maps back.
        for &i in Interp::ALL {
            let arg = InterpArg::from_str(i.name(), false).unwrap_or_else(|e| panic!("--interp {}: {e}", i.name()));
            assert_eq!(arg.to_possible_value().map(|v| v.get_name().to_string()), Some(i.name().to_string()));
            assert_eq!(interp(Some(arg)), i);
        }
        // The earlier spellings stay accepted.
        for (old, i) in [("rbf", Interp::ThinPlate), ("positive-tps", Interp::PositiveThinPlate)] {
            assert_eq!(InterpArg::from_str(old, false).map(|a| interp(Some(a))), Ok(i), "{old}");
        }
    }
}

//! The interpolants' names: [`Interp`], its canonical names (the `--interp` values) and their parsing.

use std::str::FromStr;

use crate::error::RenderError;

/// Which interpolant turns a query direction into weights over the sampled directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Interp {
    /// The paper's convex blend of the three vertices of the Delaunay triangle holding the query (C⁰).
    Barycentric,
    /// Sibson natural-neighbour coordinates in the stereographic plane (C¹ except at the samples).
    NaturalNeighbor,
    /// Thin-plate-spline RBF cardinal functions on the unit vectors (C¹, smooth); weights may be negative.
    ThinPlate,
    /// A choice per factor mode among barycentric, natural neighbour and thin plate, made by leave-one-out
    /// cross-validation on the model's own coefficients ([`Hemisphere::choose`]; no images needed): each interior
    /// sample's representation vector is predicted from the others, and the interpolant with the least
    /// σ²-weighted error wins. Resolved by [`crate::Renderer::new`]; a bare [`Hemisphere`] lookup, which has no
    /// coefficients to score, uses the thin plate. The default (docs/interpolation.md has the measurements).
    ///
    /// [`Hemisphere`]: crate::hemisphere::Hemisphere
    /// [`Hemisphere::choose`]: crate::hemisphere::Hemisphere::choose
    #[default]
    Auto,
    /// The thin-plate cardinal functions with their negative lobes cut off and the rest renormalised to sum 1:
    /// a convex blend (weights ≥ 0) that is still exact at the samples.
    PositiveThinPlate,
    /// The joint (view, light) interpolant over the sampled pairs in half-vector space ([`crate::joint`]), its
    /// parameters chosen by cross-validation on the model ([`crate::choose`]). Not separable: resolved by
    /// [`crate::Renderer`]; a bare [`Hemisphere`] lookup, which sees one mode only, uses the thin plate.
    ///
    /// [`Hemisphere`]: crate::hemisphere::Hemisphere
    HalfVector,
}

impl Interp {
    /// Every interpolant, in the order of the docs' tables.
    pub const ALL: &'static [Interp] = &[
        Interp::Barycentric,
        Interp::NaturalNeighbor,
        Interp::ThinPlate,
        Interp::PositiveThinPlate,
        Interp::HalfVector,
        Interp::Auto,
    ];

    /// The interpolants [`Interp::Auto`] chooses from.
    pub const AUTO_CANDIDATES: &'static [Interp] = &[Interp::Barycentric, Interp::NaturalNeighbor, Interp::ThinPlate];

    /// The canonical name (`barycentric`, `natural`, `tps`, `tps-positive`, `halfvector`, `auto`): the `--interp`
    /// value, as accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            Interp::Barycentric => "barycentric",
            Interp::NaturalNeighbor => "natural",
            Interp::ThinPlate => "tps",
            Interp::PositiveThinPlate => "tps-positive",
            Interp::HalfVector => "halfvector",
            Interp::Auto => "auto",
        }
    }
}

impl std::fmt::Display for Interp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Interp {
    type Err = RenderError;

    /// Accepts the [`Interp::name`]s and their aliases: `barycentric` (`bary`), `natural` (`nn`, `sibson`), `tps`
    /// (`rbf`, `thinplate`), `tps-positive` (`tps+`), `halfvector` (`joint`), `auto`; case-insensitive.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "barycentric" | "bary" => Ok(Interp::Barycentric),
            "natural" | "nn" | "sibson" | "natural-neighbor" | "natural-neighbour" => Ok(Interp::NaturalNeighbor),
            "rbf" | "tps" | "thinplate" | "thin-plate" => Ok(Interp::ThinPlate),
            "tps-positive" | "tps+" | "positive-tps" => Ok(Interp::PositiveThinPlate),
            "halfvector" | "half-vector" | "joint" => Ok(Interp::HalfVector),
            "auto" | "loo" => Ok(Interp::Auto),
            _ => Err(RenderError::UnknownName {
                what: "interpolant",
                value: s.to_string(),
                expected: "auto, barycentric, halfvector, natural, tps (rbf), tps-positive",
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interp_names_parse() {
        assert_eq!("barycentric".parse::<Interp>().unwrap(), Interp::Barycentric);
        assert_eq!("natural".parse::<Interp>().unwrap(), Interp::NaturalNeighbor);
        assert_eq!("rbf".parse::<Interp>().unwrap(), Interp::ThinPlate);
        assert_eq!("TPS".parse::<Interp>().unwrap(), Interp::ThinPlate);
        assert!("cubic".parse::<Interp>().is_err());
        assert_eq!(Interp::default(), Interp::Auto);
        assert_eq!("auto".parse::<Interp>().unwrap(), Interp::Auto);
        for &i in Interp::ALL {
            assert_eq!(i.name().parse::<Interp>().unwrap(), i);
        }
    }
}

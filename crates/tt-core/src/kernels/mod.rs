//! Every SIMD kernel of the crate, each beside its scalar reference, behind one instruction-set level.
//!
//! The level ([`Isa`]) is detected once per process ([`Isa::active`]); each dispatcher takes the level it runs at,
//! so the math layers (gram, hooi, basis, contract, source) pass [`Isa::active`] and tests pass every level the host
//! supports ([`Isa::levels`]). The `force-scalar` cargo feature makes the active level [`Isa::Scalar`], so that a
//! whole test run exercises the portable paths on a SIMD host.
//!
//! - [`tile`]: register tiles of small matrix products (mode products and the basis's last product);
//! - [`gemm`]: a small matrix times a strided block, in those tiles;
//! - [`last_product`]: the basis's fused texel-major last product;
//! - [`syrk`]: the lower-triangle SYRK of the Gram matrices, and its software prefetch;
//! - [`dfmf`]: three low-rank channels decoded, colour-transformed and interleaved in one pass;
//! - [`dot`]: the dot products of the eq. (8) contraction, f32 and f16;
//! - [`transpose`]: f32 transposes between factor-major blocks and the texel-major basis;
//! - [`view`]: the block view ([`view::BlockRef`]) and the 64-byte-aligned staging buffers they all read and write.
//!
//! `unsafe` code lives here (and in the basis buffer's memory map): every block carries a SAFETY comment.

pub(crate) mod dfmf;
pub(crate) mod dot;
pub(crate) mod gemm;
pub(crate) mod last_product;
pub(crate) mod syrk;
pub(crate) mod tile;
pub(crate) mod transpose;
pub(crate) mod view;

#[cfg(test)]
mod harness;

use std::sync::OnceLock;

/// An instruction-set level; each level includes the ones below it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// Portable code (and the reference the SIMD kernels are tested against).
    Scalar,
    /// AVX2 and FMA: the ymm kernels.
    Avx2Fma,
    /// AVX2, FMA and F16C: adds the fused f16 → f32 dot product.
    Avx2FmaF16c,
    /// AVX-512F and VL (with AVX2, FMA and F16C): the zmm kernels.
    Avx512,
}

impl Isa {
    /// Every level, lowest first.
    #[cfg(test)]
    pub const ALL: [Isa; 4] = [Isa::Scalar, Isa::Avx2Fma, Isa::Avx2FmaF16c, Isa::Avx512];

    /// The highest level this CPU runs, detected once (regardless of the `force-scalar` feature).
    pub fn host() -> Isa {
        static HOST: OnceLock<Isa> = OnceLock::new();
        *HOST.get_or_init(detect)
    }

    /// The level the library's dispatchers run at: [`Isa::host`], or [`Isa::Scalar`] with the `force-scalar`
    /// feature.
    #[inline]
    pub fn active() -> Isa {
        if cfg!(feature = "force-scalar") {
            Isa::Scalar
        } else {
            Isa::host()
        }
    }

    /// Whether this CPU runs the kernels of this level.
    #[inline]
    pub fn runs(self) -> bool {
        self <= Isa::host()
    }

    /// Every level this CPU runs, lowest first (always including [`Isa::Scalar`]).
    #[cfg(test)]
    pub fn levels() -> Vec<Isa> {
        let mut v: Vec<Isa> = Isa::ALL.into_iter().filter(|isa| isa.runs()).collect();
        v.sort();
        v
    }

    /// Whether this level has the AVX2 and FMA kernels (the ymm tiles, and AVX under them).
    #[inline]
    pub(crate) fn has_avx2(self) -> bool {
        self >= Isa::Avx2Fma
    }
}

/// The highest level whose features the CPU reports.
fn detect() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
        let f16c = avx2 && is_x86_feature_detected!("f16c");
        if f16c && is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vl") {
            return Isa::Avx512;
        }
        if f16c {
            return Isa::Avx2FmaF16c;
        }
        if avx2 {
            return Isa::Avx2Fma;
        }
    }
    Isa::Scalar
}

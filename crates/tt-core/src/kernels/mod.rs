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
//! - [`rows`]: f32 rows summed in f64, and distances (the joint interpolant's cardinal functions and kernel values);
//! - [`transpose`]: f32 transposes between factor-major blocks and the texel-major basis;
//! - [`view`]: the block view ([`view::BlockRef`]) and the 64-byte-aligned staging buffers they all read and write.
//!
//! `unsafe` code lives here (and in the basis buffer's memory map): every block carries a SAFETY comment.

pub(crate) mod dfmf;
pub(crate) mod dot;
pub(crate) mod gemm;
mod isa;
pub(crate) mod last_product;
pub(crate) mod rows;
pub(crate) mod syrk;
pub(crate) mod tile;
pub(crate) mod transpose;
pub(crate) mod view;

#[cfg(test)]
mod harness;

pub use isa::Isa;

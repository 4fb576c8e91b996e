//! The rendering kernel: the coefficient-vector contraction d = T ×₂ lᵀ ×₃ vᵀ (eq. 8), per texel (eq. 9).
//!
//! For the basis layout of [`Basis`] (texel-major), contracting every factor mode with a coefficient vector is one
//! dot product per texel with the Kronecker product w = c_1 ⊗ … ⊗ c_N (for a BTF, w = l ⊗ v). Precomputing w once
//! turns eq. (8) into a single memory-bound pass over the basis; contracting mode after mode would read the basis and
//! then a large intermediate.

use half::f16;
use rayon::prelude::*;

use crate::error::{Result, TtError};
use crate::kernels::{dot, Isa};
use crate::model::{Basis, BasisValues};

/// The Kronecker product w = c_1 ⊗ … ⊗ c_N, row-major (the last vector varies fastest), matching the basis layout.
pub fn kron(vectors: &[&[f32]]) -> Vec<f32> {
    let mut w = vec![1.0f32];
    for v in vectors {
        let mut next = Vec::with_capacity(w.len() * v.len());
        for &a in &w {
            next.extend(v.iter().map(|&b| a * b));
        }
        w = next;
    }
    w
}

fn check_weights(basis: &Basis, w: &[f32]) -> Result<()> {
    if w.len() != basis.per_texel() {
        return Err(TtError::Shape {
            arg: "weights",
            detail: format!("{} weights for a basis with {} vectors per texel", w.len(), basis.per_texel()),
        });
    }
    Ok(())
}

/// Checks that one coefficient vector per mode is given, each of that mode's rank, and returns their Kronecker
/// product.
pub fn weights(basis: &Basis, coeffs: &[&[f32]]) -> Result<Vec<f32>> {
    if coeffs.len() != basis.ranks().len() {
        return Err(TtError::Shape {
            arg: "coeffs",
            detail: format!("{} coefficient vectors for {} factor modes", coeffs.len(), basis.ranks().len()),
        });
    }
    for (n, (c, &r)) in coeffs.iter().zip(basis.ranks()).enumerate() {
        if c.len() != r {
            return Err(TtError::Shape {
                arg: "coeffs",
                detail: format!("coefficient vector {n} has length {} but the mode's rank is {r}", c.len()),
            });
        }
    }
    Ok(kron(coeffs))
}

/// Eq. (8): `out[t] = Σ_r T[t, r] · w[r]` for every texel, with w from [`weights`] or [`kron`]. Parallel over texel
/// blocks.
pub fn contract_weights(basis: &Basis, w: &[f32], out: &mut [f32]) -> Result<()> {
    check_weights(basis, w)?;
    if out.len() != basis.texels() {
        return Err(TtError::Shape {
            arg: "out",
            detail: format!("output has {} values for {} texels", out.len(), basis.texels()),
        });
    }
    let p = w.len();
    // About 1 MiB of basis per task: large enough to amortise scheduling, small enough to balance 2+ threads.
    let block = ((1 << 18) / p.max(1)).clamp(16, 1 << 14);
    let isa = Isa::active();
    match basis.values() {
        BasisValues::F32(s) => {
            let vals: &[f32] = s.as_ref().as_ref();
            out.par_chunks_mut(block).enumerate().for_each(|(b, o)| {
                let base = b * block;
                for (k, y) in o.iter_mut().enumerate() {
                    let t = base + k;
                    *y = dot::dot_f32(isa, &vals[t * p..(t + 1) * p], w);
                }
            });
        }
        BasisValues::F16(s) => {
            let vals: &[f16] = s.as_ref().as_ref();
            out.par_chunks_mut(block).enumerate().for_each(|(b, o)| {
                let base = b * block;
                let mut buf = vec![0f32; p];
                for (k, y) in o.iter_mut().enumerate() {
                    let t = base + k;
                    *y = dot::dot_f16(isa, &vals[t * p..(t + 1) * p], w, &mut buf);
                }
            });
        }
    }
    Ok(())
}

/// Eq. (8) with one coefficient vector per factor mode (for a BTF: `[l, v]`).
pub fn contract(basis: &Basis, coeffs: &[&[f32]], out: &mut [f32]) -> Result<()> {
    let w = weights(basis, coeffs)?;
    contract_weights(basis, &w, out)
}

/// The sum of outer products `out = Σ_g x_g ⊗ y_g` (row-major, rows × cols), for `x` holding the `inner` vectors x_g
/// (each `rows` long) and `y` the `inner` vectors y_g (each `cols` long), one after the other: the product Xᵀ·Y in
/// f32 with the register tiles of the mode products (each sum over g in order, from zero, with fused
/// multiply-adds at every instruction-set level). This is the joint interpolant's W = Σ_g x_g ⊗ y_g over a pixel's
/// groups of sampled pairs.
///
/// Errors when a slice's length is not its shape's.
pub fn outer_sum_f32(x: &[f32], y: &[f32], (rows, inner, cols): (usize, usize, usize), out: &mut [f32]) -> Result<()> {
    for (arg, len, want) in
        [("x", x.len(), inner * rows), ("y", y.len(), inner * cols), ("out", out.len(), rows * cols)]
    {
        if len != want {
            return Err(TtError::Shape {
                arg,
                detail: format!("{len} values for a sum of {inner} outer products of {rows} × {cols}, not {want}"),
            });
        }
    }
    if inner == 0 {
        out.iter_mut().for_each(|v| *v = 0.0);
        return Ok(());
    }
    crate::kernels::gemm::small_gemm_tn(Isa::active(), x, rows, inner, y, 0, cols, out, 0, cols, cols);
    Ok(())
}

/// `out[r] += Σ_n b[n] · rows[n · m + r]` for `r < m = out.len()` (a matrix–vector product with the matrix stored
/// by rows of the sum), from f32 rows accumulated in f64 (each value widened before its multiply-add): the joint
/// interpolant's cardinal functions, whose coefficients are stored in f32 to halve the bytes a query reads.
///
/// Errors when `rows` does not hold `b.len()` rows of `out.len()` values.
pub fn weighted_rows_f32(rows: &[f32], b: &[f64], out: &mut [f64]) -> Result<()> {
    if rows.len() != b.len() * out.len() {
        return Err(TtError::Shape {
            arg: "rows",
            detail: format!("{} values for {} rows of {}", rows.len(), b.len(), out.len()),
        });
    }
    crate::kernels::rows::weighted_rows_f32(Isa::active(), rows, b, out);
    Ok(())
}

/// The distances `out[n] = |x − e_n|` of a query to m points given by coordinate (`coords[d · m + n]` is coordinate
/// d of point n, `m = out.len()`) with their squared norms `norms[n] = |e_n|²`, computed as
/// √max(0, |e_n|² + |x|² − 2 x·e_n) (vectorised; the cancellation costs a few digits of distances near 0): the
/// joint interpolant's kernel values at a query.
///
/// Errors when `coords` does not hold `x.len()` rows of `out.len()` values or `norms` is not `out.len()` long.
pub fn distances_f64(coords: &[f64], norms: &[f64], x: &[f64], out: &mut [f64]) -> Result<()> {
    if coords.len() != x.len() * out.len() || norms.len() != out.len() {
        return Err(TtError::Shape {
            arg: "coords",
            detail: format!(
                "{} coordinates and {} norms for {} points of dimension {}",
                coords.len(),
                norms.len(),
                out.len(),
                x.len()
            ),
        });
    }
    crate::kernels::rows::distances_f64(Isa::active(), coords, norms, x, out);
    Ok(())
}

/// Eq. (9) for one texel: `Σ_r T[t, r] · w[r]`. `w` must have [`Basis::per_texel`] entries and `t < texels`
/// (checked by debug assertions only: this is the inner loop of curved-surface rendering). `scratch` is reused for
/// f16 conversion and must hold `per_texel` values.
pub fn texel_value(basis: &Basis, t: usize, w: &[f32], scratch: &mut [f32]) -> f32 {
    let p = w.len();
    debug_assert_eq!(p, basis.per_texel());
    match basis.values() {
        BasisValues::F32(s) => dot_f32(&s.as_ref().as_ref()[t * p..(t + 1) * p], w),
        BasisValues::F16(s) => dot_f16(&s.as_ref().as_ref()[t * p..(t + 1) * p], w, scratch),
    }
}

/// `Σ a[k]·b[k]` with a vectorised kernel chosen at run time.
#[inline]
pub fn dot_f32(a: &[f32], b: &[f32]) -> f32 {
    dot::dot_f32(Isa::active(), a, b)
}

/// `Σ a[k]·b[k]` for an f16 `a`: a fused convert-and-dot kernel where the CPU has F16C (or AVX-512), else converted
/// through `scratch` (which must then hold `a.len()` values).
#[inline]
pub fn dot_f16(a: &[f16], b: &[f32], scratch: &mut [f32]) -> f32 {
    dot::dot_f16(Isa::active(), a, b, scratch)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contraction_equals_explicit_sum() {
        let (t, r1, r2) = (50, 3, 4);
        let vals: Vec<f32> = (0..t * r1 * r2).map(|i| (i as f32 * 0.37).sin()).collect();
        let basis = Basis::from_f32(t, vec![r1, r2], vals.clone()).unwrap();
        let l = [0.2f32, -0.5, 0.9];
        let v = [1.0f32, 0.1, -0.3, 0.4];
        let mut out = vec![0.0; t];
        contract(&basis, &[&l, &v], &mut out).unwrap();
        for tt in 0..t {
            let mut s = 0f64;
            for i in 0..r1 {
                for j in 0..r2 {
                    s += f64::from(vals[tt * r1 * r2 + i * r2 + j]) * f64::from(l[i]) * f64::from(v[j]);
                }
            }
            assert!((f64::from(out[tt]) - s).abs() < 1e-5);
        }
        let mut out16 = vec![0.0; t];
        contract(&basis.to_f16(), &[&l, &v], &mut out16).unwrap();
        for (a, b) in out.iter().zip(&out16) {
            assert!((a - b).abs() < 1e-2);
        }
        assert!(contract(&basis, &[&l], &mut out).is_err());
        assert!(contract(&basis, &[&l, &l], &mut out).is_err());
        assert!(contract(&basis, &[&l, &v], &mut out[..3]).is_err());
    }
}

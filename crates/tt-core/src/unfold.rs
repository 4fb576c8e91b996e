//! Mode-n flattening (Fig. 2), folding, and the mode-n product `A ×_n M` (§2), as small composable operations in the
//! style of TensorLy's `unfold` / `fold` / `mode_dot`.
//!
//! A mode is a [`TensorMode`]: the texel mode, or factor mode `n`, numbered from 0 as everywhere in the crate (see
//! the crate docs). For a BTF the factor modes are 0 = illumination, 1 = view, so the paper's
//! `D ×₂ U_illumᵀ ×₃ U_viewᵀ` (eq. 7) is `mode_dot(mode_dot(D, Factor(0), U_illumᵀ), Factor(1), U_viewᵀ)`.
//!
//! [`unfold`] materialises D_(n) and is meant for small tensors and tests: the fitting code never forms an
//! unfolding, it streams Gram matrices over texel blocks ([`crate::gram`]).

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};
use nalgebra::DMatrix;

use crate::block::{self, BlockRef};
use crate::error::{Result, TtError};
use crate::tensor::{multi_index, DataTensor};

/// A mode of the data tensor: the texel mode, or factor mode `n` (0-based, the texel mode not counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TensorMode {
    /// The texel mode (the paper's first mode, of size T).
    Texel,
    /// Factor mode `n`: `n`-th of [`DataTensor::factor_dims`].
    Factor(usize),
}

impl TensorMode {
    /// Every mode of a tensor with `factors` factor modes, the texel mode first.
    pub fn all(factors: usize) -> impl Iterator<Item = TensorMode> {
        std::iter::once(TensorMode::Texel).chain((0..factors).map(TensorMode::Factor))
    }

    /// The mode's place among all modes, texel mode first: its axis in the paper's order (and in
    /// [`DataTensor::view`]).
    pub fn axis(self) -> usize {
        match self {
            TensorMode::Texel => 0,
            TensorMode::Factor(n) => n + 1,
        }
    }
}

impl std::fmt::Display for TensorMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TensorMode::Texel => f.write_str("the texel mode"),
            TensorMode::Factor(n) => write!(f, "factor mode {n}"),
        }
    }
}

fn all_dims(d: &DataTensor) -> Vec<usize> {
    let mut v = vec![d.texels()];
    v.extend_from_slice(d.factor_dims());
    v
}

/// The mode's axis among all modes, when the tensor has it.
fn check_mode(d: &DataTensor, mode: TensorMode) -> Result<usize> {
    match mode {
        TensorMode::Factor(n) if n >= d.factor_dims().len() => Err(TtError::Invalid {
            arg: "mode",
            detail: format!("{mode} does not exist: the tensor has factor modes 0..{}", d.factor_dims().len()),
        }),
        _ => Ok(mode.axis()),
    }
}

/// The mode-n unfolding D_(n) (`I_n × ∏_{m≠n} I_m`), in f64. Column index: the remaining indices in row-major order
/// (texel index first, then the factor modes except `mode`). Any fixed column order gives the same column space.
pub fn unfold(d: &DataTensor, mode: TensorMode) -> Result<DMatrix<f64>> {
    let mode = check_mode(d, mode)?;
    let dims = all_dims(d);
    let rows = dims[mode];
    let cols = dims.iter().product::<usize>() / rows;
    let mut m = DMatrix::<f64>::zeros(rows, cols);
    for img in 0..d.images() {
        let fidx = multi_index(d.factor_dims(), img);
        for (tx, &v) in d.image(img).iter().enumerate() {
            let mut full = Vec::with_capacity(dims.len());
            full.push(tx);
            full.extend_from_slice(&fidx);
            let r = full[mode];
            let c = full.iter().enumerate().filter(|&(k, _)| k != mode).fold(0usize, |acc, (k, &i)| acc * dims[k] + i);
            m[(r, c)] = f64::from(v);
        }
    }
    Ok(m)
}

/// The inverse of [`unfold`]: folds `m` back into a tensor with `texels` texels and the given factor dims.
pub fn fold(m: &DMatrix<f64>, mode: TensorMode, texels: usize, factor_dims: &[usize]) -> Result<DataTensor> {
    let mut d = DataTensor::zeros(texels, factor_dims)?;
    let mode = check_mode(&d, mode)?;
    let dims = all_dims(&d);
    let cols = dims.iter().product::<usize>() / dims[mode];
    if m.nrows() != dims[mode] || m.ncols() != cols {
        return Err(TtError::Shape {
            arg: "m",
            detail: format!("{}×{} matrix, mode {mode} unfolding needs {}×{}", m.nrows(), m.ncols(), dims[mode], cols),
        });
    }
    for img in 0..d.images() {
        let fidx = multi_index(factor_dims, img);
        for tx in 0..texels {
            let mut full = Vec::with_capacity(dims.len());
            full.push(tx);
            full.extend_from_slice(&fidx);
            let r = full[mode];
            let c = full.iter().enumerate().filter(|&(k, _)| k != mode).fold(0usize, |acc, (k, &i)| acc * dims[k] + i);
            d.image_mut(img)[tx] = m[(r, c)] as f32;
        }
    }
    Ok(d)
}

/// The mode-n product `D ×_n M` (§2): `M` is `J × I_n`; the result has `J` in place of `I_n`.
/// Factor modes run as blocked f32 GEMMs; the texel mode as one `(images × T)·Mᵀ` GEMM.
pub fn mode_dot(d: &DataTensor, mode: TensorMode, m: &DMatrix<f64>) -> Result<DataTensor> {
    let axis = check_mode(d, mode)?;
    let dims = all_dims(d);
    if m.ncols() != dims[axis] || m.nrows() == 0 {
        return Err(TtError::Shape {
            arg: "m",
            detail: format!("{}×{} matrix for {mode} of size {}", m.nrows(), m.ncols(), dims[axis]),
        });
    }
    let mf = Mat::<f32>::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] as f32);
    let TensorMode::Factor(n) = mode else {
        let (f, t, j) = (d.images(), d.texels(), m.nrows());
        let mut out = vec![0f32; f * j];
        let src = MatRef::from_row_major_slice(d.as_slice(), f, t);
        let dst = MatMut::from_row_major_slice_mut(&mut out, f, j);
        matmul(dst, Accum::Replace, src, mf.transpose(), 1.0, Par::rayon(0));
        return DataTensor::from_vec(out, j, d.factor_dims());
    };
    let t = d.texels();
    let b = BlockRef { data: d.as_slice(), dims: d.factor_dims(), cols: t, row_stride: t };
    let out = block::mode_dot(&b, n, mf.as_ref());
    let dims = out.dims.clone();
    DataTensor::from_vec(out.into_vec(), t, &dims)
}

/// A sequence of mode products `D ×_{n1} M1 ×_{n2} M2 …` (footnote 2: products on distinct modes commute).
pub fn multi_mode_dot(d: &DataTensor, products: &[(TensorMode, &DMatrix<f64>)]) -> Result<DataTensor> {
    let mut cur = d.clone();
    for &(mode, m) in products {
        cur = mode_dot(&cur, mode, m)?;
    }
    Ok(cur)
}

#[cfg(test)]
mod tests {
    use super::TensorMode::Factor;
    use super::*;

    fn sample() -> DataTensor {
        DataTensor::from_fn(5, &[3, 4], |t, i| ((t * 31 + i[0] * 7 + i[1] * 13) % 17) as f32 - 8.0).unwrap()
    }

    #[test]
    fn fold_inverts_unfold() {
        let d = sample();
        for mode in TensorMode::all(2) {
            let m = unfold(&d, mode).unwrap();
            assert_eq!(m.nrows(), [5, 3, 4][mode.axis()]);
            assert_eq!(fold(&m, mode, 5, &[3, 4]).unwrap(), d);
        }
        assert!(unfold(&d, Factor(2)).is_err());
        // Factor mode 0 is the first factor dimension: the rows of its unfolding are its 3 indices.
        let u = unfold(&d, Factor(0)).unwrap();
        assert_eq!(u[(2, 0)], f64::from(d.get(0, &[2, 0])));
    }

    #[test]
    fn mode_dot_is_matrix_product_of_unfolding() {
        // B_(n) = M A_(n) (§2).
        let d = sample();
        for mode in TensorMode::all(2) {
            let size = [5, 3, 4][mode.axis()];
            let m = DMatrix::<f64>::from_fn(2, size, |i, j| (i as f64 + 1.0) * 0.25 - j as f64 * 0.125);
            let b = mode_dot(&d, mode, &m).unwrap();
            let want = &m * unfold(&d, mode).unwrap();
            let got = unfold(&b, mode).unwrap();
            assert!((got - want).norm() < 1e-4, "{mode}");
        }
        let bad = DMatrix::<f64>::zeros(2, 7);
        assert!(mode_dot(&d, Factor(0), &bad).is_err());
    }

    #[test]
    fn products_on_distinct_modes_commute() {
        let d = sample();
        let a = DMatrix::<f64>::from_fn(2, 3, |i, j| (i * 3 + j) as f64 * 0.1);
        let b = DMatrix::<f64>::from_fn(3, 4, |i, j| (i + 2 * j) as f64 * 0.05 - 0.2);
        let x = multi_mode_dot(&d, &[(Factor(0), &a), (Factor(1), &b)]).unwrap();
        let y = multi_mode_dot(&d, &[(Factor(1), &b), (Factor(0), &a)]).unwrap();
        for (p, q) in x.as_slice().iter().zip(y.as_slice()) {
            assert!((p - q).abs() < 1e-5);
        }
    }
}

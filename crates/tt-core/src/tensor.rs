//! The data tensor D (texels × factor modes) and its memory layout.
//!
//! The paper writes D ∈ ℝ^{T×I×V} (texels × illuminations × views, §3). Here the factor modes may be any number
//! (the paper's future work adds exposure or time), and the layout is chosen for the Gram and basis loops:
//! **the factor modes are outer, row-major, and the texel index is innermost**, so every sample image is one
//! contiguous run of `T` values:
//!
//! ```text
//! D[t, i_1, …, i_N]  is stored at  (i_1·s_1 + … + i_N·s_N)·T + t,   s_N = 1, s_n = s_{n+1}·I_{n+1}
//! ```
//!
//! With that layout every mode-n unfolding D_(n) is a sum of strided matrices with unit column stride (see
//! [`crate::unfold`]), which is what a GEMM wants, and decoding an image writes one contiguous slice. A texel is one
//! channel of one pixel: `t = (row·width + col)·channels + c`, with row 0 at the top of the image.
//!
//! As an ndarray ([`DataTensor::view`], [`DataTensor::from_array`]) the axes are in the paper's order, texels ×
//! factor modes (`[T, I_1, …, I_N]`), over the same memory: the texel axis has stride 1 and the axis of I_n stride
//! `s_n·T`. In code the factor modes are numbered from 0, so the size of factor mode n is I_{n+1} and its axis is
//! n + 1 ([`crate::unfold::TensorMode::axis`]). An image stack held as a standard-layout `[I_1, …, I_N, T]` array
//! is exactly this memory; `permuted_axes([N, 0, …, N−1])` turns it into the texels × modes order without a copy.

use ndarray::{Array, ArrayD, ArrayViewD, ArrayViewMutD, Dimension, IxDyn, ShapeBuilder};

use crate::error::{Result, TtError};

/// The data tensor D: `texels` rows of values under each combination of factor-mode indices.
#[derive(Debug, Clone, PartialEq)]
pub struct DataTensor {
    data: Vec<f32>,
    texels: usize,
    factor_dims: Vec<usize>,
}

/// Row-major strides of the factor modes (`s_N = 1`).
pub fn factor_strides(factor_dims: &[usize]) -> Vec<usize> {
    let mut s = vec![1usize; factor_dims.len()];
    for n in (0..factor_dims.len().saturating_sub(1)).rev() {
        s[n] = s[n + 1] * factor_dims[n + 1];
    }
    s
}

/// Flat (row-major) index of a multi-index over the factor modes.
pub fn flat_index(factor_dims: &[usize], idx: &[usize]) -> usize {
    debug_assert_eq!(factor_dims.len(), idx.len());
    idx.iter().zip(factor_dims).fold(0, |acc, (&i, &d)| acc * d + i)
}

/// The multi-index of a flat (row-major) index over the factor modes.
pub fn multi_index(factor_dims: &[usize], mut flat: usize) -> Vec<usize> {
    let mut idx = vec![0; factor_dims.len()];
    for n in (0..factor_dims.len()).rev() {
        idx[n] = flat % factor_dims[n];
        flat /= factor_dims[n];
    }
    idx
}

pub(crate) fn check_dims(texels: usize, factor_dims: &[usize], arg: &'static str) -> Result<usize> {
    if texels == 0 {
        return Err(TtError::EmptyMode { arg, detail: "the texel mode has size 0".into() });
    }
    if factor_dims.is_empty() {
        return Err(TtError::EmptyMode { arg, detail: "a data tensor needs at least one factor mode".into() });
    }
    if let Some(n) = factor_dims.iter().position(|&d| d == 0) {
        return Err(TtError::EmptyMode { arg, detail: format!("factor mode {n} has size 0") });
    }
    let images = factor_dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .and_then(|f| f.checked_mul(texels).map(|_| f))
        .ok_or_else(|| TtError::Shape { arg, detail: "tensor size overflows usize".into() })?;
    Ok(images)
}

impl DataTensor {
    /// A zero tensor with `texels` texels and the given factor-mode sizes.
    pub fn zeros(texels: usize, factor_dims: &[usize]) -> Result<Self> {
        let images = check_dims(texels, factor_dims, "factor_dims")?;
        let mut data = vec![0.0; images * texels];
        crate::buffer::advise_huge_pages(&mut data);
        Ok(Self { data, texels, factor_dims: factor_dims.to_vec() })
    }

    /// Wraps values already in the crate's layout (see the module docs).
    pub fn from_vec(data: Vec<f32>, texels: usize, factor_dims: &[usize]) -> Result<Self> {
        let images = check_dims(texels, factor_dims, "factor_dims")?;
        if data.len() != images * texels {
            return Err(TtError::Shape {
                arg: "data",
                detail: format!(
                    "{} values given, {} texels × {:?} needs {}",
                    data.len(),
                    texels,
                    factor_dims,
                    images * texels
                ),
            });
        }
        Ok(Self { data, texels, factor_dims: factor_dims.to_vec() })
    }

    /// Takes an ndarray with axes texels × factor modes (`[T, I_1, …, I_N]`, see the module docs). When its memory is
    /// already in the tensor's layout (texel stride 1, factor axes row-major after it, as [`DataTensor::into_array`]
    /// gives and a standard-layout `[I_1, …, I_N, T]` stack permuted gives) the array's buffer becomes the tensor's
    /// without a copy; any other layout is copied once into it.
    pub fn from_array<D: Dimension>(a: Array<f32, D>) -> Result<Self> {
        let a = a.into_dyn();
        let Some((&texels, factor_dims)) = a.shape().split_first() else {
            return Err(TtError::EmptyMode { arg: "array", detail: "a 0-dimensional array has no texel axis".into() });
        };
        let factor_dims = factor_dims.to_vec();
        let images = check_dims(texels, &factor_dims, "array")?;
        // The tensor's memory order as a standard-layout array: factor modes outer, texel innermost.
        let mut order: Vec<usize> = (1..a.ndim()).collect();
        order.push(0);
        let stack = a.permuted_axes(order);
        let n = images * texels;
        let data = if stack.is_standard_layout() {
            let (v, offset) = stack.into_raw_vec_and_offset();
            if offset == Some(0) && v.len() == n {
                v
            } else {
                // A standard-layout array over part of a larger buffer: its values are one contiguous run there.
                let start = offset.unwrap_or(0);
                v.get(start..start + n).map(<[f32]>::to_vec).ok_or_else(|| TtError::Shape {
                    arg: "array",
                    detail: format!("{n} values do not fit the array's buffer of {}", v.len()),
                })?
            }
        } else {
            stack.iter().copied().collect()
        };
        Self::from_vec(data, texels, &factor_dims)
    }

    /// Builds a tensor from a function of `(texel, factor multi-index)`.
    pub fn from_fn(texels: usize, factor_dims: &[usize], mut f: impl FnMut(usize, &[usize]) -> f32) -> Result<Self> {
        let mut d = Self::zeros(texels, factor_dims)?;
        for img in 0..d.images() {
            let idx = multi_index(factor_dims, img);
            for (t, v) in d.image_mut(img).iter_mut().enumerate() {
                *v = f(t, &idx);
            }
        }
        Ok(d)
    }

    /// Number of texels T (pixels × channels).
    pub fn texels(&self) -> usize {
        self.texels
    }

    /// Sizes of the factor modes (for the paper's case `[illuminations, views]`).
    pub fn factor_dims(&self) -> &[usize] {
        &self.factor_dims
    }

    /// Number of factor modes N.
    pub fn order(&self) -> usize {
        self.factor_dims.len()
    }

    /// Number of sample images, the product of the factor-mode sizes.
    pub fn images(&self) -> usize {
        self.data.len() / self.texels
    }

    /// All values, in the crate's layout.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// All values, mutable, in the crate's layout.
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Consumes the tensor, returning its values.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }

    /// Shape `[T, I_1, …, I_N]` and element strides `[1, s_1·T, …, s_N·T]` of the ndarray forms.
    fn array_layout(&self) -> (IxDyn, IxDyn) {
        let mut shape = vec![self.texels];
        shape.extend_from_slice(&self.factor_dims);
        let mut strides = vec![1];
        strides.extend(factor_strides(&self.factor_dims).iter().map(|&s| s * self.texels));
        (IxDyn(&shape), IxDyn(&strides))
    }

    /// The tensor as an ndarray view with axes texels × factor modes (`[T, I_1, …, I_N]`), over the tensor's own
    /// storage (no copy): `view()[[t, i_1, …]] == get(t, &[i_1, …])`. For the paper's two modes,
    /// `.into_dimensionality::<ndarray::Ix3>()` gives an `ArrayView3`.
    pub fn view(&self) -> ArrayViewD<'_, f32> {
        let (shape, strides) = self.array_layout();
        // The constructors checked that `data` holds exactly T·∏I_n values, so this shape and these strides fit it.
        ArrayViewD::from_shape(shape.strides(strides), &self.data).expect("the tensor's storage fits its shape")
    }

    /// [`DataTensor::view`], mutable: lets a caller fill the tensor in place through ndarray.
    pub fn view_mut(&mut self) -> ArrayViewMutD<'_, f32> {
        let (shape, strides) = self.array_layout();
        ArrayViewMutD::from_shape(shape.strides(strides), &mut self.data).expect("the tensor's storage fits its shape")
    }

    /// Consumes the tensor into an owned ndarray with the axes and strides of [`DataTensor::view`], reusing its
    /// buffer (no copy). [`DataTensor::from_array`] takes it back without a copy.
    pub fn into_array(self) -> ArrayD<f32> {
        let (shape, strides) = self.array_layout();
        ArrayD::from_shape_vec(shape.strides(strides), self.data).expect("the tensor's storage fits its shape")
    }

    /// The sample image at a flat factor index (see [`flat_index`]).
    pub fn image(&self, flat: usize) -> &[f32] {
        &self.data[flat * self.texels..(flat + 1) * self.texels]
    }

    /// The sample image at a flat factor index, mutable.
    pub fn image_mut(&mut self, flat: usize) -> &mut [f32] {
        let t = self.texels;
        &mut self.data[flat * t..(flat + 1) * t]
    }

    /// One entry `D[t, idx…]`.
    pub fn get(&self, t: usize, idx: &[usize]) -> f32 {
        self.data[flat_index(&self.factor_dims, idx) * self.texels + t]
    }

    /// The squared Frobenius norm ‖D‖², accumulated in f64.
    pub fn norm_sq(&self) -> f64 {
        sum_squares(&self.data, f64::from)
    }

    /// Errors with [`TtError::NonFinite`] when any entry is NaN or ±Inf.
    pub fn check_finite(&self) -> Result<()> {
        check_finite(&self.data, "tensor")
    }
}

/// Σ f(x)² in f64, in parallel over fixed chunks summed in order, so the result does not depend on the thread count.
pub(crate) fn sum_squares<T: Copy + Sync>(data: &[T], f: impl Fn(T) -> f64 + Sync) -> f64 {
    use rayon::prelude::*;
    let parts: Vec<f64> = data.par_chunks(1 << 16).map(|c| c.iter().map(|&x| f(x) * f(x)).sum::<f64>()).collect();
    parts.iter().sum()
}

/// Errors with [`TtError::NonFinite`] when any entry of `data` is NaN or ±Inf.
pub fn check_finite(data: &[f32], arg: &'static str) -> Result<()> {
    use rayon::prelude::*;
    let count = data.par_iter().filter(|x| !x.is_finite()).count();
    if count == 0 {
        return Ok(());
    }
    let first = data.iter().position(|x| !x.is_finite()).unwrap_or(0);
    Err(TtError::NonFinite { arg, count, first })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_factor_major_texel_minor() {
        let d = DataTensor::from_fn(3, &[2, 4], |t, i| (t * 100 + i[0] * 10 + i[1]) as f32).unwrap();
        assert_eq!(d.get(2, &[1, 3]), 213.0);
        assert_eq!(d.as_slice()[(4 + 3) * 3 + 2], 213.0);
        assert_eq!(multi_index(&[2, 4], 7), vec![1, 3]);
        assert_eq!(factor_strides(&[2, 4, 5]), vec![20, 5, 1]);
    }

    #[test]
    fn rejects_bad_shapes() {
        assert!(matches!(DataTensor::zeros(0, &[2]), Err(TtError::EmptyMode { .. })));
        assert!(matches!(DataTensor::zeros(2, &[]), Err(TtError::EmptyMode { .. })));
        assert!(matches!(DataTensor::zeros(2, &[3, 0]), Err(TtError::EmptyMode { .. })));
        assert!(matches!(DataTensor::from_vec(vec![0.0; 5], 2, &[3]), Err(TtError::Shape { .. })));
        let mut d = DataTensor::zeros(2, &[2]).unwrap();
        d.as_mut_slice()[3] = f32::NAN;
        assert!(matches!(d.check_finite(), Err(TtError::NonFinite { count: 1, first: 3, .. })));
    }
}

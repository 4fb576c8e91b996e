//! The TensorTexture model: the basis T (eq. 7), the mode matrices Û_n with their sampled directions, and what is
//! needed to write renders back in the input's encoding.

use std::sync::Arc;

use half::f16;
use nalgebra::DMatrix;
use ndarray::{Array2, ArrayView2, ArrayViewD, Dimension, IxDyn, ShapeBuilder};

use crate::direction::Direction;
use crate::error::{Result, TtError};
use crate::mode::Ranks;

/// How sample values were encoded in the input images; renders are written back the same way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueEncoding {
    /// 8-bit integer samples, scaled to [0, 1]. RMS and PSNR are reported on the 0–255 scale.
    Unorm8,
    /// 16-bit integer samples, scaled to [0, 1]. RMS and PSNR are reported on the 0–65535 scale.
    Unorm16,
    /// Floating-point samples (OpenEXR), taken as is. PSNR uses peak 1.0.
    Float,
}

impl ValueEncoding {
    /// The factor from model values to the images' own scale (255 for 8-bit, 65535 for 16-bit, 1 for float).
    pub fn scale(self) -> f64 {
        match self {
            ValueEncoding::Unorm8 => 255.0,
            ValueEncoding::Unorm16 => 65535.0,
            ValueEncoding::Float => 1.0,
        }
    }

    /// A stable name used in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ValueEncoding::Unorm8 => "unorm8",
            ValueEncoding::Unorm16 => "unorm16",
            ValueEncoding::Float => "float",
        }
    }

    /// The inverse of [`ValueEncoding::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "unorm8" => Some(ValueEncoding::Unorm8),
            "unorm16" => Some(ValueEncoding::Unorm16),
            "float" => Some(ValueEncoding::Float),
            _ => None,
        }
    }
}

/// Geometry and encoding of the sample images.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageFormat {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels per pixel (1 grey, 3 RGB).
    pub channels: usize,
    /// Sample encoding of the input images.
    pub encoding: ValueEncoding,
    /// True when sRGB-encoded input was linearised before fitting (`--linearize`); renders are re-encoded.
    pub linearized: bool,
}

impl ImageFormat {
    /// Texels per image: `width · height · channels`.
    pub fn texels(&self) -> usize {
        self.width * self.height * self.channels
    }
}

/// One of the data-tensor modes a joint mode merges ([`FactorMode::merges`]), with its sampled directions.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedMode {
    /// The merged mode's name ([`crate::mode::ILLUM`], [`crate::mode::VIEW`]).
    pub name: String,
    /// Its sampled directions, in data-tensor order.
    pub directions: Vec<Direction>,
}

/// One factor mode of the model (for the paper: illumination or view), or a **joint** mode that merges several
/// data-tensor modes into one (PCA, the paper's Fig. 8 baseline: the single mode `illum*view`).
///
/// A joint mode's rows are the samples of its merged modes in the data tensor's flat order
/// ([`crate::tensor::flat_index`] over the merged modes' sizes, the last fastest): for `illum*view`, the sample of
/// light `il` and view `iv` is row `il · n_view + iv`. With one joint mode of rank K the model is the PCA of the
/// images: `u` holds the K principal coefficient vectors (orthonormal columns, the right singular vectors of
/// D_(texel)) and the basis the K eigentextures scaled by their singular values, so `basis × u[row]ᵀ` is the
/// image of that sample (eq. 8 with one mode).
#[derive(Debug, Clone, PartialEq)]
pub struct FactorMode {
    /// The mode's name: [`crate::mode::ILLUM`] and [`crate::mode::VIEW`] for a BTF; for a joint mode the merged
    /// modes' names joined by [`crate::mode::JOINT_SEPARATOR`] (`illum*view`, [`crate::mode::joint_name`]).
    pub name: String,
    /// The sampled direction of each row of `u` (one per index of this mode in the data tensor). Empty for a joint
    /// mode, whose rows are (light, view) pairs: their directions are those of [`FactorMode::merges`].
    pub directions: Vec<Direction>,
    /// The (truncated) mode matrix Û_n, `samples × rank`, with orthonormal columns. Its rows are the
    /// representation vectors of the sampled directions (paper §3).
    pub u: DMatrix<f64>,
    /// All singular values σ_n,k of this mode from the N-mode SVD, descending (not only the kept ones).
    pub sigma: Vec<f64>,
    /// Empty for a plain mode. For a joint mode, the data-tensor modes it merges, in data-tensor order, with
    /// their directions; `∏ merges[m].directions.len()` is the number of rows of `u`.
    pub merges: Vec<MergedMode>,
}

impl FactorMode {
    /// True for a joint mode (one that merges several data-tensor modes, [`FactorMode::merges`]).
    pub fn is_joint(&self) -> bool {
        !self.merges.is_empty()
    }

    /// The named direction lists this mode carries: `[(name, directions)]` for a plain mode, one per merged mode
    /// for a joint one. These are the `directions.NAME` tensors of a model file.
    pub fn direction_lists(&self) -> Vec<(&str, &[Direction])> {
        if self.is_joint() {
            self.merges.iter().map(|m| (m.name.as_str(), m.directions.as_slice())).collect()
        } else {
            vec![(self.name.as_str(), self.directions.as_slice())]
        }
    }

    /// The row of `u` for the sample with index `idx[m]` in each merged mode `m` (for a plain mode, `idx = [i]`
    /// gives row `i`); `None` when `idx` has the wrong length or an index is out of range.
    pub fn row_of(&self, idx: &[usize]) -> Option<usize> {
        let dims: Vec<usize> = self.direction_lists().iter().map(|(_, d)| d.len()).collect();
        if idx.len() != dims.len() || idx.iter().zip(&dims).any(|(&i, &d)| i >= d) {
            return None;
        }
        Some(crate::tensor::flat_index(&dims, idx))
    }

    /// The kept rank R_n (columns of `u`).
    pub fn rank(&self) -> usize {
        self.u.ncols()
    }

    /// Number of sampled directions (rows of `u`).
    pub fn samples(&self) -> usize {
        self.u.nrows()
    }

    /// The representation vector (row of Û_n) of sample `i`, as f32.
    pub fn row_f32(&self, i: usize) -> Vec<f32> {
        self.u.row(i).iter().map(|&x| x as f32).collect()
    }

    /// A mode from an ndarray mode matrix Û_n (rows = samples, columns = rank). A column-major (`.f()`) array hands
    /// its buffer to the matrix without a copy; any other layout is copied once.
    pub fn from_array(
        name: impl Into<String>,
        directions: Vec<Direction>,
        u: Array2<f64>,
        sigma: Vec<f64>,
    ) -> Result<Self> {
        Ok(Self { name: name.into(), directions, u: matrix_from_array(u)?, sigma, merges: Vec::new() })
    }

    /// Û_n as an ndarray view, rows = samples, columns = rank, over the matrix's own column-major storage (no copy;
    /// strides `(1, samples)`).
    pub fn u_view(&self) -> ArrayView2<'_, f64> {
        matrix_view(&self.u)
    }
}

/// A column-major nalgebra matrix as an ndarray view of the same shape over the same memory (strides `(1, rows)`).
pub fn matrix_view(m: &DMatrix<f64>) -> ArrayView2<'_, f64> {
    let (r, c) = m.shape();
    // A DMatrix stores exactly rows·cols values column by column, so this shape and these strides fit its slice.
    ArrayView2::from_shape((r, c).strides((1, r)), m.as_slice()).expect("a DMatrix's storage fits its shape")
}

/// An ndarray matrix as a nalgebra `DMatrix` (column-major). A column-major array's buffer is taken over without a
/// copy; any other layout is copied once.
pub fn matrix_from_array(a: Array2<f64>) -> Result<DMatrix<f64>> {
    let (r, c) = a.dim();
    if !a.t().is_standard_layout() {
        return Ok(DMatrix::from_fn(r, c, |i, j| a[[i, j]]));
    }
    let n = r * c;
    let (v, offset) = a.into_raw_vec_and_offset();
    let start = offset.unwrap_or(0);
    if start == 0 && v.len() == n {
        return Ok(DMatrix::from_vec(r, c, v));
    }
    // A column-major array over part of a larger buffer: its values are one contiguous run there.
    v.get(start..start + n).map(|s| DMatrix::from_column_slice(r, c, s)).ok_or_else(|| buffer_error(n, v.len()))
}

fn buffer_error(n: usize, len: usize) -> TtError {
    TtError::Shape { arg: "array", detail: format!("{n} values do not fit the array's buffer of {len}") }
}

/// Takes an owned standard-layout array's buffer without a copy when it holds exactly the array; copies otherwise.
pub(crate) fn standard_vec<A: Copy, D: Dimension>(a: ndarray::Array<A, D>) -> Result<Vec<A>> {
    if !a.is_standard_layout() {
        return Ok(a.iter().copied().collect());
    }
    let n = a.len();
    let (v, offset) = a.into_raw_vec_and_offset();
    let start = offset.unwrap_or(0);
    if start == 0 && v.len() == n {
        return Ok(v);
    }
    v.get(start..start + n).map(<[A]>::to_vec).ok_or_else(|| buffer_error(n, v.len()))
}

/// Shared, read-only storage of basis values: an owned `Vec` or a memory-mapped file region.
pub type Storage<T> = Arc<dyn AsRef<[T]> + Send + Sync>;

/// The values of the TensorTextures basis, in f32 or f16.
#[derive(Clone)]
pub enum BasisValues {
    /// Single precision.
    F32(Storage<f32>),
    /// Half precision (`--f16`): half the memory traffic when rendering.
    F16(Storage<f16>),
}

impl std::fmt::Debug for BasisValues {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BasisValues::F32(s) => write!(f, "F32({} values)", s.as_ref().as_ref().len()),
            BasisValues::F16(s) => write!(f, "F16({} values)", s.as_ref().as_ref().len()),
        }
    }
}

impl BasisValues {
    /// Number of stored values.
    pub fn len(&self) -> usize {
        match self {
            BasisValues::F32(s) => s.as_ref().as_ref().len(),
            BasisValues::F16(s) => s.as_ref().as_ref().len(),
        }
    }

    /// True when no values are stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes per stored value.
    pub fn value_bytes(&self) -> usize {
        match self {
            BasisValues::F32(_) => 4,
            BasisValues::F16(_) => 2,
        }
    }
}

/// The TensorTextures basis T = D ×₂ Û_illumᵀ ×₃ Û_viewᵀ (eq. 7), generalised to N factor modes.
///
/// Layout: **texel-major**, `T[t, r_1, …, r_N]` at `t·(R_1⋯R_N) + flat(r)`, so rendering (eq. 8) is one
/// contiguous dot product per texel.
#[derive(Debug, Clone)]
pub struct Basis {
    texels: usize,
    ranks: Vec<usize>,
    values: BasisValues,
}

impl Basis {
    /// Wraps basis values; checks that their count is `texels · ∏ ranks`.
    pub fn new(texels: usize, ranks: Vec<usize>, values: BasisValues) -> Result<Self> {
        let per = crate::tensor::check_dims(texels, &ranks, "ranks")?;
        if values.len() != per * texels {
            return Err(TtError::Shape {
                arg: "basis",
                detail: format!(
                    "{} values, but {} texels × ranks {:?} needs {}",
                    values.len(),
                    texels,
                    ranks,
                    per * texels
                ),
            });
        }
        Ok(Self { texels, ranks, values })
    }

    /// From owned f32 values.
    pub fn from_f32(texels: usize, ranks: Vec<usize>, values: Vec<f32>) -> Result<Self> {
        Self::new(texels, ranks, BasisValues::F32(Arc::new(values)))
    }

    /// From an ndarray with axes texels × factor modes (`[T, R_1, …, R_N]`). A standard-layout array hands its
    /// buffer to the basis without a copy; any other layout is copied once into the basis's texel-major layout.
    pub fn from_array<D: Dimension>(a: ndarray::Array<f32, D>) -> Result<Self> {
        let a = a.into_dyn();
        let Some((&texels, ranks)) = a.shape().split_first() else {
            return Err(TtError::EmptyMode { arg: "array", detail: "a 0-dimensional array has no texel axis".into() });
        };
        let ranks = ranks.to_vec();
        Self::from_f32(texels, ranks, standard_vec(a)?)
    }

    /// Shape `[T, R_1, …, R_N]` of the ndarray forms.
    fn array_shape(&self) -> IxDyn {
        let mut shape = vec![self.texels];
        shape.extend_from_slice(&self.ranks);
        IxDyn(&shape)
    }

    /// An f32 basis as an ndarray view with axes texels × factor modes (`[T, R_1, …, R_N]`, standard layout), over the
    /// basis's own storage (no copy, also for a memory-mapped model file). `None` for an f16 basis (see
    /// [`Basis::view_f16`], or [`Basis::to_f32_vec`] for a converted copy).
    pub fn view(&self) -> Option<ArrayViewD<'_, f32>> {
        match &self.values {
            BasisValues::F32(s) => ArrayViewD::from_shape(self.array_shape(), s.as_ref().as_ref()).ok(),
            BasisValues::F16(_) => None,
        }
    }

    /// [`Basis::view`] for an f16 basis; `None` for an f32 one.
    pub fn view_f16(&self) -> Option<ArrayViewD<'_, f16>> {
        match &self.values {
            BasisValues::F16(s) => ArrayViewD::from_shape(self.array_shape(), s.as_ref().as_ref()).ok(),
            BasisValues::F32(_) => None,
        }
    }

    /// Number of texels T.
    pub fn texels(&self) -> usize {
        self.texels
    }

    /// The ranks R_1 … R_N.
    pub fn ranks(&self) -> &[usize] {
        &self.ranks
    }

    /// Basis vectors per texel, ∏ R_n.
    pub fn per_texel(&self) -> usize {
        self.ranks.iter().product()
    }

    /// The stored values.
    pub fn values(&self) -> &BasisValues {
        &self.values
    }

    /// Size of the stored values in bytes.
    pub fn size_bytes(&self) -> usize {
        self.values.len() * self.values.value_bytes()
    }

    /// The values as f32 (borrowed when stored as f32, converted otherwise).
    pub fn to_f32_vec(&self) -> Vec<f32> {
        match &self.values {
            BasisValues::F32(s) => s.as_ref().as_ref().to_vec(),
            BasisValues::F16(s) => s.as_ref().as_ref().iter().map(|h| h.to_f32()).collect(),
        }
    }

    /// ‖T‖², summed in f64 over the stored values (in parallel, in an order independent of the thread count). For a
    /// basis of orthonormal mode matrices it equals ‖Z‖², so ‖D‖² − ‖T‖² is the eq. (3) error: an independent check
    /// of the error a fit reports from its Grams.
    pub fn norm_sq(&self) -> f64 {
        use crate::tensor::sum_squares;
        match &self.values {
            BasisValues::F32(s) => sum_squares(s.as_ref().as_ref(), f64::from),
            BasisValues::F16(s) => sum_squares(s.as_ref().as_ref(), |h: f16| f64::from(h.to_f32())),
        }
    }

    /// A copy with values rounded to f16.
    pub fn to_f16(&self) -> Basis {
        let v: Vec<f16> = match &self.values {
            BasisValues::F32(s) => s.as_ref().as_ref().iter().map(|&x| f16::from_f32(x)).collect(),
            BasisValues::F16(s) => s.as_ref().as_ref().to_vec(),
        };
        Basis { texels: self.texels, ranks: self.ranks.clone(), values: BasisValues::F16(Arc::new(v)) }
    }
}

/// Figures of merit recorded with a fit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FitStats {
    /// ‖D‖², the data's squared Frobenius norm.
    pub data_norm_sq: f64,
    /// The exact squared error ‖D − D̂‖² = ‖D‖² − ‖Z‖² (eq. 3).
    pub error_sq: f64,
    /// The bound on it from the discarded singular values (eq. 4).
    pub error_bound_sq: f64,
    /// HOOI iterations run (0 when the truncated N-mode SVD is already optimal).
    pub iterations: usize,
}

impl FitStats {
    /// Relative error ‖D − D̂‖ / ‖D‖.
    pub fn rel_error(&self) -> f64 {
        if self.data_norm_sq > 0.0 {
            (self.error_sq.max(0.0) / self.data_norm_sq).sqrt()
        } else {
            0.0
        }
    }

    /// Relative eq. 4 bound sqrt(Σ discarded σ²) / ‖D‖.
    pub fn rel_error_bound(&self) -> f64 {
        if self.data_norm_sq > 0.0 {
            (self.error_bound_sq.max(0.0) / self.data_norm_sq).sqrt()
        } else {
            0.0
        }
    }

    /// RMS error per value on the model's value scale, for `values` entries of D.
    pub fn rms(&self, values: usize) -> f64 {
        (self.error_sq.max(0.0) / values.max(1) as f64).sqrt()
    }
}

/// A fitted TensorTexture: everything needed to render the surface under any view and light.
#[derive(Debug, Clone)]
pub struct TensorTexture {
    /// The sample images' geometry and encoding.
    pub format: ImageFormat,
    /// The factor modes, in data-tensor order (for a BTF fitted by `tt fit`: [`crate::mode::ILLUM`], then
    /// [`crate::mode::VIEW`]; look modes up by name, as a model file may hold them in another order).
    pub modes: Vec<FactorMode>,
    /// The basis T (eq. 7).
    pub basis: Basis,
    /// Error figures of the fit.
    pub stats: FitStats,
}

impl TensorTexture {
    /// The mode with the given name.
    pub fn mode(&self, name: &str) -> Option<&FactorMode> {
        self.modes.iter().find(|m| m.name == name)
    }

    /// Index of the mode with the given name.
    pub fn mode_index(&self, name: &str) -> Option<usize> {
        self.modes.iter().position(|m| m.name == name)
    }

    /// The kept rank of each mode, by name.
    pub fn ranks(&self) -> Ranks {
        self.modes.iter().map(|m| (m.name.as_str(), m.rank())).collect()
    }

    /// True when the model is a PCA of the images: a single joint mode ([`FactorMode::merges`]).
    pub fn is_pca(&self) -> bool {
        self.modes.len() == 1 && self.modes[0].is_joint()
    }

    /// Checks that every part agrees with every other: unique mode names, texel counts, ranks, direction counts,
    /// joint modes (named after their merged modes, which cover exactly their rows), finiteness.
    pub fn validate(&self) -> Result<()> {
        validate_modes(&self.modes)?;
        if self.format.texels() != self.basis.texels() {
            return Err(TtError::Shape {
                arg: "format",
                detail: format!(
                    "{}×{}×{} texels but the basis has {}",
                    self.format.width,
                    self.format.height,
                    self.format.channels,
                    self.basis.texels()
                ),
            });
        }
        if self.modes.len() != self.basis.ranks().len() {
            return Err(TtError::Shape {
                arg: "modes",
                detail: format!("{} modes but the basis has {} ranks", self.modes.len(), self.basis.ranks().len()),
            });
        }
        for (n, (m, &r)) in self.modes.iter().zip(self.basis.ranks()).enumerate() {
            if m.rank() != r {
                return Err(TtError::Shape {
                    arg: "modes",
                    detail: format!(
                        "mode {} ({}) has a {}×{} matrix but basis rank {r}",
                        n,
                        m.name,
                        m.samples(),
                        m.rank()
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Checks factor modes on their own, before there is a basis (a model file streamed as it is computed checks its
/// head with this): unique names, joint modes well formed, each rank in 1 ..= samples, one direction per row of a
/// plain mode, finite matrices. [`TensorTexture::validate`] adds the checks against the basis.
pub fn validate_modes(modes: &[FactorMode]) -> Result<()> {
    crate::mode::check_names(&modes.iter().map(|m| m.name.as_str()).collect::<Vec<_>>())?;
    // Every direction list (a plain mode's, or each merged mode's) has its own name.
    let lists: Vec<&str> = modes.iter().flat_map(|m| m.direction_lists().into_iter().map(|(n, _)| n)).collect();
    crate::mode::check_names(&lists)?;
    for (n, m) in modes.iter().enumerate() {
        check_joint(m)?;
        if m.rank() == 0 || m.rank() > m.samples() {
            return Err(TtError::Shape {
                arg: "modes",
                detail: format!("mode {} ({}) has a {}×{} matrix", n, m.name, m.samples(), m.rank()),
            });
        }
        if !m.is_joint() && m.directions.len() != m.samples() {
            return Err(TtError::Shape {
                arg: "modes",
                detail: format!(
                    "mode {} ({}) has {} directions for {} rows",
                    n,
                    m.name,
                    m.directions.len(),
                    m.samples()
                ),
            });
        }
        if m.u.iter().any(|x| !x.is_finite()) || m.sigma.iter().any(|x| !x.is_finite()) {
            return Err(TtError::NonFinite { arg: "mode matrix", count: 1, first: 0 });
        }
    }
    Ok(())
}

/// A plain mode's name holds no [`crate::mode::JOINT_SEPARATOR`]; a joint mode is named after its merged modes (at
/// least two, each with directions), holds no direction list of its own, and has one row per combination of
/// their samples.
fn check_joint(m: &FactorMode) -> Result<()> {
    use crate::mode::{joint_name, JOINT_SEPARATOR};
    let bad = |detail: String| Err(TtError::Invalid { arg: "modes", detail });
    if !m.is_joint() {
        if m.name.contains(JOINT_SEPARATOR) {
            return bad(format!("mode {:?} is named like a joint mode but merges no modes", m.name));
        }
        return Ok(());
    }
    if m.merges.len() < 2 {
        return bad(format!("joint mode {:?} merges {} mode(s); it needs at least 2", m.name, m.merges.len()));
    }
    if let Some(x) = m.merges.iter().find(|x| x.name.contains(JOINT_SEPARATOR) || x.name.contains(',')) {
        return bad(format!("merged mode name {:?} of {:?} holds a `{JOINT_SEPARATOR}` or `,`", x.name, m.name));
    }
    let names: Vec<&str> = m.merges.iter().map(|x| x.name.as_str()).collect();
    if m.name != joint_name(&names) {
        return bad(format!(
            "joint mode {:?} must be named {:?} after the modes it merges",
            m.name,
            joint_name(&names)
        ));
    }
    if !m.directions.is_empty() {
        return bad(format!(
            "joint mode {:?} holds {} directions of its own (they belong to its merged modes)",
            m.name,
            m.directions.len()
        ));
    }
    let sizes: Vec<usize> = m.merges.iter().map(|x| x.directions.len()).collect();
    let samples = sizes.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    if samples != Some(m.samples()) {
        return Err(TtError::Shape {
            arg: "modes",
            detail: format!(
                "joint mode {:?} has {} rows, but its merged modes' {} directions make {}",
                m.name,
                m.samples(),
                sizes.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(" × "),
                samples.map_or("an overflowing count".into(), |s| s.to_string())
            ),
        });
    }
    Ok(())
}

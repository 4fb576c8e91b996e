//! The TensorTexture model: the basis T (eq. 7), the mode matrices Û_n with their sampled directions, and what is
//! needed to write renders back in the input's encoding.

use std::sync::Arc;

use half::f16;
use nalgebra::DMatrix;

use crate::direction::Direction;
use crate::error::{Result, TtError};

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

/// One factor mode of the model (for the paper: illumination or view).
#[derive(Debug, Clone, PartialEq)]
pub struct FactorMode {
    /// The mode's name: `illum` and `view` for a BTF.
    pub name: String,
    /// The sampled direction of each row of `u` (one per index of this mode in the data tensor).
    pub directions: Vec<Direction>,
    /// The (truncated) mode matrix Û_n, `samples × rank`, with orthonormal columns. Its rows are the
    /// representation vectors of the sampled directions (paper §3).
    pub u: DMatrix<f64>,
    /// All singular values σ_n,k of this mode from the N-mode SVD, descending (not only the kept ones).
    pub sigma: Vec<f64>,
}

impl FactorMode {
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
    /// The factor modes, in data-tensor order (for a BTF: `illum`, then `view`).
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

    /// Checks that every part agrees with every other: texel counts, ranks, direction counts, finiteness.
    pub fn validate(&self) -> Result<()> {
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
        for (n, m) in self.modes.iter().enumerate() {
            if m.rank() != self.basis.ranks()[n] || m.rank() == 0 || m.rank() > m.samples() {
                return Err(TtError::Shape {
                    arg: "modes",
                    detail: format!(
                        "mode {} ({}) has a {}×{} matrix but basis rank {}",
                        n,
                        m.name,
                        m.samples(),
                        m.rank(),
                        self.basis.ranks()[n]
                    ),
                });
            }
            if m.directions.len() != m.samples() {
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
}

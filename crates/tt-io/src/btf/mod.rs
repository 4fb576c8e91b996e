//! Bonn University's binary BTF containers (`.btf`, the UBO2014 database): the header as a typed [`BtfInfo`], and
//! the factorised payload decoded texel block by texel block ([`BtfFile`]), so that a material larger than memory
//! streams into the fit through [`tt_core::source::Source::Blocks`].
//!
//! Read: `!DFMF08FCR` (per-channel factorisation of decorrelated colour, UBO2014), `!FMF12FCER`, `!FMF06FCR` and
//! `!FMF06FC` (one factorisation of all channels). Recognised but refused with [`BtfError::Unsupported`]:
//! `!PVF06FC(R)` and `!BDIF06R2!`. The layout follows the two public readers, cited line by line in
//! [`header`]/[`decode`] as `btflib <file>:<line>` (Bonn's MATLAB `cgbonn/btflib`, `matlab/@btf/private/`) and
//! `btf.hh:<line>` (`zeroeffects/btf`). All values are little-endian.
//!
//! A texel of DFMF is `Σₖ U_c[v·nL + l, k] · SxV_c[y·W + x, k]` per channel c, then the colour model, then the
//! division by cos θ_l when the cosine flag is set. It lands at texel `(y·W + x)·channels + c` under the factor
//! index `[l, v]` of the data tensor (lights first).
//!
//! ```
//! // A file that is not a BTF gets one error naming the file and the field.
//! let p = std::env::temp_dir().join(format!("tt-btf-doc-{}.btf", std::process::id()));
//! std::fs::write(&p, b"!NOTABTF and some bytes").unwrap();
//! let e = tt_io::btf::BtfFile::open(&p).unwrap_err();
//! assert!(e.to_string().contains("signature"));
//! std::fs::remove_file(&p).unwrap();
//! ```

pub mod decode;
pub mod header;

use std::path::{Path, PathBuf};

use tt_core::{Direction, TtError};

pub use decode::{BtfFactors, BtfFile, NonLinear};

/// Everything that can go wrong reading a `.btf` file; each variant names the file and, where it applies, the
/// header or payload field at fault.
#[derive(thiserror::Error, Debug)]
pub enum BtfError {
    /// The file could not be opened, read or memory-mapped.
    #[error("cannot {what} {path:?}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not start with a known Bonn signature.
    #[error("{path:?}: signature {found:?} is not a Bonn BTF signature (known: {known})")]
    Signature {
        /// The file.
        path: PathBuf,
        /// The first bytes of the file, as text.
        found: String,
        /// The known signatures.
        known: String,
    },
    /// A valid field whose value (a format, version, colour model or scalar size) this reader does not support.
    #[error("{path:?}: {field}: {detail}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// The value and what is supported.
        detail: String,
    },
    /// A field that contradicts the file or another field.
    #[error("{path:?}: {field}: {detail}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What is wrong.
        detail: String,
    },
    /// The file ends before a field's bytes.
    #[error("{path:?}: {field} needs bytes {start}..{end} but the file has {len} bytes")]
    Short {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// First byte of the field.
        start: u64,
        /// One past its last byte.
        end: u64,
        /// The file's length.
        len: u64,
    },
    /// A block request outside the data, or a core error.
    #[error("{path:?}: {source}")]
    Core {
        /// The file.
        path: PathBuf,
        /// The core's error.
        source: TtError,
    },
}

/// The payload format, from the signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BtfFormat {
    /// `!DFMF08FCR`: one factorisation per (decorrelated) colour channel.
    Dfmf,
    /// `!FMF12FCER`, `!FMF06FCR`, `!FMF06FC`: one factorisation whose rows interleave the channels.
    Fmf,
}

/// One channel's stored factorisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Components C stored.
    pub components: usize,
    /// Rows of U (`nL·nV` for DFMF, `channels·nL·nV` for FMF, shared by all channels).
    pub rows: usize,
    /// Rows of SxV (`width·height`).
    pub cols: usize,
    /// Bytes per stored scalar: 2 (half), 4 (float) or 8 (double).
    pub scalar_bytes: usize,
}

/// The typed header of a Bonn `.btf` file.
#[derive(Debug, Clone, PartialEq)]
pub struct BtfInfo {
    /// The signature, e.g. `!DFMF08FCR`.
    pub signature: String,
    /// The payload format.
    pub format: BtfFormat,
    /// The meta-data version (1 to 4).
    pub version: u32,
    /// Measurement setup description.
    pub measurement_setup: String,
    /// Image sensor description.
    pub image_sensor: String,
    /// Light source description.
    pub light_source: String,
    /// Pixels per millimetre.
    pub ppmm: f32,
    /// RGB scale factors (stored, not applied, as in btflib).
    pub rgb_scale: [f32; 3],
    /// True when the data holds the cos θ_l factor, which decoding divides out.
    pub cosine_flag: bool,
    /// The measurement XML (empty before version 3).
    pub xml: String,
    /// Channel names (`R`, `G`, `B` before version 4).
    pub channel_names: Vec<String>,
    /// View directions in file order (rows of the view mode), in the project's conventions.
    pub views: Vec<Direction>,
    /// Light directions in file order (rows of the illumination mode).
    pub lights: Vec<Direction>,
    /// Texture width in pixels.
    pub width: usize,
    /// Texture height in pixels.
    pub height: usize,
    /// Local frame rotations stored (read past, not used).
    pub rotations: usize,
    /// DFMF's maximum component count; FMF's first component count.
    pub max_components: usize,
    /// DFMF colour model: 0 RGB, 11 log-Y with U/Y and V/Y (FMF: 0).
    pub colour_model: i32,
    /// FMF dynamic range reduction (non-zero: the data is log(x + ε)); 0 for DFMF.
    pub dynamic_range_reduction: u32,
    /// Per channel: the stored factorisation.
    pub channels: Vec<ChannelInfo>,
    /// Length of the file in bytes.
    pub file_bytes: u64,
}

impl BtfInfo {
    /// Texels per image: `width · height · channels`.
    pub fn texels(&self) -> usize {
        self.width * self.height * self.channel_names.len()
    }

    /// Factor-mode sizes `[lights, views]`.
    pub fn factor_dims(&self) -> [usize; 2] {
        [self.lights.len(), self.views.len()]
    }

    /// Bytes of the whole decoded data tensor as f32.
    pub fn decoded_bytes(&self) -> u64 {
        self.texels() as u64 * (self.lights.len() * self.views.len()) as u64 * 4
    }

    /// The model format for a fit of this file: float samples, not linearised.
    pub fn image_format(&self) -> tt_core::ImageFormat {
        tt_core::ImageFormat {
            width: self.width,
            height: self.height,
            channels: self.channel_names.len(),
            encoding: tt_core::ValueEncoding::Float,
            linearized: false,
        }
    }
}

/// True when `path` has the `.btf` extension (any case) and is not a folder: such paths go to this reader, whose
/// errors then name the file (missing, unreadable or malformed).
pub fn is_btf(path: &Path) -> bool {
    !path.is_dir() && path.extension().is_some_and(|e| e.eq_ignore_ascii_case("btf"))
}

/// A few lines describing the file for `tt info`.
pub fn describe(info: &BtfInfo, path: &Path) -> String {
    let mut s = String::new();
    let scal = |b: usize| match b {
        2 => "half",
        4 => "float",
        _ => "double",
    };
    let colour = match (info.format, info.colour_model) {
        (BtfFormat::Fmf, _) => {
            if info.dynamic_range_reduction != 0 {
                "RGB, log dynamic range".to_string()
            } else {
                "RGB".to_string()
            }
        }
        (_, 0) => "0 (RGB)".to_string(),
        (_, 11) => "11 (log Y, U/Y, V/Y)".to_string(),
        (_, m) => m.to_string(),
    };
    let range = |d: &[Direction], what: &str| {
        let max = d.iter().map(|x| x.theta_deg()).fold(0.0, f64::max);
        format!("{} {what} (θ up to {max:.1}°)", d.len())
    };
    s += &format!("{}\n", path.display());
    s += &format!(
        "  signature     {} (meta-data version {}), {:.2} MB\n",
        info.signature,
        info.version,
        info.file_bytes as f64 / 1e6
    );
    s += &format!("  setup         {} / {} / {}\n", info.measurement_setup, info.image_sensor, info.light_source);
    s += &format!("  directions    {} × {}\n", range(&info.views, "views"), range(&info.lights, "lights"));
    s += &format!(
        "  texture       {}×{}, {} channel(s) [{}], {:.3} px/mm\n",
        info.width,
        info.height,
        info.channel_names.len(),
        info.channel_names.join(", "),
        info.ppmm
    );
    let comps: Vec<String> =
        info.channels.iter().map(|c| format!("{} ({})", c.components, scal(c.scalar_bytes))).collect();
    s += &format!("  components    {} per channel, colour model {colour}\n", comps.join(", "));
    s += &format!("  cosine flag   {}\n", if info.cosine_flag { "set (divided out when decoding)" } else { "not set" });
    s += &format!(
        "  decoded       {} images × {} texels = {:.2} GB as f32\n",
        info.lights.len() * info.views.len(),
        info.texels(),
        info.decoded_bytes() as f64 / 1e9
    );
    s
}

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
mod error;
pub mod header;
mod info;

use std::path::Path;

pub use decode::{BtfFactors, BtfFile, NonLinear};
pub use error::BtfError;
pub use info::{describe, BtfFormat, BtfInfo, ChannelInfo};

/// True when `path` has the `.btf` extension (any case) and is not a folder: such paths go to this reader, whose
/// errors then name the file (missing, unreadable or malformed).
pub fn is_btf(path: &Path) -> bool {
    !path.is_dir() && path.extension().is_some_and(|e| e.eq_ignore_ascii_case("btf"))
}

//! The typed header of a `.btf` file ([`BtfInfo`]) and its description for `tt info`.

use std::path::Path;

use tt_core::Direction;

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

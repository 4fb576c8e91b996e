//! `tt synth PRESET OUT`: write a synthetic BTF image set.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use tt_io::write::{ExrCompression, ImageFileFormat};
use tt_report::synth::{synth_set, DirectionSet, SynthJob};
use tt_synth::{Naming, Preset};

use super::job_error::job_error;
use crate::progress::Bars;

/// The surface preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    /// Overlapping embossed metal coins on a basket-weave of threads.
    Coins,
    /// An ear of corn: rows of glossy kernels over a dark cob.
    Corn,
    /// Glossy lacquered tiles in dark glaze colours, with sharp white highlights, in thin dark grout.
    Lacquer,
}

/// `--format`: the image format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// 8-bit PNG (tone-mapped, sRGB-encoded).
    Png,
    /// 16-bit PNG (tone-mapped, sRGB-encoded).
    Png16,
    /// OpenEXR: linear radiance, unclipped, half float (compression: --exr-compression).
    Exr,
    /// 8-bit JPEG, quality 95.
    #[value(alias = "jpeg")]
    Jpg,
}

/// `--exr-compression`: the OpenEXR block compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExrCompressionArg {
    /// PIZ (wavelet + Huffman), as renderers and UTIA write.
    Piz,
    /// ZIP (deflate, 16-line blocks).
    Zip,
    /// Uncompressed.
    None,
}

impl From<ExrCompressionArg> for ExrCompression {
    fn from(c: ExrCompressionArg) -> Self {
        match c {
            ExrCompressionArg::Piz => ExrCompression::Piz,
            ExrCompressionArg::Zip => ExrCompression::Zip,
            ExrCompressionArg::None => ExrCompression::None,
        }
    }
}

/// `--naming`: the file naming.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NamingArg {
    /// Per-view folders, spaces (as the Bonn BTF database).
    Ubo,
    /// Underscores (as the UTIA BTF database).
    Utia,
    /// Numbered files; the angles are in the manifest only.
    Plain,
}

/// `--directions`: a built-in set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DirectionPreset {
    /// The paper's 37 views × 21 lights.
    Paper,
    /// 81 × 81, as the Bonn BTF database.
    Bonn,
}

/// A built-in direction set by name, else a file of directions.
fn parse_directions(s: &str) -> Result<DirectionSet, String> {
    Ok(match DirectionPreset::from_str(s, true) {
        Ok(DirectionPreset::Paper) => DirectionSet::Paper,
        Ok(DirectionPreset::Bonn) => DirectionSet::Bonn,
        Err(_) => DirectionSet::File(PathBuf::from(s)),
    })
}

/// `tt synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Surface preset.
    #[arg(value_enum, ignore_case = true)]
    pub preset: PresetArg,
    /// Output folder (created if missing).
    pub out: PathBuf,
    /// Texels per side.
    #[arg(long, default_value_t = 128)]
    pub res: usize,
    /// Direction set: paper (37 views × 21 lights), bonn (81 × 81), or a FILE of `view θ φ` / `light θ φ` lines.
    #[arg(long, default_value = "paper", value_parser = parse_directions, value_name = "paper|bonn|FILE")]
    pub directions: DirectionSet,
    /// Image format: png, png16 or jpg (tone-mapped, sRGB-encoded), or exr (linear radiance, unclipped, half float).
    #[arg(long, value_enum, ignore_case = true, default_value = "png")]
    pub format: FormatArg,
    /// Compression of --format exr.
    #[arg(long, value_enum, ignore_case = true, default_value = "piz")]
    pub exr_compression: ExrCompressionArg,
    /// File naming: ubo (per-view folders, spaces), utia (underscores) or plain (manifest only).
    #[arg(long, value_enum, ignore_case = true, default_value = "ubo")]
    pub naming: NamingArg,
    /// Do not write manifest.csv (the names then carry the angles).
    #[arg(long)]
    pub no_manifest: bool,
    /// Also write N held-out (view, light) pairs at novel directions into `<OUT>-heldout/`.
    #[arg(long, default_value_t = 0)]
    pub heldout: usize,
    /// Seed of the procedural layout.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// Checks the arguments, writes the set, and says where.
pub fn run(a: &SynthArgs, bars: &Bars) -> Result<()> {
    let naming = match a.naming {
        NamingArg::Ubo => Naming::Ubo,
        NamingArg::Utia => Naming::Utia,
        NamingArg::Plain => Naming::Plain,
    };
    if naming == Naming::Plain && a.no_manifest {
        bail!("plain names carry no angles, so they need the manifest (--naming plain with --no-manifest)");
    }
    let job = SynthJob {
        preset: match a.preset {
            PresetArg::Coins => Preset::Coins,
            PresetArg::Corn => Preset::Corn,
            PresetArg::Lacquer => Preset::Lacquer,
        },
        out: a.out.clone(),
        res: a.res,
        directions: a.directions.clone(),
        format: match a.format {
            FormatArg::Png => ImageFileFormat::Png8,
            FormatArg::Png16 => ImageFileFormat::Png16,
            FormatArg::Exr => ImageFileFormat::ExrHalf { compression: a.exr_compression.into() },
            FormatArg::Jpg => ImageFileFormat::Jpeg { quality: 95 },
        },
        naming,
        manifest: !a.no_manifest,
        heldout: a.heldout,
        seed: a.seed,
    };
    let s = synth_set(&job, bars).map_err(job_error)?;
    crate::present::synth(&s);
    Ok(())
}

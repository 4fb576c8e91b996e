//! `tt render MODEL --view θ,φ --light θ,φ -o IMAGE`: render a model on a plane (eq. 8) or a surface (eq. 9).

use std::path::PathBuf;
use tt_io::budget::MemoryBudget;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use tt_core::Direction;
use tt_io::write::ImageFileFormat;
use tt_render::Surface;
use tt_report::render::{render_files, Orbit, RenderJob};

use super::args::{check_output_parent, direction, parse_angles, parse_size};
use super::job_error::job_error;
use super::options::{interp, InterpArg};
use crate::progress::Bars;

/// `--surface`: what to render onto.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SurfaceArg {
    /// The square [−1, 1]² in the z = 0 plane.
    #[value(alias = "flat")]
    Plane,
    /// The unit sphere, poles on the world y axis.
    Sphere,
    /// The unit-radius open tube along the world y axis.
    Cylinder,
}

impl From<SurfaceArg> for Surface {
    fn from(s: SurfaceArg) -> Self {
        match s {
            SurfaceArg::Plane => Surface::Plane,
            SurfaceArg::Sphere => Surface::Sphere,
            SurfaceArg::Cylinder => Surface::Cylinder,
        }
    }
}

/// `tt render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Model file.
    pub model: PathBuf,
    /// View direction θ,φ in degrees (world space for curved surfaces).
    #[arg(long, value_parser = parse_angles, allow_hyphen_values = true)]
    pub view: (f64, f64),
    /// Light direction θ,φ in degrees (world space for curved surfaces).
    #[arg(long, value_parser = parse_angles, allow_hyphen_values = true)]
    pub light: (f64, f64),
    /// Output image: .png (8 or 16 bit, in the model's encoding) or .exr (float).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Render onto a surface seen by an orthographic camera; without it, the texture itself is rendered (eq. 8).
    #[arg(long, value_enum, ignore_case = true)]
    pub surface: Option<SurfaceArg>,
    /// Output size WxH for surface renders.
    #[arg(long, value_parser = parse_size, default_value = "256x256")]
    pub size: (usize, usize),
    /// Texture repeats over the surface.
    #[arg(long, default_value_t = 1.0)]
    pub tile: f64,
    /// Interpolation at novel directions: auto (default: the one of the separable blends and halfvector with the
    /// least cross-validation error on the model's own reconstructions), halfvector (joint over sampled (view,
    /// light) pairs in half-vector space), barycentric (the paper's), natural, tps (thin-plate spline),
    /// tps-positive.
    #[arg(long, value_enum, ignore_case = true)]
    pub interp: Option<InterpArg>,
    /// Write N frames with the light orbiting in φ (at the --light θ), plus an animated GIF.
    #[arg(long, conflicts_with = "orbit_view")]
    pub orbit_light: Option<usize>,
    /// Write N frames with the view orbiting in φ (at the --view θ), plus an animated GIF.
    #[arg(long)]
    pub orbit_view: Option<usize>,
    /// PNG bit depth (default: 16 for 16-bit models, else 8).
    #[arg(long)]
    pub bits: Option<u8>,
    /// Exposure in stops for PNG/JPEG (and orbit GIF) output of a float (HDR, e.g. EXR-fitted) model: each linear
    /// value is multiplied by 2^EV, then clamped to [0, 1], then sRGB-encoded. Default 0. EXR output is always
    /// the linear, unclipped render.
    #[arg(long, allow_hyphen_values = true)]
    pub exposure: Option<f64>,
}

/// Checks the arguments, renders, and prints the written files.
pub fn run(a: &RenderArgs, bars: &Bars, memory: MemoryBudget) -> Result<()> {
    check_output_parent(&a.output, "-o")?;
    if !(a.tile.is_finite() && a.tile > 0.0) {
        bail!("must be a positive number (--tile {})", a.tile);
    }
    let view = direction("--view", a.view)?;
    let surface = a.surface.map(Surface::from);
    let light = if surface.is_some() {
        // A world-space light may lie below the horizon of part of the object; any finite angles are fine.
        Direction::new_unchecked(a.light.0.to_radians(), a.light.1.to_radians())
    } else {
        direction("--light", a.light)?
    };
    let format = ImageFileFormat::from_path(&a.output)
        .ok_or_else(|| anyhow::anyhow!("unknown output format, use .png, .exr or .jpg (-o {})", a.output.display()))?;
    match (format, a.bits) {
        (ImageFileFormat::Png8, Some(b)) if b != 8 && b != 16 => bail!("PNG bit depth must be 8 or 16 (--bits {b})"),
        _ => {}
    }
    let orbit = match (a.orbit_light, a.orbit_view) {
        (Some(0), _) | (_, Some(0)) => bail!("an orbit needs at least 1 frame (--orbit-light/--orbit-view 0)"),
        (Some(n), _) => Some(Orbit::Light(n)),
        (None, Some(n)) => Some(Orbit::View(n)),
        (None, None) => None,
    };
    let job = RenderJob {
        model: a.model.clone(),
        view,
        light,
        output: a.output.clone(),
        format,
        bits: a.bits,
        surface,
        size: a.size,
        tile: a.tile,
        interp: interp(a.interp),
        orbit,
        exposure: a.exposure,
        memory,
    };
    let written = render_files(&job, bars).map_err(job_error)?;
    crate::present::files(&written);
    Ok(())
}

//! Rendering a model to image files: one frame, or an orbit of frames plus an animated GIF; the texture itself
//! (eq. 8) or a surface seen by an orthographic camera (eq. 9).

use std::path::{Path, PathBuf};
use tt_io::budget::MemoryBudget;

use tt_core::{Direction, TensorTexture, ValueEncoding};
use tt_io::model_file::load_model_within;
use tt_io::write::{write_gif, write_image, ImageFileFormat};
use tt_render::{Interp, Renderer, Surface, SurfaceRender};

use crate::error::{ReportError, Result};
use crate::progress::Progress;
use crate::stored::to_stored_pixels;

/// Which direction an orbit turns in φ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orbit {
    /// The light orbits, at the light's θ.
    Light(usize),
    /// The view orbits, at the view's θ.
    View(usize),
}

/// `render_files`' options.
#[derive(Debug, Clone)]
pub struct RenderJob {
    /// The model file.
    pub model: PathBuf,
    /// View direction (world space for surfaces).
    pub view: Direction,
    /// Light direction (world space for surfaces).
    pub light: Direction,
    /// Output image path; orbit frames go beside it as `STEM_000.EXT`, the GIF as `STEM.gif`.
    pub output: PathBuf,
    /// The file format (for PNG, the depth is settled by [`png_depth`] from the model).
    pub format: ImageFileFormat,
    /// PNG bit depth asked for (8 or 16); `None` follows the model's encoding.
    pub bits: Option<u8>,
    /// A surface to render onto; `None` renders the texture itself.
    pub surface: Option<Surface>,
    /// Output width and height for surface renders.
    pub size: (usize, usize),
    /// Texture repeats over the surface.
    pub tile: f64,
    /// Hemisphere interpolation.
    pub interp: Interp,
    /// An orbit of frames; one frame writes a single image, as without an orbit.
    pub orbit: Option<Orbit>,
    /// Exposure in stops for the display files (PNG, JPEG, GIF) of a float model (see [`expose`]; `None` is 0).
    /// EXR output is always the linear, unclipped render, so an exposure for it, or for an 8/16-bit model, is an
    /// error.
    pub exposure: Option<f64>,
    /// The memory budget (`tt --memory`): a mapped basis larger than half of it has its pages dropped window by
    /// window as it is rendered.
    pub memory: MemoryBudget,
}

/// One rendered frame in the model's stored encoding.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels (alpha last for surface renders).
    pub channels: usize,
    /// The values, row 0 at the top.
    pub data: Vec<f32>,
}

/// The PNG depth for a model: 16 bits when asked or when the model is 16-bit and nothing is asked, else 8.
/// Other formats pass through.
pub fn png_depth(format: ImageFileFormat, model: &TensorTexture, bits: Option<u8>) -> ImageFileFormat {
    match (format, bits) {
        (ImageFileFormat::Png8, Some(16)) => ImageFileFormat::Png16,
        (ImageFileFormat::Png8, None) if model.format.encoding == ValueEncoding::Unorm16 => ImageFileFormat::Png16,
        (f, _) => f,
    }
}

/// Renders one frame: the texture itself (eq. 8) or a surface (eq. 9), re-encoded to the model's stored encoding.
pub fn render_frame(
    r: &Renderer<'_>,
    surface: Option<Surface>,
    view: Direction,
    light: Direction,
    size: (usize, usize),
    tile: f64,
    interp: Interp,
) -> Result<Frame> {
    let model = r.model();
    let mut f = match surface {
        None => {
            let data = r.render_plane(view, light)?;
            Frame { width: model.format.width, height: model.format.height, channels: model.format.channels, data }
        }
        Some(s) => {
            let opts = SurfaceRender { surface: s, view, light, width: size.0, height: size.1, tile, interp };
            let img = r.render_surface(&opts)?;
            Frame { width: img.width, height: img.height, channels: img.channels, data: img.data }
        }
    };
    to_stored_pixels(model, &mut f.data, f.channels, surface.is_some());
    Ok(f)
}

/// The display tone curve of a float (linear HDR) frame: colour × 2^EV, clamped to [0, 1], then sRGB-encoded
/// (IEC 61966-2-1); alpha is left as it is.
pub fn expose(f: &Frame, ev: f64, has_alpha: bool) -> Frame {
    let colour = if has_alpha { f.channels - 1 } else { f.channels };
    let gain = 2f64.powf(ev) as f32;
    let mut data = f.data.clone();
    for px in data.chunks_mut(f.channels) {
        for v in &mut px[..colour] {
            *v = tt_io::srgb::encode((*v * gain).clamp(0.0, 1.0));
        }
    }
    Frame { width: f.width, height: f.height, channels: f.channels, data }
}

/// A frame as RGB(A) for a GIF: grey expanded to RGB, colour clamped to [0, 1], alpha kept when `has_alpha`.
/// Returns the values and their channel count.
pub fn gif_frame(f: &Frame, has_alpha: bool) -> (Vec<f32>, usize) {
    let colour = if has_alpha { f.channels - 1 } else { f.channels };
    let oc = if has_alpha { 4 } else { 3 };
    let mut out = Vec::with_capacity(f.width * f.height * oc);
    for px in f.data.chunks(f.channels) {
        for k in 0..3 {
            out.push(px[if colour == 1 { 0 } else { k.min(colour - 1) }].clamp(0.0, 1.0));
        }
        if has_alpha {
            out.push(px[f.channels - 1]);
        }
    }
    (out, oc)
}

/// The path of orbit frame `k`: `STEM_kkk.EXT` beside `out`.
pub fn frame_path(out: &Path, k: usize) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "frame".into());
    let ext = out.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "png".into());
    out.with_file_name(format!("{stem}_{k:03}.{ext}"))
}

/// Loads the model and writes the job's image(s); returns the written files (frames first, then the GIF).
pub fn render_files(job: &RenderJob, progress: &dyn Progress) -> Result<Vec<PathBuf>> {
    let lm = load_model_within(&job.model, &job.memory)?;
    let model = &lm.model;
    let format = png_depth(job.format, model, job.bits);
    let r = releasing(Renderer::new(model, job.interp)?, &lm, &job.memory);
    let (view, light) = (job.view, job.light);
    let frames: Vec<(Direction, Direction)> = match job.orbit {
        Some(Orbit::Light(n)) => tt_render::orbit(light, n).into_iter().map(|l| (view, l)).collect(),
        Some(Orbit::View(n)) => tt_render::orbit(view, n).into_iter().map(|v| (v, light)).collect(),
        None => vec![(view, light)],
    };
    let frame = |v, l| render_frame(&r, job.surface, v, l, job.size, job.tile, job.interp);
    // A float model is linear: its display files (all but EXR) get the exposure and the sRGB tone curve.
    let hdr = model.format.encoding == ValueEncoding::Float;
    let exr_out = matches!(format, ImageFileFormat::Exr | ImageFileFormat::ExrHalf { .. });
    if let Some(ev) = job.exposure {
        let detail = if !ev.is_finite() {
            Some(format!("must be a finite number of stops (--exposure {ev})"))
        } else if !hdr {
            Some("the model holds display-encoded 8/16-bit values; exposure applies to float (HDR) models".into())
        } else if exr_out && job.orbit.is_none() {
            Some("EXR output is the linear, unclipped render; exposure applies to PNG/JPEG output".into())
        } else {
            None
        };
        if let Some(detail) = detail {
            return Err(ReportError::Exposure { detail });
        }
    }
    let ev = job.exposure.unwrap_or(0.0);
    let display = |f: Frame| if hdr { expose(&f, ev, job.surface.is_some()) } else { f };
    if frames.len() == 1 {
        let f = frame(view, light)?;
        let f = if exr_out { f } else { display(f) };
        write_image(&job.output, f.width, f.height, f.channels, &f.data, format)?;
        return Ok(vec![job.output.clone()]);
    }
    progress.begin("frames", Some(frames.len()));
    let result = (|| -> Result<Vec<PathBuf>> {
        let mut written = Vec::with_capacity(frames.len() + 1);
        let mut gif = Vec::with_capacity(frames.len());
        let mut dims = (0, 0, 0);
        for (k, &(v, l)) in frames.iter().enumerate() {
            let f = frame(v, l)?;
            let path = frame_path(&job.output, k);
            let shown = display(f.clone());
            let file = if exr_out { &f } else { &shown };
            write_image(&path, file.width, file.height, file.channels, &file.data, format)?;
            written.push(path);
            let (g, c) = gif_frame(&shown, job.surface.is_some());
            dims = (f.width, f.height, c);
            gif.push(g);
            progress.count(k + 1, frames.len());
        }
        let gif_path = job.output.with_extension("gif");
        write_gif(&gif_path, dims.0, dims.1, &gif, dims.2, 80)?;
        written.push(gif_path);
        Ok(written)
    })();
    progress.end();
    result
}

/// `r` rendering window by window and dropping each window's mapped pages after it, when the loaded model's basis
/// is mapped and larger than half the memory budget (mapped pages count in the process's memory); else `r` as it
/// is (a basis that fits keeps its pages, so repeated renders do not read it again).
pub(crate) fn releasing<'a>(
    r: Renderer<'a>,
    lm: &tt_io::model_file::LoadedModel,
    budget: &MemoryBudget,
) -> Renderer<'a> {
    let budget = budget.bytes();
    match &lm.pages {
        Some(p) if lm.model.basis.size_bytes() as u64 > budget / 2 => {
            let p = p.clone();
            r.with_window_release(std::sync::Arc::new(move |t0, t1| p.release(t0, t1)))
        }
        _ => r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_frames_are_numbered_beside_the_output() {
        assert_eq!(frame_path(Path::new("out/orbit.png"), 7), PathBuf::from("out/orbit_007.png"));
        assert_eq!(frame_path(Path::new("o.exr"), 12), PathBuf::from("o_012.exr"));
    }

    #[test]
    fn exposure_scales_clamps_then_encodes_and_keeps_alpha() {
        let f = Frame { width: 2, height: 1, channels: 2, data: vec![0.25, 0.5, 3.0, 1.0] };
        let e = expose(&f, 1.0, true);
        // 0.25 × 2 = 0.5 → sRGB 0.7354; 3 × 2 clamps to 1; alpha untouched.
        assert!((e.data[0] - 0.735_357).abs() < 1e-5, "{}", e.data[0]);
        assert_eq!((e.data[1], e.data[3]), (0.5, 1.0));
        assert!((e.data[2] - 1.0).abs() < 1e-6, "{}", e.data[2]);
        let e = expose(&f, -2.0, false);
        assert!((e.data[1] - tt_io::srgb::encode(0.125)).abs() < 1e-7);
    }

    #[test]
    fn gif_frames_expand_grey_and_keep_alpha() {
        let f = Frame { width: 2, height: 1, channels: 2, data: vec![0.25, 1.0, 1.5, 0.0] };
        let (g, c) = gif_frame(&f, true);
        assert_eq!(c, 4);
        assert_eq!(g, vec![0.25, 0.25, 0.25, 1.0, 1.0, 1.0, 1.0, 0.0]);
        let f = Frame { width: 1, height: 1, channels: 3, data: vec![0.1, 0.2, 0.3] };
        assert_eq!(gif_frame(&f, false), (vec![0.1, 0.2, 0.3], 3));
    }
}

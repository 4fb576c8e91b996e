//! The image writers: PNG 8/16-bit, JPEG, OpenEXR and animated GIF, each written through [`super::write_atomic`].

use std::path::Path;

use super::atomic::write_atomic;
use super::error::WriteError;

/// The file format of an image output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFileFormat {
    /// PNG, 8 bits per channel (values in [0, 1] scaled by 255).
    Png8,
    /// PNG, 16 bits per channel (values in [0, 1] scaled by 65535).
    Png16,
    /// Baseline JPEG with the given quality (1–100); alpha is dropped.
    Jpeg {
        /// Encoder quality, 1–100.
        quality: u8,
    },
    /// OpenEXR with 32-bit float channels, values written as is, compressed losslessly (RLE or ZIP, per block).
    Exr,
    /// OpenEXR with 16-bit half-float channels (values rounded to the nearest half, unclipped), the way renderers
    /// and BTF archives such as UTIA store linear radiance.
    ExrHalf {
        /// The block compression.
        compression: ExrCompression,
    },
}

/// The lossless block compression of an OpenEXR file written as [`ImageFileFormat::ExrHalf`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExrCompression {
    /// PIZ (wavelet + Huffman, 32-line blocks): what renderers and UTIA write by default.
    #[default]
    Piz,
    /// ZIP (deflate, 16-line blocks).
    Zip,
    /// Uncompressed.
    None,
}

impl std::str::FromStr for ExrCompression {
    type Err = String;
    /// `piz`, `zip` or `none` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "piz" => Ok(Self::Piz),
            "zip" => Ok(Self::Zip),
            "none" => Ok(Self::None),
            _ => Err(format!("unknown EXR compression {s:?} (expected piz, zip or none)")),
        }
    }
}

impl ImageFileFormat {
    /// Guesses the format from the file extension (case-insensitive): `.png` → [`ImageFileFormat::Png8`],
    /// `.jpg`/`.jpeg` → [`ImageFileFormat::Jpeg`] with quality 95, `.exr` → [`ImageFileFormat::Exr`].
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "png" => Some(Self::Png8),
            "jpg" | "jpeg" => Some(Self::Jpeg { quality: 95 }),
            "exr" => Some(Self::Exr),
            _ => None,
        }
    }

    /// The conventional file extension (without the dot).
    pub fn extension(self) -> &'static str {
        match self {
            Self::Png8 | Self::Png16 => "png",
            Self::Jpeg { .. } => "jpg",
            Self::Exr | Self::ExrHalf { .. } => "exr",
        }
    }
}

pub use crate::srgb::{decode as srgb_decode, encode as srgb_encode};

fn to_u8(v: f32) -> u8 {
    // NaN clamps to 0 through the saturating cast.
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn to_u16(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0).round() as u16
}

fn check_shape(
    path: &Path,
    width: usize,
    height: usize,
    channels: usize,
    len: usize,
) -> Result<(u32, u32), WriteError> {
    if !(1..=4).contains(&channels) {
        return Err(WriteError::shape(path, format!("{channels} channels (must be 1, 2, 3 or 4)")));
    }
    if width == 0 || height == 0 {
        return Err(WriteError::shape(path, format!("empty image {width}×{height}")));
    }
    let need = width.checked_mul(height).and_then(|p| p.checked_mul(channels));
    if need != Some(len) {
        return Err(WriteError::shape(
            path,
            format!("{len} values given, a {width}×{height} image with {channels} channels needs {need:?}"),
        ));
    }
    let w = u32::try_from(width).map_err(|_| WriteError::shape(path, format!("width {width} is too large")))?;
    let h = u32::try_from(height).map_err(|_| WriteError::shape(path, format!("height {height} is too large")))?;
    Ok((w, h))
}

/// Writes an image (values interleaved row-major, row 0 at the top) atomically in the given format.
///
/// For PNG and JPEG the values are clamped to [0, 1] and rounded (`(v·255).round()`, or `·65535` for 16-bit);
/// JPEG drops the alpha channel. EXR stores the values unclipped (channels `Y`, `Y,A`, `R,G,B` or `R,G,B,A`): as
/// 32-bit floats ([`ImageFileFormat::Exr`]) or rounded to half floats ([`ImageFileFormat::ExrHalf`]).
pub fn write_image(
    path: &Path,
    width: usize,
    height: usize,
    channels: usize,
    values: &[f32],
    format: ImageFileFormat,
) -> Result<(), WriteError> {
    use image::ImageEncoder;
    let (w, h) = check_shape(path, width, height, channels, values.len())?;
    let color8 = match channels {
        1 => image::ExtendedColorType::L8,
        2 => image::ExtendedColorType::La8,
        3 => image::ExtendedColorType::Rgb8,
        _ => image::ExtendedColorType::Rgba8,
    };
    match format {
        ImageFileFormat::Png8 => {
            let bytes: Vec<u8> = values.iter().map(|&v| to_u8(v)).collect();
            write_atomic(path, |out| {
                image::codecs::png::PngEncoder::new(out)
                    .write_image(&bytes, w, h, color8)
                    .map_err(|e| WriteError::encode(path, e))
            })
        }
        ImageFileFormat::Png16 => {
            let color = match channels {
                1 => image::ExtendedColorType::L16,
                2 => image::ExtendedColorType::La16,
                3 => image::ExtendedColorType::Rgb16,
                _ => image::ExtendedColorType::Rgba16,
            };
            // The encoder takes native-endian samples and reorders them for PNG.
            let bytes: Vec<u8> = values.iter().flat_map(|&v| to_u16(v).to_ne_bytes()).collect();
            write_atomic(path, |out| {
                image::codecs::png::PngEncoder::new(out)
                    .write_image(&bytes, w, h, color)
                    .map_err(|e| WriteError::encode(path, e))
            })
        }
        ImageFileFormat::Jpeg { quality } => {
            let (bytes, color): (Vec<u8>, _) = match channels {
                1 => (values.iter().map(|&v| to_u8(v)).collect(), image::ExtendedColorType::L8),
                2 => (values.chunks_exact(2).map(|p| to_u8(p[0])).collect(), image::ExtendedColorType::L8),
                3 => (values.iter().map(|&v| to_u8(v)).collect(), image::ExtendedColorType::Rgb8),
                _ => (
                    values.chunks_exact(4).flat_map(|p| [to_u8(p[0]), to_u8(p[1]), to_u8(p[2])]).collect(),
                    image::ExtendedColorType::Rgb8,
                ),
            };
            let quality = quality.clamp(1, 100);
            write_atomic(path, |out| {
                image::codecs::jpeg::JpegEncoder::new_with_quality(out, quality)
                    .write_image(&bytes, w, h, color)
                    .map_err(|e| WriteError::encode(path, e))
            })
        }
        ImageFileFormat::Exr => write_exr(path, width, height, channels, values, None),
        ImageFileFormat::ExrHalf { compression } => write_exr(path, width, height, channels, values, Some(compression)),
    }
}

/// Writes an OpenEXR file: 32-bit floats with the crate's small lossless encoding (`half: None`), or half floats
/// with the given compression in scan-line blocks.
fn write_exr(
    path: &Path,
    width: usize,
    height: usize,
    channels: usize,
    values: &[f32],
    half: Option<ExrCompression>,
) -> Result<(), WriteError> {
    use exr::prelude::*;
    let names: &[&str] = match channels {
        1 => &["Y"],
        2 => &["Y", "A"],
        3 => &["R", "G", "B"],
        _ => &["R", "G", "B", "A"],
    };
    let list: Vec<AnyChannel<FlatSamples>> = names
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let samples = values.iter().skip(c).step_by(channels).copied();
            let samples = match half {
                None => FlatSamples::F32(samples.collect()),
                Some(_) => FlatSamples::F16(samples.map(f16::from_f32).collect()),
            };
            AnyChannel::new(*name, samples)
        })
        .collect();
    let encoding = match half {
        None => Encoding::SMALL_LOSSLESS,
        Some(c) => Encoding {
            compression: match c {
                ExrCompression::Piz => Compression::PIZ,
                ExrCompression::Zip => Compression::ZIP16,
                ExrCompression::None => Compression::Uncompressed,
            },
            blocks: Blocks::ScanLines,
            line_order: LineOrder::Increasing,
        },
    };
    let layer = Layer::new((width, height), LayerAttributes::default(), encoding, AnyChannels::sort(list.into()));
    let image = Image::from_layer(layer);
    write_atomic(path, |out| image.write().to_buffered(out).map_err(|e| WriteError::encode(path, e)))
}

/// Writes an animated GIF that loops forever. Each frame holds `width·height·channels` values in [0, 1]
/// (`channels` 3 = RGB or 4 = RGBA), row 0 at the top; every frame is shown for `delay_ms` milliseconds.
pub fn write_gif(
    path: &Path,
    width: usize,
    height: usize,
    frames: &[Vec<f32>],
    channels: usize,
    delay_ms: u32,
) -> Result<(), WriteError> {
    use image::codecs::gif::{GifEncoder, Repeat};
    if channels != 3 && channels != 4 {
        return Err(WriteError::shape(path, format!("{channels} channels (a GIF frame must be RGB or RGBA)")));
    }
    if frames.is_empty() {
        return Err(WriteError::shape(path, "no frames to write".into()));
    }
    let mut images = Vec::with_capacity(frames.len());
    for (k, frame) in frames.iter().enumerate() {
        let (w, h) = check_shape(path, width, height, channels, frame.len())
            .map_err(|e| WriteError::shape(path, format!("frame {k}: {e}")))?;
        let rgba: Vec<u8> = frame
            .chunks_exact(channels)
            .flat_map(|p| [to_u8(p[0]), to_u8(p[1]), to_u8(p[2]), if channels == 4 { to_u8(p[3]) } else { 255 }])
            .collect();
        let buf = image::RgbaImage::from_raw(w, h, rgba)
            .ok_or_else(|| WriteError::shape(path, format!("frame {k}: buffer size mismatch")))?;
        let delay = image::Delay::from_numer_denom_ms(delay_ms, 1);
        images.push(image::Frame::from_parts(buf, 0, 0, delay));
    }
    write_atomic(path, |out| {
        // Speed 10: a good palette at a fraction of the default (speed 1) cost.
        let mut enc = GifEncoder::new_with_speed(out, 10);
        enc.set_repeat(Repeat::Infinite).map_err(|e| WriteError::encode(path, e))?;
        enc.encode_frames(images).map_err(|e| WriteError::encode(path, e))?;
        // Dropping the encoder writes the GIF trailer before the file is flushed.
        drop(enc);
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use std::fs::File;

    use super::*;

    fn ramp(w: usize, h: usize, c: usize) -> Vec<f32> {
        (0..w * h * c).map(|i| ((i * 37) % 256) as f32 / 255.0).collect()
    }

    #[test]
    fn png8_round_trip_all_channel_counts() {
        let dir = tempfile::tempdir().unwrap();
        for c in 1..=4 {
            let (w, h) = (7, 5);
            let v = ramp(w, h, c);
            let p = dir.path().join(format!("a{c}.png"));
            write_image(&p, w, h, c, &v, ImageFileFormat::Png8).unwrap();
            let img = image::open(&p).unwrap();
            assert_eq!((img.width(), img.height()), (7, 5));
            assert_eq!(usize::from(img.color().channel_count()), c);
            let bytes = img.into_bytes();
            let expect: Vec<u8> = v.iter().map(|&x| (x * 255.0).round() as u8).collect();
            assert_eq!(bytes, expect);
        }
    }

    #[test]
    fn png_clamps_and_rounds() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        write_image(&p, 4, 1, 1, &[-0.5, 1.5, 0.5, f32::NAN], ImageFileFormat::Png8).unwrap();
        assert_eq!(image::open(&p).unwrap().into_luma8().into_raw(), vec![0, 255, 128, 0]);
    }

    #[test]
    fn png16_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (6, 4);
        let v: Vec<f32> = (0..w * h * 3).map(|i| i as f32 / (w * h * 3) as f32).collect();
        let p = dir.path().join("b.png");
        write_image(&p, w, h, 3, &v, ImageFileFormat::Png16).unwrap();
        let img = image::open(&p).unwrap().into_rgb16();
        let got = img.into_raw();
        for (g, x) in got.iter().zip(&v) {
            assert_eq!(*g, (x * 65535.0).round() as u16);
        }
    }

    #[test]
    fn exr_round_trip() {
        use exr::prelude::*;
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (5, 3);
        let v: Vec<f32> = (0..w * h * 3).map(|i| i as f32 * 0.25 - 3.0).collect();
        let p = dir.path().join("e.exr");
        write_image(&p, w, h, 3, &v, ImageFileFormat::Exr).unwrap();
        let img = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_file(&p)
            .unwrap();
        let layer = &img.layer_data;
        assert_eq!(layer.size, Vec2(w, h));
        for ch in &layer.channel_data.list {
            let c = match ch.name.to_string().as_str() {
                "R" => 0,
                "G" => 1,
                "B" => 2,
                other => panic!("unexpected channel {other}"),
            };
            let got: Vec<f32> = ch.sample_data.values_as_f32().collect();
            let expect: Vec<f32> = v.iter().skip(c).step_by(3).copied().collect();
            assert_eq!(got, expect, "channel {c}");
        }
    }

    #[test]
    fn jpeg_drops_alpha_and_is_close() {
        let dir = tempfile::tempdir().unwrap();
        let v: Vec<f32> = (0..16 * 16).flat_map(|_| [0.8, 0.4, 0.2, 0.5]).collect();
        let p = dir.path().join("j.jpg");
        write_image(&p, 16, 16, 4, &v, ImageFileFormat::Jpeg { quality: 95 }).unwrap();
        let img = image::open(&p).unwrap();
        assert_eq!(img.color().channel_count(), 3);
        let px = img.into_rgb8().get_pixel(8, 8).0;
        assert!((i32::from(px[0]) - 204).abs() <= 3 && (i32::from(px[2]) - 51).abs() <= 3, "{px:?}");
    }

    #[test]
    fn gif_has_all_frames() {
        use image::AnimationDecoder;
        let dir = tempfile::tempdir().unwrap();
        let frames: Vec<Vec<f32>> = (0..3).map(|k| vec![k as f32 / 2.0; 4 * 4 * 3]).collect();
        let p = dir.path().join("g.gif");
        write_gif(&p, 4, 4, &frames, 3, 100).unwrap();
        let dec = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(File::open(&p).unwrap())).unwrap();
        let got = dec.into_frames().collect_frames().unwrap();
        assert_eq!(got.len(), 3);
        assert_eq!(got[2].buffer().get_pixel(1, 1).0[0], 255);
        assert!(write_gif(&p, 4, 4, &[], 3, 100).is_err());
    }

    #[test]
    fn missing_parent_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nope").join("x.png");
        let e = write_image(&p, 1, 1, 1, &[0.5], ImageFileFormat::Png8).unwrap_err();
        assert!(matches!(e, WriteError::MissingParent { .. }));
        assert!(e.to_string().contains("nope"), "{e}");
    }

    #[test]
    fn shape_errors_name_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.png");
        let e = write_image(&p, 2, 2, 3, &[0.0; 11], ImageFileFormat::Png8).unwrap_err();
        assert!(matches!(e, WriteError::Shape { .. }) && e.to_string().contains("s.png"));
        assert!(write_image(&p, 2, 2, 5, &[0.0; 20], ImageFileFormat::Png8).is_err());
        assert!(!p.exists());
    }

    #[test]
    fn format_from_extension() {
        assert_eq!(ImageFileFormat::from_path(Path::new("a/b.PNG")), Some(ImageFileFormat::Png8));
        assert_eq!(ImageFileFormat::from_path(Path::new("b.jpeg")), Some(ImageFileFormat::Jpeg { quality: 95 }));
        assert_eq!(ImageFileFormat::from_path(Path::new("b.exr")), Some(ImageFileFormat::Exr));
        assert_eq!(ImageFileFormat::from_path(Path::new("b.tif")), None);
        assert_eq!(ImageFileFormat::from_path(Path::new("b")), None);
    }
}

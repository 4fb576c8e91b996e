//! Image writers (PNG 8/16-bit, JPEG, OpenEXR, animated GIF) and atomic file writes.
//!
//! Every output goes through [`write_atomic`]: the bytes are written to a temporary file in the destination's
//! folder (`.<name>.tmp-<pid>-<counter>`), flushed, synced, and renamed over the destination, so a reader never
//! sees a half-written file and a failed write leaves nothing behind (the temporary file is removed on error).
//! A process killed mid-write (SIGKILL, OOM killer) cannot remove its temporary file; the next write of the same
//! destination removes such stale temporaries, those whose process is gone ([`remove_stale_temporaries`]).
//!
//! Image values are interleaved row-major with row 0 at the top of the image (the workspace convention: texture +y
//! points up the image). Channel counts: 1 (grey), 2 (grey + alpha), 3 (RGB), 4 (RGBA).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

/// Everything that can go wrong while writing a file. Every variant names the destination path.
#[derive(Debug, Error)]
pub enum WriteError {
    /// An I/O operation failed (creating, writing, syncing or renaming the file).
    #[error("cannot write {path}: {what}: {source}")]
    Io {
        /// The destination file.
        path: PathBuf,
        /// The step that failed.
        what: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The destination's parent folder does not exist (it is not created).
    #[error("cannot write {path}: the folder {parent} does not exist")]
    MissingParent {
        /// The destination file.
        path: PathBuf,
        /// The missing folder.
        parent: PathBuf,
    },
    /// The encoder rejected the data.
    #[error("cannot encode {path}: {detail}")]
    Encode {
        /// The destination file.
        path: PathBuf,
        /// The encoder's message.
        detail: String,
    },
    /// The values do not match the stated image shape.
    #[error("cannot write {path}: {detail}")]
    Shape {
        /// The destination file.
        path: PathBuf,
        /// What is inconsistent, with the sizes involved.
        detail: String,
    },
}

impl WriteError {
    fn io(path: &Path, what: &'static str, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), what, source }
    }
    fn encode(path: &Path, detail: impl std::fmt::Display) -> Self {
        Self::Encode { path: path.to_path_buf(), detail: detail.to_string() }
    }
    fn shape(path: &Path, detail: String) -> Self {
        Self::Shape { path: path.to_path_buf(), detail }
    }
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes a file atomically: `f` writes into a buffered temporary file in `path`'s folder, which is then flushed,
/// synced and renamed over `path`. On any error (including one returned by `f`) the temporary file is removed and
/// `path` is left untouched. The parent folder must exist; it is not created.
pub fn write_atomic<F>(path: &Path, f: F) -> Result<(), WriteError>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<(), WriteError>,
{
    let tmp = temporary_path(path)?;
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| WriteError::io(path, "creating the temporary file", e))?;
        let mut w = BufWriter::new(file);
        f(&mut w)?;
        w.flush().map_err(|e| WriteError::io(path, "flushing", e))?;
        let file = w.into_inner().map_err(|e| WriteError::io(path, "flushing", e.into_error()))?;
        file.sync_all().map_err(|e| WriteError::io(path, "syncing", e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| WriteError::io(path, "renaming the temporary file", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Disk writes started while a large file is still being written: a helper thread syncs the file's data
/// (`fdatasync` on a second handle) each time [`Writeback::STEP`] more bytes have been handed to the kernel, so the
/// disk takes the file while the rest of it is computed and written, and the writer's final sync waits for the
/// last step only. The model writer uses it; errors of the helper's syncs come back from [`Writeback::finish`].
///
/// After each sync the helper drops the synced pages from the page cache (`POSIX_FADV_DONTNEED`, Linux): the next
/// writes then reuse those pages instead of taking fresh ones, and a file of many gigabytes passes through a page
/// cache footprint of a few steps. Fresh pages cost more to allocate than the copy into them (on a virtual
/// machine the host backs each one), and a fit that has just written its model does not read it back.
pub(crate) struct Writeback {
    pending: u64,
    /// Bytes handed to the kernel so far: the file's length, as it is written front to back.
    total: u64,
    tx: Option<std::sync::mpsc::SyncSender<u64>>,
    thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

impl Writeback {
    /// Bytes written between two syncs.
    pub(crate) const STEP: u64 = 64 << 20;

    /// A helper for `file`; `None` where the handle cannot be cloned or the thread cannot start (the writer then
    /// syncs everything at the end, as without one).
    pub(crate) fn start(file: &File) -> Option<Self> {
        let handle = file.try_clone().ok()?;
        // One pending request at most: a step that finds the helper busy is folded into its next sync.
        let (tx, rx) = std::sync::mpsc::sync_channel::<u64>(1);
        let thread = std::thread::Builder::new()
            .name("tt-writeback".into())
            .spawn(move || {
                let mut dropped = 0;
                rx.iter().try_for_each(|upto| {
                    handle.sync_data()?;
                    drop_cached(&handle, dropped, upto);
                    dropped = dropped.max(upto);
                    Ok(())
                })
            })
            .ok()?;
        Some(Self { pending: 0, total: 0, tx: Some(tx), thread: Some(thread) })
    }

    /// Counts `n` more bytes handed to the kernel; past a step, asks the helper for a sync.
    pub(crate) fn wrote(&mut self, n: usize) {
        self.pending += n as u64;
        self.total += n as u64;
        if self.pending >= Self::STEP && self.tx.as_ref().is_some_and(|tx| tx.try_send(self.total).is_ok()) {
            self.pending = 0;
        }
    }

    /// Waits for the helper's last sync and stops it; its first error, if any.
    pub(crate) fn finish(mut self) -> std::io::Result<()> {
        self.stop()
    }

    fn stop(&mut self) -> std::io::Result<()> {
        drop(self.tx.take());
        match self.thread.take() {
            Some(t) => t.join().unwrap_or_else(|_| Err(std::io::Error::other("the writeback thread panicked"))),
            None => Ok(()),
        }
    }
}

/// Drops bytes `from .. to` of a synced file from the page cache (advice only: where it is refused, or on other
/// systems, the pages stay cached, as without it).
fn drop_cached(file: &File, from: u64, to: u64) {
    #[cfg(target_os = "linux")]
    if let Some(len) = std::num::NonZeroU64::new(to.saturating_sub(from)) {
        let _ = rustix::fs::fadvise(file, from, Some(len), rustix::fs::Advice::DontNeed);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (file, from, to);
}

impl Drop for Writeback {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// A fresh temporary path for writing `path` atomically: `.<name>.tmp-<pid>-<counter>` in `path`'s folder, which
/// must exist (stale temporaries of the same name are removed first, see [`remove_stale_temporaries`]). For
/// writers that cannot use [`write_atomic`]'s closure (the model writer, which seeks back to its header); they
/// sync and rename the file themselves and remove it on failure.
pub fn temporary_path(path: &Path) -> Result<PathBuf, WriteError> {
    let name = path.file_name().ok_or_else(|| WriteError::shape(path, "the path has no file name".into()))?;
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(WriteError::MissingParent { path: path.to_path_buf(), parent });
    }
    remove_stale_temporaries(&parent, name);
    let counter = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}-{}", std::process::id(), counter));
    Ok(parent.join(tmp_name))
}

/// Removes the temporary files `.<name>.tmp-<pid>-<counter>` in `parent` left by processes that no longer run
/// (killed mid-write), so that they do not pile up. A process counts as running while `/proc/<pid>` exists; where
/// there is no `/proc` nothing is removed (the stale files are then only ignored). Errors are ignored: this is
/// housekeeping, and another writer may remove the same file first.
pub fn remove_stale_temporaries(parent: &Path, name: &std::ffi::OsStr) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(name);
    prefix.push(".tmp-");
    let Some(prefix) = prefix.to_str() else { return };
    let Ok(entries) = std::fs::read_dir(parent) else { return };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(rest) = file.to_str().and_then(|f| f.strip_prefix(prefix)) else { continue };
        let Some((pid, counter)) = rest.split_once('-') else { continue };
        let (Ok(pid), Ok(_)) = (pid.parse::<u32>(), counter.parse::<u64>()) else { continue };
        if pid != std::process::id() && !Path::new("/proc").join(pid.to_string()).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Writes `bytes` to `path` atomically (see [`write_atomic`]).
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic(path, |w| w.write_all(bytes).map_err(|e| WriteError::io(path, "writing", e)))
}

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
    use super::*;

    fn ramp(w: usize, h: usize, c: usize) -> Vec<f32> {
        (0..w * h * c).map(|i| ((i * 37) % 256) as f32 / 255.0).collect()
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()
    }

    /// How many pages of `path` are in the page cache (`mincore` of a mapping of it).
    #[cfg(target_os = "linux")]
    #[allow(unsafe_code)] // a mapping of the test's own file and `mincore` on it, see the SAFETY notes
    fn cached_pages(path: &Path) -> usize {
        let f = File::open(path).unwrap();
        // SAFETY: the file is not modified while mapped (the test owns it).
        let map = unsafe { memmap2::Mmap::map(&f) }.unwrap();
        let pages = map.len().div_ceil(4096);
        let mut vec = vec![0u8; pages];
        // SAFETY: `map` is a live mapping of `map.len()` bytes, and `vec` has one byte per page of it.
        let r = unsafe { libc::mincore(map.as_ptr() as *mut libc::c_void, map.len(), vec.as_mut_ptr()) };
        assert_eq!(r, 0, "mincore: {}", std::io::Error::last_os_error());
        vec.iter().filter(|&&v| v & 1 == 1).count()
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn writeback_drops_the_synced_pages_from_the_page_cache() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("f");
        let mut f = File::create(&p).unwrap();
        let mut wb = Writeback::start(&f).expect("a writeback helper");
        f.write_all(&vec![7u8; 3 << 20]).unwrap();
        // tmpfs keeps its pages whatever the advice (they are the file); other file systems drop clean ones.
        let tmpfs = rustix::fs::statfs(t.path()).map(|s| s.f_type as u64 == 0x0102_1994).unwrap_or(true);
        assert!(tmpfs || cached_pages(&p) > 0, "the written pages are not cached to begin with");
        wb.wrote(Writeback::STEP as usize);
        wb.finish().unwrap();
        if !tmpfs {
            assert_eq!(cached_pages(&p), 0, "the synced pages are still cached");
        }
        // Dropped from the cache, not from the file.
        assert_eq!(std::fs::read(&p).unwrap(), vec![7u8; 3 << 20]);
    }

    #[test]
    fn writeback_syncs_each_step_and_reports_a_failed_sync() {
        // A regular file: a step's worth of writes asks for a sync, which succeeds.
        let t = tempfile::tempdir().unwrap();
        let mut f = File::create(t.path().join("f")).unwrap();
        let mut wb = Writeback::start(&f).expect("a writeback helper");
        f.write_all(&[7u8; 4096]).unwrap();
        wb.wrote(Writeback::STEP as usize);
        assert_eq!(wb.pending, 0, "the step did not ask for a sync");
        wb.wrote(1);
        assert_eq!(wb.pending, 1);
        wb.finish().unwrap();
        // A device that cannot sync (fdatasync on /dev/null is EINVAL): the helper's error comes back at the end.
        #[cfg(target_os = "linux")]
        {
            let null = File::options().write(true).open("/dev/null").unwrap();
            let mut wb = Writeback::start(&null).expect("a writeback helper");
            wb.wrote(Writeback::STEP as usize);
            assert!(wb.finish().is_err(), "a failed sync was not reported");
        }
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
    fn failing_closure_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bin");
        let r = write_atomic(&p, |w| {
            w.write_all(b"partial").unwrap();
            Err(WriteError::encode(&p, "boom"))
        });
        assert!(matches!(r, Err(WriteError::Encode { .. })));
        assert!(leftovers(dir.path()).is_empty(), "{:?}", leftovers(dir.path()));
        // An existing file survives a failed rewrite unchanged.
        write_atomic_bytes(&p, b"old").unwrap();
        let _ = write_atomic(&p, |_| Err(WriteError::encode(&p, "boom")));
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(leftovers(dir.path()), vec!["x.bin".to_string()]);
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

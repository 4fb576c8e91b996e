//! Atomic file writes, and the image writers built on them ([`images`]: PNG 8/16-bit, JPEG, OpenEXR, animated
//! GIF).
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

pub mod images;

pub use images::{srgb_decode, srgb_encode, write_gif, write_image, ExrCompression, ImageFileFormat};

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

#[cfg(test)]
mod tests {
    use super::*;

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
}

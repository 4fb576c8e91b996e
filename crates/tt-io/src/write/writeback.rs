//! Disk writes started while a large file is still being written ([`Writeback`]).

use std::fs::File;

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

#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::path::Path;

    use super::*;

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
}

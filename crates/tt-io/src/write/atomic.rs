//! Atomic writes: a temporary file in the destination's folder, synced and renamed over it, and the cleanup of
//! temporaries left by killed processes.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::error::WriteError;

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

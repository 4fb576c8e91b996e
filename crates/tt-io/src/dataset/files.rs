//! The folder walk of discovery.

use std::path::{Path, PathBuf};

use super::error::{io_err, DatasetError};

/// All regular files under `dir` (recursively; symbolic links to files are followed, to folders not).
pub(super) fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), DatasetError> {
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let entry = entry.map_err(io_err(dir))?;
        let path = entry.path();
        let ft = entry.file_type().map_err(io_err(&path))?;
        if ft.is_dir() {
            walk(&path, out)?;
        } else if ft.is_file() || (ft.is_symlink() && std::fs::metadata(&path).is_ok_and(|m| m.is_file())) {
            out.push(path);
        }
    }
    Ok(())
}

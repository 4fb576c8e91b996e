//! Discovery (the folder walk and the scan by file name) and the assembly of the full (light × view) grid.

use std::collections::BTreeMap;
use std::path::Path;

use tt_core::Direction;

use super::error::{deg2, dir_deg, DatasetError, Location};
use super::files::walk;
use super::manifest::{scan_manifest, MANIFEST_NAME};
use super::names::{dir_key, key_dir, parse_name, NameError};
use super::types::{Grid, Sample, Scan};

/// File extensions (compared case-insensitively) that count as sample images when discovering by name.
pub const IMAGE_EXTENSIONS: [&str; 4] = ["jpg", "jpeg", "png", "exr"];

/// How many missing grid pairs a [`DatasetError::MissingPairs`] message lists.
const MISSING_LISTED: usize = 5;

fn check_folder(dir: &Path) -> Result<(), DatasetError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(DatasetError::NotAFolder(dir.to_path_buf())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(DatasetError::FolderMissing(dir.to_path_buf())),
        Err(e) => Err(DatasetError::Io { path: dir.to_path_buf(), source: e }),
    }
}

fn is_image_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

fn is_hidden(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.'))
}

/// Discovers the sample images of a folder and their directions, without decoding anything and without requiring
/// a full grid (so it also serves held-out evaluation folders).
///
/// A `manifest.csv` at the top of `dir` wins: only the files it lists are used. Otherwise the folder is searched
/// recursively, paths are sorted, and each image file's stem is parsed with [`parse_angles_from_name`](super::parse_angles_from_name).
pub fn scan(dir: &Path) -> Result<Scan, DatasetError> {
    check_folder(dir)?;
    let manifest = dir.join(MANIFEST_NAME);
    if manifest.is_file() {
        return scan_manifest(dir, &manifest);
    }
    let mut files = Vec::new();
    walk(dir, &mut files)?;
    files.sort();
    let mut samples = Vec::new();
    let mut ignored = 0;
    for path in files {
        if is_hidden(&path) || !is_image_name(&path) {
            ignored += 1;
            continue;
        }
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        match parse_name(&stem) {
            Ok(Some((view, light))) => samples.push(Sample { path, view, light }),
            Ok(None) => ignored += 1,
            Err(NameError::Missing(missing)) => return Err(DatasetError::MissingTokens { file: path, missing }),
            Err(NameError::Repeated(token)) => return Err(DatasetError::RepeatedToken { file: path, token }),
            Err(NameError::Angle(detail)) => return Err(DatasetError::BadAngle { at: Location::File(path), detail }),
        }
    }
    if samples.is_empty() {
        return Err(DatasetError::NoImages { dir: dir.to_path_buf(), ignored });
    }
    Ok(Scan { root: dir.to_path_buf(), samples, ignored, from_manifest: false })
}

/// Arranges a scan's samples on the full (light × view) grid: sorted unique directions, and the file of each flat
/// index `il·V + iv`. Errors on a duplicate pair (naming both files) or missing pairs (listing the first few).
pub fn grid(scan: &Scan) -> Result<Grid, DatasetError> {
    let mut vkeys = BTreeMap::new();
    let mut lkeys = BTreeMap::new();
    for s in &scan.samples {
        vkeys.insert(dir_key(s.view), ());
        lkeys.insert(dir_key(s.light), ());
    }
    let vkeys: Vec<(i64, i64)> = vkeys.into_keys().collect();
    let lkeys: Vec<(i64, i64)> = lkeys.into_keys().collect();
    let (nv, nl) = (vkeys.len(), lkeys.len());
    let views: Vec<Direction> = vkeys.iter().copied().map(key_dir).collect();
    let lights: Vec<Direction> = lkeys.iter().copied().map(key_dir).collect();

    let mut slots: Vec<Option<&Sample>> = vec![None; nv * nl];
    for s in &scan.samples {
        let (Ok(iv), Ok(il)) = (vkeys.binary_search(&dir_key(s.view)), lkeys.binary_search(&dir_key(s.light))) else {
            continue; // unreachable: every key was inserted above
        };
        let (Some(slot), Some(&v), Some(&l)) = (slots.get_mut(il * nv + iv), views.get(iv), lights.get(il)) else {
            continue;
        };
        if let Some(prev) = slot {
            return Err(DatasetError::Duplicate {
                first: prev.path.clone(),
                second: s.path.clone(),
                view: dir_deg(v),
                light: dir_deg(l),
            });
        }
        *slot = Some(s);
    }
    let missing: Vec<usize> = slots.iter().enumerate().filter(|(_, s)| s.is_none()).map(|(f, _)| f).collect();
    if !missing.is_empty() {
        let mut examples: Vec<String> = missing
            .iter()
            .take(MISSING_LISTED)
            .filter_map(|&f| {
                let (v, l) = (views.get(f % nv)?, lights.get(f / nv)?);
                Some(format!("view {} light {}", deg2(dir_deg(*v)), deg2(dir_deg(*l))))
            })
            .collect();
        if missing.len() > MISSING_LISTED {
            examples.push("…".into());
        }
        return Err(DatasetError::MissingPairs {
            dir: scan.root.clone(),
            count: missing.len(),
            total: nv * nl,
            views: nv,
            lights: nl,
            examples: examples.join("; "),
        });
    }
    let files = slots.into_iter().flatten().map(|s| s.path.clone()).collect();
    Ok(Grid { lights, views, files })
}

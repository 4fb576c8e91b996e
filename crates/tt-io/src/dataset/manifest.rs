//! `manifest.csv`: the image list with its angles (columns `file,theta_v,phi_v,theta_l,phi_l`, degrees).

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::error::{io_err, DatasetError, Location};
use super::files::walk;
use super::names::direction_deg;
use super::types::{Sample, Scan};

/// The manifest file name looked for at the top of a dataset folder.
pub const MANIFEST_NAME: &str = "manifest.csv";

/// The manifest's columns (any order; the header line is required).
pub const MANIFEST_COLUMNS: [&str; 5] = ["file", "theta_v", "phi_v", "theta_l", "phi_l"];

/// Splits one CSV line into fields: `,` separated, surrounding whitespace trimmed, `"…"` quoting with `""` for a
/// literal quote (quoted fields keep their inner whitespace and commas).
fn split_csv(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        while chars.peek().is_some_and(|c| c.is_whitespace()) {
            chars.next();
        }
        let mut field = String::new();
        if chars.peek() == Some(&'"') {
            chars.next();
            loop {
                match chars.next() {
                    None => return Err("unterminated quoted field".into()),
                    Some('"') if chars.peek() == Some(&'"') => {
                        chars.next();
                        field.push('"');
                    }
                    Some('"') => break,
                    Some(c) => field.push(c),
                }
            }
            while chars.peek().is_some_and(|c| c.is_whitespace()) {
                chars.next();
            }
            match chars.next() {
                None => {
                    fields.push(field);
                    return Ok(fields);
                }
                Some(',') => fields.push(field),
                Some(c) => return Err(format!("unexpected {c:?} after a quoted field")),
            }
        } else {
            loop {
                match chars.next() {
                    None => {
                        fields.push(field.trim_end().to_string());
                        return Ok(fields);
                    }
                    Some(',') => break,
                    Some(c) => field.push(c),
                }
            }
            fields.push(field.trim_end().to_string());
        }
    }
}

pub(super) fn scan_manifest(dir: &Path, manifest: &Path) -> Result<Scan, DatasetError> {
    let text = std::fs::read_to_string(manifest).map_err(io_err(manifest))?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let mut lines = text.split('\n').enumerate().map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)));
    let row_err =
        |line: usize, detail: String| DatasetError::ManifestRow { manifest: manifest.to_path_buf(), line, detail };

    // Header: the first non-blank line, the five column names in any order.
    let (hline, header) = lines.by_ref().find(|(_, l)| !l.trim().is_empty()).unwrap_or((1, ""));
    let header_err = || DatasetError::ManifestHeader {
        manifest: manifest.to_path_buf(),
        line: hline,
        found: header.trim().to_string(),
    };
    let names = split_csv(header).map_err(|_| header_err())?;
    let mut col = [0usize; 5];
    if names.len() != MANIFEST_COLUMNS.len() {
        return Err(header_err());
    }
    for (slot, want) in col.iter_mut().zip(MANIFEST_COLUMNS) {
        *slot = names.iter().position(|n| n.eq_ignore_ascii_case(want)).ok_or_else(header_err)?;
    }

    let mut samples = Vec::new();
    for (line, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        let fields = split_csv(l).map_err(|e| row_err(line, e))?;
        if fields.len() != MANIFEST_COLUMNS.len() {
            return Err(row_err(
                line,
                format!(
                    "expected {} columns (file,theta_v,phi_v,theta_l,phi_l), found {}",
                    MANIFEST_COLUMNS.len(),
                    fields.len()
                ),
            ));
        }
        let at = || Location::ManifestLine { manifest: manifest.to_path_buf(), line };
        let get = |k: usize| col.get(k).and_then(|&c| fields.get(c)).map(String::as_str).unwrap_or("");
        let mut angles = [0.0f64; 4];
        for (k, a) in angles.iter_mut().enumerate() {
            let name = MANIFEST_COLUMNS.get(k + 1).copied().unwrap_or("?");
            let s = get(k + 1);
            *a = s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| DatasetError::BadAngle {
                at: at(),
                detail: format!("{name} = {s:?} is not a number"),
            })?;
        }
        let [tv, pv, tl, pl] = angles;
        let view = direction_deg(tv, pv, "view").map_err(|detail| DatasetError::BadAngle { at: at(), detail })?;
        let light = direction_deg(tl, pl, "light").map_err(|detail| DatasetError::BadAngle { at: at(), detail })?;
        let file = get(0);
        let path = dir.join(file);
        if file.is_empty() || !path.is_file() {
            return Err(DatasetError::ManifestMissingFile { manifest: manifest.to_path_buf(), line, file: path });
        }
        samples.push(Sample { path, view, light });
    }
    if samples.is_empty() {
        return Err(DatasetError::NoImages { dir: dir.to_path_buf(), ignored: 0 });
    }

    // Files under the folder that the manifest does not list.
    let mut all = Vec::new();
    walk(dir, &mut all)?;
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let listed: HashSet<PathBuf> = samples.iter().map(|s| canon(&s.path)).collect();
    let me = canon(manifest);
    let ignored = all.iter().map(|p| canon(p)).filter(|p| *p != me && !listed.contains(p)).count();
    Ok(Scan { root: dir.to_path_buf(), samples, ignored, from_manifest: true })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_quoted_and_trimmed() {
        assert_eq!(split_csv(" a.png , 1,2 ").unwrap(), vec!["a.png", "1", "2"]);
        assert_eq!(split_csv("\"x, y \"\"z\"\".png\",1").unwrap(), vec!["x, y \"z\".png", "1"]);
        assert_eq!(split_csv("a,").unwrap(), vec!["a", ""]);
        assert!(split_csv("\"abc").is_err());
        assert!(split_csv("\"abc\" d,1").is_err());
    }
}

//! End-to-end tests of `tt` on hostile inputs (issue 19): images whose headers claim far more pixels than the
//! machine can hold, and the `--memory` budget. Each must end in exit code 1 (not an abort's 134) with one
//! `error:` line naming the file and the sizes, before any heavy work, and leave no output behind.

mod common;

use std::path::{Path, PathBuf};

use common::{s, tt};
use tt_io::write::{write_image, ImageFileFormat};

/// Runs a command that must fail with exit code 1 and one error line containing every `needles` entry.
fn fails_with(args: &[&str], needles: &[&str]) -> String {
    let o = tt(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "tt {args:?}: exit {:?}, stderr {err}", o.status);
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "tt {args:?}: expected one error line, got {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "error for {args:?} does not contain {n:?}: {err}");
    }
    err
}

/// PNG: the IHDR chunk's width and height (big-endian) patched, and its CRC recomputed.
fn patch_png(bytes: &mut [u8], w: u32, h: u32) {
    assert_eq!(&bytes[12..16], b"IHDR");
    bytes[16..20].copy_from_slice(&w.to_be_bytes());
    bytes[20..24].copy_from_slice(&h.to_be_bytes());
    let crc = crc32fast::hash(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
}

/// JPEG: the SOF0 segment's height and width (big-endian, after the length and the precision byte) patched.
fn patch_jpeg(bytes: &mut [u8], w: u16, h: u16) {
    let i = bytes.windows(2).position(|m| m == [0xFF, 0xC0]).expect("SOF0 marker");
    bytes[i + 5..i + 7].copy_from_slice(&h.to_be_bytes());
    bytes[i + 7..i + 9].copy_from_slice(&w.to_be_bytes());
}

/// OpenEXR: the `dataWindow` attribute's box (xmin, ymin, xmax, ymax as little-endian i32) patched.
fn patch_exr(bytes: &mut [u8], w: i32, h: i32) {
    let key = b"dataWindow\0box2i\0";
    let i = bytes.windows(key.len()).position(|m| m == key).expect("dataWindow attribute") + key.len() + 4;
    for (k, v) in [0, 0, w - 1, h - 1].into_iter().enumerate() {
        bytes[i + 4 * k..i + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
}

/// A 3 × 3 (light × view) grid (a hemisphere needs 3 directions) of small valid images in `format`, each then patched by `patch`.
fn grid(dir: &Path, format: ImageFileFormat, patch: impl Fn(&mut Vec<u8>)) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).unwrap();
    let mut files = vec![];
    for (tl, pl) in [(0, 0), (30, 90), (30, 200)] {
        for (tv, pv) in [(0, 0), (45, 0), (45, 120)] {
            let name = format!("tl{tl:03}_pl{pl:03}_tv{tv:03}_pv{pv:03}.{}", format.extension());
            let path = dir.join(name);
            let values: Vec<f32> = (0..8 * 8 * 3).map(|i| (i % 7) as f32 / 7.0).collect();
            write_image(&path, 8, 8, 3, &values, format).unwrap();
            let mut bytes = std::fs::read(&path).unwrap();
            patch(&mut bytes);
            std::fs::write(&path, bytes).unwrap();
            files.push(path);
        }
    }
    files
}

/// The first file of the grid in the order `tt` reports it (lights, then views, sorted).
fn first(files: &[PathBuf]) -> &str {
    files[0].file_name().unwrap().to_str().unwrap()
}

#[test]
fn huge_png_headers_are_refused_before_allocation() {
    // The case: small PNGs whose headers claim 40000 × 40000 (nine of them: a 160.9 GiB data tensor).
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("png");
    let files = grid(&dir, ImageFileFormat::Png8, |b| patch_png(b, 40000, 40000));
    let out = t.path().join("m.safetensors");
    fails_with(&["fit", s(&dir), "-o", s(&out)], &[first(&files), "40000×40000", "160.9 GiB", "--memory"]);
    // The same under an explicit budget, which the message names.
    fails_with(
        &["fit", s(&dir), "-o", s(&out), "--memory", "4G"],
        &[first(&files), "40000×40000", "4.0 GiB (set by --memory)"],
    );
    assert!(!out.exists());
}

#[test]
fn huge_jpeg_headers_are_refused_before_allocation() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("jpg");
    // Padded after the end marker to the length a 40000² JPEG needs at least (one bit per 8 × 8 block), so that
    // the size, not the length, is what is refused; unpadded, the file is refused as truncated.
    let patch = |b: &mut Vec<u8>| {
        patch_jpeg(b, 40000, 40000);
        b.resize(3_200_000, 0);
    };
    let files = grid(&dir, ImageFileFormat::Jpeg { quality: 90 }, patch);
    let out = t.path().join("m.safetensors");
    fails_with(&["fit", s(&dir), "-o", s(&out)], &[first(&files), "40000×40000", "160.9 GiB"]);
    assert!(!out.exists());
    let short = t.path().join("short");
    let files = grid(&short, ImageFileFormat::Jpeg { quality: 90 }, |b| patch_jpeg(b, 40000, 40000));
    fails_with(&["fit", s(&short), "-o", s(&out)], &[first(&files), "40000 × 40000", "truncated"]);
    assert!(!out.exists());
}

#[test]
fn huge_exr_headers_are_refused_before_allocation() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("exr");
    let files = grid(&dir, ImageFileFormat::Exr, |b| patch_exr(b, 40000, 40000));
    let out = t.path().join("m.safetensors");
    fails_with(&["fit", s(&dir), "-o", s(&out)], &[first(&files), "40000×40000", "160.9 GiB"]);
    assert!(!out.exists());
}

#[test]
fn memory_flag_bounds_fit_and_eval() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("small");
    let files = grid(&dir, ImageFileFormat::Png8, |_| {});
    let out = t.path().join("m.safetensors");
    // 9 images of 8 × 8 × 3: a 6.8 KiB tensor, about 14.2 KiB at the fit's peak.
    fails_with(&["fit", s(&dir), "-o", s(&out), "--memory", "8K"], &[first(&files), "14.2 KiB", "8.0 KiB"]);
    assert!(!out.exists());
    let o = tt(&["fit", s(&dir), "-o", s(&out), "--memory", "1.5GiB", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // A bad size is a usage error naming the flag.
    let o = tt(&["fit", s(&dir), "-o", s(&out), "--memory", "4X"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--memory") && err.contains("4X"), "{err}");

    // eval decodes references one by one: a huge header is refused before its decode buffer is allocated.
    let refs = t.path().join("refs");
    let rfiles = grid(&refs, ImageFileFormat::Png8, |b| patch_png(b, 40000, 40000));
    fails_with(&["eval", s(&out), s(&refs), "--memory", "1G"], &[first(&rfiles), "40000×40000", "1.0 GiB"]);
}

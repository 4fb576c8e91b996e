//! One test per validation case of the folder loader: the error variant, and that the one-line message names the
//! offending file or manifest line.

use std::path::Path;

use exr::prelude::write_rgb_file;
use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use tt_io::dataset::{load, scan, DatasetError, LoadOptions, Location};

fn load_err(dir: &Path) -> (DatasetError, String) {
    let e = load(dir, &LoadOptions::default()).unwrap_err();
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(!msg.contains('\n'), "message must be one line: {msg}");
    (e, msg)
}

fn grey(dir: &Path, name: &str, w: u32, h: u32) {
    GrayImage::from_pixel(w, h, Luma([100])).save(dir.join(name)).unwrap();
}

/// A complete 2 views × 2 lights grey grid.
fn grid(dir: &Path) {
    for tv in [0, 30] {
        for tl in [15, 45] {
            grey(dir, &format!("tv{tv:03}_pv000_tl{tl:03}_pl000.png"), 4, 4);
        }
    }
}

#[test]
fn complete_grid_loads() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    assert_eq!(load(tmp.path(), &LoadOptions::default()).unwrap().tensor.factor_dims(), &[2, 2]);
}

#[test]
fn missing_pair() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    std::fs::remove_file(tmp.path().join("tv030_pv000_tl015_pl000.png")).unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::MissingPairs { count: 1, total: 4, views: 2, lights: 2, .. }), "{msg}");
    assert!(msg.contains("view (30°, 0°) light (15°, 0°)"), "{msg}");
    assert!(msg.contains("1 of 4"), "{msg}");
}

#[test]
fn many_missing_pairs_list_only_the_first_few() {
    let tmp = tempfile::tempdir().unwrap();
    for k in 0..8 {
        grey(tmp.path(), &format!("tv{}_pv0_tl{}_pl0.png", k * 10, k * 10), 2, 2);
    }
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::MissingPairs { count: 56, total: 64, .. }), "{msg}");
    assert_eq!(msg.matches("view (").count(), 5, "{msg}");
}

#[test]
fn duplicate_pair() {
    let tmp = tempfile::tempdir().unwrap();
    grey(tmp.path(), "a tv030 pv060 tl015 pl000.png", 2, 2);
    grey(tmp.path(), "b_TV030_PV060_TL015_PL000.png", 2, 2);
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::Duplicate { .. }), "{msg}");
    assert!(msg.contains("a tv030 pv060 tl015 pl000.png") && msg.contains("b_TV030_PV060_TL015_PL000.png"), "{msg}");
    assert!(msg.contains("view (30°, 60°) light (15°, 0°)"), "{msg}");
}

#[test]
fn duplicate_at_theta_zero_with_different_phi() {
    let tmp = tempfile::tempdir().unwrap();
    grey(tmp.path(), "tv000_pv000_tl010_pl000.png", 2, 2);
    grey(tmp.path(), "tv000_pv090_tl010_pl000.png", 2, 2);
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::Duplicate { .. }), "{msg}");
    assert!(msg.contains("tv000_pv000_tl010_pl000.png") && msg.contains("tv000_pv090_tl010_pl000.png"), "{msg}");
}

#[test]
fn size_mismatch() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    grey(tmp.path(), "tv030_pv000_tl045_pl000.png", 4, 5);
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::Mismatch { what: "size", .. }), "{msg}");
    assert!(msg.contains("tv030_pv000_tl045_pl000.png") && msg.contains("4×5") && msg.contains("4×4"), "{msg}");
    assert!(msg.contains("tv000_pv000_tl015_pl000.png"), "names the first image: {msg}");
}

#[test]
fn channel_count_mismatch() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    RgbImage::new(4, 4).save(tmp.path().join("tv030_pv000_tl015_pl000.png")).unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::Mismatch { what: "channel count", .. }), "{msg}");
    assert!(
        msg.contains("tv030_pv000_tl015_pl000.png") && msg.contains("channel count 3") && msg.contains("1"),
        "{msg}"
    );
}

#[test]
fn encoding_mismatch() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    let img: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::new(4, 4);
    img.save(tmp.path().join("tv000_pv000_tl045_pl000.png")).unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::Mismatch { what: "encoding", .. }), "{msg}");
    assert!(msg.contains("tv000_pv000_tl045_pl000.png") && msg.contains("unorm16") && msg.contains("unorm8"), "{msg}");
}

#[test]
fn corrupt_header() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    std::fs::write(tmp.path().join("tv030_pv000_tl045_pl000.png"), b"this is not an image").unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::Corrupt { .. }), "{msg}");
    assert!(msg.contains("tv030_pv000_tl045_pl000.png"), "{msg}");
}

#[test]
fn truncated_image_fails_during_decode_with_decoder_message() {
    let tmp = tempfile::tempdir().unwrap();
    // Noise so the compressed data is long enough to cut inside the pixel data, header intact.
    let noisy = GrayImage::from_fn(64, 64, |x, y| Luma([((x * 7919 + y * 104729) % 251) as u8]));
    for tv in [0, 30] {
        noisy.save(tmp.path().join(format!("tv{tv}_pv0_tl0_pl0.png"))).unwrap();
    }
    let p = tmp.path().join("tv30_pv0_tl0_pl0.png");
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    let (e, msg) = load_err(tmp.path());
    let DatasetError::Corrupt { file, detail } = &e else { panic!("{msg}") };
    assert_eq!(file, &p);
    assert!(!detail.is_empty(), "{msg}");
    assert!(msg.contains("tv30_pv0_tl0_pl0.png"), "{msg}");
}

/// A JPEG cut just after its scan header decodes without an error (the decoder fills the missing blocks with
/// grey), so the loader refuses it by its length before decoding, naming the file.
#[test]
fn jpeg_cut_in_its_scan_is_refused_as_truncated() {
    let tmp = tempfile::tempdir().unwrap();
    let flat = RgbImage::from_pixel(1024, 1024, image::Rgb([90, 120, 150]));
    for tv in [0, 30] {
        flat.save(tmp.path().join(format!("tv{tv}_pv0_tl0_pl0.jpg"))).unwrap();
    }
    let p = tmp.path().join("tv30_pv0_tl0_pl0.jpg");
    let bytes = std::fs::read(&p).unwrap();
    let sos = bytes.windows(2).position(|w| w == [0xff, 0xda]).expect("a scan header");
    std::fs::write(&p, &bytes[..sos + 64]).unwrap();
    let (e, msg) = load_err(tmp.path());
    let DatasetError::Corrupt { file, detail } = &e else { panic!("{msg}") };
    assert_eq!(file, &p);
    assert!(detail.contains("truncated"), "{msg}");
}

#[test]
fn nan_in_exr() {
    let tmp = tempfile::tempdir().unwrap();
    write_rgb_file(tmp.path().join("tv0_pv0_tl0_pl0.exr"), 4, 4, |_, _| (1.0f32, 2.0f32, 3.0f32)).unwrap();
    write_rgb_file(tmp.path().join("tv0_pv0_tl10_pl0.exr"), 4, 4, |x, y| {
        let bad = if y == 1 && x < 3 { f32::NAN } else { 0.5 };
        (bad, 0.5f32, if x == 0 && y == 0 { f32::INFINITY } else { 0.0 })
    })
    .unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::NonFinite { count: 4, .. }), "{msg}");
    assert!(msg.contains("tv0_pv0_tl10_pl0.exr") && msg.contains('4'), "{msg}");
}

#[test]
fn theta_90_in_name() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    grey(tmp.path(), "tv090_pv000_tl015_pl000.png", 4, 4);
    let e = scan(tmp.path()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(&e, DatasetError::BadAngle { at: Location::File(_), .. }), "{msg}");
    assert!(msg.contains("tv090_pv000_tl015_pl000.png") && msg.contains("90"), "{msg}");
}

#[test]
fn partial_tokens_in_name() {
    let tmp = tempfile::tempdir().unwrap();
    grid(tmp.path());
    grey(tmp.path(), "00001 tv030 pv000 tl015.png", 4, 4);
    let (e, msg) = load_err(tmp.path());
    let DatasetError::MissingTokens { missing, .. } = &e else { panic!("{msg}") };
    assert_eq!(missing, &vec!["pl"]);
    assert!(msg.contains("00001 tv030 pv000 tl015.png") && msg.contains("missing pl"), "{msg}");
}

fn manifest(dir: &Path, rows: &str) {
    grey(dir, "a.png", 2, 2);
    grey(dir, "b.png", 2, 2);
    std::fs::write(dir.join("manifest.csv"), format!("file,theta_v,phi_v,theta_l,phi_l\n{rows}")).unwrap();
}

#[test]
fn manifest_theta_90() {
    let tmp = tempfile::tempdir().unwrap();
    manifest(tmp.path(), "a.png,0,0,0,0\nb.png,0,0,95,0\n");
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(&e, DatasetError::BadAngle { at: Location::ManifestLine { line: 3, .. }, .. }), "{msg}");
    assert!(msg.contains("manifest.csv") && msg.contains("line 3") && msg.contains("95"), "{msg}");
}

#[test]
fn manifest_angle_not_a_number() {
    let tmp = tempfile::tempdir().unwrap();
    manifest(tmp.path(), "a.png,0,0,0,0\nb.png,0,abc,10,0\n");
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(&e, DatasetError::BadAngle { at: Location::ManifestLine { line: 3, .. }, .. }), "{msg}");
    assert!(msg.contains("line 3") && msg.contains("phi_v") && msg.contains("abc"), "{msg}");
}

#[test]
fn manifest_missing_file() {
    let tmp = tempfile::tempdir().unwrap();
    manifest(tmp.path(), "a.png,0,0,0,0\nnope.png,0,0,10,0\n");
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(&e, DatasetError::ManifestMissingFile { line: 3, .. }), "{msg}");
    assert!(msg.contains("nope.png") && msg.contains("line 3"), "{msg}");
}

#[test]
fn manifest_wrong_column_count() {
    let tmp = tempfile::tempdir().unwrap();
    manifest(tmp.path(), "a.png,0,0,0,0\n\nb.png,0,0,10\n");
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(&e, DatasetError::ManifestRow { line: 4, .. }), "{msg}");
    assert!(msg.contains("manifest.csv") && msg.contains("line 4") && msg.contains("found 4"), "{msg}");
}

#[test]
fn manifest_without_header() {
    let tmp = tempfile::tempdir().unwrap();
    grey(tmp.path(), "a.png", 2, 2);
    std::fs::write(tmp.path().join("manifest.csv"), "a.png,0,0,0,0\n").unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(&e, DatasetError::ManifestHeader { line: 1, .. }), "{msg}");
    assert!(msg.contains("manifest.csv") && msg.contains("a.png,0,0,0,0"), "{msg}");
}

#[test]
fn empty_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::NoImages { ignored: 0, .. }), "{msg}");
    assert!(msg.contains(tmp.path().to_str().unwrap()), "{msg}");
}

#[test]
fn no_images_only_other_files() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("notes.txt"), "x").unwrap();
    grey(tmp.path(), "preview.png", 2, 2);
    let (e, msg) = load_err(tmp.path());
    assert!(matches!(e, DatasetError::NoImages { ignored: 2, .. }), "{msg}");
}

#[test]
fn folder_missing_or_not_a_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("no_such_btf");
    let (e, msg) = load_err(&missing);
    assert!(matches!(e, DatasetError::FolderMissing(_)), "{msg}");
    assert!(msg.contains("no_such_btf"), "{msg}");
    grey(tmp.path(), "file.png", 2, 2);
    let (e, msg) = load_err(&tmp.path().join("file.png"));
    assert!(matches!(e, DatasetError::NotAFolder(_)), "{msg}");
}

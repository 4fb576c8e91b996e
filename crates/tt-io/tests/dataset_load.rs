//! Loading BTF folders: formats, naming schemes, manifest, and the tensor layout (image (il, iv) at il·V + iv).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use exr::prelude::{f16, AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, SmallVec};
use image::{GrayAlphaImage, GrayImage, ImageBuffer, Rgb, RgbImage, Rgba};
use tt_core::{Direction, ValueEncoding};
use tt_io::dataset::{
    self, load, probe_image, read_image, read_image_into, scan, DatasetError, ImageInfo, LoadOptions,
};

/// A distinct 8-bit value for every (light, view, x, y, channel).
fn pat(il: usize, iv: usize, x: u32, y: u32, c: usize) -> u8 {
    ((il * 37 + iv * 11 + x as usize * 5 + y as usize * 3 + c * 71) % 256) as u8
}

fn degs(d: Direction) -> (f64, f64) {
    ((d.theta_deg() * 1e6).round() / 1e6, (d.phi_deg() * 1e6).round() / 1e6)
}

fn opts() -> LoadOptions<'static> {
    LoadOptions::default()
}

fn mkdir(p: &Path) {
    std::fs::create_dir_all(p).unwrap();
}

const W: u32 = 5;
const H: u32 = 4;

#[test]
#[allow(clippy::needless_range_loop)]
fn utia_png8_rgb_grid_layout() {
    let tmp = tempfile::tempdir().unwrap();
    // Lights and views written in unsorted order: the loader must sort them by (θ, φ).
    let lights = [(60.0, 0.0), (0.0, 0.0), (30.0, 90.0)];
    let views = [(45.0, 180.0), (15.0, 0.0)];
    let sorted_l = [1usize, 2, 0]; // sorted light index -> position in `lights`
    let sorted_v = [1usize, 0];
    for (pl, l) in lights.iter().enumerate() {
        for (pv, v) in views.iter().enumerate() {
            let name = format!("tl{:03}_pl{:03}_tv{:03}_pv{:03}.png", l.0, l.1, v.0, v.1);
            RgbImage::from_fn(W, H, |x, y| Rgb([pat(pl, pv, x, y, 0), pat(pl, pv, x, y, 1), pat(pl, pv, x, y, 2)]))
                .save(tmp.path().join(name))
                .unwrap();
        }
    }
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.tensor.factor_dims(), &[3, 2]);
    assert_eq!(ds.tensor.texels(), (W * H * 3) as usize);
    assert_eq!(ds.format.channels, 3);
    assert_eq!(ds.format.encoding, ValueEncoding::Unorm8);
    assert!(!ds.format.linearized);
    assert_eq!((ds.format.width, ds.format.height), (W as usize, H as usize));
    let ld: Vec<_> = ds.lights.iter().map(|&d| degs(d)).collect();
    assert_eq!(ld, vec![(0.0, 0.0), (30.0, 90.0), (60.0, 0.0)]);
    let vd: Vec<_> = ds.views.iter().map(|&d| degs(d)).collect();
    assert_eq!(vd, vec![(15.0, 0.0), (45.0, 180.0)]);
    assert_eq!(ds.ignored, 0);
    for il in 0..3 {
        for iv in 0..2 {
            let (pl, pv) = (sorted_l[il], sorted_v[iv]);
            let f = il * 2 + iv;
            let img = ds.tensor.image(f);
            for y in 0..H {
                for x in 0..W {
                    for c in 0..3 {
                        let t = ((y * W + x) as usize) * 3 + c;
                        let want = f64::from(pat(pl, pv, x, y, c)) / 255.0;
                        assert!((f64::from(img[t]) - want).abs() < 1e-6, "image {f} texel {t}");
                        assert_eq!(ds.tensor.get(t, &[il, iv]), img[t]);
                    }
                }
            }
            let l = lights[pl];
            let v = views[pv];
            let want_name = format!("tl{:03}_pl{:03}_tv{:03}_pv{:03}.png", l.0, l.1, v.0, v.1);
            assert_eq!(ds.files[f].file_name().unwrap().to_str().unwrap(), want_name);
        }
    }
}

#[test]
fn ubo_subfolders_jpeg_with_spaces_and_index_prefix() {
    let tmp = tempfile::tempdir().unwrap();
    let views = [(30.0, 30.0), (0.0, 0.0)];
    let lights = [(0.0, 0.0), (15.0, 300.0)];
    let mut idx = 0;
    for (iv, v) in views.iter().enumerate() {
        let sub = tmp.path().join(format!("tv{:03}_pv{:03}", v.0, v.1));
        mkdir(&sub);
        for (il, l) in lights.iter().enumerate() {
            idx += 1;
            let name = format!("{idx:05} tl{:03} pl{:03} tv{:03} pv{:03}.jpg", l.0, l.1, v.0, v.1);
            RgbImage::from_fn(16, 8, |x, y| Rgb([pat(il, iv, x, y, 0), 128, (x * 16) as u8]))
                .save(sub.join(name))
                .unwrap();
        }
    }
    // Ignored: a text file and an image without tokens.
    std::fs::write(tmp.path().join("readme.txt"), "BTF").unwrap();
    GrayImage::new(4, 4).save(tmp.path().join("thumbnail.png")).unwrap();
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.ignored, 2);
    assert_eq!(ds.tensor.factor_dims(), &[2, 2]);
    assert_eq!(ds.format.encoding, ValueEncoding::Unorm8);
    assert_eq!(degs(ds.views[0]), (0.0, 0.0));
    assert_eq!(degs(ds.views[1]), (30.0, 30.0));
    assert_eq!(degs(ds.lights[1]), (15.0, 300.0));
    // Compare against an independent decode through the image crate.
    for f in 0..4 {
        let reference = image::open(&ds.files[f]).unwrap().to_rgb8();
        let want: Vec<f32> = reference.as_raw().iter().map(|&v| f32::from(v) / 255.0).collect();
        let got = ds.tensor.image(f);
        assert_eq!(got.len(), want.len());
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-6);
        }
    }
    // The file at flat index il·V + iv has the right tokens.
    let name = ds.files[2 + 1].file_name().unwrap().to_str().unwrap().to_string();
    assert!(name.contains("tl015 pl300 tv030 pv030"), "{name}");
}

#[test]
fn grey_png8_and_grey_alpha() {
    let tmp = tempfile::tempdir().unwrap();
    GrayImage::from_fn(W, H, |x, y| image::Luma([pat(0, 0, x, y, 0)]))
        .save(tmp.path().join("tv0_pv0_tl0_pl0.png"))
        .unwrap();
    GrayAlphaImage::from_fn(W, H, |x, y| image::LumaA([pat(1, 0, x, y, 0), 7]))
        .save(tmp.path().join("tv0_pv0_tl20_pl0.png"))
        .unwrap();
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.format.channels, 1);
    assert_eq!(ds.tensor.texels(), (W * H) as usize);
    for il in 0..2 {
        for y in 0..H {
            for x in 0..W {
                let t = (y * W + x) as usize;
                let want = f64::from(pat(il, 0, x, y, 0)) / 255.0;
                assert!((f64::from(ds.tensor.get(t, &[il, 0])) - want).abs() < 1e-6);
            }
        }
    }
    let info = probe_image(&tmp.path().join("tv0_pv0_tl20_pl0.png"), &Default::default()).unwrap();
    assert_eq!(info, ImageInfo { width: W as usize, height: H as usize, channels: 1, encoding: ValueEncoding::Unorm8 });
}

#[test]
fn rgba_png16_drops_alpha_and_scales_by_65535() {
    let tmp = tempfile::tempdir().unwrap();
    let val = |x: u32, y: u32, c: u32| -> u16 { (x * 9001 + y * 1234 + c * 20000 + 17) as u16 };
    for (k, tl) in [0, 40].iter().enumerate() {
        let img: ImageBuffer<Rgba<u16>, Vec<u16>> = ImageBuffer::from_fn(W, H, |x, y| {
            Rgba([val(x, y, 0) + k as u16, val(x, y, 1), val(x, y, 2), 999 + x as u16])
        });
        img.save(tmp.path().join(format!("tv10_pv20_tl{tl}_pl0.png"))).unwrap();
    }
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.format.encoding, ValueEncoding::Unorm16);
    assert_eq!(ds.format.channels, 3);
    for k in 0..2usize {
        for y in 0..H {
            for x in 0..W {
                for c in 0..3u32 {
                    let t = ((y * W + x) * 3 + c) as usize;
                    let raw = val(x, y, c) + if c == 0 { k as u16 } else { 0 };
                    let want = f64::from(raw) / 65535.0;
                    assert!((f64::from(ds.tensor.get(t, &[k, 0])) - want).abs() < 1e-7);
                }
            }
        }
    }
}

fn write_exr_rgb(path: &Path, f: impl Fn(usize, usize) -> (f32, f32, f32) + Sync) {
    exr::prelude::write_rgb_file(path, W as usize, H as usize, f).unwrap();
}

fn write_exr_y(path: &Path, values: Vec<f32>) {
    let ch = AnyChannel::new("Y", FlatSamples::F32(values));
    let layer = Layer::new(
        (W as usize, H as usize),
        LayerAttributes::default(),
        Encoding::default(),
        AnyChannels::sort(SmallVec::from_vec(vec![ch])),
    );
    exr::prelude::WritableImage::write(&Image::from_layer(layer)).to_file(path).unwrap();
}

fn exr_val(il: usize, x: usize, y: usize, c: usize) -> f32 {
    // Outside [0, 1] on purpose: EXR values are taken as is.
    (il as f32) * 10.0 + x as f32 * 0.25 - y as f32 * 1.5 + c as f32 * 100.0
}

#[test]
fn exr_float_rgb_exact_values() {
    let tmp = tempfile::tempdir().unwrap();
    for il in 0..2 {
        write_exr_rgb(&tmp.path().join(format!("tv5_pv0_tl{}_pl0.exr", il * 10)), move |x, y| {
            (exr_val(il, x, y, 0), exr_val(il, x, y, 1), exr_val(il, x, y, 2))
        });
    }
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.format.encoding, ValueEncoding::Float);
    assert_eq!(ds.format.channels, 3);
    for il in 0..2 {
        for y in 0..H as usize {
            for x in 0..W as usize {
                for c in 0..3 {
                    let t = (y * W as usize + x) * 3 + c;
                    assert_eq!(ds.tensor.get(t, &[il, 0]), exr_val(il, x, y, c), "il {il} x {x} y {y} c {c}");
                }
            }
        }
    }
}

#[test]
fn exr_half_rgb() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("img.exr");
    exr::prelude::write_rgb_file(&p, 3, 2, |x, y| {
        (f16::from_f32(x as f32 + 0.5), f16::from_f32(y as f32 * 2.0), f16::from_f32(-0.25))
    })
    .unwrap();
    let (info, v) = read_image(&p, false, &Default::default()).unwrap();
    assert_eq!(info, ImageInfo { width: 3, height: 2, channels: 3, encoding: ValueEncoding::Float });
    assert_eq!(&v[..6], &[0.5, 0.0, -0.25, 1.5, 0.0, -0.25]);
    assert_eq!(&v[9..12], &[0.5, 2.0, -0.25]);
}

#[test]
fn exr_luminance_only() {
    let tmp = tempfile::tempdir().unwrap();
    for il in 0..2 {
        let vals: Vec<f32> = (0..(W * H) as usize).map(|i| exr_val(il, i % W as usize, i / W as usize, 0)).collect();
        write_exr_y(&tmp.path().join(format!("TV0_PV0_TL{}_PL45.exr", 20 + il * 10)), vals);
    }
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.format.channels, 1);
    assert_eq!(ds.format.encoding, ValueEncoding::Float);
    for il in 0..2 {
        for i in 0..(W * H) as usize {
            assert_eq!(ds.tensor.get(i, &[il, 0]), exr_val(il, i % W as usize, i / W as usize, 0));
        }
    }
    assert_eq!(degs(ds.lights[1]), (30.0, 45.0));
}

#[test]
fn manifest_wins_over_names() {
    let tmp = tempfile::tempdir().unwrap();
    let sub = tmp.path().join("imgs");
    mkdir(&sub);
    // The names carry misleading tokens; the manifest's angles must be used.
    let files = ["a tv080 pv000 tl080 pl000.png", "b, with comma.png", "c.png", "d.png"];
    for (k, f) in files.iter().enumerate() {
        GrayImage::from_pixel(3, 3, image::Luma([k as u8 * 50])).save(sub.join(f)).unwrap();
    }
    // Not listed: ignored.
    GrayImage::new(3, 3).save(sub.join("tv10_pv0_tl10_pl0.png")).unwrap();
    let manifest = "  file , theta_v, phi_v, theta_l, phi_l  \n\
                    imgs/a tv080 pv000 tl080 pl000.png,0,0,0,0\n\
                    \"imgs/b, with comma.png\",0,0,45,-90\n\
                    \n\
                    imgs/c.png , 20 , 370 , 0 , 0\r\n\
                    imgs/d.png,20,10,45,270\n";
    std::fs::write(tmp.path().join("manifest.csv"), manifest).unwrap();
    let s = scan(tmp.path()).unwrap();
    assert!(s.from_manifest);
    assert_eq!(s.samples.len(), 4);
    assert_eq!(s.ignored, 1);
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.tensor.factor_dims(), &[2, 2]);
    assert_eq!(degs(ds.views[1]), (20.0, 10.0)); // 370° normalised
    assert_eq!(degs(ds.lights[1]), (45.0, 270.0)); // -90° normalised
                                                   // light 0 view 0: a; light 1 view 0: b; light 0 view 1: c; light 1 view 1: d.
    for (f, k) in [(0usize, 0u8), (2, 1), (1, 2), (3, 3)] {
        assert!((ds.tensor.image(f)[4] - f32::from(k * 50) / 255.0).abs() < 1e-6, "flat {f}");
        assert_eq!(ds.files[f], sub.join(files[k as usize]));
    }
}

#[test]
fn case_insensitive_tokens_and_extensions() {
    let tmp = tempfile::tempdir().unwrap();
    GrayImage::new(2, 2).save(tmp.path().join("x.png")).unwrap();
    std::fs::rename(tmp.path().join("x.png"), tmp.path().join("TV030_Pv000_tL015_PL090.PNG")).unwrap();
    let s = scan(tmp.path()).unwrap();
    assert_eq!(s.samples.len(), 1);
    assert_eq!(degs(s.samples[0].view), (30.0, 0.0));
    assert_eq!(degs(s.samples[0].light), (15.0, 90.0));
}

#[test]
fn theta_zero_views_with_different_phi_are_one_direction() {
    let tmp = tempfile::tempdir().unwrap();
    // UBO-style: the nadir view appears with different φ under different lights.
    for (name, v) in
        [("tv000_pv000_tl10_pl0", 1u8), ("tv000_pv090_tl20_pl0", 2), ("tv30_pv0_tl10_pl0", 3), ("tv30_pv0_tl20_pl0", 4)]
    {
        GrayImage::from_pixel(2, 2, image::Luma([v])).save(tmp.path().join(format!("{name}.png"))).unwrap();
    }
    let ds = load(tmp.path(), &opts()).unwrap();
    assert_eq!(ds.views.len(), 2);
    assert_eq!(degs(ds.views[0]), (0.0, 0.0));
    assert!((ds.tensor.get(0, &[1, 0]) - 2.0 / 255.0).abs() < 1e-7);
}

#[test]
fn linearize_applies_srgb_decode() {
    let tmp = tempfile::tempdir().unwrap();
    let vals = [0u8, 10, 128, 255];
    GrayImage::from_fn(4, 1, |x, _| image::Luma([vals[x as usize]]))
        .save(tmp.path().join("tv0_pv0_tl0_pl0.png"))
        .unwrap();
    let o = LoadOptions { linearize: true, ..Default::default() };
    let ds = load(tmp.path(), &o).unwrap();
    assert!(ds.format.linearized);
    for (t, &v) in vals.iter().enumerate() {
        let c = f64::from(v) / 255.0;
        let want = if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
        assert!((f64::from(ds.tensor.get(t, &[0, 0])) - want).abs() < 1e-6, "{v}");
    }
    // 128 is well below its linear value 0.2158 when not linearised, 0.502 otherwise.
    let plain = load(tmp.path(), &opts()).unwrap();
    assert!((plain.tensor.get(2, &[0, 0]) - 128.0 / 255.0).abs() < 1e-6);
}

#[test]
fn linearize_on_exr_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    write_exr_rgb(&tmp.path().join("tv0_pv0_tl0_pl0.exr"), |_, _| (0.5, 0.5, 0.5));
    let e = load(tmp.path(), &LoadOptions { linearize: true, ..Default::default() }).unwrap_err();
    assert!(matches!(e, DatasetError::LinearizeFloat { .. }), "{e}");
    assert!(e.to_string().contains("tv0_pv0_tl0_pl0.exr"), "{e}");
}

#[test]
fn progress_reports_every_image() {
    let tmp = tempfile::tempdir().unwrap();
    for tl in 0..3 {
        for tv in 0..4 {
            GrayImage::new(3, 3).save(tmp.path().join(format!("tv{}_pv0_tl{}_pl0.png", tv * 10, tl * 10))).unwrap();
        }
    }
    let calls = AtomicUsize::new(0);
    let max = AtomicUsize::new(0);
    let cb = |done: usize, total: usize| {
        assert_eq!(total, 12);
        calls.fetch_add(1, Ordering::SeqCst);
        max.fetch_max(done, Ordering::SeqCst);
    };
    let ds = load(tmp.path(), &LoadOptions { linearize: false, progress: Some(&cb), ..Default::default() }).unwrap();
    assert_eq!(ds.tensor.images(), 12);
    assert_eq!(calls.load(Ordering::SeqCst), 12);
    assert_eq!(max.load(Ordering::SeqCst), 12);
}

#[test]
fn read_image_into_checks_expectation_and_buffer() {
    let tmp = tempfile::tempdir().unwrap();
    let p: PathBuf = tmp.path().join("a.png");
    RgbImage::from_fn(3, 2, |x, y| Rgb([x as u8, y as u8, 200])).save(&p).unwrap();
    let info = probe_image(&p, &Default::default()).unwrap();
    assert_eq!(info, ImageInfo { width: 3, height: 2, channels: 3, encoding: ValueEncoding::Unorm8 });
    let mut out = vec![0.0f32; 18];
    read_image_into(&p, &info, false, &Default::default(), &mut out).unwrap();
    let (_, direct) = read_image(&p, false, &Default::default()).unwrap();
    assert_eq!(out, direct);
    assert!((out[3 * 3 + 1] - 1.0 / 255.0).abs() < 1e-7); // row 1, col 0, green = y
    let wrong = ImageInfo { channels: 1, ..info };
    let mut small = vec![0.0f32; 6];
    let e = read_image_into(&p, &wrong, false, &Default::default(), &mut small).unwrap_err();
    assert!(matches!(e, DatasetError::Unexpected { .. }) && e.to_string().contains("a.png"), "{e}");
    let e = read_image_into(&p, &info, false, &Default::default(), &mut small).unwrap_err();
    assert!(matches!(e, DatasetError::BufferSize { needed: 18, got: 6, .. }), "{e}");
}

#[test]
fn scan_does_not_require_a_grid() {
    let tmp = tempfile::tempdir().unwrap();
    GrayImage::new(2, 2).save(tmp.path().join("tv10_pv0_tl0_pl0.png")).unwrap();
    GrayImage::new(2, 2).save(tmp.path().join("tv20_pv0_tl30_pl0.png")).unwrap();
    let s = scan(tmp.path()).unwrap();
    assert_eq!(s.samples.len(), 2);
    assert!(!s.from_manifest);
    let e = dataset::grid(&s).unwrap_err();
    assert!(matches!(e, DatasetError::MissingPairs { count: 2, total: 4, .. }), "{e}");
}

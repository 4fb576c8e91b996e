//! OpenEXR files in CIE XYZ (UTIA style) load as linear sRGB, and the dataset records the colour space.

use exr::prelude::*;
use tt_io::colour::{ColourSpace, XYZ_TO_LINEAR_SRGB};
use tt_io::dataset::{load, read_image, LoadOptions};

/// Writes a 3 × 2 half-float PIZ EXR with channels X, Y, Z (written by the exr crate itself).
fn write_xyz(path: &std::path::Path, xyz: &[[f32; 3]]) {
    let ch = |k: usize, name: &str| {
        AnyChannel::new(name, FlatSamples::F16(xyz.iter().map(|p| f16::from_f32(p[k])).collect()))
    };
    let list: Vec<AnyChannel<FlatSamples>> = vec![ch(0, "X"), ch(1, "Y"), ch(2, "Z")];
    let enc = Encoding { compression: Compression::PIZ, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let layer = Layer::new((3, 2), LayerAttributes::default(), enc, AnyChannels::sort(list.into()));
    Image::from_layer(layer).write().to_file(path).unwrap();
}

#[test]
fn xyz_exr_is_converted_to_linear_srgb() {
    let tmp = tempfile::tempdir().unwrap();
    // D65 white at Y = 4 (HDR), the sRGB red primary, a grey, mid values, and black.
    let xyz = [
        [3.8019, 4.0, 4.3553],
        [0.4124, 0.2126, 0.0193],
        [0.0951, 0.1, 0.1089],
        [0.3, 0.5, 0.2],
        [0.7, 0.4, 0.9],
        [0.0, 0.0, 0.0],
    ];
    let file = tmp.path().join("tl000_pl000_tv000_pv000.exr");
    write_xyz(&file, &xyz);
    let (info, v) = read_image(&file, false, &Default::default()).unwrap();
    assert_eq!((info.width, info.height, info.channels), (3, 2, 3));
    for (k, p) in xyz.iter().enumerate() {
        // Independent reference: the half-rounded XYZ through the standard matrix.
        let h = p.map(|x| f64::from(f16::from_f32(x).to_f32()));
        for c in 0..3 {
            let m = XYZ_TO_LINEAR_SRGB[c];
            let want = m[0] * h[0] + m[1] * h[1] + m[2] * h[2];
            assert!((f64::from(v[3 * k + c]) - want).abs() < 1e-5, "pixel {k} channel {c}: {} vs {want}", v[3 * k + c]);
        }
    }
    // White stays white (R = G = B = 4 up to half rounding), red is red.
    assert!(v[..3].iter().all(|&x| (x - 4.0).abs() < 0.01), "{:?}", &v[..3]);
    assert!((v[3] - 1.0).abs() < 2e-3 && v[4].abs() < 2e-3 && v[5].abs() < 2e-3, "{:?}", &v[3..6]);
    let ds = load(tmp.path(), &LoadOptions::default()).unwrap();
    assert_eq!(ds.colour_space, ColourSpace::LinearSrgbFromXyz);
    assert_eq!(ds.tensor.as_slice(), &v[..]);
}

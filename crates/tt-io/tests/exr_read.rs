//! The direct OpenEXR read (`read_image`: the exr crate's block API, our PIZ decoder) against the exr crate's
//! whole-image read, the independent reference, on files the exr crate's writer makes: every compression our users'
//! files have, both line orders, sizes that are not multiples of a block, HALF and FLOAT channels, Y, RGB, RGBA and
//! XYZ; NaN and infinite samples, counted in every compression; and corrupt or truncated PIZ files, which must give
//! a typed error naming the file and never a panic.

use std::path::Path;

use exr::prelude::*;
use tt_io::dataset::{read_image, DatasetError};

/// A small deterministic generator (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// How the sample values look: `Smooth` is an HDR image (gradients, a highlight, noise, negative values), `Wild`
/// random finite bit patterns (many distinct values: the 16-bit wavelet and long Huffman codes), `Skewed` values
/// whose frequencies fall off geometrically (Huffman codes from 1 bit to well past the decoder's 14-bit first-level table),
/// `RunsAtEnd` noise in the first half of every 32-line PIZ block and a constant in the second (runs of equal
/// values, the run-length code, at the end of each block's data), `Constant` one value everywhere.
#[derive(Clone, Copy, Debug)]
enum Values {
    Smooth,
    Wild,
    Skewed,
    RunsAtEnd,
    Constant,
}

fn values(w: usize, h: usize, channel: usize, kind: Values, rng: &mut Rng) -> Vec<f32> {
    let mut v = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let s = match kind {
                Values::Smooth => {
                    let (u, t) = (x as f32 / w as f32, y as f32 / h as f32);
                    let d2 = (u - 0.6).powi(2) + (t - 0.3).powi(2);
                    let highlight = 40.0 * (-d2 * 80.0).exp();
                    0.2 + 0.5 * u * (1.0 + channel as f32 * 0.3) + highlight + 0.01 * rng.unit() - 0.05 * t
                }
                Values::Wild => loop {
                    let f = f32::from(f16::from_bits(rng.next() as u16));
                    if f.is_finite() {
                        break f;
                    }
                },
                Values::Skewed => {
                    // Level k (probability 2^-(k+1)) holds 2^k values: each about 2^-(2k+1) likely.
                    let k = rng.next().leading_zeros().min(12);
                    let index = (1u64 << k) | (rng.next() & ((1 << k) - 1));
                    f32::from(f16::from_bits(0x3c00 + index as u16))
                }
                Values::RunsAtEnd if y % 32 < 16 => 1.0 + rng.unit(),
                Values::RunsAtEnd => 0.5,
                Values::Constant => 2.0,
            };
            v.push(s);
        }
    }
    v
}

/// Writes one layer with the exr crate's writer; `half[c]` chooses HALF or FLOAT for channel `c`.
#[allow(clippy::too_many_arguments)]
fn write(
    path: &Path,
    names: &[&str],
    half: &[bool],
    (w, h): (usize, usize),
    compression: Compression,
    line_order: LineOrder,
    kind: Values,
    seed: u64,
) {
    let mut rng = Rng(seed);
    let channels =
        names.iter().zip(half).enumerate().map(|(c, (&name, &half))| (name, half, values(w, h, c, kind, &mut rng)));
    write_channels(path, (w, h), compression, line_order, channels.collect());
}

/// Writes one layer of `(name, half, values)` channels with the exr crate's writer (HALF where `half`).
fn write_channels(
    path: &Path,
    size: (usize, usize),
    compression: Compression,
    line_order: LineOrder,
    channels: Vec<(&str, bool, Vec<f32>)>,
) {
    let list: Vec<AnyChannel<FlatSamples>> = channels
        .into_iter()
        .map(|(name, half, v)| {
            let samples = if half {
                FlatSamples::F16(v.iter().map(|&x| f16::from_f32(x)).collect())
            } else {
                FlatSamples::F32(v)
            };
            AnyChannel::new(name, samples)
        })
        .collect();
    let enc = Encoding { compression, blocks: Blocks::ScanLines, line_order };
    let layer = Layer::new(size, LayerAttributes::default(), enc, AnyChannels::sort(list.into()));
    Image::from_layer(layer).write().to_file(path).unwrap();
}

/// The exr crate's whole-image read, kept channels picked and converted the way `read_image` documents: R, G, B
/// (alpha dropped), else X, Y, Z converted to linear sRGB, else Y.
fn reference(path: &Path) -> Vec<f32> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .unwrap();
    let list = &image.layer_data.channel_data.list;
    let find = |n: &str| list.iter().position(|c| c.name.to_string() == n);
    let (picked, xyz) = match (find("R"), find("G"), find("B"), find("X"), find("Y"), find("Z")) {
        (Some(r), Some(g), Some(b), ..) => (vec![r, g, b], false),
        (_, _, _, Some(x), Some(y), Some(z)) => (vec![x, y, z], true),
        (_, _, _, _, Some(y), _) => (vec![y], false),
        _ => panic!("no channels to pick"),
    };
    let pixels = image.layer_data.size.area();
    let mut out = vec![0f32; pixels * picked.len()];
    for (k, &ci) in picked.iter().enumerate() {
        let column: Vec<f32> = list[ci].sample_data.values_as_f32().collect();
        for (p, v) in column.into_iter().enumerate() {
            out[p * picked.len() + k] = v;
        }
    }
    if xyz {
        tt_io::colour::xyz_to_linear_srgb(&mut out);
    }
    out
}

fn assert_same_bits(path: &Path, what: &str) {
    let (info, got) = read_image(path, false, &Default::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
    let want = reference(path);
    assert_eq!(got.len(), want.len(), "{what}: {info}");
    let differ = got.iter().zip(&want).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
    assert_eq!(differ, 0, "{what}: {differ} of {} values differ from the exr crate's read", got.len());
}

const COMPRESSIONS: [Compression; 5] =
    [Compression::Uncompressed, Compression::RLE, Compression::ZIP1, Compression::ZIP16, Compression::PIZ];

#[test]
fn direct_read_equals_the_exr_crate_read() {
    let tmp = tempfile::tempdir().unwrap();
    let layouts: [(&[&str], &[bool]); 6] = [
        (&["R", "G", "B"], &[true, true, true]),
        (&["R", "G", "B"], &[false, false, false]),
        (&["A", "B", "G", "R"], &[true, true, false, true]),
        (&["Y"], &[true]),
        (&["X", "Y", "Z"], &[true, true, true]),
        (&["B", "G", "R", "Z", "depth"], &[true, true, true, false, false]),
    ];
    let sizes = [(128, 128), (37, 45), (1, 1), (131, 33), (3, 70)];
    let mut n = 0;
    for compression in COMPRESSIONS {
        for (names, half) in layouts {
            for size in sizes {
                for order in [LineOrder::Increasing, LineOrder::Decreasing] {
                    n += 1;
                    let path = tmp.path().join(format!("f{n}.exr"));
                    write(&path, names, half, size, compression, order, Values::Smooth, n);
                    assert_same_bits(&path, &format!("{compression:?} {names:?} {half:?} {size:?} {order:?}"));
                }
            }
        }
    }
}

/// NaN and infinite samples in kept channels, in the first and the second block of a file, are counted and refused
/// (`DatasetError::NonFinite`) in every compression and sample type; one in a dropped channel (alpha) is not counted.
#[test]
fn non_finite_samples_are_counted_in_every_compression() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (16usize, 40usize);
    // (channel, x, y, value): R in the first 32-line block, G and B in the second, A dropped.
    let bad = [(0usize, 0usize, 3usize, f32::NAN), (1, 5, 35, f32::INFINITY), (2, 15, 39, f32::NEG_INFINITY)];
    for compression in COMPRESSIONS {
        for half in [true, false] {
            let path = tmp.path().join(format!("nan-{compression:?}-{half}.exr"));
            let channels = ["R", "G", "B", "A"]
                .iter()
                .enumerate()
                .map(|(c, &name)| {
                    let mut v: Vec<f32> = (0..w * h).map(|p| 0.25 + (p % 7) as f32 * 0.5 + c as f32).collect();
                    for &(bc, x, y, value) in &bad {
                        if bc == c {
                            v[y * w + x] = value;
                        }
                    }
                    if name == "A" {
                        v[7] = f32::NAN;
                    }
                    (name, half, v)
                })
                .collect();
            write_channels(&path, (w, h), compression, LineOrder::Increasing, channels);
            match read_image(&path, false, &Default::default()) {
                Err(DatasetError::NonFinite { file, count }) => {
                    assert_eq!(count, bad.len(), "{compression:?}, half {half}");
                    assert_eq!(file, path);
                }
                other => panic!("{compression:?}, half {half}: expected a non-finite error, got {other:?}"),
            }
        }
    }
}

/// Random bit patterns: more than 2¹⁴ distinct values in a block (the 16-bit wavelet step), long Huffman codes,
/// FLOAT channels whose two 16-bit halves are separate wavelet planes.
#[test]
fn direct_read_equals_the_exr_crate_read_on_wild_values() {
    let tmp = tempfile::tempdir().unwrap();
    let layouts: [(&[&str], &[bool]); 3] =
        [(&["R", "G", "B"], &[true, true, true]), (&["R", "G", "B"], &[false, false, true]), (&["Y"], &[false])];
    let mut n = 0;
    for compression in [Compression::PIZ, Compression::ZIP16, Compression::RLE] {
        for (names, half) in layouts {
            for size in [(600, 70), (257, 31)] {
                n += 1;
                let path = tmp.path().join(format!("w{n}.exr"));
                write(&path, names, half, size, compression, LineOrder::Increasing, Values::Wild, 1000 + n);
                assert_same_bits(&path, &format!("wild {compression:?} {names:?} {half:?} {size:?}"));
            }
        }
    }
}

/// The Huffman decoder's paths: codes longer than its first-level table (and than OpenEXR's 14 bits), a 1-bit
/// code, run-length codes ending a block, blocks narrower and wider than the decoder's 8-byte reads.
#[test]
fn direct_read_equals_the_exr_crate_read_on_code_length_extremes() {
    let tmp = tempfile::tempdir().unwrap();
    let mut n = 0;
    for kind in [Values::Skewed, Values::RunsAtEnd, Values::Constant] {
        for (names, half) in [(&["R", "G", "B"][..], &[true, true, true][..]), (&["Y"][..], &[false][..])] {
            for size in [(1200, 64), (96, 40), (5, 33), (1, 1)] {
                n += 1;
                let path = tmp.path().join(format!("x{n}.exr"));
                write(&path, names, half, size, Compression::PIZ, LineOrder::Increasing, kind, 2000 + n);
                assert_same_bits(&path, &format!("{kind:?} {names:?} {half:?} {size:?}"));
            }
        }
    }
}

/// Truncated files and corrupted bytes in PIZ blocks: a typed error naming the file or, where the damage leaves
/// a decodable block, the same values as the exr crate's read; never a panic.
#[test]
fn corrupt_piz_blocks_are_typed_errors() {
    for (kind, size) in [(Values::Smooth, (67, 70)), (Values::Skewed, (300, 40))] {
        corrupt_piz_blocks(kind, size);
    }
}

fn corrupt_piz_blocks(kind: Values, size: (usize, usize)) {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good.exr");
    write(&good, &["R", "G", "B"], &[true, true, true], size, Compression::PIZ, LineOrder::Increasing, kind, 7);
    let bytes = std::fs::read(&good).unwrap();
    let bad = tmp.path().join("bad.exr");
    // The pixel data starts after the header and the offset table, whose first entry points just past itself.
    let blocks = exr::meta::MetaData::read_from_file(&good, false).unwrap().headers[0].chunk_count;
    let word = |p: usize| u64::from_le_bytes(bytes[p..p + 8].try_into().unwrap()) as usize;
    let header_end = (0..bytes.len() - 8).find(|&p| word(p) == p + 8 * blocks).unwrap() + 8 * blocks;
    let check_error = |what: &str| match read_image(&bad, false, &Default::default()) {
        Err(DatasetError::Corrupt { file, detail }) => {
            assert_eq!(file, bad, "{what}");
            assert!(!detail.is_empty(), "{what}");
            None
        }
        Err(DatasetError::NonFinite { file, .. }) => {
            assert_eq!(file, bad, "{what}");
            None
        }
        Err(e) => panic!("{what}: not a Corrupt error: {e}"),
        Ok((_, v)) => Some(v),
    };
    for cut in (header_end..bytes.len()).step_by(97).chain([bytes.len() - 1]) {
        std::fs::write(&bad, &bytes[..cut]).unwrap();
        assert!(
            check_error(&format!("{kind:?} cut at {cut}")).is_none(),
            "{kind:?}: a file cut at {cut} of {} read",
            bytes.len()
        );
    }
    let (mut errors, mut same) = (0, 0);
    let mut rng = Rng(99);
    for trial in 0..400 {
        let mut b = bytes.clone();
        for _ in 0..1 + trial % 3 {
            let at = header_end + (rng.next() as usize) % (bytes.len() - header_end);
            b[at] ^= 1 << (rng.next() % 8);
        }
        std::fs::write(&bad, &b).unwrap();
        match check_error(&format!("{kind:?} trial {trial}")) {
            None => errors += 1,
            Some(v) => {
                // The damage left a decodable stream: the exr crate must decode the same values.
                if let Ok(img) = std::panic::catch_unwind(|| reference(&bad)) {
                    assert!(v.iter().zip(&img).all(|(a, b)| a.to_bits() == b.to_bits()), "{kind:?} trial {trial}");
                }
                same += 1;
            }
        }
    }
    assert!(errors > 0 && errors + same == 400, "{kind:?}: {errors} errors, {same} decoded");
}

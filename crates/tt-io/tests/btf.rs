//! `.btf` reading: round trips of known factorisations (written by the independent writer in `common/`) to known
//! texels, one error per inconsistency, and the streamed fit against the in-memory fit.

mod common;

use common::btf_writer::{quant, write_dfmf, write_fmf, Factor, Spec};
use tt_core::fit::{fit, fit_source, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::source::{BlockSource, TexelBlocks};
use tt_core::{Ranks, Source, TtError};
use tt_io::btf::{BtfError, BtfFile, BtfFormat};

/// A deterministic value in [-1, 1).
fn rnd(state: &mut u64) -> f64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

fn dirs(n: usize, theta_max: f32, phase: f32) -> Vec<(f32, f32)> {
    // φ runs over (-π, π], as btflib's cart2sph2 (atan2) writes it.
    (0..n).map(|k| (theta_max * (k + 1) as f32 / (n + 1) as f32, phase + 2.0 * k as f32 - 3.0)).collect()
}

/// Factors with decreasing singular values, quantised to the scalar size.
fn factors(nch: usize, rows: usize, cols: usize, comps: usize, s: u8, seed: u64) -> Vec<Factor> {
    let mut st = seed;
    (0..nch)
        .map(|_| {
            let sig: Vec<f64> = (0..comps).map(|k| quant(4.0 / (1 << k) as f64, s)).collect();
            let u = (0..rows * comps).map(|_| quant(rnd(&mut st) * 0.5, s)).collect();
            let sxv = (0..cols * comps).map(|i| quant(rnd(&mut st) * sig[i % comps] * 0.5, s)).collect();
            Factor { s: sig, u, sxv }
        })
        .collect()
}

fn dfmf_spec(nv: usize, nl: usize, w: u32, h: u32, comps: usize, s: u8) -> Spec {
    let f = factors(3, nv * nl, (w * h) as usize, comps, s, 7 + nv as u64);
    let mut sp = Spec::dfmf(dirs(nv, 1.2, 0.1), dirs(nl, 1.3, -0.2), w, h, f);
    sp.scalar = s;
    sp
}

/// The texels an independent decoder expects, in f64: `out[(l·nV + v)·T + t]`.
fn reference(sp: &Spec) -> Vec<f64> {
    let (nv, nl) = (sp.views.len(), sp.lights.len());
    let nch = sp.channel_names.len();
    let px = (sp.width * sp.height) as usize;
    let t = px * nch;
    let fmf = !sp.signature.starts_with("!DFMF");
    let mut out = vec![0f64; nl * nv * t];
    for l in 0..nl {
        for v in 0..nv {
            for p in 0..px {
                let mut vals = vec![0f64; nch];
                for (c, val) in vals.iter_mut().enumerate() {
                    let (f, row) =
                        if fmf { (&sp.factors[0], (v * nl + l) * nch + c) } else { (&sp.factors[c], v * nl + l) };
                    let k = f.s.len();
                    *val = (0..k).map(|j| f.u[row * k + j] * f.sxv[p * k + j]).sum();
                }
                if !fmf && sp.colour_model == 11 {
                    let e = 1e-5;
                    let y = vals[0].exp() - e;
                    let (u, w) = (vals[1] * (y + e), vals[2] * (y + e));
                    vals = vec![y + 1.13983 * w, y - 0.39465 * u - 0.5806 * w, y + 2.03211 * u];
                }
                if fmf && sp.drr != 0 {
                    vals.iter_mut().for_each(|x| *x = x.exp() - 1e-5);
                }
                for (c, &x) in vals.iter().enumerate() {
                    let x = if sp.cosine != 0 { x / f64::from(sp.lights[l].0).cos() } else { x };
                    out[(l * nv + v) * t + p * nch + c] = x;
                }
            }
        }
    }
    out
}

fn write(bytes: &[u8]) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.btf");
    std::fs::write(&p, bytes).unwrap();
    (dir, p)
}

/// Decodes with blocks whose edges fall inside pixels and checks every texel against the reference.
fn check_round_trip(sp: &Spec, bytes: &[u8], tol: f64) {
    let (_d, p) = write(bytes);
    let f = BtfFile::open(&p).unwrap();
    let want = reference(sp);
    let t = f.texels();
    let n = f.factor_dims().iter().product::<usize>();
    assert_eq!(n * t, want.len());
    let max = want.iter().fold(0f64, |a, x| a.max(x.abs()));
    let mut worst = 0f64;
    let mut edges: Vec<usize> = [0, 7, 8, 29].into_iter().filter(|&e| e < t).collect();
    edges.push(t);
    for w in edges.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let mut out = vec![f32::NAN; n * (t1 - t0)];
        f.read_block(t0, t1, &mut out).unwrap();
        // Every value written (a NaN left behind would not show in the max below).
        assert!(out.iter().all(|x| x.is_finite()), "block {t0}..{t1} left values unwritten");
        for fi in 0..n {
            for tt in t0..t1 {
                worst = worst.max((f64::from(out[fi * (t1 - t0) + tt - t0]) - want[fi * t + tt]).abs());
            }
        }
    }
    assert!(worst <= tol * max, "worst |decoded − reference| = {worst:e} (max value {max})");
    let d = f.to_tensor().unwrap();
    let [nl, nv] = [f.info().lights.len(), f.info().views.len()];
    let mut img = vec![0f32; t];
    f.decode_image(nl - 1, nv - 2, &mut img).unwrap();
    let whole = d.image((nl - 1) * nv + nv - 2);
    let worst = img.iter().zip(whole).fold(0f32, |a, (x, y)| a.max((x - y).abs()));
    assert!(f64::from(worst) <= tol * max, "one image against the whole decode: {worst:e}");
}

#[test]
fn dfmf_half_rgb_round_trip_and_header() {
    let sp = dfmf_spec(4, 5, 7, 3, 4, 2);
    let bytes = write_dfmf(&sp);
    check_round_trip(&sp, &bytes, 1e-6);
    let (_d, p) = write(&bytes);
    let f = BtfFile::open(&p).unwrap();
    let i = f.info();
    assert_eq!((i.signature.as_str(), i.format, i.version), ("!DFMF08FCR", BtfFormat::Dfmf, 4));
    assert_eq!((i.width, i.height, i.texels(), i.factor_dims()), (7, 3, 63, [5, 4]));
    assert_eq!((i.measurement_setup.as_str(), i.image_sensor.as_str()), ("Bonn test dome", "test sensor"));
    assert_eq!((i.ppmm, i.rgb_scale, i.cosine_flag, i.xml.as_str()), (7.5, [1.0, 0.9, 1.1], false, "<measurement/>"));
    assert_eq!(i.channel_names, ["R", "G", "B"]);
    assert_eq!(i.channels[1].components, 4);
    assert_eq!(i.channels[1].scalar_bytes, 2);
    // Angles as stored, with negative φ folded into [0°, 360°).
    for (d, &(t, ph)) in i.views.iter().zip(&sp.views) {
        assert!((d.theta - f64::from(t)).abs() < 1e-7);
        assert!((d.phi - f64::from(ph).rem_euclid(std::f64::consts::TAU)).abs() < 1e-6, "{} vs {ph}", d.phi);
    }
    assert!((i.lights[1].phi_deg() - (-0.2f64 + 2.0 - 3.0).to_degrees().rem_euclid(360.0)).abs() < 1e-4);
    let text = tt_io::btf::describe(i, &p);
    assert!(text.contains("4 views (") && text.contains("5 lights (") && text.contains("!DFMF08FCR"), "{text}");
}

#[test]
fn dfmf_float_colour_model_11_with_cosine_flag() {
    let mut sp = dfmf_spec(3, 4, 5, 4, 3, 4);
    sp.colour_model = 11;
    sp.cosine = 1;
    check_round_trip(&sp, &write_dfmf(&sp), 2e-6);
}

#[test]
fn dfmf_double_and_version_1_header() {
    let mut sp = dfmf_spec(2, 3, 4, 2, 2, 8);
    sp.version = 1;
    sp.channel_names = vec!["R".into(), "G".into(), "B".into()];
    check_round_trip(&sp, &write_dfmf(&sp), 1e-6);
}

#[test]
fn fmf_interleaved_rows_and_log_range() {
    let (nv, nl, w, h) = (3, 2, 4, 3);
    let f = factors(1, 3 * nv * nl, w * h, 3, 4, 99).remove(0);
    let mut sp = Spec::dfmf(dirs(nv, 1.0, 0.3), dirs(nl, 1.1, 0.0), w as u32, h as u32, vec![f]);
    sp.channel_names = vec!["R".into(), "G".into(), "B".into()];
    sp.signature = "!FMF12FCER".into();
    sp.scalar = 4;
    sp.drr = 1;
    check_round_trip(&sp, &write_fmf(&sp), 2e-6);
    sp.signature = "!FMF06FC".into();
    sp.drr = 0;
    check_round_trip(&sp, &write_fmf(&sp), 2e-6);
}

/// The fused AVX2 decoder (colour model, cosine scale and interleave in the GEMM's tile epilogue) against the GEMM
/// path with the scalar colour model, on blocks cutting pixels at either edge, both nonlinear transforms (the ones
/// it decodes): within the f32 sums' rounding carried through exp_fast (2e-7 relative) and the colour matrix.
#[test]
fn fused_decoder_matches_the_scalar_path() {
    use tt_core::Isa;
    if Isa::host() < Isa::Avx2Fma {
        eprintln!("no AVX2 here: only the scalar path exists");
        return;
    }
    let mut cm11 = dfmf_spec(5, 7, 13, 5, 24, 4);
    cm11.colour_model = 11;
    cm11.cosine = 1;
    let f = factors(1, 3 * 3 * 4, 9 * 5, 7, 4, 5).remove(0);
    let mut fmf = Spec::dfmf(dirs(3, 1.0, 0.3), dirs(4, 1.1, 0.0), 9, 5, vec![f]);
    fmf.channel_names = vec!["R".into(), "G".into(), "B".into()];
    fmf.signature = "!FMF12FCER".into();
    fmf.scalar = 4;
    fmf.drr = 1;
    // Half floats, so that U is packed as f16.
    let mut cm11_half = dfmf_spec(4, 6, 9, 7, 16, 2);
    cm11_half.colour_model = 11;
    let files = [
        ("colour model 11", write_dfmf(&cm11)),
        ("colour model 11, half floats", write_dfmf(&cm11_half)),
        ("FMF", write_fmf(&fmf)),
    ];
    for (name, bytes) in files {
        let (_d, p) = write(&bytes);
        let f = BtfFile::open(&p).unwrap();
        let (t, n) = (f.texels(), f.factor_dims().iter().product::<usize>());
        for (t0, t1) in [(0, t), (1, t - 1), (2, 50), (50, 51), (3, (3 + 48 * 3 + 1).min(t)), (t - 5, t)] {
            let (mut fused, mut scalar) = (vec![f32::NAN; n * (t1 - t0)], vec![f32::NAN; n * (t1 - t0)]);
            f.decode_block_at(Isa::host(), t0, t1, &mut fused).unwrap();
            f.decode_block_at(Isa::Scalar, t0, t1, &mut scalar).unwrap();
            let max = scalar.iter().fold(0f32, |a, x| a.max(x.abs()));
            for (i, (&a, &b)) in fused.iter().zip(&scalar).enumerate() {
                assert!(
                    (a - b).abs() <= 4e-7 * b.abs() + 1e-6 * max,
                    "{name}, block {t0}..{t1}: row {} texel {}: fused {a} against {b}",
                    i / (t1 - t0),
                    i % (t1 - t0)
                );
            }
        }
    }
}

fn open_err(bytes: &[u8]) -> BtfError {
    let (_d, p) = write(bytes);
    BtfFile::open(&p).unwrap_err()
}

/// The error's field (Invalid/Unsupported/Short) or kind, and that the message names the file.
fn field(e: &BtfError) -> String {
    let s = e.to_string();
    assert!(s.contains("m.btf"), "{s}");
    match e {
        BtfError::Invalid { field, .. } | BtfError::Unsupported { field, .. } => field.clone(),
        BtfError::Short { field, .. } => format!("short: {field}"),
        BtfError::Signature { .. } => "signature".into(),
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn every_inconsistency_gets_its_error() {
    let base = dfmf_spec(2, 3, 3, 2, 2, 2);
    let good = write_dfmf(&base);
    let with = |f: &dyn Fn(&mut Spec)| {
        let mut s = base.clone();
        f(&mut s);
        field(&open_err(&write_dfmf(&s)))
    };
    assert_eq!(field(&open_err(b"!NOTABTF0000000")), "signature");
    assert_eq!(with(&|s| s.signature = "!PVF06FC".into()), "signature");
    assert_eq!(with(&|s| s.signature = "!BDIF06R2!".into()), "signature");
    assert_eq!(with(&|s| s.version = 9), "header version");
    assert_eq!(with(&|s| s.header_size_adjust = 4), "header size");
    assert_eq!(with(&|s| s.colour_model = 3), "colour model");
    assert_eq!(with(&|s| s.scalar = 3), "channel 0 scalar size");
    assert_eq!(with(&|s| s.rows = Some(7)), "channel 0 rows");
    assert_eq!(with(&|s| s.cols = Some(5)), "channel 0 cols");
    assert_eq!(with(&|s| s.max_components = Some(1)), "channel 0 components");
    assert_eq!(with(&|s| s.views[1].0 = 1.6), "view 1 direction");
    assert_eq!(with(&|s| s.lights[2].0 = -0.1), "light 2 direction");
    assert_eq!(
        with(&|s| {
            let mut l = vec![s.lights.clone(); 2];
            l[1][1].1 += 0.5;
            s.lights_per_view = Some(l);
        }),
        "view 1 light list"
    );
    assert_eq!(
        with(&|s| {
            let mut l = vec![s.lights.clone(); 2];
            l[1].pop();
            s.lights_per_view = Some(l);
        }),
        "view 1 light list"
    );
    // A short file, and trailing bytes.
    assert_eq!(field(&open_err(&good[..good.len() - 1])), "short: channel 2 SxV");
    assert_eq!(field(&open_err(&good[..300])), "short: channel names");
    let mut long = good.clone();
    long.push(0);
    assert_eq!(field(&open_err(&long)), "file length");
    // Counts the file cannot hold are refused before anything is allocated.
    let header_end = 10 + u32::from_le_bytes(good[10..14].try_into().unwrap()) as usize;
    let mut huge = good.clone();
    huge[header_end..header_end + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert_eq!(field(&open_err(&huge)), "short: view directions");
}

#[test]
fn huge_component_count_is_short_not_an_allocation() {
    let base = dfmf_spec(2, 3, 3, 2, 2, 2);
    let mut b = write_dfmf(&base);
    // Patch channel 0's component count (after max components, colour model, mean and transform) to 2^30.
    let header_end = 10 + u32::from_le_bytes(b[10..14].try_into().unwrap()) as usize;
    let dirs_bytes = 4 + 2 * (8 + 4 + 3 * 8) + 8 + 4;
    let ch0 = header_end + dirs_bytes + 4 + 4 + 12 + 36;
    b[header_end + dirs_bytes..header_end + dirs_bytes + 4].copy_from_slice(&(1u32 << 30).to_le_bytes());
    assert_eq!(b[ch0], 2, "scalar size of channel 0");
    b[ch0 + 1..ch0 + 5].copy_from_slice(&(1u32 << 30).to_le_bytes());
    assert_eq!(field(&open_err(&b)), "short: channel 0 S");
}

/// A source whose second block fails.
struct Failing<'a>(&'a BtfFile);

impl TexelBlocks for Failing<'_> {
    fn texels(&self) -> usize {
        self.0.texels()
    }
    fn factor_dims(&self) -> &[usize] {
        self.0.factor_dims()
    }
    fn read_block(&self, t0: usize, t1: usize, out: &mut [f32]) -> tt_core::Result<()> {
        if t0 > 0 {
            return Err(TtError::Read { what: "failing.btf".into(), detail: "disk on fire".into() });
        }
        self.0.read_block(t0, t1, out)
    }
}

#[test]
fn streamed_fit_equals_in_memory_fit() {
    // 96 × 64 × 3 = 18432 texels: more than one block of every pass.
    let sp = dfmf_spec(4, 5, 96, 64, 3, 2);
    let (_d, p) = write(&write_dfmf(&sp));
    let f = BtfFile::open(&p).unwrap();
    let d = f.to_tensor().unwrap();
    let want = reference(&sp);
    let worst = d.as_slice().iter().zip(&want).fold(0f64, |a, (&x, &y)| a.max((f64::from(x) - y).abs()));
    assert!(worst < 1e-5, "decoded tensor vs reference: {worst:e}");
    let opts = FitOptions { ranks: Ranks::from([(ILLUM, 3), (VIEW, 2)]), ..Default::default() };
    let mem = fit(&d, &[ILLUM, VIEW], &opts).unwrap();
    let bs = BlockSource::new(&f);
    let st = fit_source(Source::Blocks(&bs), &[ILLUM, VIEW], &opts, &|_| {}).unwrap();
    assert!(mem.stats.rel_error() > 1e-3, "the test needs a truncation error");
    assert!((st.stats.rel_error() - mem.stats.rel_error()).abs() < 1e-6);
    for (a, b) in st.u.iter().zip(&mem.u) {
        for c in 0..a.ncols() {
            let sign = if a.column(c).dot(&b.column(c)) < 0.0 { -1.0 } else { 1.0 };
            let diff = (a.column(c) * sign - b.column(c)).amax();
            assert!(diff < 1e-5, "mode matrix column {c}: {diff:e}");
        }
    }
    let (bs_a, bs_b) = (st.basis.values(), mem.basis.values());
    let (tt_core::BasisValues::F32(x), tt_core::BasisValues::F32(y)) = (bs_a, bs_b) else { panic!("f32 bases") };
    let (x, y): (&[f32], &[f32]) = (x.as_ref().as_ref(), y.as_ref().as_ref());
    let scale = y.iter().fold(0f32, |a, v| a.max(v.abs()));
    let worst = x.iter().zip(y).fold(0f32, |a, (p, q)| a.max((p.abs() - q.abs()).abs()));
    assert!(worst <= 1e-4 * scale, "basis {worst:e}");

    // A failing block read comes back as the source's typed error, not a panic.
    let fail = Failing(&f);
    let bs = BlockSource::new(&fail);
    let e = fit_source(Source::Blocks(&bs), &[ILLUM, VIEW], &opts, &|_| {}).unwrap_err();
    assert!(matches!(&e, TtError::Read { what, .. } if what == "failing.btf"), "{e}");
}

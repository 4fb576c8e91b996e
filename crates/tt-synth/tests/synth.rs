//! Properties of the synthetic BTF: determinism, value range, shadows and parallax that move the right way, the
//! data tensor's layout, and the folder writer (names, manifest, held-out pairs, formats).

use std::path::Path;

use tt_core::Direction;
use tt_io::write::{srgb_decode, ImageFileFormat};
use tt_synth::{paper_directions, write_set, Naming, Preset, Radiance, Synth, SynthOptions, WriteOptions};

fn deg(t: f64, p: f64) -> Direction {
    Direction::from_degrees(t, p).unwrap()
}

fn synth(preset: Preset, res: usize) -> Synth {
    Synth::new(SynthOptions { preset, res, seed: 11 }).unwrap()
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64
}

fn mean_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from((x - y).abs())).sum::<f64>() / a.len() as f64
}

/// Luminance-ish grey image (mean of RGB), linear.
fn grey(img: &[f32]) -> Vec<f32> {
    img.chunks_exact(3).map(|p| (srgb_decode(p[0]) + srgb_decode(p[1]) + srgb_decode(p[2])) / 3.0).collect()
}

#[test]
fn renders_are_deterministic_and_in_range() {
    for preset in Preset::all() {
        let a = synth(preset, 32).render(deg(30.0, 60.0), deg(45.0, 200.0));
        let b = synth(preset, 32).render(deg(30.0, 60.0), deg(45.0, 200.0));
        assert_eq!(a.len(), 32 * 32 * 3);
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "{preset}");
        assert!(a.iter().all(|v| (0.0..=1.0).contains(v)), "{preset}");
        // A different seed is a different surface.
        let c =
            Synth::new(SynthOptions { preset, res: 32, seed: 12 }).unwrap().render(deg(30.0, 60.0), deg(45.0, 200.0));
        assert!(mean_abs_diff(&a, &c) > 0.01, "{preset}");
        // Not a blank image: real spatial variation.
        let m = mean(&a);
        let var = a.iter().map(|&x| (f64::from(x) - m).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(var.sqrt() > 0.05, "{preset}: std {}", var.sqrt());
    }
}

#[test]
fn shadows_move_with_the_light() {
    let s = synth(Preset::Coins, 64);
    let from_px = s.render(deg(0.0, 0.0), deg(75.0, 0.0));
    let from_mx = s.render(deg(0.0, 0.0), deg(75.0, 180.0));
    assert!(mean_abs_diff(&from_px, &from_mx) > 0.08, "{}", mean_abs_diff(&from_px, &from_mx));
    // Overhead light is brighter on average than grazing light (cosine falloff plus shadows).
    let overhead = mean(&grey(&s.render(deg(0.0, 0.0), deg(0.0, 0.0))));
    let grazing = mean(&grey(&s.render(deg(0.0, 0.0), deg(75.0, 0.0))));
    assert!(overhead > 1.5 * grazing, "overhead {overhead} grazing {grazing}");

    // Direction: texels just to the −x side (image left) of a tall step up are shadowed by a light from +x
    // (φ = 0) and lit by a light from −x.
    let n = s.res();
    let h = s.heightfield();
    let (gp, gm) = (grey(&from_px), grey(&from_mx));
    let (mut sum_p, mut sum_m, mut count) = (0.0, 0.0, 0);
    for r in 0..n {
        for c in 0..n - 3 {
            let here = h[r * n + c];
            let right = h[r * n + c + 3];
            if right - here > 0.012 {
                sum_p += f64::from(gp[r * n + c]);
                sum_m += f64::from(gm[r * n + c]);
                count += 1;
            }
        }
    }
    assert!(count > 20, "{count}");
    assert!(sum_p < 0.6 * sum_m, "left of steps: light from +x {sum_p}, from −x {sum_m} over {count}");

    // Same for a light from +y (φ = 90°): the texels *below* a step up in the image are shadowed.
    let from_py = grey(&s.render(deg(0.0, 0.0), deg(75.0, 90.0)));
    let from_my = grey(&s.render(deg(0.0, 0.0), deg(75.0, 270.0)));
    let (mut sp, mut sm, mut k) = (0.0, 0.0, 0);
    for r in 3..n {
        for c in 0..n {
            // Row r − 3 is higher in the image (texture +y).
            if h[(r - 3) * n + c] - h[r * n + c] > 0.012 {
                sp += f64::from(from_py[r * n + c]);
                sm += f64::from(from_my[r * n + c]);
                k += 1;
            }
        }
    }
    assert!(k > 20 && sp < 0.6 * sm, "below steps: light from +y {sp}, from −y {sm} over {k}");
}

#[test]
fn parallax_shifts_with_the_view() {
    // Seen from θ = 45° toward +x, raised features appear shifted toward −x (reference point x shows the surface
    // at x + h·tanθ): the best alignment of the oblique image onto the straight-down one is a positive shift.
    // Corn: high relief everywhere (the coins' weave is low and fine, and dominates a whole-image alignment).
    let n = 64;
    let s = synth(Preset::Corn, n);
    let top = grey(&s.render(deg(0.0, 0.0), deg(0.0, 0.0)));
    let side = grey(&s.render(deg(45.0, 0.0), deg(0.0, 0.0)));
    let err = |shift: i64| -> f64 {
        let mut e = 0.0;
        for r in 0..n {
            for c in 0..n {
                let c2 = (c as i64 + shift).rem_euclid(n as i64) as usize;
                e += f64::from(side[r * n + c] - top[r * n + c2]).powi(2);
            }
        }
        e
    };
    let best = (-8..=8).min_by(|&a, &b| err(a).total_cmp(&err(b))).unwrap();
    // Kernel tops (h ≈ 0.03–0.06) move by 2–4 texels at N = 64.
    assert!((1..=5).contains(&best), "best shift {best}");
    // Seen from φ = 180° the shift reverses.
    let side_m = grey(&s.render(deg(45.0, 180.0), deg(0.0, 0.0)));
    let err_m = |shift: i64| -> f64 {
        let mut e = 0.0;
        for r in 0..n {
            for c in 0..n {
                let c2 = (c as i64 + shift).rem_euclid(n as i64) as usize;
                e += f64::from(side_m[r * n + c] - top[r * n + c2]).powi(2);
            }
        }
        e
    };
    let best_m = (-8..=8).min_by(|&a, &b| err_m(a).total_cmp(&err_m(b))).unwrap();
    assert!((-5..=-1).contains(&best_m), "best shift from φ=180°: {best_m}");
    assert!(err(best) < 0.8 * err(0));
    // And no vertical shift for a view along x: the best y shift is 0.
    let err_y = |shift: i64| -> f64 {
        let mut e = 0.0;
        for r in 0..n {
            let r2 = (r as i64 + shift).rem_euclid(n as i64) as usize;
            for c in 0..n {
                let c2 = (c as i64 + best).rem_euclid(n as i64) as usize;
                e += f64::from(side[r * n + c] - top[r2 * n + c2]).powi(2);
            }
        }
        e
    };
    let best_y = (-4..=4).min_by(|&a, &b| err_y(a).total_cmp(&err_y(b))).unwrap();
    assert_eq!(best_y, 0);
}

#[test]
fn tensor_layout_matches_single_renders() {
    let s = synth(Preset::Corn, 16);
    let views = [deg(0.0, 0.0), deg(30.0, 90.0), deg(50.0, 200.0)];
    let lights = [deg(10.0, 0.0), deg(60.0, 300.0)];
    let d = s.tensor(&views, &lights).unwrap();
    assert_eq!(d.factor_dims(), &[2, 3]);
    assert_eq!(d.texels(), 16 * 16 * 3);
    for (il, &l) in lights.iter().enumerate() {
        for (iv, &v) in views.iter().enumerate() {
            assert_eq!(d.image(il * 3 + iv), s.render(v, l).as_slice(), "light {il} view {iv}");
        }
    }
    assert!(s.tensor(&[], &lights).is_err());
    let mut wrong = vec![0.0; 5];
    assert!(s.render_into(views[0], lights[0], &mut wrong).is_err());
    assert!(Synth::new(SynthOptions { res: 2, ..Default::default() }).is_err());
}

/// The brightest 1 % of texels under mirror geometry (view θ = 20°, light opposite at 20°: the half vector is the
/// normal of flat texels), and their mean linear radiance there over that with the light 10° further off.
fn mirror_falloff(preset: Preset) -> (f64, f64) {
    let s = synth(preset, 64);
    let grey_lin = |img: Vec<f32>| -> Vec<f32> { img.chunks_exact(3).map(|p| (p[0] + p[1] + p[2]) / 3.0).collect() };
    let view = deg(20.0, 0.0);
    let at = grey_lin(s.render_as(view, deg(20.0, 180.0), Radiance::Linear));
    let off = grey_lin(s.render_as(view, deg(30.0, 180.0), Radiance::Linear));
    let mut idx: Vec<usize> = (0..at.len()).collect();
    idx.sort_by(|&i, &j| at[j].total_cmp(&at[i]));
    let top = &idx[..at.len() / 100];
    let sum = |img: &[f32]| top.iter().map(|&i| f64::from(img[i])).sum::<f64>();
    (sum(&at) / top.len() as f64, sum(&at) / sum(&off))
}

#[test]
fn lacquer_highlights_are_sharp() {
    // The lacquer's flat tile tops flash at the mirror direction and fall off within 10° of the light; the coins'
    // and corn's broader lobes keep most of their peak.
    let (peak, lacquer) = mirror_falloff(Preset::Lacquer);
    let (coins_peak, coins) = mirror_falloff(Preset::Coins);
    let (_, corn) = mirror_falloff(Preset::Corn);
    assert!(peak > 10.0 && peak > 2.0 * coins_peak, "lacquer peak {peak}, coins {coins_peak}");
    assert!(lacquer > 4.0 && lacquer > 3.0 * coins.max(corn), "falloff lacquer {lacquer}, coins {coins}, corn {corn}");
}

fn read_manifest(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("manifest.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("file,theta_v,phi_v,theta_l,phi_l"));
    lines.map(|l| l.split(',').map(str::to_string).collect()).collect()
}

fn small_opts<'a>() -> WriteOptions<'a> {
    WriteOptions::new(vec![deg(0.0, 0.0), deg(30.0, 30.0)], vec![deg(0.0, 0.0), deg(45.0, 90.0), deg(60.0, 330.0)])
}

#[test]
fn writes_ubo_names_with_manifest_and_heldout() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("set");
    let s = synth(Preset::Coins, 16);
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let progress = |_done: usize, total: usize| {
        assert_eq!(total, 6 + 3);
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let opts = WriteOptions { heldout: 3, progress: Some(&progress), ..small_opts() };
    let sum = write_set(&s, &out, &opts).unwrap();
    assert_eq!((sum.images, sum.heldout), (6, 3));
    assert_eq!(calls.load(std::sync::atomic::Ordering::Relaxed), 9);
    let f = out.join("tv030_pv030").join("00005 tl060 pl330 tv030 pv030.png");
    assert!(f.is_file(), "{f:?}");
    assert!(out.join("tv000_pv000").join("00000 tl000 pl000 tv000 pv000.png").is_file());
    let rows = read_manifest(&out);
    assert_eq!(rows.len(), 6);
    assert_eq!(rows[4], ["tv030_pv030/00004 tl045 pl090 tv030 pv030.png", "30", "30", "45", "90"]);
    // The written image is the in-memory render, quantised to 8 bits.
    let img = image::open(&f).unwrap().into_rgb8().into_raw();
    let r = s.render(deg(30.0, 30.0), deg(60.0, 330.0));
    assert!(img.iter().zip(&r).all(|(&a, &b)| (f32::from(a) - b * 255.0).abs() <= 0.5 + 1e-3));
    // No temporary files left behind.
    for e in std::fs::read_dir(out.join("tv030_pv030")).unwrap() {
        assert!(!e.unwrap().file_name().to_string_lossy().starts_with('.'));
    }

    // Held-out: sibling folder, manifest with exact angles, directions off the grid, images match renders.
    let hd = sum.heldout_dir.clone().unwrap();
    assert_eq!(hd, tmp.path().join("set-heldout"));
    let rows = read_manifest(&hd);
    assert_eq!(rows.len(), 3);
    for (row, &(v, l)) in rows.iter().zip(&sum.heldout_pairs) {
        let num = |k: usize| row[k].parse::<f64>().unwrap();
        assert!((num(1) - v.theta_deg()).abs() < 1e-6 && (num(2) - v.phi_deg()).abs() < 1e-6);
        assert!((num(3) - l.theta_deg()).abs() < 1e-6 && (num(4) - l.phi_deg()).abs() < 1e-6);
        assert!(opts.views.iter().all(|g| g.angle_to(v) >= 5f64.to_radians() - 1e-9));
        assert!(opts.lights.iter().all(|g| g.angle_to(l) >= 5f64.to_radians() - 1e-9));
        assert!(v.theta_deg() > 0.0 && v.theta_deg() <= 30.0 + 1e-9, "capped at the views' largest θ");
        assert!(l.theta_deg() > 0.0 && l.theta_deg() <= 60.0 + 1e-9);
        let img = image::open(hd.join(&row[0])).unwrap().into_rgb8().into_raw();
        let r = s.render(v, l);
        assert!(img.iter().zip(&r).all(|(&a, &b)| (f32::from(a) - b * 255.0).abs() <= 0.5 + 1e-3));
    }
    // Deterministic: the same synth picks the same held-out pairs.
    let again = write_set(&s, &tmp.path().join("again"), &WriteOptions { heldout: 3, ..small_opts() }).unwrap();
    assert_eq!(again.heldout_pairs, sum.heldout_pairs);
}

#[test]
fn writes_utia_and_plain_names() {
    let tmp = tempfile::tempdir().unwrap();
    let s = synth(Preset::Corn, 16);
    let out = tmp.path().join("utia");
    write_set(&s, &out, &WriteOptions { naming: Naming::Utia, manifest: false, ..small_opts() }).unwrap();
    let mut names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names.len(), 6, "{names:?}");
    assert!(names.contains(&"tl045_pl090_tv030_pv030.png".to_string()), "{names:?}");
    assert!(!out.join("manifest.csv").exists());

    let out = tmp.path().join("plain");
    write_set(&s, &out, &WriteOptions { naming: Naming::Plain, ..small_opts() }).unwrap();
    let rows = read_manifest(&out);
    assert_eq!(rows[1], ["img00001.png", "0", "0", "45", "90"]);
    assert!(out.join("img00005.png").is_file());
    // Plain names without a manifest would lose the angles.
    let e = write_set(
        &s,
        &tmp.path().join("bad"),
        &WriteOptions { naming: Naming::Plain, manifest: false, ..small_opts() },
    );
    assert!(e.is_err());
    // Fractional angles that round to the same name are refused for UTIA names.
    let clash = WriteOptions::new(vec![deg(10.2, 0.0), deg(10.4, 0.0)], vec![deg(0.0, 0.0)]);
    let e = write_set(&s, &tmp.path().join("clash"), &WriteOptions { naming: Naming::Utia, ..clash }).unwrap_err();
    assert!(e.to_string().contains("tv010"), "{e}");
}

#[test]
fn writes_png16_and_exr() {
    let tmp = tempfile::tempdir().unwrap();
    let s = synth(Preset::Coins, 16);
    let opts = WriteOptions::new(vec![deg(30.0, 30.0)], vec![deg(45.0, 90.0)]);
    let r = s.render(deg(30.0, 30.0), deg(45.0, 90.0));

    let out = tmp.path().join("p16");
    write_set(&s, &out, &WriteOptions { format: ImageFileFormat::Png16, naming: Naming::Utia, ..opts }).unwrap();
    let img = image::open(out.join("tl045_pl090_tv030_pv030.png")).unwrap();
    assert_eq!(img.color(), image::ColorType::Rgb16);
    let px = img.into_rgb16().into_raw();
    assert!(px.iter().zip(&r).all(|(&a, &b)| (f32::from(a) - b * 65535.0).abs() <= 0.5 + 0.01));

    let opts = WriteOptions::new(vec![deg(30.0, 30.0)], vec![deg(45.0, 90.0)]);
    let out = tmp.path().join("exr");
    write_set(&s, &out, &WriteOptions { format: ImageFileFormat::Exr, naming: Naming::Utia, ..opts }).unwrap();
    let p = out.join("tl045_pl090_tv030_pv030.exr");
    let img = exr::prelude::read_first_rgba_layer_from_file(
        &p,
        |res, _| vec![[0f32; 3]; res.width() * res.height()],
        |buf: &mut Vec<[f32; 3]>, pos, (r, g, b, _a): (f32, f32, f32, f32)| buf[pos.y() * 16 + pos.x()] = [r, g, b],
    )
    .unwrap();
    let got: Vec<f32> = img.layer_data.channel_data.pixels.iter().flatten().copied().collect();
    let linear = s.render_as(deg(30.0, 30.0), deg(45.0, 90.0), Radiance::Linear);
    assert_eq!(got, linear, "a float EXR holds the linear radiance exactly");
}

/// Reads every channel of an EXR file with the exr crate: (compression, [(name, is half, samples as f32)]).
fn read_exr_channels(p: &Path) -> (exr::compression::Compression, Vec<(String, bool, Vec<f32>)>) {
    use exr::prelude::*;
    let img = read().no_deep_data().largest_resolution_level().all_channels().first_valid_layer().all_attributes();
    let img = img.from_file(p).unwrap();
    let chans = img
        .layer_data
        .channel_data
        .list
        .iter()
        .map(|c| {
            let (half, v) = match &c.sample_data {
                FlatSamples::F16(v) => (true, v.iter().map(|x| x.to_f32()).collect()),
                FlatSamples::F32(v) => (false, v.clone()),
                FlatSamples::U32(v) => (false, v.iter().map(|&x| x as f32).collect()),
            };
            (c.name.to_string(), half, v)
        })
        .collect();
    (img.layer_data.encoding.compression, chans)
}

#[test]
fn exr_sets_hold_half_float_hdr_radiance_with_the_chosen_compression() {
    use exr::compression::Compression;
    use tt_io::write::ExrCompression;
    let tmp = tempfile::tempdir().unwrap();
    let n = 48;
    let s = synth(Preset::Coins, n);
    // Mirror geometry: the half vector is the normal, so the flat coin faces show their specular peak.
    let (v, l) = (deg(30.0, 0.0), deg(30.0, 180.0));
    let linear = s.render_as(v, l, Radiance::Linear);
    let display = s.render(v, l);
    for (c, want) in [
        (ExrCompression::Piz, Compression::PIZ),
        (ExrCompression::Zip, Compression::ZIP16),
        (ExrCompression::None, Compression::Uncompressed),
    ] {
        let out = tmp.path().join(format!("{c:?}"));
        let opts = WriteOptions { heldout: 2, ..WriteOptions::new(vec![v], vec![l]) };
        let w = write_set(
            &s,
            &out,
            &WriteOptions { format: ImageFileFormat::ExrHalf { compression: c }, naming: Naming::Utia, ..opts },
        )
        .unwrap();
        let (comp, chans) = read_exr_channels(&out.join("tl030_pl180_tv030_pv000.exr"));
        assert_eq!(comp, want);
        let names: Vec<&str> = chans.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["B", "G", "R"], "sorted RGB channels");
        assert!(chans.iter().all(|c| c.1), "half-float samples");
        for (k, rgb) in linear.chunks_exact(3).enumerate() {
            for (ci, name) in ["R", "G", "B"].iter().enumerate() {
                let got = chans.iter().find(|c| c.0 == *name).unwrap().2[k];
                assert_eq!(got, exr::prelude::f16::from_f32(rgb[ci]).to_f32(), "texel {k} {name}");
            }
        }
        // Real HDR: the highlights are far above 1 and several times the median, where the display image is
        // clipped into [0, 1].
        let max = linear.iter().copied().fold(0f32, f32::max);
        let mut sorted = linear.clone();
        sorted.sort_by(f32::total_cmp);
        let median = sorted[sorted.len() / 2];
        assert!(max > 2.0 && max > 5.0 * median, "max {max} median {median}");
        assert!(display.iter().all(|x| (0.0..=1.0).contains(x)));
        // Held-out images come in the same format.
        let held = w.heldout_dir.unwrap();
        let first = std::fs::read_dir(&held)
            .unwrap()
            .filter_map(|e| e.ok())
            .find(|e| e.path().extension().is_some_and(|x| x == "exr"));
        let (hc, hch) = read_exr_channels(&first.unwrap().path());
        assert_eq!(hc, want);
        assert!(hch.iter().all(|c| c.1));
    }
}

#[test]
#[ignore = "throughput report, not a check: cargo test --release -p tt-synth -- --ignored --nocapture"]
fn report_throughput() {
    let (views, lights) = paper_directions();
    let s = synth(Preset::Coins, 128);
    let t = std::time::Instant::now();
    let d = s.tensor(&views, &lights).unwrap();
    let secs = t.elapsed().as_secs_f64();
    println!("{:.2} M texel-samples/s", (d.images() * 128 * 128) as f64 / secs / 1e6);
}

//! End-to-end tests of the `tt` binary on small `tt synth` sets: the pipeline, `compress` = `fit`, and every
//! documented bad input (non-zero exit, one clear `error:` line naming the culprit, no output file left behind).

mod common;

use std::path::{Path, PathBuf};

use common::{coins_set as synth_set, fails, json_num, ok, s};

#[test]
fn fit_compress_render_eval_pipeline() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path(), &[]);
    let full = t.path().join("full.safetensors");
    let j = ok(&["fit", s(&set), "-o", s(&full), "--json", "-q"]);
    for key in ["illum_rank", "view_rank", "basis", "rel_error", "error_bound", "rms", "iterations", "seconds"] {
        assert!(j.contains(&format!("\"{key}\":")), "{key} missing: {j}");
    }
    assert!(j.contains("\"timings\":{\"load\":") && j.contains("\"decompose\":") && j.contains("\"basis\":"));
    assert_eq!(json_num(&j, "illum_rank"), 21.0);
    assert_eq!(json_num(&j, "view_rank"), 37.0);
    let small = t.path().join("small.safetensors");
    let report = t.path().join("report");
    let c = ok(&[
        "compress",
        s(&full),
        "-o",
        s(&small),
        "--illum-rank",
        "5",
        "--view-rank",
        "30",
        "--report",
        s(&report),
        "--json",
    ]);
    let rel = json_num(&c, "rel_error");
    assert!(rel > 0.0 && rel <= json_num(&c, "error_bound") * (1.0 + 1e-9), "{c}");
    for f in ["report.md", "table.md", "table.json", "sheet.png", "spectra.png"] {
        assert!(report.join(f).is_file(), "{f} missing");
    }
    let info = ok(&["info", s(&small), "--json"]);
    assert_eq!(json_num(&info, "basis"), 150.0);
    let out = t.path().join("r.png");
    ok(&["render", s(&small), "--view", "20,30", "--light", "40,100", "-o", s(&out)]);
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (12, 12));
    let sphere = t.path().join("sphere.exr");
    ok(&[
        "render",
        s(&small),
        "--view",
        "0,0",
        "--light",
        "0,0",
        "--surface",
        "sphere",
        "--size",
        "32x24",
        "-o",
        s(&sphere),
    ]);
    assert!(sphere.is_file());
    let orbit = t.path().join("orbit.png");
    ok(&["render", s(&small), "--view", "0,0", "--light", "45,0", "--orbit-light", "3", "-o", s(&orbit), "-q"]);
    for f in ["orbit_000.png", "orbit_001.png", "orbit_002.png", "orbit.gif"] {
        assert!(t.path().join(f).is_file(), "{f} missing");
    }
    let e = ok(&["eval", s(&full), s(&set.with_file_name("set-heldout")), "--json"]);
    assert!(e.contains("\"images\":[{\"file\":"), "{e}");
    assert!(json_num(&e, "psnr") > 15.0, "{e}");
    // Evaluating at the sampled directions reproduces the inputs (full rank: only 8-bit rounding remains).
    let e = ok(&["eval", s(&full), s(&set), "--json", "--interp", "barycentric"]);
    assert!(json_num(&e, "rms") < 0.01, "{e}");
}

#[test]
fn compress_equals_fit_at_the_same_ranks() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path(), &[]);
    let full = t.path().join("full.safetensors");
    ok(&["fit", s(&set), "-o", s(&full), "-q"]);
    let direct = t.path().join("direct.safetensors");
    let jd = ok(&["fit", s(&set), "-o", s(&direct), "--illum-rank", "6", "--view-rank", "9", "--tol", "0", "--json"]);
    let comp = t.path().join("comp.safetensors");
    let jc =
        ok(&["compress", s(&full), "-o", s(&comp), "--illum-rank", "6", "--view-rank", "9", "--tol", "0", "--json"]);
    let (a, b) = (json_num(&jd, "rel_error"), json_num(&jc, "rel_error"));
    assert!((a - b).abs() <= 1e-4 * a, "fit {a} vs compress {b}");
    let (ra, rb) = (t.path().join("a.png"), t.path().join("b.png"));
    ok(&["render", s(&direct), "--view", "25,40", "--light", "35,200", "-o", s(&ra), "--bits", "16"]);
    ok(&["render", s(&comp), "--view", "25,40", "--light", "35,200", "-o", s(&rb), "--bits", "16"]);
    let read = |p: &Path| image::open(p).unwrap().to_rgb32f().into_raw();
    let (x, y) = (read(&ra), read(&rb));
    let diff = x.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(diff < 2e-3, "renders differ by {diff}");
    // A rank left out keeps the model's: compressing the 6 × 9 model's light mode alone to 4 keeps its view rank 9.
    let lights = t.path().join("lights.safetensors");
    let jl = ok(&["compress", s(&direct), "-o", s(&lights), "--illum-rank", "4", "--json"]);
    assert_eq!((json_num(&jl, "illum_rank"), json_num(&jl, "view_rank")), (4.0, 9.0), "{jl}");
    fails(&["compress", s(&direct), "-o", s(&lights), "--view-rank", "10"], "the model's view rank 9");
}

#[test]
fn demo_runs_end_to_end() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("demo");
    let o = ok(&["demo", s(&out), "--small", "-q"]);
    assert!(o.contains("eval") && o.contains("PSNR"), "{o}");
    for f in ["plane.png", "sphere.png", "orbit/orbit.gif", "report/report.md", "coins-11x37.safetensors"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

/// A hash of a file's bytes (std's SipHash with its fixed keys: the same bytes give the same value in every run).
fn file_hash(p: &Path) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    std::fs::read(p).unwrap().hash(&mut h);
    h.finish()
}

#[test]
fn the_same_folder_and_options_give_byte_identical_model_files() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path(), &[]);
    let runs: [&[&str]; 3] =
        [&["--illum-rank", "5", "--view-rank", "9"], &["--f16"], &["--method", "pca", "--basis", "40"]];
    for (k, opts) in runs.iter().enumerate() {
        let (a, b) = (t.path().join(format!("a{k}.safetensors")), t.path().join(format!("b{k}.safetensors")));
        for out in [&a, &b] {
            let mut args = vec!["fit", s(&set), "-o", s(out), "-q"];
            args.extend_from_slice(opts);
            ok(&args);
        }
        assert_eq!(file_hash(&a), file_hash(&b), "tt fit {opts:?} twice gave different files");
        let bytes = std::fs::read(&a).unwrap();
        assert!(!bytes.windows(13).any(|w| w == b"x.fit_seconds"), "fit time in the file of {opts:?}");
    }
    // The fit time goes into the file only when asked.
    let timed = t.path().join("timed.safetensors");
    ok(&["fit", s(&set), "-o", s(&timed), "-q", "--record-time"]);
    assert!(std::fs::read(&timed).unwrap().windows(13).any(|w| w == b"x.fit_seconds"));
}

#[test]
fn help_states_the_conventions() {
    for cmd in [vec!["--help"], vec!["render", "--help"], vec!["fit", "--help"]] {
        let h = ok(&cmd);
        assert!(h.contains("degrees") && h.contains("counter-clockwise") && h.contains("from the surface to the"));
    }
}

/// Copies a folder tree.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

fn first_image(dir: &Path) -> PathBuf {
    let mut stack = vec![dir.to_path_buf()];
    let mut found = Vec::new();
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "png" || x == "exr") {
                found.push(p);
            }
        }
    }
    found.sort();
    found.remove(0)
}

fn no_output(p: &Path) {
    assert!(!p.exists(), "{} was left behind", p.display());
    let dir = p.parent().unwrap();
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp"), "temporary file {name} left behind");
    }
}

#[test]
fn bad_inputs_fail_cleanly() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path(), &["--no-manifest", "--naming", "utia"]);
    let outdir = t.path().join("out");
    std::fs::create_dir_all(&outdir).unwrap();
    let model = outdir.join("m.safetensors");

    // Missing folder.
    fails(&["fit", s(&t.path().join("nope")), "-o", s(&model)], "nope");
    no_output(&model);

    // Corrupt image.
    let bad = t.path().join("corrupt");
    copy_dir(&set, &bad);
    let victim = first_image(&bad);
    std::fs::write(&victim, b"not a png at all").unwrap();
    fails(&["fit", s(&bad), "-o", s(&model)], victim.file_name().unwrap().to_str().unwrap());
    no_output(&model);

    // Inconsistent image size.
    let sized = t.path().join("sized");
    copy_dir(&set, &sized);
    let victim = first_image(&sized);
    image::RgbImage::new(5, 7).save(&victim).unwrap();
    fails(&["fit", s(&sized), "-o", s(&model)], victim.file_name().unwrap().to_str().unwrap());
    no_output(&model);

    // Duplicate direction: a second file with the same angles.
    let dup = t.path().join("dup");
    copy_dir(&set, &dup);
    let victim = first_image(&dup);
    let twin = victim.with_file_name(format!("copy_{}", victim.file_name().unwrap().to_str().unwrap()));
    std::fs::copy(&victim, &twin).unwrap();
    fails(&["fit", s(&dup), "-o", s(&model)], "copy_");
    no_output(&model);

    // Missing grid pair.
    let gap = t.path().join("gap");
    copy_dir(&set, &gap);
    std::fs::remove_file(first_image(&gap)).unwrap();
    fails(&["fit", s(&gap), "-o", s(&model)], "no image");
    no_output(&model);

    // Unparseable angles in a manifest.
    let man = t.path().join("man");
    copy_dir(&set, &man);
    let img = first_image(&man);
    let name = img.file_name().unwrap().to_str().unwrap().to_string();
    std::fs::write(man.join("manifest.csv"), format!("file,theta_v,phi_v,theta_l,phi_l\n{name},abc,0,0,0\n")).unwrap();
    fails(&["fit", s(&man), "-o", s(&model)], "manifest.csv");
    no_output(&model);

    // NaN in an EXR.
    let exr_set = t.path().join("exrset");
    ok(&["synth", "coins", s(&exr_set), "--res", "8", "--format", "exr", "--naming", "utia"]);
    let victim = first_image(&exr_set);
    let px: Vec<f32> = (0..8 * 8).map(|k| if k == 5 { f32::NAN } else { 0.5 }).collect();
    exr::prelude::write_rgb_file(&victim, 8, 8, |x, y| {
        let v = px[y * 8 + x];
        (v, v, v)
    })
    .unwrap();
    fails(&["fit", s(&exr_set), "-o", s(&model)], victim.file_name().unwrap().to_str().unwrap());
    no_output(&model);

    // A rank too large, and a zero rank.
    fails(&["fit", s(&set), "-o", s(&model), "--illum-rank", "22"], "--illum-rank");
    fails(&["fit", s(&set), "-o", s(&model), "--view-rank", "0"], "--view-rank");
    no_output(&model);

    // Good model for the remaining cases.
    ok(&["fit", s(&set), "-o", s(&model), "-q"]);
    let r = outdir.join("r.png");
    fails(&["render", s(&model), "--view", "abc", "--light", "0,0", "-o", s(&r)], "--view");
    fails(&["render", s(&model), "--view", "95,0", "--light", "0,0", "-o", s(&r)], "--view");
    fails(&["render", s(&model), "--view", "0,0", "--light", "0,0", "-o", s(&r), "--surface", "torus"], "--surface");
    fails(&["render", s(&model), "--view", "0,0", "--light", "0,0", "-o", s(&r), "--interp", "cubic"], "--interp");
    fails(&["render", s(&model), "--view", "0,0", "--light", "0,0", "-o", s(&outdir.join("r.bmp"))], "r.bmp");
    fails(&["render", s(&model), "--view", "0,0", "--light", "0,0", "-o", s(&t.path().join("no/dir/r.png"))], "no/dir");
    no_output(&r);
    let c = outdir.join("c.safetensors");
    fails(&["compress", s(&model), "-o", s(&c), "--illum-rank", "30", "--view-rank", "3"], "--illum-rank");
    no_output(&c);

    // A truncated model file and one with a changed byte.
    let bytes = std::fs::read(&model).unwrap();
    let trunc = outdir.join("trunc.safetensors");
    std::fs::write(&trunc, &bytes[..bytes.len() / 2]).unwrap();
    fails(&["render", s(&trunc), "--view", "0,0", "--light", "0,0", "-o", s(&r)], "trunc.safetensors");
    fails(&["info", s(&trunc)], "trunc.safetensors");
    let mut changed = bytes.clone();
    let k = changed.len() - 100;
    changed[k] ^= 0x10;
    let altered = outdir.join("altered.safetensors");
    std::fs::write(&altered, &changed).unwrap();
    fails(&["render", s(&altered), "--view", "0,0", "--light", "0,0", "-o", s(&r)], "altered.safetensors");
    fails(&["eval", s(&altered), s(&set)], "altered.safetensors");
    no_output(&r);
}

/// Reads an 8-bit PNG's RGB samples.
fn png_rgb(p: &Path) -> Vec<u8> {
    image::open(p).unwrap().into_rgb8().into_raw()
}

#[test]
fn hdr_exr_pipeline_exposure_and_relative_error() {
    let tmp = tempfile::tempdir().unwrap();
    let set = synth_set(tmp.path(), &["--format", "exr"]);
    let held = tmp.path().join("set-heldout");
    let model = tmp.path().join("m.safetensors");
    ok(&["fit", s(&set), "-o", s(&model)]);
    let info = ok(&["info", s(&model), "--json"]);
    assert!(info.contains("\"colour_space\":\"linear-srgb\""), "{info}");
    // eval on float data: PSNR (peak 1) and the relative RMS error, which must match the text report.
    let j = ok(&["eval", s(&model), s(&held), "--json"]);
    let rel = json_num(&j, "rel_rms");
    assert!(rel > 0.0 && rel < 1.0, "{j}");
    let text = ok(&["eval", s(&model), s(&held)]);
    assert!(text.contains(&format!("{rel:.4}")), "{text}");
    // EXR output is linear and unclipped; PNG output is 2^EV · value, clamped, sRGB-encoded.
    let exr = tmp.path().join("r.exr");
    let view = ["--view", "30,0", "--light", "30,180"];
    ok(&[&["render", s(&model), "-o", s(&exr)][..], &view[..]].concat());
    let (_, lin) = tt_io::dataset::read_image(&exr, false, &Default::default()).unwrap();
    assert!(lin.iter().any(|&x| x > 1.0), "highlights above 1 survive in EXR output");
    for ev in ["0", "-2"] {
        let png = tmp.path().join(format!("r{ev}.png"));
        ok(&[&["render", s(&model), "-o", s(&png), "--exposure", ev][..], &view[..]].concat());
        let gain = 2f32.powf(ev.parse().unwrap());
        let got = png_rgb(&png);
        for (&g, &x) in got.iter().zip(&lin) {
            let want = (tt_io::write::srgb_encode((x * gain).clamp(0.0, 1.0)) * 255.0).round();
            assert!((f32::from(g) - want).abs() <= 1.0, "EV {ev}: {g} vs {want} (linear {x})");
        }
    }
    fails(&[&["render", s(&model), "-o", s(&exr), "--exposure", "1"][..], &view[..]].concat(), "--exposure");
}

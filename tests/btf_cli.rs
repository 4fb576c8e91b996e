//! End-to-end tests of `tt info`, `tt fit` and `tt eval` on a small `.btf` file written by the independent writer
//! of `crates/tt-io/tests/common/`.

#[path = "../crates/tt-io/tests/common/btf_writer.rs"]
mod btf_writer;
mod common;

use btf_writer::{random_dfmf, random_dfmf_spec, write_dfmf};
use common::tt;

/// A 4-view × 5-light DFMF file of 6 × 5 RGB texels, C = 3, half floats.
fn small_dfmf() -> Vec<u8> {
    random_dfmf([4, 5, 6, 5, 3], 3, 1.0, 0.25)
}

#[test]
fn a_nonlinear_colour_model_is_decoded_and_says_why() {
    // Colour model 11 (log Y, U/Y, V/Y) is not linear in the factors: the fit decodes, once into memory when the
    // data fits the budget, else in every pass, says which and why, and at full rank still reproduces the samples.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("cm11.btf");
    let mut sp = random_dfmf_spec([4, 5, 6, 5, 3], 3, 1.0, 0.25);
    sp.colour_model = 11;
    std::fs::write(&f, write_dfmf(&sp)).unwrap();
    let fs = f.to_str().unwrap();
    for (memory, path) in [("1G", "decoded once into memory"), ("4K", "decoded block by block in every pass")] {
        let m = dir.path().join(format!("m{memory}.safetensors"));
        let o = tt(&["--memory", memory, "fit", fs, "-o", m.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains(path) && out.contains("colour model 11 is not linear"), "{memory}: {out}");
        let o = tt(&["eval", m.to_str().unwrap(), fs, "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let rms = v["rms"].as_f64().unwrap();
        assert!(rms < 1e-5, "{memory}: full-rank eval RMS {rms}");
    }
}

#[test]
fn info_fit_eval_on_a_btf_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("mat.btf");
    std::fs::write(&f, small_dfmf()).unwrap();
    let fs = f.to_str().unwrap();
    let o = tt(&["info", fs]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("!DFMF08FCR") && out.contains("4 views") && out.contains("5 lights"), "{out}");
    assert!(out.contains("6×5, 3 channel(s)") && out.contains("decoded"), "{out}");

    let m = dir.path().join("m.safetensors");
    let ms = m.to_str().unwrap();
    let o = tt(&["fit", fs, "-o", ms, "--illum-rank", "5", "--view-rank", "4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("from the file's own factors") && out.contains("stages"), "{out}");
    // Full rank: the model reproduces the file's samples.
    let o = tt(&["eval", ms, fs, "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let rms: f64 =
        out.split("\"rms\":").nth(1).and_then(|r| r.split([',', '}']).next()).unwrap().trim().parse().unwrap();
    assert!(rms < 1e-5, "full-rank eval RMS {rms}: {out}");

    // `--samples 3` compares 3 of the 20 samples, evenly spaced over l·n_view + v (0, 6, 13), each with the same
    // figures as in the whole evaluation of a reduced model.
    let small = dir.path().join("small.safetensors");
    let o = tt(&["fit", fs, "-o", small.to_str().unwrap(), "--illum-rank", "2", "--view-rank", "2", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eval = |extra: &[&str]| -> serde_json::Value {
        let o = tt(&[&["eval", small.to_str().unwrap(), fs, "--json"][..], extra].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (all, some) = (eval(&[]), eval(&["--samples", "3"]));
    let files = |v: &serde_json::Value| -> Vec<String> {
        v["images"].as_array().unwrap().iter().map(|i| i["file"].as_str().unwrap().to_string()).collect()
    };
    assert_eq!(files(&all).len(), 20);
    let picked = files(&some);
    assert_eq!(picked.len(), 3);
    for (name, want) in picked.iter().zip(["light 0 view 0", "light 1 view 2", "light 3 view 1"]) {
        assert!(name.ends_with(want), "{name} is not {want}");
        let a = all["images"].as_array().unwrap().iter().find(|i| i["file"] == name.as_str()).unwrap();
        let b = some["images"].as_array().unwrap().iter().find(|i| i["file"] == name.as_str()).unwrap();
        assert_eq!(a["rms"], b["rms"], "{name}");
    }
    let o = tt(&["eval", small.to_str().unwrap(), fs, "--samples", "0"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--samples"));

    // A lying file: one error line naming the file and the field, no model written.
    let mut bad = small_dfmf();
    bad.truncate(bad.len() - 3);
    let b = dir.path().join("bad.btf");
    std::fs::write(&b, bad).unwrap();
    let m2 = dir.path().join("m2.safetensors");
    let o = tt(&["fit", b.to_str().unwrap(), "-o", m2.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && !err.contains("panicked"), "{err}");
    assert!(err.contains("bad.btf") && err.contains("channel 2 SxV"), "{err}");
    assert!(!m2.exists());
}

//! End-to-end tests of PCA models (`--method pca --basis K`, one joint `illum*view` mode) through the `tt` binary:
//! fit, compress, render, eval on held-out directions, info, and the bad inputs (one clear error, nothing written).

mod common;

use common::{coins_set, fails, json_num, ok, s};

#[test]
fn pca_fit_render_eval_info() {
    let t = tempfile::tempdir().unwrap();
    let set = coins_set(t.path(), &[]);
    let held = set.with_file_name("set-heldout");

    // All 777 basis images: every sample is reproduced (only the 8-bit rounding of the inputs remains).
    let full = t.path().join("pca-full.safetensors");
    let j = ok(&["fit", s(&set), "-o", s(&full), "--method", "pca", "--json", "-q"]);
    assert_eq!(json_num(&j, "basis"), 777.0, "{j}");
    let e = ok(&["eval", s(&full), s(&set), "--json", "--interp", "barycentric"]);
    assert!(json_num(&e, "rms") < 0.01, "{e}");

    // 111 basis images: the fit's error, a held-out evaluation, renders of a plane and a sphere.
    let pca = t.path().join("pca.safetensors");
    let j = ok(&["fit", s(&set), "-o", s(&pca), "--method", "pca", "--basis", "111", "--json", "-q"]);
    assert_eq!(json_num(&j, "basis"), 111.0, "{j}");
    let rel = json_num(&j, "rel_error");
    assert!(rel > 0.0 && rel < 0.5, "{j}");
    let e = ok(&["eval", s(&pca), s(&held), "--json"]);
    assert!(json_num(&e, "psnr") > 15.0, "{e}");
    let e_train = ok(&["eval", s(&pca), s(&set), "--json", "--interp", "barycentric"]);
    // At the sampled directions the eval RMS is the fit's own error, which the fit measures from its residual.
    let (eval_rms, fit_rms) = (json_num(&e_train, "rms"), json_num(&j, "rms"));
    eprintln!("PCA 111: eval RMS {eval_rms}, fit RMS {fit_rms}");
    assert!((eval_rms - fit_rms).abs() < 0.02 * fit_rms, "{e_train} {j}");
    let plane = t.path().join("plane.png");
    ok(&["render", s(&pca), "--view", "30,45", "--light", "60,200", "-o", s(&plane), "-q"]);
    let sphere = t.path().join("sphere.png");
    ok(&[
        "render",
        s(&pca),
        "--view",
        "20,270",
        "--light",
        "45,135",
        "--surface",
        "sphere",
        "--size",
        "32x24",
        "-o",
        s(&sphere),
        "-q",
    ]);
    assert!(plane.is_file() && sphere.is_file());

    let info = ok(&["info", s(&pca)]);
    assert!(info.contains("PCA") && info.contains("K = 111"), "{info}");
    assert!(info.contains("illum*view") && info.contains("21 illum × 37 view"), "{info}");
    let ij = ok(&["info", s(&pca), "--json"]);
    assert!(ij.contains("\"method\":\"pca\"") && ij.contains("\"name\":\"illum*view\""), "{ij}");
    let tj = ok(&["info", s(&full), "--json"]);
    assert!(tj.contains("\"method\":\"pca\""), "{tj}");

    // The PCA of a full-rank TensorTextures model is the PCA of its data: the same error as the direct fit, and the
    // same renders at held-out directions.
    let tt_full = t.path().join("tt.safetensors");
    ok(&["fit", s(&set), "-o", s(&tt_full), "-q"]);
    assert!(ok(&["info", s(&tt_full), "--json"]).contains("\"method\":\"tensortextures\""));
    let via = t.path().join("via.safetensors");
    let c = ok(&["compress", s(&tt_full), "-o", s(&via), "--method", "pca", "--basis", "111", "--json", "-q"]);
    eprintln!("PCA 111 of the full-rank model: rel. error {} (direct fit {rel})", json_num(&c, "rel_error"));
    assert!((json_num(&c, "rel_error") - rel).abs() <= 0.02 * rel, "{c} vs {j}");
    let ev = ok(&["eval", s(&via), s(&held), "--json"]);
    assert!((json_num(&ev, "psnr") - json_num(&e, "psnr")).abs() < 0.05, "{ev} vs {e}");
}

#[test]
fn bad_pca_arguments_fail_clearly_and_write_nothing() {
    let t = tempfile::tempdir().unwrap();
    let set = coins_set(t.path(), &[]);
    let out = t.path().join("out.safetensors");
    let o = s(&out);
    fails(&["fit", s(&set), "-o", o, "--method", "pca", "--basis", "0"], "--basis 0");
    let e = fails(&["fit", s(&set), "-o", o, "--method", "pca", "--basis", "778"], "--basis 778");
    assert!(e.contains("777"), "{e}");
    fails(&["fit", s(&set), "-o", o, "--method", "pca", "--illum-rank", "3"], "--illum-rank 3");
    fails(&["fit", s(&set), "-o", o, "--method", "pca", "--basis", "9", "--view-rank", "3"], "--view-rank 3");
    fails(&["fit", s(&set), "-o", o, "--basis", "9"], "--method pca");
    fails(&["fit", s(&set), "-o", o, "--method", "svd"], "--method");
    assert!(!out.exists());

    let model = t.path().join("m.safetensors");
    ok(&["fit", s(&set), "-o", s(&model), "--illum-rank", "3", "--view-rank", "5", "-q"]);
    // A rank-3 × 5 model holds 15 basis images: no PCA of it has more.
    let e = fails(&["compress", s(&model), "-o", o, "--method", "pca", "--basis", "16"], "--basis 16");
    assert!(e.contains("15"), "{e}");
    fails(&["compress", s(&model), "-o", o, "--method", "pca", "--report", s(&t.path().join("r"))], "--report");
    assert!(!out.exists());
}

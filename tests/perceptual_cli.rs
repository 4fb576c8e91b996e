//! End-to-end tests of the perceptual metrics (issue 21): `tt eval --json` reports SSIM and ꟻLIP per image and
//! overall, and `tt compress --report --heldout` writes the Fig. 8 table with model bytes and held-out columns whose
//! TensorTextures row agrees with `tt eval` of the compressed model.

mod common;

use std::path::{Path, PathBuf};

use common::{coins_set, ok, s, tt};
use serde_json::Value;

fn json(text: &str) -> Value {
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} missing or not a number in {v}"))
}

/// A small coins set (12² texels, the paper's 37 × 21 directions) with 4 held-out pairs, fitted at full rank.
fn fitted(dir: &Path, extra: &[&str]) -> (PathBuf, PathBuf, PathBuf) {
    let set = coins_set(dir, extra);
    let full = dir.join("full.safetensors");
    ok(&["fit", s(&set), "-o", s(&full), "-q"]);
    (set.clone(), set.with_file_name("set-heldout"), full)
}

#[test]
fn eval_json_has_ssim_and_flip_per_image_and_overall() {
    let t = tempfile::tempdir().unwrap();
    let (set, held, full) = fitted(t.path(), &[]);
    let e = json(&ok(&["eval", s(&full), s(&held), "--json"]));
    let images = e["images"].as_array().unwrap();
    assert_eq!(images.len(), 4, "{e}");
    let (mut ssim, mut flip) = (0.0, 0.0);
    for i in images {
        let (si, fi) = (num(i, "ssim"), num(i, "flip"));
        assert!(si > 0.0 && si < 1.0 && fi > 0.0 && fi < 1.0, "{i}");
        ssim += si / 4.0;
        flip += fi / 4.0;
    }
    // The overall figures are the means over the images.
    assert!((num(&e, "ssim") - ssim).abs() < 1e-12 && (num(&e, "flip") - flip).abs() < 1e-12, "{e}");
    // At the sampled directions a full-rank model reproduces the images up to 8-bit rounding.
    let e = json(&ok(&["eval", s(&full), s(&set), "--json", "--interp", "barycentric"]));
    assert_eq!(e["images"].as_array().unwrap().len(), 21 * 37);
    assert!(num(&e, "ssim") > 0.999 && num(&e, "flip") < 1e-3, "{}", e["ssim"]);
    let text = ok(&["eval", s(&full), s(&held)]);
    assert!(text.contains("SSIM") && text.contains("ꟻLIP") && text.contains("means over the images"), "{text}");
}

#[test]
fn compress_report_heldout_has_the_new_columns_and_agrees_with_eval() {
    let t = tempfile::tempdir().unwrap();
    let (_, held, full) = fitted(t.path(), &[]);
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
        "--heldout",
        s(&held),
        "--interp",
        "barycentric",
        "--json",
    ]);
    let c = json(&c);
    let table = json(&std::fs::read_to_string(report.join("table.json")).unwrap());
    assert_eq!(&table, &c["report"]["table"]);
    let rows = table.as_array().unwrap();
    // Fig. 8's pairs for 21 × 37, scaled: (1, 37), (3, 37), (4, 31), (5, 30), (21, 2); each with PCA.
    assert_eq!(rows.len(), 10, "{table}");
    for r in rows {
        let h = &r["heldout"];
        for key in ["rms", "psnr", "ssim", "flip"] {
            assert!(h[key].as_f64().is_some(), "held-out {key} missing: {r}");
        }
        assert!(num(r, "model_bytes") > 0.0 && num(r, "ssim") > 0.0 && num(r, "flip") >= 0.0, "{r}");
    }
    // The TensorTextures row at the requested ranks: its held-out figures are those of the compressed model
    // rendered by `tt eval` with the same interpolation (barycentric, given to both: the default `auto` is
    // cross-validated on each command's own model), through the renderer's own path.
    let tt_row = rows.iter().find(|r| r["illum_rank"] == 5 && r["view_rank"] == 30).unwrap();
    let e = json(&ok(&["eval", s(&small), s(&held), "--json", "--interp", "barycentric"]));
    let h = &tt_row["heldout"];
    for key in ["rms", "ssim", "flip"] {
        assert!((num(h, key) - num(&e, key)).abs() < 2e-3, "{key}: report {} vs eval {}", h[key], e[key]);
    }
    // Its model bytes are the file's tensors: the file adds only its header (with its reserved metadata room) and
    // the small σ / direction tensors.
    let file = std::fs::metadata(&small).unwrap().len() as f64;
    let bytes = num(tt_row, "model_bytes");
    let slack = (tt_io::model_file::META_ROOM + 16384) as f64;
    assert!(bytes < file && file - bytes < slack, "model bytes {bytes} for a {file}-byte file");
    // PCA's row at the same basis count: basis [texels, 150] + coefficients [777, 150].
    let pca_row = rows.iter().find(|r| r["method"] == "PCA" && r["basis"] == 150).unwrap();
    assert_eq!(num(pca_row, "model_bytes"), (12 * 12 * 3 * 150 * 4 + 777 * 150 * 8) as f64);
    let md = std::fs::read_to_string(report.join("table.md")).unwrap();
    for col in ["model bytes", "SSIM", "ꟻLIP", "held-out RMS", "held-out PSNR", "held-out SSIM", "held-out ꟻLIP"] {
        assert!(md.contains(col), "{col} missing: {md}");
    }
    let sheet = image::open(report.join("sheet.png")).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (5 * 12 + 4 * 8, 12), "five panels: 3 images and 2 ꟻLIP maps");
    // `--interp` blends both methods' held-out directions with another interpolant: the TensorTextures row is then
    // `tt eval --interp` of the same model, and differs from the barycentric figures.
    let r3 = t.path().join("report3");
    let small3 = t.path().join("small3.safetensors");
    let args = ["--illum-rank", "5", "--view-rank", "30", "--report", s(&r3), "--heldout", s(&held)];
    let c3 =
        json(&ok(&[&["compress", s(&full), "-o", s(&small3)][..], &args, &["--interp", "natural", "--json"]].concat()));
    let row3 = c3["report"]["table"].as_array().unwrap().iter().find(|r| r["illum_rank"] == 5 && r["view_rank"] == 30);
    let h3 = &row3.unwrap()["heldout"];
    let e3 = json(&ok(&["eval", s(&small3), s(&held), "--json", "--interp", "natural"]));
    assert!((num(h3, "rms") - num(&e3, "rms")).abs() < 2e-3, "natural: report {} vs eval {}", h3["rms"], e3["rms"]);
    assert!((num(h3, "rms") - num(h, "rms")).abs() > 1e-3, "natural {} = barycentric {}", h3["rms"], h["rms"]);
    let o = tt(&["compress", s(&full), "-o", s(&small3), "--report", s(&r3), "--interp", "natural"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--heldout"));
    // Without --heldout there are no held-out figures; --heldout needs an existing folder.
    let r2 = t.path().join("report2");
    let c = json(&ok(&["compress", s(&full), "-o", s(&small), "--illum-rank", "3", "--report", s(&r2), "--json"]));
    assert!(c["report"]["table"].as_array().unwrap().iter().all(|r| r["heldout"].is_null()));
    let o = tt(&["compress", s(&full), "-o", s(&small), "--report", s(&r2), "--heldout", s(&t.path().join("nope"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--heldout") && !err.contains("panicked"), "{err}");
}

#[test]
fn hdr_eval_reports_flip_of_the_displayed_images() {
    let t = tempfile::tempdir().unwrap();
    let (_, held, full) = fitted(t.path(), &["--format", "exr"]);
    let e = json(&ok(&["eval", s(&full), s(&held), "--json"]));
    assert!(num(&e, "ssim") > 0.0 && num(&e, "ssim") <= 1.0 && num(&e, "flip") > 0.0, "{e}");
    let text = ok(&["eval", s(&full), s(&held)]);
    assert!(text.contains("sRGB-encoded, LDR-ꟻLIP"), "{text}");
}

//! The report's writers: the table as Markdown and JSON, and the report folder (`report.md`, `table.md`,
//! `table.json`, with the pictures of [`super::sheet`]).

use super::heldout::Heldout;
use std::path::Path;

use tt_core::hooi::HooiOptions;
use tt_core::pca::pca_of_basis;
use tt_core::TensorTexture;
use tt_io::write::write_atomic_bytes;

use super::design::{mode_indices, TRAINING_SUBSET};
use super::sheet::{sample_images, write_pictures};
use super::table::fig8_table;
use super::types::{Fig8Report, Fig8Row};
use crate::error::{ReportError, Result};
use crate::json::Json;
use crate::metrics::{flip_mean, images, ssim, Rgb8};
use crate::progress::Progress;

/// `x` with `decimals` decimals, or `–` when not finite.
fn num(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        "–".to_string()
    }
}

/// The table as Markdown: the held-out columns only when some row has them.
pub fn table_markdown(rows: &[Fig8Row]) -> String {
    let held = rows.iter().any(|r| r.heldout.is_some());
    let mut md =
        String::from("| method | views × illums | basis vectors | compression | model bytes | RMS | SSIM | ꟻLIP |");
    let mut rule = String::from("|---|---|---|---|---|---|---|---|");
    if held {
        md.push_str(" held-out RMS | held-out PSNR | held-out SSIM | held-out ꟻLIP |");
        rule.push_str("---|---|---|---|");
    }
    md.push('\n');
    md.push_str(&rule);
    md.push('\n');
    for r in rows {
        let ranks = match r.ranks {
            None => "—".to_string(),
            Some((illum, view)) => format!("{view} × {illum}"),
        };
        md.push_str(&format!(
            "| {} | {} | {} | {:.1}% | {} | {:.3} | {} | {} |",
            r.method.name(),
            ranks,
            r.basis,
            100.0 * r.compression,
            r.bytes,
            r.rms,
            num(r.ssim, 4),
            num(r.flip, 4)
        ));
        if held {
            match r.heldout {
                Some(h) => md.push_str(&format!(
                    " {:.3} | {} dB | {} | {} |",
                    h.rms,
                    num(h.psnr, 2),
                    num(h.ssim, 4),
                    num(h.flip, 4)
                )),
                None => md.push_str(" – | – | – | – |"),
            }
        }
        md.push('\n');
    }
    md
}

/// The table as JSON (`illum_rank` / `view_rank` null for PCA; `heldout` null without a held-out folder).
pub fn table_json(rows: &[Fig8Row]) -> Json {
    Json::Arr(
        rows.iter()
            .map(|r| {
                let (i, v) = match r.ranks {
                    Some((i, v)) => (Json::from(i), Json::from(v)),
                    None => (Json::Null, Json::Null),
                };
                let heldout = r.heldout.map_or(Json::Null, |h| {
                    Json::obj([
                        ("rms", Json::from(h.rms)),
                        ("psnr", Json::from(h.psnr)),
                        ("ssim", Json::from(h.ssim)),
                        ("flip", Json::from(h.flip)),
                    ])
                });
                Json::obj([
                    ("method", Json::from(r.method.name())),
                    ("illum_rank", i),
                    ("view_rank", v),
                    ("basis", Json::from(r.basis)),
                    ("compression", Json::from(r.compression)),
                    ("model_bytes", Json::from(r.bytes as f64)),
                    ("rms", Json::from(r.rms)),
                    ("ssim", Json::from(r.ssim)),
                    ("flip", Json::from(r.flip)),
                    ("heldout", heldout),
                ])
            })
            .collect(),
    )
}

/// Writes the report folder for `input` compressed to `compressed`; `heldout` adds the held-out columns (see
/// [`fig8_table`]).
pub fn write_report(
    input: &TensorTexture,
    compressed: &TensorTexture,
    dir: &Path,
    hooi_opts: &HooiOptions,
    heldout: Option<Heldout<'_>>,
    progress: &dyn Progress,
) -> Result<Fig8Report> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::CreateDir {
        what: "report",
        path: dir.into(),
        source,
    })?;
    progress.begin("PCA of the image Gram", None);
    let table = pca_of_basis(&input.basis)
        .map_err(ReportError::from)
        .and_then(|pca| Ok((fig8_table(input, compressed, &pca, hooi_opts, heldout, progress)?, pca)));
    progress.end();
    let (rows, pca) = table?;
    let md = table_markdown(&rows);
    write_atomic_bytes(&dir.join("table.md"), md.as_bytes())?;
    write_atomic_bytes(&dir.join("table.json"), format!("{}\n", table_json(&rows)).as_bytes())?;
    let (il, vw) = mode_indices(input);
    let f = input.format;
    let sample = sample_images(input, compressed, &pca)?;
    let (k, li, vi) = (sample.eigentextures, sample.light, sample.view);
    write_pictures(dir, input, &sample)?;
    let light = input.modes[il].directions[li];
    let view = input.modes[vw].directions[vi];
    let req = (compressed.modes[il].rank(), compressed.modes[vw].rank());
    let shown = |i: usize| Rgb8::from_stored(&sample.images[i], &f);
    let (s0, s1, s2) = (shown(0), shown(1), shown(2));
    let held_text = match heldout {
        Some(h) => format!(
            " The held-out columns compare renders at the novel directions of {} with its images: TensorTextures \
             blends the rows of its mode matrices, PCA its sampled coefficient vectors, both with the same {} \
             weights of the view and light hemispheres (w_l · w_v for PCA).",
            h.dir.display(),
            h.interp.name()
        ),
        None => String::new(),
    };
    let report = format!(
        "# TensorTextures vs PCA (Fig. 8)\n\n\
         Compression is the paper's measure, 1 − basis vectors / images ({} images); model bytes are the basis \
         ({} values) plus the f64 mode matrices (PCA: the coefficients [samples, k]). RMS is on the images' \
         0–{} scale, over all samples, relative to the data the input model represents (exact for a full-rank \
         input). SSIM and ꟻLIP (LDR-ꟻLIP at 67 pixels per degree) compare the 8-bit sRGB images as displayed{}, \
         as means over {} training samples evenly spaced over the sample index.{held_text}\n\n{md}\n\
         ![sheet](sheet.png)\n\n\
         `sheet.png`: the sample at view (θ {:.0}°, φ {:.0}°) and light (θ {:.0}°, φ {:.0}°): input model | PCA with \
         {k} eigentextures | TensorTextures {} views × {} illums | ꟻLIP of PCA | ꟻLIP of TensorTextures (magma: \
         black 0, yellow 1). Here PCA has SSIM {:.4} and ꟻLIP {:.4}, TensorTextures SSIM {:.4} and ꟻLIP {:.4}.\n\n\
         ![spectra](spectra.png)\n\n\
         `spectra.png`: σ of the view mode (blue) and the illumination mode (orange), log scale, normalised to the \
         largest.\n",
        images(input),
        crate::metrics::basis_dtype(compressed),
        f.encoding.scale(),
        if f.encoding == tt_core::ValueEncoding::Float {
            " (float values clamped to [0, 1] and sRGB-encoded, as `tt render` writes PNG)"
        } else {
            ""
        },
        TRAINING_SUBSET.min(images(input)),
        view.theta_deg(),
        view.phi_deg(),
        light.theta_deg(),
        light.phi_deg(),
        req.1,
        req.0,
        ssim(&s0, &s1),
        flip_mean(&sample.flip_maps[0]),
        ssim(&s0, &s2),
        flip_mean(&sample.flip_maps[1]),
    );
    write_atomic_bytes(&dir.join("report.md"), report.as_bytes())?;
    Ok(Fig8Report { dir: dir.to_path_buf(), rows })
}

#[cfg(test)]
mod tests {
    use super::super::types::{HeldOut, Method};
    use super::*;

    #[test]
    fn table_rows_print_views_by_illums() {
        let held = HeldOut { rms: 3.0, psnr: 38.5, ssim: 0.9, flip: 0.05 };
        let rows = [
            Fig8Row {
                method: Method::TensorTextures,
                ranks: Some((11, 37)),
                basis: 407,
                compression: 0.476,
                bytes: 1000,
                rms: 1.5,
                ssim: 0.95,
                flip: 0.0625,
                heldout: Some(held),
            },
            Fig8Row {
                method: Method::Pca,
                ranks: None,
                basis: 407,
                compression: 0.476,
                bytes: 2000,
                rms: 2.25,
                ssim: 0.5,
                flip: 0.125,
                heldout: None,
            },
        ];
        let md = table_markdown(&rows);
        assert!(md.contains("| TensorTextures | 37 × 11 | 407 | 47.6% | 1000 | 1.500 | 0.9500 | 0.0625 | 3.000 | 38.50 dB | 0.9000 | 0.0500 |"), "{md}");
        assert!(md.contains("| PCA | — | 407 | 47.6% | 2000 | 2.250 | 0.5000 | 0.1250 | – | – | – | – |"), "{md}");
        let j = table_json(&rows).to_string();
        assert!(j.starts_with(r#"[{"method":"TensorTextures","illum_rank":11,"view_rank":37,"basis":407"#), "{j}");
        assert!(j.contains(r#""model_bytes":1000,"rms":1.5,"ssim":0.95,"flip":0.0625,"heldout":{"rms":3,"psnr":38.5,"ssim":0.9,"flip":0.05}"#), "{j}");
        assert!(j.contains(r#"{"method":"PCA","illum_rank":null,"view_rank":null"#), "{j}");
        assert!(j.contains(r#""heldout":null"#), "{j}");
        // Without held-out figures the columns go.
        let md = table_markdown(&rows[1..]);
        assert!(!md.contains("held-out") && md.contains("| 2.250 | 0.5000 | 0.1250 |\n"), "{md}");
    }
}

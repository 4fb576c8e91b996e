//! The JSON objects of `tt fit --json`, `tt compress --json` and `tt eval --json`, built from the jobs' summaries
//! (shared by the `tt` binary and the Python package, so both give the same keys and values).

use crate::eval::EvalSummary;
use crate::fig8::{table_json, Fig8Report};
use crate::fit::{ModelSummary, StageSeconds};
use crate::json::Json;
use crate::{ILLUM, VIEW};

/// The `timings` object of a fit or compression summary.
pub fn timings_json(t: &StageSeconds) -> Json {
    let mut pairs = Vec::new();
    if let Some(load) = t.load {
        pairs.push(("load", Json::from(load)));
    }
    pairs.push(("decompose", Json::from(t.decompose)));
    if let Some(basis) = t.basis {
        pairs.push(("basis", Json::from(basis)));
    }
    if let Some(g) = t.grams {
        pairs.push(("grams", Json::from(g)));
    }
    if let Some(d) = t.decode_threads {
        pairs.push(("decode_thread_seconds", Json::from(d)));
    }
    Json::obj(pairs)
}

/// The `report` object: the Fig. 8 folder and its table.
pub fn report_json(r: &Fig8Report) -> Json {
    Json::obj([("dir", Json::from(r.dir.display().to_string())), ("table", table_json(&r.rows))])
}

/// The JSON object of `tt fit --json` / `tt compress --json`.
pub fn model_json(s: &ModelSummary) -> Json {
    let mut pairs: Vec<(&str, Json)> = vec![
        ("illum_rank", s.rank(ILLUM).into()),
        ("view_rank", s.rank(VIEW).into()),
        ("basis", s.basis.into()),
        ("images", s.images.into()),
        ("compression", s.compression.into()),
        ("rel_error", s.rel_error.into()),
        ("error_bound", s.error_bound.into()),
        ("rms", s.rms.into()),
        ("psnr", s.psnr.into()),
        ("iterations", s.iterations.into()),
        ("seconds", s.seconds.into()),
        ("timings", timings_json(&s.timings)),
        ("model", s.model.display().to_string().into()),
        ("model_bytes", (s.model_bytes as f64).into()),
        ("raw_bytes", (s.raw_bytes as f64).into()),
        ("basis_dtype", s.basis_dtype.into()),
    ];
    if let Some(n) = s.ignored_files {
        pairs.push(("ignored_files", n.into()));
    }
    if let Some(p) = &s.data_path {
        pairs.push(("data_path", p.as_str().into()));
    }
    if let Some(r) = &s.report {
        pairs.push(("report", report_json(r)));
    }
    Json::obj(pairs)
}

/// The JSON object of `tt eval --json`.
pub fn eval_json(s: &EvalSummary) -> Json {
    let images = s
        .images
        .iter()
        .map(|i| {
            Json::obj([
                ("file", Json::from(i.name.as_str())),
                ("rms", Json::from(i.rms)),
                ("psnr", Json::from(i.psnr)),
                ("ssim", Json::from(i.ssim)),
                ("flip", Json::from(i.flip)),
            ])
        })
        .collect();
    Json::obj([
        ("rms", Json::from(s.rms)),
        ("psnr", Json::from(s.psnr)),
        ("ssim", Json::from(s.ssim)),
        ("flip", Json::from(s.flip)),
        ("rel_rms", Json::from(s.rel_rms)),
        ("interp", Json::from(s.interp.name())),
        ("scale", Json::from(s.scale)),
        ("images", Json::Arr(images)),
    ])
}

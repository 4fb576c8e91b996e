//! Presentation: every line `tt` prints on stdout, as text or as one JSON object, from the jobs' typed summaries.
//! A closed stdout (`tt info m | head -1`) is not an error: write results are ignored instead of panicking.

use std::io::Write as _;
use std::path::PathBuf;

use tt_report::demo::DemoSummary;
use tt_report::eval::EvalSummary;
use tt_report::fit::ModelSummary;
use tt_report::info::ModelInfo;
use tt_report::json::Json;
pub use tt_report::summary_json::{eval_json, model_json};
use tt_report::{ILLUM, VIEW};
use tt_synth::WriteSummary;

/// Prints one line on stdout.
fn say(line: impl std::fmt::Display) {
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// `tt fit` / `tt compress`.
pub fn model_summary(s: &ModelSummary, heading: &str, as_json: bool) {
    if as_json {
        say(model_json(s));
        return;
    }
    let ranks: Vec<String> = s.ranks.iter().map(|m| format!("{} {}/{}", m.name, m.rank, m.samples)).collect();
    say(heading);
    say(format_args!("  ranks         {}", ranks.join(", ")));
    say(format_args!(
        "  basis         {} vectors for {} images ({:.1}% compression, paper's measure)",
        s.basis,
        s.images,
        100.0 * s.compression
    ));
    let (mb, rb) = (s.model_bytes as f64, s.raw_bytes as f64);
    say(format_args!(
        "  model file    {:.1} MB ({:.1}% of the raw {:.1} MB of samples)",
        mb / 1e6,
        100.0 * mb / rb,
        rb / 1e6
    ));
    say(format_args!("  rel. error    {:.6} (eq. 3), bound {:.6} (eq. 4)", s.rel_error, s.error_bound));
    say(format_args!(
        "  RMS           {:.4} on the images' 0–{} scale (PSNR {:.2} dB){}",
        s.rms,
        s.scale,
        s.psnr,
        if s.linearized { ", in linear light" } else { "" }
    ));
    say(format_args!("  HOOI          {} iteration(s)", s.iterations));
    say(format_args!("  time          {:.2} s", s.seconds));
    if let Some(p) = &s.data_path {
        say(format_args!("  data          {p}"));
        let t = &s.timings;
        let secs = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{x:.2} s"));
        let mut line = format!("  stages        load {}, decompose {:.2} s", secs(t.load), t.decompose);
        if let Some(g) = t.grams {
            line += &format!(" (Grams + N-mode SVD {g:.2} s)");
        }
        line += &format!(", basis {}", secs(t.basis));
        if let Some(d) = t.decode_threads {
            line += &format!(" (reading blocks {d:.2} thread-seconds)");
        }
        say(line);
    }
    if let Some(n) = s.ignored_files.filter(|&n| n > 0) {
        say(format_args!("  ignored       {n} file(s) without angles in their names"));
    }
    if let Some(r) = &s.report {
        say(format_args!("  report        {}", r.dir.join("report.md").display()));
    }
}

/// `tt render`: the written files.
pub fn files(written: &[PathBuf]) {
    for w in written {
        say(w.display());
    }
}

/// `tt eval`.
pub fn eval(s: &EvalSummary, as_json: bool) {
    if as_json {
        say(eval_json(s));
        return;
    }
    for i in &s.images {
        say(format_args!("{:>10.4} RMS {:>7.2} dB  SSIM {:.4}  ꟻLIP {:.4}  {}", i.rms, i.psnr, i.ssim, i.flip, i.name));
    }
    say(format_args!(
        "overall: RMS {:.4} on the 0–{} scale, PSNR {:.2} dB over {} image(s) ({} interpolation)",
        s.rms,
        s.scale,
        s.psnr,
        s.images.len(),
        s.interp.name()
    ));
    say(format_args!(
        "overall: SSIM {:.4}, ꟻLIP {:.4} (means over the images, on the 8-bit sRGB images as displayed{})",
        s.ssim,
        s.flip,
        if s.scale == 1.0 { "; float values clamped to [0, 1] and sRGB-encoded, LDR-ꟻLIP" } else { "" }
    ));
    if s.scale == 1.0 {
        say(format_args!("relative RMS error ‖d − d̂‖/‖d‖ {:.4} (PSNR takes 1.0 as the peak of float data)", s.rel_rms));
    }
}

/// The JSON object of `tt info --json`.
pub fn info_json(i: &ModelInfo) -> Json {
    let modes = i
        .modes
        .iter()
        .map(|m| {
            Json::obj([
                ("name", Json::from(m.name.as_str())),
                ("directions", Json::from(m.directions)),
                ("rank", Json::from(m.rank)),
                ("sigma", Json::from(m.sigma.clone())),
                (
                    "merges",
                    Json::Arr(
                        m.merges
                            .iter()
                            .map(|(n, d)| Json::obj([("name", Json::from(n.as_str())), ("directions", Json::from(*d))]))
                            .collect(),
                    ),
                ),
            ])
        })
        .collect();
    let f = i.format;
    Json::obj([
        ("file", Json::from(i.file.display().to_string())),
        ("colour_space", i.colour_space.as_deref().map_or(Json::Null, Json::from)),
        ("file_bytes", Json::from(i.file_bytes as f64)),
        ("format_version", Json::from(i.format_version as usize)),
        ("tool_version", Json::from(i.tool_version.as_str())),
        ("width", Json::from(f.width)),
        ("height", Json::from(f.height)),
        ("channels", Json::from(f.channels)),
        ("encoding", Json::from(f.encoding.name())),
        ("linearized", Json::from(f.linearized)),
        ("method", Json::from(i.method)),
        ("basis", Json::from(i.basis)),
        ("basis_dtype", Json::from(i.basis_dtype)),
        ("images", Json::from(i.images)),
        ("compression", Json::from(i.compression)),
        ("rel_error", Json::from(i.rel_error)),
        ("error_bound", Json::from(i.error_bound)),
        ("rms", Json::from(i.rms)),
        ("iterations", Json::from(i.iterations)),
        ("modes", Json::Arr(modes)),
    ])
}

/// `tt info`.
pub fn info(i: &ModelInfo, as_json: bool) {
    if as_json {
        say(info_json(i));
        return;
    }
    let f = i.format;
    say(i.file.display());
    say(format_args!(
        "  file          {:.2} MB, format version {}, written by {}",
        i.file_bytes as f64 / 1e6,
        i.format_version,
        i.tool_version
    ));
    if let Some(s) = &i.source {
        say(format_args!("  source        {s}"));
    }
    say(format_args!(
        "  images        {}×{}, {} channel(s), {}{}",
        f.width,
        f.height,
        f.channels,
        f.encoding.name(),
        if f.linearized { ", fitted in linear light" } else { "" }
    ));
    if let Some(c) = &i.colour_space {
        let described = tt_io::colour::ColourSpace::from_name(c).map_or(c.as_str(), |cs| cs.describe());
        say(format_args!("  colour space  {described}"));
    }
    if i.method == "pca" {
        say(format_args!("  method        PCA (eigentextures), K = {} basis images", i.basis));
    } else {
        say(format_args!("  method        TensorTextures"));
    }
    say(format_args!(
        "  basis         {} vectors ({}), {:.1}% compression of {} images",
        i.basis,
        i.basis_dtype,
        100.0 * i.compression,
        i.images
    ));
    say(format_args!(
        "  rel. error    {:.6} (eq. 3), bound {:.6} (eq. 4), {} HOOI iteration(s)",
        i.rel_error, i.error_bound, i.iterations
    ));
    for m in &i.modes {
        let shown: Vec<String> = m.sigma.iter().take(8).map(|s| format!("{s:.4}")).collect();
        if !m.merges.is_empty() {
            let merged: Vec<String> = m.merges.iter().map(|(n, d)| format!("{d} {n}")).collect();
            say(format_args!(
                "  mode {} (joint: {} directions = {} samples), rank {}, σ = {}{}",
                m.name,
                merged.join(" × "),
                m.directions,
                m.rank,
                shown.join(" "),
                if m.sigma.len() > 8 { " …" } else { "" }
            ));
            continue;
        }
        say(format_args!(
            "  mode {:<8} {} directions, rank {}, σ = {}{}",
            m.name,
            m.directions,
            m.rank,
            shown.join(" "),
            if m.sigma.len() > 8 { " …" } else { "" }
        ));
    }
}

/// `tt info FILE.btf`.
pub fn btf_info(i: &tt_io::btf::BtfInfo, path: &std::path::Path, as_json: bool) {
    if !as_json {
        say(tt_io::btf::describe(i, path).trim_end());
        return;
    }
    let comps: Vec<Json> = i.channels.iter().map(|c| Json::from(c.components)).collect();
    say(Json::obj([
        ("file", Json::from(path.display().to_string())),
        ("file_bytes", Json::from(i.file_bytes as f64)),
        ("signature", Json::from(i.signature.as_str())),
        ("version", Json::from(i.version as usize)),
        ("views", Json::from(i.views.len())),
        ("lights", Json::from(i.lights.len())),
        ("width", Json::from(i.width)),
        ("height", Json::from(i.height)),
        ("channels", Json::from(i.channel_names.len())),
        ("components", Json::Arr(comps)),
        ("colour_model", Json::from(i.colour_model as f64)),
        ("cosine_flag", Json::from(i.cosine_flag)),
        ("decoded_bytes", Json::from(i.decoded_bytes() as f64)),
    ]));
}

/// `tt synth`.
pub fn synth(s: &WriteSummary) {
    say(format_args!("wrote {} images to {} in {:.1} s", s.images, s.out_dir.display(), s.seconds));
    if let Some(h) = &s.heldout_dir {
        say(format_args!("wrote {} held-out images to {}", s.heldout, h.display()));
    }
}

/// `tt view`: the page's address, and whether a browser was opened on it.
pub fn view(url: &str, asked_to_open: bool, opened: bool) {
    say(format_args!("tt view: {url} (Ctrl-C stops)"));
    if asked_to_open && !opened {
        say("no browser found to open; visit the address above");
    }
}

/// The figures of a fit or compression on one line, for the demo.
fn brief(s: &ModelSummary) -> String {
    format!(
        "rel. error {:.4} (eq. 4 bound {:.4}), RMS {:.3}, PSNR {:.2} dB, {:.1}% compression, {:.2} s",
        s.rel_error,
        s.error_bound,
        s.rms,
        s.psnr,
        100.0 * s.compression,
        s.seconds
    )
}

/// `tt demo`.
pub fn demo(d: &DemoSummary) {
    say("tt demo: the TensorTextures pipeline on built-in synthetic coins (no downloads)");
    let line = |l: std::fmt::Arguments<'_>| say(format_args!("  {l}"));
    let s = &d.synth;
    line(format_args!(
        "synth    {} coins images at {}² (37 views × 21 lights) + {} held-out, {:.1} s → {}",
        s.images,
        d.res,
        s.heldout,
        s.seconds,
        s.out_dir.display()
    ));
    let (f, c) = (&d.fit, &d.compress);
    line(format_args!("fit      full rank {}×{}: {} → {}", f.rank(ILLUM), f.rank(VIEW), brief(f), f.model.display()));
    line(format_args!(
        "compress {} illums × {} views (the paper's): {} → {}",
        c.rank(ILLUM),
        c.rank(VIEW),
        brief(c),
        c.model.display()
    ));
    if let Some(r) = &c.report {
        line(format_args!("report   {}", r.dir.join("report.md").display()));
    }
    let deg = |d: &tt_core::Direction| format!("({:.0}°, {:.0}°)", d.theta_deg(), d.phi_deg());
    for r in &d.renders {
        let last = r.files.last().map(|x| x.display().to_string()).unwrap_or_default();
        match (r.surface, r.frames) {
            (None, 0) => {
                line(format_args!("render   plane, novel view {}, light {} → {last}", deg(&r.view), deg(&r.light)))
            }
            (Some(s), 0) => line(format_args!(
                "render   {} (eq. 9), view {}, light {} → {last}",
                s.name(),
                deg(&r.view),
                deg(&r.light)
            )),
            (_, n) => line(format_args!("render   light orbit, {n} frames + GIF → {last}")),
        }
    }
    for e in &d.evals {
        line(format_args!(
            "eval     {:<9} at {} held-out directions, {:<11}: RMS {:.3} (0–255), PSNR {:.2} dB",
            e.model,
            d.heldout,
            e.summary.interp.name(),
            e.summary.rms,
            e.summary.psnr
        ));
    }
    say(format_args!("  done in {:.1} s; pictures: {}", d.seconds, d.out.display()));
}

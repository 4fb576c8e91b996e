//! Shared by the browser test and the frame-rate example: a fitted synthetic model, headless Chromium, PSNR.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tt_core::fit::{fit, FitOptions};
use tt_core::mode::{ILLUM, VIEW};
use tt_core::pca::fit_pca;
use tt_core::{ImageFormat, MergedMode, TensorTexture, ValueEncoding};
use tt_synth::{Synth, SynthOptions};

/// A full-rank fit of the synthetic coins at `res`² texels over the paper's 37 views × 21 lights.
pub fn synth_model(res: usize) -> TensorTexture {
    let synth = Synth::new(SynthOptions { res, ..SynthOptions::default() }).unwrap();
    let (views, lights) = tt_synth::paper_directions();
    let d = synth.tensor(&views, &lights).unwrap();
    let f = fit(&d, &[ILLUM, VIEW], &FitOptions::default()).unwrap();
    let format =
        ImageFormat { width: res, height: res, channels: 3, encoding: ValueEncoding::Unorm8, linearized: false };
    f.into_model(format, vec![(ILLUM.into(), lights), (VIEW.into(), views)]).unwrap()
}

/// The PCA (one joint `illum*view` mode) with `k` components of the synthetic coins at `res`² texels over the
/// paper's 37 views × 21 lights.
pub fn synth_pca(res: usize, k: usize) -> TensorTexture {
    let synth = Synth::new(SynthOptions { res, ..SynthOptions::default() }).unwrap();
    let (views, lights) = tt_synth::paper_directions();
    let d = synth.tensor(&views, &lights).unwrap();
    let merges = vec![
        MergedMode { name: ILLUM.into(), directions: lights },
        MergedMode { name: VIEW.into(), directions: views },
    ];
    let format =
        ImageFormat { width: res, height: res, channels: 3, encoding: ValueEncoding::Unorm8, linearized: false };
    fit_pca(d, merges, format, k, &|_| {}).unwrap().0
}

/// Debian's `chromium` (or `chromium-browser`) on the PATH, or `$TT_CHROMIUM`.
pub fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("TT_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n))).find(|p| p.is_file())
}

/// Headless Chromium with software WebGL (SwiftShader through ANGLE), as root, with a fresh profile.
fn chromium_command(bin: &Path, profile: &Path, w: usize, h: usize) -> Command {
    let mut c = Command::new(bin);
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--force-device-scale-factor=1",
        "--virtual-time-budget=60000",
    ])
    .arg(format!("--user-data-dir={}", profile.display()))
    .arg(format!("--window-size={w},{h}"))
    .stdin(Stdio::null());
    c
}

fn run_with_timeout(mut c: Command, limit: Duration) -> std::process::Output {
    let child = c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("start chromium");
    let id = child.id();
    let start = Instant::now();
    let waiter = std::thread::spawn(move || child.wait_with_output());
    while !waiter.is_finished() {
        if start.elapsed() > limit {
            // Our own child only, by its id.
            let _ = Command::new("kill").arg(id.to_string()).status();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    waiter.join().expect("join").expect("chromium output")
}

/// Loads `url` at a `w × h` window and returns the screenshot as RGBA8.
pub fn screenshot(bin: &Path, url: &str, w: usize, h: usize) -> image::RgbaImage {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("profile");
    std::fs::create_dir(&profile).unwrap();
    let shot = dir.path().join("shot.png");
    let mut c = chromium_command(bin, &profile, w, h);
    c.arg(format!("--screenshot={}", shot.display())).arg(url);
    let out = run_with_timeout(c, Duration::from_secs(180));
    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("no screenshot ({e}); chromium said:\n{}", String::from_utf8_lossy(&out.stderr)));
    img.to_rgba8()
}

/// Loads `url` and returns the DOM after the virtual-time budget (`--dump-dom`).
pub fn dump_dom(bin: &Path, url: &str, w: usize, h: usize) -> String {
    let dir = tempfile::tempdir().unwrap();
    let profile = dir.path().join("profile");
    std::fs::create_dir(&profile).unwrap();
    let mut c = chromium_command(bin, &profile, w, h);
    c.arg("--dump-dom").arg(url);
    let out = run_with_timeout(c, Duration::from_secs(300));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// PSNR in dB (peak 255) over the RGB of the top-left `rgb.width × rgb.height` region of `shot` against `reference`
/// (RGB, row-major, values on 0–255).
pub fn psnr(shot: &image::RgbaImage, width: usize, height: usize, reference: &[f64]) -> f64 {
    let mut se = 0.0;
    for row in 0..height {
        for col in 0..width {
            let p = shot.get_pixel(col as u32, row as u32);
            for k in 0..3 {
                let d = f64::from(p[k]) - reference[(row * width + col) * 3 + k];
                se += d * d;
            }
        }
    }
    let mse = se / (width * height * 3) as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10()
}

/// PSNR in dB (peak 1) and the largest absolute difference over the colour values (alpha skipped) of two float
/// images with `channels` values per pixel, alpha last.
pub fn float_error(a: &[f32], b: &[f32], channels: usize) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let (mut se, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
    for (pa, pb) in a.chunks_exact(channels).zip(b.chunks_exact(channels)) {
        for (&x, &y) in pa[..channels - 1].iter().zip(&pb[..channels - 1]) {
            let d = f64::from(x) - f64::from(y);
            se += d * d;
            max = max.max(d.abs());
            n += 1;
        }
    }
    (10.0 * (1.0 / (se / n.max(1) as f64).max(1e-20)).log10(), max)
}

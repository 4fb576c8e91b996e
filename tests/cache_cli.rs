//! The streamed fit of an image folder over the memory budget (issue 17): the folder is decoded once into a
//! texel-blocked cache on disk and the fit reads it block by block. Checked against the in-memory fit of the same
//! folder (the same rel. error to 1e-12 and mode matrices to 1e-10: both cut their f32 sums at the same texels),
//! the cache gone after a fit and after a failed one, and a folder over the cache disk's free space refused before
//! any image is decoded.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{json_num, s, succeeded};
use tt_io::model_file::load_model;
use tt_report::fit::{fit_folder_with, FitJob};
use tt_report::ReportError;

/// A budget that the in-memory fit of [`synth_set`] exceeds (its peak is about 75 MiB) and the streamed fit, with
/// two threads, fits (about 48 MiB).
const BUDGET: &str = "60M";

fn tt(args: &[&str]) -> Output {
    // Two threads: the streamed fit's estimate counts per-thread buffers.
    Command::new(env!("CARGO_BIN_EXE_tt")).env("RAYON_NUM_THREADS", "2").args(args).output().expect("run tt")
}

fn ok(args: &[&str]) -> String {
    succeeded(args, tt(args))
}

/// A coins set of 192² RGB texels under 9 views × 9 lights: a 35.8 MB data tensor.
fn synth_set(dir: &Path) -> PathBuf {
    let dirs = dir.join("dirs.txt");
    let lines: Vec<String> = [(0, 0), (30, 0), (30, 90), (30, 180), (30, 270), (45, 45), (60, 0), (60, 120), (60, 240)]
        .iter()
        .map(|(t, p)| format!("both {t} {p}"))
        .collect();
    std::fs::write(&dirs, lines.join("\n")).unwrap();
    let set = dir.join("set");
    ok(&["synth", "coins", s(&set), "--res", "192", "--directions", s(&dirs)]);
    set
}

fn files_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()
}

#[test]
fn the_streamed_fit_gives_the_in_memory_model_and_leaves_no_cache() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path());
    let cache = t.path().join("cache");
    std::fs::create_dir(&cache).unwrap();
    let (mem, streamed) = (t.path().join("mem.safetensors"), t.path().join("streamed.safetensors"));
    let ranks = ["--illum-rank", "4", "--view-rank", "6"];
    let mut a = vec!["fit", s(&set), "-o", s(&mem)];
    a.extend(ranks);
    let out_mem = ok(&a);
    assert!(out_mem.contains("in memory"), "{out_mem}");
    let mut a = vec!["--memory", BUDGET, "fit", s(&set), "-o", s(&streamed), "--cache-dir", s(&cache)];
    a.extend(ranks);
    let out = ok(&a);
    assert!(out.contains(&format!("streamed from an on-disk cache at {}", cache.display())), "{out}");
    assert!(files_in(&cache).is_empty(), "cache left behind: {:?}", files_in(&cache));

    let (m, st) = (load_model(&mem).unwrap().model, load_model(&streamed).unwrap().model);
    let (e, es) = (m.stats.rel_error(), st.stats.rel_error());
    // The streamed passes cut their f32 sums at the in-memory passes' texels (tt_core::gram), so the two fits
    // agree to f64 rounding (the issue asks 1e-6 and 1e-5).
    assert!((e - es).abs() <= 1e-12 * e, "rel. error in memory {e} vs streamed {es}");
    assert!(m.stats.iterations >= 1);
    for (a, b) in m.modes.iter().zip(&st.modes) {
        assert_eq!((&a.name, a.u.shape()), (&b.name, b.u.shape()));
        for j in 0..a.u.ncols() {
            // Columns are determined up to sign.
            let sign = if a.u.column(j).dot(&b.u.column(j)) < 0.0 { -1.0 } else { 1.0 };
            let d = (a.u.column(j) - b.u.column(j) * sign).amax();
            assert!(d <= 1e-10, "mode {} column {j} differs by {d}", a.name);
        }
    }

    // JSON names the path too; the same fit again writes the same bytes.
    let first = std::fs::read(&streamed).unwrap();
    let mut a = vec!["--memory", BUDGET, "fit", s(&set), "-o", s(&streamed), "--cache-dir", s(&cache), "--json"];
    a.extend(ranks);
    let j = ok(&a);
    assert!(std::fs::read(&streamed).unwrap() == first, "the streamed fit twice gave different files");
    assert!(j.contains("\"data_path\":\"streamed from an on-disk cache"), "{j}");
    assert!((json_num(&j, "rel_error") - e).abs() <= 1e-9 * e);
}

/// Truncates an image after its first bytes, so that its header reads and its pixels do not.
fn damage(set: &Path) -> String {
    // `tt synth` writes one folder per view (UBO naming).
    let mut files: Vec<PathBuf> = std::fs::read_dir(set)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .flat_map(|d| std::fs::read_dir(d.path()).unwrap().flatten().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    files.sort();
    let victim = &files[files.len() / 2];
    let bytes = std::fs::read(victim).unwrap();
    std::fs::write(victim, &bytes[..bytes.len() / 3]).unwrap();
    victim.file_name().unwrap().to_string_lossy().into_owned()
}

#[test]
fn a_failed_streamed_fit_leaves_no_cache_and_no_model() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path());
    let victim = damage(&set);
    let cache = t.path().join("cache");
    std::fs::create_dir(&cache).unwrap();
    let out = t.path().join("m.safetensors");
    let o = tt(&["--memory", BUDGET, "fit", s(&set), "-o", s(&out), "--cache-dir", s(&cache), "--illum-rank", "4"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains(&victim) && !err.contains("panicked"), "{err}");
    assert!(files_in(&cache).is_empty(), "cache left behind: {:?}", files_in(&cache));
    assert!(!out.exists());
}

#[test]
fn a_folder_over_the_budget_and_the_free_space_is_refused_before_decoding() {
    let t = tempfile::tempdir().unwrap();
    let set = synth_set(t.path());
    // A damaged image: had any image been decoded, the error would name it instead.
    damage(&set);
    let job = FitJob {
        ranks: vec![("illum".into(), 4), ("view".into(), 6)],
        memory: tt_io::budget::MemoryBudget::new(tt_io::budget::parse_size(BUDGET).unwrap()),
        ..FitJob::new(&set, t.path().join("m"))
    };
    // The cache holds the PNGs' 8-bit codes: 8.5 MiB, a quarter of the f32 tensor.
    let free = 5 << 20;
    let e = fit_folder_with(&job, t.path(), Some(free), &tt_report::NoProgress).unwrap_err();
    assert!(matches!(e, ReportError::FitBudget(tt_io::fit_plan::FitBudgetError::Space { .. })), "{e}");
    let msg = e.to_string();
    for part in ["8.5 MiB", "5.0 MiB free", "60.0 MiB", "--memory", "--cache-dir"] {
        assert!(msg.contains(part), "{part:?} not in {msg}");
    }
    assert!(files_in(t.path()).iter().all(|f| !f.starts_with(".tt-cache")));
}

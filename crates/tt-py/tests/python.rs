//! Runs the Python package's tests (`crates/tt-py/tests/test_*.py`: the model API and the Mitsuba 3 BSDF) from
//! `cargo test`: sets up a virtual environment under the target folder (maturin, numpy, pytest, mitsuba from the
//! package index; cached between runs), builds the package into it with maturin (reusing this target folder), writes
//! the fixtures with the jobs behind `tt synth`, `tt fit` and `tt render` (the reference renders), and runs pytest.
//! Without Python ≥ 3.9 or the package index, it prints SKIPPED with the reason instead of failing; so it does when
//! `TT_PY_TESTS=skip` (CI's second, scalar-kernel pass: the Python layer has no kernel of its own).

use std::path::{Path, PathBuf};
use std::process::Command;

use tt_core::Direction;
use tt_render::{Interp, Surface};
use tt_report::fit::{fit_folder, FitJob};
use tt_report::render::{render_files, RenderJob};
use tt_report::synth::{synth_set, SynthJob};
use tt_report::NoProgress;
use tt_synth::Preset;

/// What the virtual environment holds; a change here re-installs it.
const REQUIREMENTS: &[&str] = &["maturin>=1.9,<2", "numpy>=1.21", "pytest>=7", "mitsuba==3.9.1"];

fn skip(reason: &str) {
    println!("SKIPPED: the Python and Mitsuba tests: {reason}");
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().expect("workspace root")
}

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| workspace().join("target"))
}

/// `python3` (or `$TT_PYTHON`) when it is CPython ≥ 3.9.
fn python() -> Result<String, String> {
    let py = std::env::var("TT_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&py)
        .args(["-c", "import sys; print(sys.version_info >= (3, 9), sys.version.split()[0])"])
        .output()
        .map_err(|e| format!("no Python interpreter ({py}: {e})"))?;
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    if !out.status.success() || !text.starts_with("True") {
        return Err(format!("{py} is not Python ≥ 3.9 ({})", text.trim()));
    }
    Ok(py)
}

/// The cached virtual environment with [`REQUIREMENTS`]; its python.
fn venv(py: &str) -> Result<PathBuf, String> {
    let dir = target_dir().join("tt-py-venv");
    let bin = dir.join("bin").join("python");
    let stamp = dir.join("requirements.txt");
    let want = REQUIREMENTS.join("\n");
    if bin.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(&want) {
        return Ok(bin);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let st = Command::new(py).args(["-m", "venv"]).arg(&dir).status().map_err(|e| e.to_string())?;
    if !st.success() {
        return Err(format!("`{py} -m venv` failed (Debian needs python3-venv)"));
    }
    let out = Command::new(&bin)
        .args(["-m", "pip", "install", "--disable-pip-version-check", "-q"])
        .args(REQUIREMENTS)
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string();
        let _ = std::fs::remove_dir_all(&dir);
        return Err(format!("pip could not install {} (no network?): {last}", REQUIREMENTS.join(", ")));
    }
    std::fs::write(&stamp, want).map_err(|e| e.to_string())?;
    Ok(bin)
}

fn deg(t: f64, p: f64) -> Direction {
    Direction::from_degrees(t, p).expect("test direction")
}

/// The reference renders: `tt render`'s job, `(file, view, light, surface, size, interp)`.
type Reference = (&'static str, (f64, f64), (f64, f64), Option<Surface>, (usize, usize), Interp);

const REFERENCES: &[Reference] = &[
    ("plane.exr", (30.0, 45.0), (60.0, 200.0), None, (256, 256), Interp::Auto),
    ("plane_offaxis.exr", (0.0, 0.0), (75.0, 300.0), None, (256, 256), Interp::Barycentric),
    ("sphere.exr", (20.0, 270.0), (45.0, 135.0), Some(Surface::Sphere), (48, 40), Interp::Auto),
    ("cylinder.exr", (35.0, 10.0), (50.0, 60.0), Some(Surface::Cylinder), (40, 48), Interp::NaturalNeighbor),
];

/// The Mitsuba scene's view and light (world = Mitsuba's rectangle frame) and the texture-frame directions of its
/// reference render: Mitsuba's rectangle has ∂p/∂v along world +y, so the texture's +y is world −y and φ flips.
const MITSUBA_VIEW: (f64, f64) = (30.0, 45.0);
const MITSUBA_LIGHT: (f64, f64) = (50.0, 120.0);

fn fixtures(dir: &Path) {
    let mut synth = SynthJob::new(Preset::Coins, dir.join("set"));
    synth.res = 24;
    synth.heldout = 4;
    synth_set(&synth, &NoProgress).expect("synth ldr");
    let mut fit = FitJob::new(dir.join("set"), dir.join("m.safetensors"));
    fit.ranks = vec![("illum".into(), 6), ("view".into(), 12)];
    fit_folder(&fit, &NoProgress).expect("fit ldr");
    let mut hdr = SynthJob::new(Preset::Coins, dir.join("hset"));
    hdr.res = 32;
    hdr.format = tt_io::write::ImageFileFormat::Exr;
    synth_set(&hdr, &NoProgress).expect("synth hdr");
    let mut fit = FitJob::new(dir.join("hset"), dir.join("h.safetensors"));
    fit.ranks = vec![("illum".into(), 8), ("view".into(), 16)];
    fit_folder(&fit, &NoProgress).expect("fit hdr");
    let render = |model: &str, out: &str, view: (f64, f64), light: (f64, f64), surface, size, interp| {
        let job = RenderJob {
            model: dir.join(model),
            view: deg(view.0, view.1),
            light: deg(light.0, light.1),
            output: dir.join(out),
            format: tt_io::write::ImageFileFormat::Exr,
            bits: None,
            surface,
            size,
            tile: 1.0,
            interp,
            orbit: None,
            exposure: None,
            memory: Default::default(),
        };
        render_files(&job, &NoProgress).expect("reference render");
    };
    for &(file, view, light, surface, size, interp) in REFERENCES {
        render("m.safetensors", file, view, light, surface, size, interp);
    }
    let flip = |(t, p): (f64, f64)| (t, -p);
    let (v, l) = (flip(MITSUBA_VIEW), flip(MITSUBA_LIGHT));
    render("h.safetensors", "mitsuba_ref_barycentric.exr", v, l, None, (0, 0), Interp::Barycentric);
    render("h.safetensors", "mitsuba_ref_auto.exr", v, l, None, (0, 0), Interp::Auto);
}

/// A libLLVM for Dr.Jit's LLVM backend (Debian's libllvm19 first) when DRJIT_LIBLLVM_PATH is not set.
fn libllvm() -> Option<PathBuf> {
    let dir = Path::new("/usr/lib/x86_64-linux-gnu");
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("libLLVM") && n.contains(".so"))
        })
        .collect();
    found.sort();
    found.iter().find(|p| p.to_string_lossy().contains("19")).or(found.last()).cloned()
}

#[test]
fn python_package_and_mitsuba_bsdf() {
    if std::env::var("TT_PY_TESTS").is_ok_and(|v| v == "skip") {
        return skip("TT_PY_TESTS=skip");
    }
    let py = match python() {
        Ok(p) => p,
        Err(e) => return skip(&e),
    };
    let vpy = match venv(&py) {
        Ok(p) => p,
        Err(e) => return skip(&e),
    };
    let venv_dir = vpy.parent().and_then(Path::parent).expect("venv folder").to_path_buf();
    let path = format!("{}:{}", venv_dir.join("bin").display(), std::env::var("PATH").unwrap_or_default());
    // Build and install the package (maturin reuses this target folder: only tt-py and pyo3 are compiled).
    let st = Command::new(venv_dir.join("bin").join("maturin"))
        .args(["develop", "--release", "--quiet"])
        .current_dir(workspace().join("crates/tt-py"))
        .env("VIRTUAL_ENV", &venv_dir)
        .env("PATH", &path)
        .env("CARGO_TARGET_DIR", target_dir())
        .status()
        .expect("maturin runs");
    assert!(st.success(), "maturin develop failed");
    let tmp = tempfile::tempdir().expect("tempdir");
    fixtures(tmp.path());
    let mut cmd = Command::new(&vpy);
    cmd.args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(workspace().join("crates/tt-py/tests"))
        .env("TT_PY_FIXTURES", tmp.path())
        .env("PATH", &path);
    if std::env::var_os("DRJIT_LIBLLVM_PATH").is_none() {
        if let Some(l) = libllvm() {
            cmd.env("DRJIT_LIBLLVM_PATH", l);
        }
    }
    let st = cmd.status().expect("pytest runs");
    assert!(st.success(), "pytest failed (exit {:?})", st.code());
}

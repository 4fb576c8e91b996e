//! The demo pipeline on built-in synthetic data: synth → fit → compress (with the Fig. 8 report) → render (plane,
//! sphere, a light orbit with its GIF) → evaluate at held-out directions, each step a library call.

use std::path::PathBuf;
use std::time::Instant;
use tt_io::budget::MemoryBudget;

use tt_core::hooi::HooiOptions;
use tt_core::Direction;
use tt_io::write::ImageFileFormat;
use tt_render::{Interp, Surface};
use tt_synth::{Preset, WriteSummary};

use crate::compress::{compress_model, CompressJob};
use crate::error::{ReportError, Result};
use crate::eval::{evaluate, EvalSummary};
use crate::fit::{fit_folder, FitJob, ModelSummary};
use crate::progress::Progress;
use crate::render::{render_files, Orbit, RenderJob};
use crate::synth::{synth_set, SynthJob};
use crate::{ILLUM, VIEW};

/// `demo`'s options.
#[derive(Debug, Clone)]
pub struct DemoJob {
    /// Output folder.
    pub out: PathBuf,
    /// Texels per side of the synthetic coins set.
    pub res: usize,
    /// A quick configuration (24² texels, 6 held-out pairs, 4 frames, 64² surface renders) for tests.
    pub small: bool,
    /// The memory budget of every step (`tt --memory`).
    pub memory: MemoryBudget,
}

/// One render of the demo.
#[derive(Debug, Clone)]
pub struct DemoRender {
    /// The surface, `None` for the texture itself.
    pub surface: Option<Surface>,
    /// View direction.
    pub view: Direction,
    /// Light direction.
    pub light: Direction,
    /// Orbit frames, 0 for a single image.
    pub frames: usize,
    /// The written files (frames, then the GIF).
    pub files: Vec<PathBuf>,
}

/// One evaluation of the demo.
#[derive(Debug, Clone)]
pub struct DemoEval {
    /// Which model: `full rank` or `11×37`.
    pub model: &'static str,
    /// The result.
    pub summary: EvalSummary,
}

/// Everything the demo made.
#[derive(Debug, Clone)]
pub struct DemoSummary {
    /// Texels per side of the set.
    pub res: usize,
    /// The synthetic set.
    pub synth: WriteSummary,
    /// The full-rank fit.
    pub fit: ModelSummary,
    /// The 11 illuminations × 37 views compression (with its report).
    pub compress: ModelSummary,
    /// The renders of the compressed model.
    pub renders: Vec<DemoRender>,
    /// Evaluations of both models at the held-out directions, with thin-plate and barycentric interpolation.
    pub evals: Vec<DemoEval>,
    /// Held-out pairs evaluated.
    pub heldout: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// The output folder.
    pub out: PathBuf,
}

/// Runs the pipeline into `job.out`.
pub fn demo(job: &DemoJob, progress: &dyn Progress) -> Result<DemoSummary> {
    let start = Instant::now();
    let out = &job.out;
    let create = |p: &PathBuf| {
        std::fs::create_dir_all(p).map_err(|source| ReportError::CreateDir { what: "demo", path: p.clone(), source })
    };
    create(out)?;
    let (res, heldout, frames, size) = if job.small { (24, 6, 4, 64) } else { (job.res, 24, 36, 384) };
    let set = out.join("coins");
    let held = out.join("coins-heldout");
    let mut sj = SynthJob::new(Preset::Coins, &set);
    sj.res = res;
    sj.heldout = heldout;
    let synth = synth_set(&sj, progress)?;
    let full = out.join("coins-full.safetensors");
    let fit = fit_folder(&FitJob { memory: job.memory, ..FitJob::new(&set, &full) }, progress)?;
    let small = out.join("coins-11x37.safetensors");
    let cj = CompressJob {
        model: full.clone(),
        output: small.clone(),
        ranks: vec![(ILLUM.to_string(), 11), (VIEW.to_string(), 37)],
        hooi: HooiOptions { max_iter: 25, tol: 1e-6 },
        f16: false,
        report: Some(out.join("report")),
        heldout: None,
        heldout_interp: crate::fig8::HELDOUT_INTERP,
        memory: job.memory,
    };
    let compress = compress_model(&cj, progress)?;
    let deg = |t: f64, p: f64| Direction::new_unchecked(t.to_radians(), p.to_radians());
    let orbit_dir = out.join("orbit");
    let shots = [
        (None, deg(35.0, 20.0), deg(50.0, 200.0), out.join("plane.png"), 0),
        (Some(Surface::Sphere), deg(20.0, 270.0), deg(45.0, 135.0), out.join("sphere.png"), 0),
        (None, deg(30.0, 0.0), deg(60.0, 0.0), orbit_dir.join("orbit.png"), frames),
    ];
    let mut renders = Vec::new();
    for (surface, view, light, output, n) in shots {
        if n > 0 {
            create(&orbit_dir)?;
        }
        let rj = RenderJob {
            model: small.clone(),
            view,
            light,
            output,
            format: ImageFileFormat::Png8,
            bits: None,
            surface,
            size: (size, size),
            tile: 2.0,
            interp: Interp::default(),
            orbit: (n > 0).then_some(Orbit::Light(n)),
            exposure: None,
            memory: job.memory,
        };
        let files = render_files(&rj, progress)?;
        renders.push(DemoRender { surface, view, light, frames: n, files });
    }
    let mut evals = Vec::new();
    for (model, name) in [(&full, "full rank"), (&small, "11×37")] {
        for interp in [Interp::default(), Interp::Barycentric] {
            evals.push(DemoEval { model: name, summary: evaluate(model, &held, interp, &job.memory, progress)? });
        }
    }
    Ok(DemoSummary {
        res,
        synth,
        fit,
        compress,
        renders,
        evals,
        heldout,
        seconds: start.elapsed().as_secs_f64(),
        out: out.clone(),
    })
}
